"""A `navjax.grid` instance as a brax `Env`, so DQN (or any learner on the agent contract) trains on it.

The action is a move (d_row, d_col); `discrete_actions` lists the 4 (or 8) moves, which is what
DQN picks among. Rewards follow `navjax.grid.tabular`: -1 per step (`step_reward`; only the
scale of the values changes with it), a blocked move stays put,
reaching the goal ends the episode; `max_steps` moves end it as a time-out. With dynamic
obstacles they move first (`step_dynamic`); stepping onto one, or swapping cells with one, is a
collision that ends the episode with `collision_reward`. Episodes start at the instance's start,
or with `exploring_starts` on a random free cell (what DQN on the grids trains with).

Observations: `cell` is the cell index (one number; pair it with DQN's `cells` embedding),
`coords` is (row, col) / grid size.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State
from flax import struct

from navjax.grid.world import GridInstance, can_move, cell_index, moves, step_dynamic

OBSERVATIONS = ("cell", "coords")
START_DRAWS = 16
"""Candidate cells an exploring start draws (with half the cells free, all miss once in 65536)."""


@struct.dataclass
class GridState:
    cell: jax.Array  # (2,)
    obstacles: jax.Array  # (D, 2) dynamic obstacles
    key: jax.Array


class GridEnv(Env):
    def __init__(self, instance: GridInstance, observation: str = "cell", connectivity: int = 4,
                 max_steps: int = 400, collision_reward: float = -10.0, exploring_starts: bool = False,
                 step_reward: float = -1.0):
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation={observation!r}; allowed: {', '.join(OBSERVATIONS)}")
        if max_steps < 1:
            raise ValueError(f"max_steps={max_steps}; must be >= 1")
        if not step_reward < 0.0:
            raise ValueError(f"step_reward={step_reward}; must be < 0 (a cost per move)")
        self.instance, self.observation, self.connectivity = instance, observation, connectivity
        self.max_steps, self.collision_reward = max_steps, collision_reward
        self.exploring_starts, self.step_reward = exploring_starts, step_reward
        self.moves = moves(connectivity)

    @property
    def observation_size(self) -> int:
        return 1 if self.observation == "cell" else 2

    @property
    def action_size(self) -> int:
        return 2

    @property
    def backend(self) -> str:
        return "grid"

    @property
    def cells(self) -> int:
        """Cell indices run below this (the `cell` observation's range)."""
        return int(np.prod(self.instance.free.shape[-2:]))

    @property
    def discrete_actions(self) -> np.ndarray:
        return self.moves.astype(np.float32)

    def _obs(self, cell: jax.Array) -> jax.Array:
        if self.observation == "cell":
            return cell_index(cell, self.instance.free.shape[-1]).astype(jnp.float32)[None]
        return cell.astype(jnp.float32) / self.instance.size.astype(jnp.float32)

    def _start(self, key: jax.Array) -> jax.Array:
        """The instance's start, or with `exploring_starts` a random free cell: the first free one
        (not the goal, not a dynamic obstacle's) among `START_DRAWS` uniform draws inside the grid,
        the start where none is (rejection sampling; a full categorical draw over every cell per
        reset costs more than the rest of the step)."""
        if not self.exploring_starts:
            return self.instance.start
        cells = jax.random.randint(key, (START_DRAWS, 2), 0, self.instance.size)
        free = self.instance.free[cells[:, 0], cells[:, 1]] & ~jnp.all(cells == self.instance.goal, axis=-1)
        free &= ~jnp.any(jnp.all(cells[:, None] == self.instance.dynamic[None], axis=-1), axis=-1)
        first = jnp.argmax(free)
        return jnp.where(free[first], cells[first], self.instance.start).astype(self.instance.start.dtype)

    def reset(self, rng: jax.Array) -> State:
        rng, start_key = jax.random.split(rng)
        nav = GridState(cell=self._start(start_key), obstacles=self.instance.dynamic, key=rng)
        zero = jnp.zeros(())
        return State(pipeline_state=nav, obs=self._obs(nav.cell), reward=zero, done=zero, metrics={},
                     info={"success": zero, "truncation": zero, "moves": zero})

    def step(self, state: State, action: jax.Array) -> State:
        nav = state.pipeline_state
        key, obstacles = nav.key, nav.obstacles
        if nav.obstacles.shape[0]:  # static maps draw no numbers (a key split per step costs more than the move)
            key, move_key = jax.random.split(nav.key)
            obstacles = step_dynamic(move_key, self.instance.free, nav.obstacles, nav.cell)
        move = jnp.clip(jnp.round(action), -1, 1).astype(jnp.int32)
        new = jnp.where(can_move(self.instance.free, nav.cell, move), nav.cell + move, nav.cell)
        onto = jnp.any(jnp.all(obstacles == new, axis=-1))
        swap = jnp.any(jnp.all(nav.obstacles == new, axis=-1) & jnp.all(obstacles == nav.cell, axis=-1))
        collision = onto | swap
        goal = jnp.all(new == self.instance.goal) & ~collision
        steps = state.info["moves"] + 1
        timeout = (steps >= self.max_steps) & ~goal & ~collision
        reward = jnp.where(collision, self.collision_reward, self.step_reward)
        done = (goal | collision | timeout).astype(jnp.float32)
        info = {**state.info, "success": goal.astype(jnp.float32), "truncation": timeout.astype(jnp.float32),
                "moves": steps}
        nav = GridState(cell=new, obstacles=obstacles, key=key)
        return state.replace(pipeline_state=nav, obs=self._obs(new), reward=reward, done=done, info=info)
