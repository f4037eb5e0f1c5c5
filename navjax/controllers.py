"""Scripted controllers.

`go_to_goal(obs, config)` turns toward the goal and drives at it, ignoring obstacles: the
baseline a learned policy has to beat. `rollout_success` plays it on held-out worlds with
`navjax.evaluate.episodes.run_episodes` and returns success / collision / timeout rates;
`scripted_policy(controller, config)` makes any `controller(obs, config)` a batched policy for
the evaluators (`navjax.evaluate.evaluate`).
"""

from __future__ import annotations

import math
from typing import Callable

import jax
import jax.numpy as jnp

from navjax.config import EnvConfig
from navjax.env import make_env
from navjax.evaluate.episodes import Policy, outcome_rates, run_episodes  # noqa: F401  (re-exported)
from navjax.world.layout import eval_keys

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


def rollout_success(env_name: str, num_episodes: int = 1000, seed: int = 0,
                    controller: Callable[[jax.Array, EnvConfig], jax.Array] = go_to_goal,
                    **overrides) -> dict[str, float]:
    """Run `controller(obs, config) -> action` on `num_episodes` held-out worlds (`eval_keys`) of
    scenario `env_name` and return the outcome rates (`success_rate`, `collision_rate`, ...: see
    `outcome_rates`)."""
    env = make_env(env_name, **overrides)
    policy = _ConfigPolicy(controller, env.config)
    return outcome_rates(run_episodes(env, policy, eval_keys(num_episodes, seed), seed))


def scripted_policy(controller: Callable[[jax.Array, EnvConfig], jax.Array], config: EnvConfig):
    """A batched deterministic `act(obs (N, D)) -> actions (N, 2)` from `controller(obs, config)`,
    hashable (a jit static), named after the controller."""
    return _ConfigPolicy(controller, config)


class _ConfigPolicy:
    """Hashable batched policy from a per-observation `controller(obs, config)` (a jit static)."""

    def __init__(self, controller, config: EnvConfig):
        self.controller, self.config = controller, config
        self.algorithm = getattr(controller, "__name__", "controller")

    def __call__(self, obs: jax.Array, key: jax.Array | None = None) -> jax.Array:
        return jax.vmap(lambda o: self.controller(o, self.config))(obs)

    def __hash__(self):
        return hash((self.controller, self.config))

    def __eq__(self, other):
        return isinstance(other, _ConfigPolicy) and (self.controller, self.config) == (other.controller, other.config)
