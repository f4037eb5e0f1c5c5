"""From policy actions to velocity commands to wheel speeds."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from navjax.arrays import array_namespace
from navjax.config import ACTION_TABLES, RobotConfig
from navjax.robot.model import geometry

ACTION_SETS: dict[str, np.ndarray] = {name: np.array(rows, np.float32) for name, rows in ACTION_TABLES.items()}
"""`navjax.config.ACTION_TABLES` as arrays: the DQN action tables by name (`EnvConfig.action_set`)."""
DISCRETE_ACTIONS = ACTION_SETS["drlnav5"]
"""turtlebot3_drlnav's five DQN actions as (fraction of v_max, fraction of omega_max)."""


def to_velocity(action: jax.Array, robot: RobotConfig) -> tuple[jax.Array, jax.Array]:
    """Map a continuous action in [-1, 1]^2 to (v, omega): v in [v_min, v_max], |omega| <= omega_max."""
    a = jnp.clip(action, -1.0, 1.0)
    v = robot.v_min + (a[..., 0] + 1.0) / 2.0 * (robot.v_max - robot.v_min)
    return v, a[..., 1] * robot.omega_max


def from_velocity(v, omega, robot: RobotConfig):
    """The action in [-1, 1]^2 whose `to_velocity` is (v, omega), clipped to [-1, 1]^2.

    The inverse of `to_velocity` on its range; NumPy inputs give a NumPy array (host controllers),
    JAX inputs a JAX array."""
    xp = array_namespace(v, omega)
    span = max(robot.v_max - robot.v_min, 1e-9)
    forward = 2.0 * (xp.asarray(v) - robot.v_min) / span - 1.0
    return xp.clip(xp.stack([forward, xp.asarray(omega) / robot.omega_max], axis=-1), -1.0, 1.0)


def discrete_to_continuous(index: jax.Array, robot: RobotConfig, action_set: str = "drlnav5") -> jax.Array:
    """The continuous action in [-1, 1]^2 that produces discrete action `index`'s (v, omega) of
    the table `action_set` (ACTION_SETS)."""
    fraction = jnp.asarray(ACTION_SETS[action_set])[index]
    return from_velocity(fraction[..., 0] * robot.v_max, fraction[..., 1] * robot.omega_max, robot)


def to_wheel_speeds(v: jax.Array, omega: jax.Array, robot: RobotConfig) -> jax.Array:
    """Differential-drive inverse kinematics: (left, right) wheel angular speeds (rad/s)."""
    g = geometry(robot)
    half = omega * g.wheel_separation / 2
    return jnp.stack([v - half, v + half], axis=-1) / g.wheel_radius


def from_wheel_speeds(wheels: jax.Array, robot: RobotConfig) -> tuple[jax.Array, jax.Array]:
    """Forward kinematics: v = r (w_r + w_l) / 2, omega = r (w_r - w_l) / L."""
    left, right = wheels[..., 0], wheels[..., 1]
    g = geometry(robot)
    r = g.wheel_radius
    return r * (right + left) / 2, r * (right - left) / g.wheel_separation
