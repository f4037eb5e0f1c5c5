"""The one policy protocol (`navjax.policies`): every consumer takes a PolicyBundle or a plain
`obs -> action` callable, the same policy gives the same numbers either way, and a policy that
does not fit the env is refused with one line."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import navjax
from navjax.agents.normalizer import Normalizer
from navjax.agents.policy import NetworkSpec, build_module, template
from navjax.deploy import Bridge
from navjax.evaluate import evaluate, run_episodes
from navjax.evaluate.animate import record
from navjax.inference import LoadedPolicy, export, load_exported
from navjax.policies import check_policy
from navjax.world.layout import eval_keys

pytestmark = pytest.mark.usefixtures("fast_compiles")


@functools.lru_cache(maxsize=None)
def env():
    return navjax.make_env("arena", time_limit=6.0)


@functools.lru_cache(maxsize=None)
def bundle():
    """A random TD3 actor with a random normaliser: a bundle as a learner's `policy(state)` gives it."""
    spec = NetworkSpec(kind="deterministic_tanh_mlp", hidden=(16, 16), observation_size=44, action_size=2,
                       normalize_obs=True)
    params = build_module(spec).init(jax.random.PRNGKey(3), jnp.zeros((1, 44)))
    rng = np.random.default_rng(3)
    norm = Normalizer(mean=jnp.asarray(rng.uniform(0, 1, 44), jnp.float32),
                      var=jnp.asarray(rng.uniform(0.05, 0.5, 44), jnp.float32), count=jnp.array(1e6))
    return template(spec).replace(params=params, normalizer=norm)


def records(result):
    e = result.episodes
    return (e.outcome, e.episode_return, e.path_length, e.steps, e.min_clearance, e.min_obstacle_distance, e.trajectory)


def assert_same_episodes(a, b):
    for ours, theirs in zip(records(a), records(b)):
        np.testing.assert_array_equal(ours, theirs)


def test_a_bundle_and_the_same_policy_as_a_plain_callable_evaluate_identically():
    b = bundle()
    reference = evaluate(env(), b, 24, seed=1, spl=False, timing=False)
    assert np.unique(reference.episodes.steps).size > 1  # the episodes differ, so the comparison means something
    result = evaluate(env(), LoadedPolicy(b, {"algorithm": "td3"}), 24, seed=1, spl=False, timing=False)
    assert_same_episodes(result, reference)  # a loaded policy is played through its bundle
    assert (reference.name, result.name) == ("policy", "td3")  # a callable's `algorithm` names it


def test_a_closure_over_a_bundle_plays_the_same_episodes_to_float_precision():
    b = bundle()
    reference = evaluate(env(), b, 24, seed=1, spl=False, timing=False)
    closure = evaluate(env(), lambda obs: b.act(obs), 24, seed=1, spl=False, timing=False)
    # its arrays are compile-time constants, which XLA may fold differently (navjax.policies)
    np.testing.assert_array_equal(closure.episodes.outcome, reference.episodes.outcome)
    np.testing.assert_array_equal(closure.episodes.steps, reference.episodes.steps)
    np.testing.assert_allclose(closure.episodes.episode_return, reference.episodes.episode_return, atol=1e-4)


def test_run_episodes_and_record_take_both_forms_alike():
    b, keys = bundle(), eval_keys(6, 0)
    loaded = LoadedPolicy(b)
    by_bundle, by_callable = run_episodes(env(), b, keys), run_episodes(env(), loaded, keys)
    np.testing.assert_array_equal(by_bundle.pipeline_state.episode_return, by_callable.pipeline_state.episode_return)
    np.testing.assert_array_equal(record(env(), b, keys[:2]).xy, record(env(), loaded, keys[:2]).xy)
    closure = run_episodes(env(), lambda obs: b.act(obs), keys)
    np.testing.assert_allclose(closure.pipeline_state.episode_return, by_bundle.pipeline_state.episode_return,
                               atol=1e-4)


def test_export_and_the_bridge_take_both_forms_alike(tmp_path):
    b = bundle()
    obs = np.asarray(jax.random.uniform(jax.random.PRNGKey(0), (5, 44)), np.float32)
    from_bundle = load_exported(export(b, tmp_path / "bundle.jaxexport", platforms=("cpu",)))(obs)
    exported = export(b.act, tmp_path / "act.jaxexport", platforms=("cpu",), observation_size=44)
    from_callable = load_exported(exported)(obs)
    np.testing.assert_array_equal(np.asarray(from_bundle), np.asarray(from_callable))
    np.testing.assert_array_equal(np.asarray(from_bundle), np.asarray(LoadedPolicy(b)(obs)))
    with pytest.raises(ValueError, match="a plain callable needs observation_size="):
        export(lambda o: o[:, :2], tmp_path / "x.jaxexport")
    command = Bridge(b, env().config).command(np.asarray(b.act(obs[:1]))[0])
    assert Bridge(b.act, env().config).command(np.asarray(b.act(obs[:1]))[0]) == command


@pytest.mark.parametrize("policy, message", [
    (lambda obs: jnp.zeros((obs.shape[0], 3)),
     r"^policy <lambda> returns actions of shape \(2, 3\) for observations of shape \(2, 44\); allowed: \(2, 2\)$"),
    (lambda obs: jnp.zeros(2), r"^policy <lambda> returns actions of shape \(2,\) .*; allowed: \(2, 2\)$"),
    (lambda obs, key: obs, r"^policy <lambda> fails on observations of shape \(2, 44\): "),
    ("td3", r"^policy 'td3'; allowed: a PolicyBundle or a callable obs \(N, O\) -> actions \(N, A\)$"),
])
def test_a_policy_that_does_not_fit_is_refused_with_one_line(policy, message):
    with pytest.raises(ValueError, match=message) as error:
        evaluate(env(), policy, 4, spl=False, timing=False)
    assert "\n" not in str(error.value)


def test_a_bundle_for_another_observation_is_refused_with_one_line():
    spec = NetworkSpec(kind="deterministic_tanh_mlp", hidden=(8,), observation_size=14, action_size=2)
    with pytest.raises(ValueError, match=r"^policy bundle takes 14 observations; this env gives 44$"):
        run_episodes(env(), template(spec), eval_keys(2, 0))
    check_policy(bundle(), 44, 2)  # the fitting one passes
