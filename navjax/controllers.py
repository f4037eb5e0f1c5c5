"""Scripted controllers.

`go_to_goal(obs, config)` turns toward the goal and drives at it, ignoring obstacles: the
baseline a learned policy has to beat. `rollout_success` plays it on held-out worlds with
`navjax.evaluate.episodes.run_episodes` and returns success / collision / timeout rates;
`scripted_policy(controller, config)` makes any `controller(obs, config)` a plain batched
`act(obs (N, D)) -> actions (N, 2)`, a `navjax.policies.Policy` for the evaluators
(`navjax.evaluate.evaluate`).
"""

from __future__ import annotations

import functools
import math
from typing import Callable

import jax
import jax.numpy as jnp

from navjax.config import EnvConfig
from navjax.env import make_env
from navjax.evaluate.episodes import outcome_rates, run_episodes  # noqa: F401  (run_episodes re-exported)
from navjax.policies import Act
from navjax.world.layout import eval_keys

ALIGNED = 0.25
"""|heading error| (rad) below which `go_to_goal` drives at full speed."""
STOP = math.pi / 2
"""|heading error| (rad) at and above which `go_to_goal` turns on the spot; linear in between."""


def go_to_goal(obs: jax.Array, config: EnvConfig) -> jax.Array:
    """Turn toward the goal, full speed when roughly aligned; reads only the heading error (obs[-3]
    / pi, or atan2 of the sin and cos entries obs[-6], obs[-5] with `observation_tail="paper000"`).

    omega aims to cancel the heading error within one control period (clipped to omega_max);
    speed falls linearly from v_max at |error| <= ALIGNED to v_min at |error| >= STOP.
    Works on one observation (D,) or a batch (..., D).
    """
    if config.observation_tail == "paper000":
        error = jnp.arctan2(obs[..., -6], obs[..., -5])
    else:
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
    return outcome_rates(run_episodes(env, scripted_policy(controller, env.config), eval_keys(num_episodes, seed)))


@functools.lru_cache(maxsize=64)
def scripted_policy(controller: Callable[[jax.Array, EnvConfig], jax.Array], config: EnvConfig) -> Act:
    """A plain batched `act(obs (N, D)) -> actions (N, 2)` from a per-observation
    `controller(obs, config)`, named after it (`act.algorithm`). Equal arguments give the same
    function object, so evaluating it again reuses the compiled rollout."""

    def act(obs: jax.Array) -> jax.Array:
        return jax.vmap(lambda o: controller(o, config))(obs)

    act.algorithm = getattr(controller, "__name__", "controller")
    return act
