"""Running observation normalisation (mean and variance merged batch by batch)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class Normalizer:
    mean: jax.Array
    var: jax.Array
    count: jax.Array


def init(size: int) -> Normalizer:
    return Normalizer(mean=jnp.zeros(size), var=jnp.ones(size), count=jnp.array(1e-4, jnp.float32))


def update(norm: Normalizer, batch: jax.Array) -> Normalizer:
    """Merge the statistics of `batch` (N, size) (Chan et al.'s parallel variance formula)."""
    batch_mean, batch_var, n = jnp.mean(batch, 0), jnp.var(batch, 0), batch.shape[0]
    total = norm.count + n
    delta = batch_mean - norm.mean
    mean = norm.mean + delta * n / total
    m2 = norm.var * norm.count + batch_var * n + delta**2 * norm.count * n / total
    return Normalizer(mean=mean, var=m2 / total, count=total)


def apply(norm: Normalizer | None, obs: jax.Array, clip: float = 10.0) -> jax.Array:
    """Standardise `obs`; identity when normalisation is off (`norm is None`)."""
    if norm is None:
        return obs
    return jnp.clip((obs - norm.mean) / jnp.sqrt(norm.var + 1e-8), -clip, clip)
