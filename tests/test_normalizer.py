"""Running observation statistics: merging batches gives the statistics of all the data at once."""

from __future__ import annotations

import jax
import numpy as np

from navjax.agents import normalizer

PRIOR = 1e-4
"""`init`'s pseudo-count: a prior of mean 0 and variance 1 weighing 1e-4 of a sample."""


def data(seed=0, sizes=(1, 7, 100, 33, 2, 250)):
    """Batches of different sizes (one of a single row, whose own variance is 0), per column far
    from the prior's mean 0 and variance 1, and from each other."""
    rng = np.random.default_rng(seed)
    loc, scale = np.array([-5.0, 0.5, 20.0, 0.0]), np.array([0.1, 2.0, 5.0, 1e-3])
    return [loc + scale * rng.standard_normal((n, 4)) for n in sizes]


def merged(batches):
    norm = normalizer.init(batches[0].shape[1])
    update = jax.jit(normalizer.update)
    for batch in batches:
        norm = update(norm, np.asarray(batch, np.float32))
    return jax.tree.map(lambda x: np.asarray(x, np.float64), norm)


def close(got, want, atol, rtol=0.0):
    """Per column: |got - want| <= atol + rtol |want| (atol may differ by column)."""
    error = np.abs(got - want)
    assert np.all(error <= atol + rtol * np.abs(want)), (got, want, error)


def prior_weighted(x):
    """Exact mean and variance of `x` pooled with the prior (count PRIOR, mean 0, variance 1)."""
    total = PRIOR + len(x)
    mean = x.sum(0) / total
    m2 = ((x - mean) ** 2).sum(0) + PRIOR * (1.0 + mean**2)
    return mean, m2 / total, total


def test_merged_batches_match_statistics_of_all_data():
    batches = data()
    x = np.concatenate(batches).astype(np.float32).astype(np.float64)  # the values the normaliser saw
    norm = merged(batches)
    mean, var, total = prior_weighted(x)
    np.testing.assert_allclose(norm.count, total, rtol=1e-6)
    # float32: the mean to ~10 ulps of the data's magnitude, the variance to 2e-6 relative.
    close(norm.mean, mean, 1e-6 * np.abs(x).max(0))
    close(norm.var, var, 0.0, rtol=2e-6)
    # And numpy's own mean / var of the concatenated data, which the prior moves by ~PRIOR / N of
    # its own weight: the mean by PRIOR |mean| / N, the variance by PRIOR (1 + mean^2) / N.
    prior_shift = PRIOR * (1 + x.mean(0) ** 2) / len(x)
    close(norm.mean, x.mean(0), 1e-6 * np.abs(x).max(0) + prior_shift)
    close(norm.var, x.var(0), prior_shift, rtol=2e-6)


def test_merge_order_and_batching_do_not_matter():
    batches = data(seed=1)
    x = np.concatenate(batches).astype(np.float32).astype(np.float64)
    one_go, reversed_order = merged([x]), merged(batches[::-1])
    prior_shift = PRIOR * (1 + x.mean(0) ** 2) / len(x)
    for norm in (one_go, reversed_order, merged(batches)):
        close(norm.mean, x.mean(0), 1e-6 * np.abs(x).max(0) + prior_shift)
        close(norm.var, x.var(0), prior_shift, rtol=2e-6)
