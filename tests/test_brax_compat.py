"""brax's own PPO trainer runs, unmodified, on a navjax env (brax 0.14.2's `ppo.train.train`).

brax 0.14.2 still calls `jax.device_put_replicated`, which jax 0.10 removed from its namespace;
importing navjax restores it (`navjax.compat`), which this test relies on.
"""

from __future__ import annotations

import jax
import numpy as np
from brax.training.agents.ppo import train as ppo

import navjax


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
