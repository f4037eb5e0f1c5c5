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


GAMMA = 0.99
GRID_DQN = dqn.DQNConfig(
    num_envs=64, total_steps=64 * 800, warmup_steps=1280, chunk_iterations=800, batch_size=128, updates_per_step=8,
    buffer_capacity=16384, n_step=1, gamma=GAMMA, critic_hidden=(), initial_q=-1.0 / (1.0 - GAMMA),
    optimizer="sgd", critic_lr=0.5 * 128, critic_loss="mse", tau=0.5, normalize_obs=False,
    epsilon_start=1.0, epsilon_final=1.0)
"""DQN for `grid_table`: replay, a target network and double-DQN targets on a linear Q-function
of the one-hot cell (an embedding row per cell). What makes it find the optimum on Table I's
largest grids (measured in docs/results.md):

- the behaviour is uniformly random throughout (epsilon 1; Q-learning is off-policy) and each
  episode starts on a random free cell and lasts `DQN_EPISODE` moves (`exploring_starts`), so the
  replay covers the whole map, not the corridors around the start;
- the table starts at -1 / (1 - gamma), the value of never arriving: a pair the replay never held
  cannot pass for a route to the goal (from 0, one such pair made every value near it too high);
- plain SGD with a step of half the TD error per sample (lr = 0.5 x batch), 1-step targets.
"""
DQN_EPISODE = 20
"""Moves per DQN training episode on the grids (then a new random start)."""
PAPER_DQN = dataclasses.replace(
    GRID_DQN, critic_hidden=(64, 64), initial_q=0.0, optimizer="adam", critic_lr=1e-3, lr_final_fraction=0.01,
    tau=0.2, total_steps=GRID_DQN.num_envs * 3200)
"""A neural-network DQN for Table I's paper setting: the one-hot cell (an embedding lookup, the
same as a Dense layer on the one-hot code) -> 64 -> 64 (ReLU) -> 4 moves, Adam at 1e-3 falling
linearly to 1e-5, replay (16 384), a Polyak target network (0.2 per update), double-DQN 1-step
targets, trained on `PAPER_DQN_REWARD` per move; the behaviour and the exploring 20-move
episodes are `GRID_DQN`'s, for four times its iterations (3200 of 8 updates): the values must
travel back up to 80 moves from the goal, and at `GRID_DQN`'s 800 iterations and a 0.05 target
1 of 30 greedy paths from 20 x 20 up reached it (docs/results.md)."""
PAPER_DQN_REWARD = -0.1
"""Reward per move for `PAPER_DQN`: -1 scaled by 0.1 (values within [-10, 0], which an
MLP's initial outputs reach sooner; the greedy path does not change with the scale)."""


def dqn_lengths(instances: GridInstance, keys: jax.Array, config: dqn.DQNConfig = GRID_DQN,
                max_steps: int = DQN_EPISODE, connectivity: int = 4, exploring_starts: bool = True,
                step_reward: float = -1.0) -> jax.Array:
    """(instances, seeds) greedy path lengths (from the start) of DQN trained on the `cell` observation."""
    cells = instances.free.shape[-2] * instances.free.shape[-1]
    config = dataclasses.replace(config, cells=cells, chunk_iterations=config.iterations)

    def one(instance, key):
        env = GridEnv(instance, "cell", connectivity, max_steps, exploring_starts=exploring_starts,
                      step_reward=step_reward)
        agent = dqn.make_agent(env, config)
        state, _ = agent.train_chunk(agent.init(key))
        bundle = agent.policy(state)
        values = build_module(bundle.network).apply(bundle.params, jnp.arange(cells, dtype=jnp.float32)[:, None])
        return tabular.greedy_path(instance, values, connectivity)[0]

    return jax.jit(jax.vmap(jax.vmap(one, in_axes=(None, 0)), in_axes=(0, None)))(instances, keys)
