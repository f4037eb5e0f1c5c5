"""Train tabular Q-learning, SARSA and DQN on batches of grid instances and seeds at once.

Each function is one jitted program vmapped over instances (stacked `GridInstance`s of one padded
shape) and seeds, and returns every run's greedy path length from the start (the number of moves,
the grid's cell count where the greedy policy never reaches the goal).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from navjax.agents import dqn
from navjax.agents.policy import build_module
from navjax.grid import tabular
from navjax.grid.env import GridEnv
from navjax.grid.world import GridInstance


def tabular_lengths(instances: GridInstance, keys: jax.Array, config: tabular.TabularConfig) -> jax.Array:
    """(2, instances, seeds) greedy path lengths: Q-learning first, then SARSA, in one program."""
    def one(instance, key, sarsa):
        q, _ = tabular.train(instance, key, config, sarsa)
        return tabular.greedy_path(instance, q, config.connectivity)[0]

    over_seeds = jax.vmap(one, in_axes=(None, 0, None))
    over_instances = jax.vmap(over_seeds, in_axes=(0, None, None))
    run = jax.jit(jax.vmap(over_instances, in_axes=(None, None, 0)))
    return run(instances, keys, jnp.array([False, True]))


GRID_DQN = dqn.DQNConfig(
    num_envs=32, total_steps=32 * 3000, warmup_steps=640, chunk_iterations=3000, batch_size=128,
    buffer_capacity=16384, n_step=4, critic_hidden=(), critic_lr=0.3, critic_loss="mse", tau=0.2,
    normalize_obs=False, epsilon_start=1.0, epsilon_final=0.0, exploration_fraction=0.6)
"""DQN for `grid_table`: a linear Q-function of the one-hot cell (an embedding row per cell), so
the learner is DQN's (replay, target network, double-DQN targets, Adam) on a tabular state."""


def dqn_lengths(instances: GridInstance, keys: jax.Array, config: dqn.DQNConfig = GRID_DQN,
                max_steps: int = 400, connectivity: int = 4, exploring_starts: bool = False) -> jax.Array:
    """(instances, seeds) greedy path lengths of DQN trained on the `cell` observation."""
    cells = instances.free.shape[-2] * instances.free.shape[-1]
    config = dataclasses.replace(config, cells=cells, chunk_iterations=config.iterations)

    def one(instance, key):
        agent = dqn.make_agent(GridEnv(instance, "cell", connectivity, max_steps, exploring_starts=exploring_starts), config)
        state, _ = agent.train_chunk(agent.init(key))
        bundle = agent.policy(state)
        values = build_module(bundle.network).apply(bundle.params, jnp.arange(cells, dtype=jnp.float32)[:, None])
        return tabular.greedy_path(instance, values, connectivity)[0]

    return jax.jit(jax.vmap(jax.vmap(one, in_axes=(None, 0)), in_axes=(0, None)))(instances, keys)
