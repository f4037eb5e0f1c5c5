"""brax's own PPO trainer runs, unmodified, on a navjax env (brax 0.14.2's `ppo.train.train`).

brax 0.14.2 still calls `jax.device_put_replicated`, which jax 0.10 removed from its namespace;
importing navjax restores it (`navjax.compat`), which this test relies on.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import Env, State
from brax.training.agents.ppo import train as ppo

import navjax
from navjax.wrappers import BraxVecEnv


def test_brax_ppo_trains_on_navjax_env():
    # Compiling brax's training epoch dominates; XLA's CPU optimisation passes would triple it.
    previous = jax.config.read("jax_disable_most_optimizations")
    jax.config.update("jax_disable_most_optimizations", True)
    try:
        _train_and_check()
    finally:
        jax.config.update("jax_disable_most_optimizations", previous)


def _train_and_check():
    env = navjax.make_env("empty")
    progress = []
    make_policy, params, metrics = ppo.train(
        environment=env,
        num_timesteps=160,  # 2 training steps of batch 8 x minibatches 2 x unroll 5 = 80 env steps
        episode_length=50,
        num_envs=8,
        unroll_length=5,
        batch_size=8,
        num_minibatches=2,
        num_updates_per_batch=1,
        num_evals=2,
        num_eval_envs=8,
        seed=0,
        progress_fn=lambda step, m: progress.append((step, m)),
    )
    # num_evals=2: one evaluation before training and one after.
    assert len(progress) == 2
    assert progress[-1][0] >= 160
    reward = float(progress[-1][1]["eval/episode_reward"])
    assert np.isfinite(reward)
    policy_params = params[1]
    leaves = jax.tree.leaves(policy_params)
    assert leaves and all(np.all(np.isfinite(np.asarray(leaf))) for leaf in leaves)
    # The trained policy acts on navjax observations with navjax's action size.
    policy = make_policy(params, deterministic=True)
    state = jax.jit(env.reset)(jax.random.PRNGKey(1))
    action, _ = policy(state.obs[None], jax.random.PRNGKey(2))
    assert action.shape == (1, env.action_size)
    assert np.all(np.abs(np.asarray(action)) <= 1.0)
    next_state = jax.jit(env.step)(state, action[0])
    assert next_state.obs.shape == (env.observation_size,)


# ------------------------------------------------------------------ BraxVecEnv on a tiny brax Env


class CountdownEnv(Env):
    """obs = [t, T]: the episode ends for real after T steps (T = `terminate_at`, or drawn from the
    reset key in 1..6). It reports success at an odd T, in `info` or `metrics` (`success_in`) or
    not at all. With `own_timeout` it flags its own time-out (`info['truncation']`) where
    T == `own_timeout`; without, it never touches `info['truncation']`."""

    def __init__(self, terminate_at=None, success_in="info", own_timeout=None):
        self.terminate_at, self.success_in, self.own_timeout = terminate_at, success_in, own_timeout

    observation_size = property(lambda self: 2)
    action_size = property(lambda self: 1)
    backend = property(lambda self: "none")

    def _flags(self, t, horizon):
        done = (t >= horizon).astype(jnp.float32)
        success = done * (horizon % 2 == 1)
        info, metrics = {}, {}
        if self.own_timeout:
            info["truncation"] = done * (horizon == self.own_timeout)
        if self.success_in == "info":
            info["success"] = success
        elif self.success_in == "metrics":
            metrics["success"] = success
        return done, info, metrics

    def reset(self, rng):
        if self.terminate_at is None:
            horizon = jax.random.randint(rng, (), 1, 7).astype(jnp.float32)
        else:
            horizon = jnp.float32(self.terminate_at)
        _, info, metrics = self._flags(jnp.zeros(()), horizon)
        return State(None, jnp.stack([jnp.zeros(()), horizon]), jnp.zeros(()), jnp.zeros(()), metrics, info)

    def step(self, state, action):
        t, horizon = state.obs[0] + 1, state.obs[1]
        done, info, metrics = self._flags(t, horizon)
        return state.replace(obs=jnp.stack([t, horizon]), reward=jnp.ones(()), done=done,
                             metrics=metrics, info={**state.info, **info})


def _run(vec, steps):
    state = vec.reset(jax.random.PRNGKey(0))
    step = jax.jit(vec.step)
    action = jnp.zeros((vec.num_envs, 1))
    for _ in range(steps):
        state = step(state, action)
        yield jax.tree.map(np.asarray, state)


def test_brax_vec_env_termination_on_the_last_step_is_not_a_time_out():
    """The env ends its episode by itself on exactly the step where episode_length is reached:
    a termination (truncation 0, so learners do not bootstrap), reported as the env's success.
    An env that never ends by itself is cut off there: a time-out (truncation 1)."""
    ends = BraxVecEnv(CountdownEnv(terminate_at=5), num_envs=2, episode_length=5)
    runs_on = BraxVecEnv(CountdownEnv(terminate_at=99), num_envs=2, episode_length=5)
    for t, (end, cut) in enumerate(zip(_run(ends, 10), _run(runs_on, 10)), start=1):
        last = t % 5 == 0
        for s in (end, cut):
            np.testing.assert_array_equal(s.done, float(last))
            np.testing.assert_array_equal(s.info["episode"]["length"], (t - 1) % 5 + 1)
            np.testing.assert_array_equal(s.obs[:, 0], 0 if last else t % 5)  # reset after the 5th step
        np.testing.assert_array_equal(end.info["truncation"], 0.0)
        np.testing.assert_array_equal(cut.info["truncation"], float(last))
        np.testing.assert_array_equal(end.info["episode"]["success"], float(last))  # T = 5 is odd
        np.testing.assert_array_equal(cut.info["episode"]["success"], 0.0)


@pytest.mark.parametrize("success_in, own_timeout", [("info", 3), ("metrics", 3), (None, 3), ("info", None)])
def test_brax_vec_env_truncation_and_success_follow_the_env(success_in, own_timeout):
    """Episodes of random length T in 1..6 under a limit of 5 steps; the env may call T = 3 its own
    time-out. Every step of every world: done where the env ended or the limit hit; truncation
    where the limit cut off a running episode or the env said so; success as the env reported.
    An env that never sets `truncation` must not see the wrapper's flag of the step before: an
    episode ending for real right after a time-out (T = 1) is no time-out."""
    limit, worlds = 5, 32
    vec = BraxVecEnv(CountdownEnv(success_in=success_in, own_timeout=own_timeout), worlds, episode_length=limit)
    seen = set()
    for s in _run(vec, 40):
        t, horizon = s.info["last_obs"][:, 0], s.info["last_obs"][:, 1]  # the true final obs
        ended = t >= horizon
        np.testing.assert_array_equal(s.done, ended | (t == limit))
        expected_truncation = ((t == limit) & ~ended) | (ended & (horizon == own_timeout))
        np.testing.assert_array_equal(s.info["truncation"], expected_truncation)
        np.testing.assert_array_equal(s.info["episode"]["length"][s.done > 0], t[s.done > 0])
        success = ended & (horizon % 2 == 1) if success_in else np.zeros(worlds, bool)
        np.testing.assert_array_equal(s.info["episode"]["success"][s.done > 0], success[s.done > 0])
        seen |= {(int(h), int(k)) for h, k in zip(horizon[s.done > 0], t[s.done > 0])}
    # Every kind of ending happened: real ends (also on the last step), own time-outs, cut-offs.
    assert seen == {(1, 1), (2, 2), (3, 3), (4, 4), (5, 5), (6, 5)}


def test_brax_vec_env_done_does_not_stick_for_an_env_that_never_sets_it():
    """brax's `fast` env never sets `done` (brax's AutoResetWrapper hands it `done` = 0 each
    step): every episode lasts exactly episode_length steps and ends as a time-out, not as a
    termination at every step after the first episode."""
    from brax import envs as brax_envs

    vec = BraxVecEnv(brax_envs.get_environment("fast"), num_envs=3, episode_length=7)
    for t, s in enumerate(_run(vec, 22), start=1):
        last = t % 7 == 0
        np.testing.assert_array_equal(s.done, float(last))
        np.testing.assert_array_equal(s.info["truncation"], float(last))
        np.testing.assert_array_equal(s.info["episode"]["length"], (t - 1) % 7 + 1)
