"""Scripted controllers and a batched episode runner for held-out evaluation.

`go_to_goal(obs, config)` turns toward the goal and drives at it, ignoring obstacles: the
baseline a learned policy has to beat. `run_episodes(env, policy, keys)` plays one episode per
reset key, all in parallel, and returns each world's final state (worlds freeze once done);
`rollout_success` summarises it into success / collision / timeout rates.
"""

from __future__ import annotations

import functools
import math
from typing import Callable

import jax
import jax.numpy as jnp
from brax.envs.base import State

from navjax.config import EnvConfig
from navjax.env import NavEnv, Outcome, make_env
from navjax.world.layout import eval_keys

Policy = Callable[[jax.Array, jax.Array], jax.Array]
"""policy(obs (N, D), key) -> actions (N, 2) in [-1, 1]^2."""

ALIGNED = 0.25
"""|heading error| (rad) below which `go_to_goal` drives at full speed."""
STOP = math.pi / 2
"""|heading error| (rad) at and above which `go_to_goal` turns on the spot; linear in between."""


def go_to_goal(obs: jax.Array, config: EnvConfig) -> jax.Array:
    """Turn toward the goal, full speed when roughly aligned; reads only the heading error obs[-3].

    omega aims to cancel the heading error within one control period (clipped to omega_max);
    speed falls linearly from v_max at |error| <= ALIGNED to v_min at |error| >= STOP.
    Works on one observation (D,) or a batch (..., D).
    """
    error = obs[..., -3] * jnp.pi
    turn = jnp.clip(error / (config.control_dt * config.robot.omega_max), -1.0, 1.0)
    speed = jnp.clip((STOP - jnp.abs(error)) / (STOP - ALIGNED), 0.0, 1.0)  # fraction of the v range
    return jnp.stack([2.0 * speed - 1.0, turn], axis=-1)


def run_episodes(env: NavEnv, policy: Policy, keys: jax.Array, seed: int = 0) -> State:
    """Play one episode per reset key (num_episodes, 2) for `env.config.max_steps` steps.

    Every world is frozen at the step its episode ends, so the returned batched State holds the
    terminal step of each episode: `info['outcome']`, `pipeline_state.steps`, `.episode_return`,
    `.path_length`, `.min_clearance`. Jitted; `seed` drives the policy's key.
    """
    return _run(env, policy, keys, jax.random.PRNGKey(seed))


@functools.partial(jax.jit, static_argnums=(0, 1))
def _run(env: NavEnv, policy: Policy, keys: jax.Array, policy_key: jax.Array) -> State:
    step = jax.vmap(env.step)

    def body(carry, _):
        state, key = carry
        key, sub = jax.random.split(key)
        new = step(state, policy(state.obs, sub))
        finished = state.done > 0
        state = jax.tree.map(
            lambda old, fresh: jnp.where(finished.reshape((-1,) + (1,) * (old.ndim - 1)), old, fresh), state, new)
        return (state, key), None

    (state, _), _ = jax.lax.scan(body, (jax.vmap(env.reset)(keys), policy_key), None, length=env.config.max_steps)
    return state


def outcome_rates(state: State) -> dict[str, float]:
    """Fractions of episodes per outcome, plus mean length and path length, from `run_episodes`."""
    outcome = state.info["outcome"]
    rate = lambda o: float(jnp.mean(outcome == o))  # noqa: E731
    nav = state.pipeline_state
    return {
        "episodes": int(outcome.shape[0]),
        "success": rate(Outcome.SUCCESS),
        "collision": rate(Outcome.COLLISION_WALL) + rate(Outcome.COLLISION_OBSTACLE),
        "collision_wall": rate(Outcome.COLLISION_WALL),
        "collision_obstacle": rate(Outcome.COLLISION_OBSTACLE),
        "timeout": rate(Outcome.TIMEOUT),
        "tumble": rate(Outcome.TUMBLE),
        "unfinished": rate(Outcome.RUNNING),
        "mean_length": float(jnp.mean(nav.steps)),
        "mean_path_length": float(jnp.mean(nav.path_length)),
    }


def rollout_success(env_name: str, num_episodes: int = 1000, seed: int = 0,
                    controller: Callable[[jax.Array, EnvConfig], jax.Array] = go_to_goal,
                    **overrides) -> dict[str, float]:
    """Run `controller(obs, config) -> action` on `num_episodes` held-out worlds (`eval_keys`) of
    scenario `env_name` and return the outcome rates (see `outcome_rates`)."""
    env = make_env(env_name, **overrides)
    policy = _ConfigPolicy(controller, env.config)
    return outcome_rates(run_episodes(env, policy, eval_keys(num_episodes, seed), seed))


class _ConfigPolicy:
    """Hashable batched policy from a per-observation `controller(obs, config)` (a jit static)."""

    def __init__(self, controller, config: EnvConfig):
        self.controller, self.config = controller, config

    def __call__(self, obs: jax.Array, key: jax.Array) -> jax.Array:
        return jax.vmap(lambda o: self.controller(o, self.config))(obs)

    def __hash__(self):
        return hash((self.controller, self.config))

    def __eq__(self, other):
        return isinstance(other, _ConfigPolicy) and (self.controller, self.config) == (other.controller, other.config)
