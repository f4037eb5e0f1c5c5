"""navjax.robot.actions: `from_velocity` inverts `to_velocity`, for NumPy and JAX arrays."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from navjax.config import RobotConfig
from navjax.robot.actions import from_velocity, to_velocity

ROBOTS = [RobotConfig(), RobotConfig(v_min=-0.1, v_max=0.5, omega_max=1.5)]


@pytest.mark.parametrize("robot", ROBOTS)
def test_from_velocity_inverts_to_velocity_on_a_grid_of_actions(robot):
    side = np.linspace(-1.0, 1.0, 21, dtype=np.float32)
    actions = np.stack(np.meshgrid(side, side, indexing="ij"), axis=-1).reshape(-1, 2)
    v, omega = to_velocity(jnp.asarray(actions), robot)
    got = from_velocity(v, omega, robot)
    assert isinstance(got, jax.Array) and got.shape == actions.shape
    np.testing.assert_allclose(np.asarray(got), actions, atol=1e-6)
    host = from_velocity(np.asarray(v, np.float64), np.asarray(omega, np.float64), robot)
    assert isinstance(host, np.ndarray)
    np.testing.assert_allclose(host, actions, atol=1e-6)


@pytest.mark.parametrize("robot", ROBOTS)
def test_to_velocity_inverts_from_velocity_and_out_of_range_commands_clip(robot):
    v = np.array([robot.v_min, (robot.v_min + robot.v_max) / 2, robot.v_max])
    omega = np.array([-robot.omega_max, 0.3, robot.omega_max])
    got_v, got_w = to_velocity(from_velocity(v, omega, robot), robot)
    np.testing.assert_allclose(np.asarray(got_v), v, atol=1e-7)
    np.testing.assert_allclose(np.asarray(got_w), omega, atol=1e-7)
    far = from_velocity(np.array([robot.v_max + 1.0, robot.v_min - 1.0]), np.array([-9.0, 9.0]), robot)
    np.testing.assert_array_equal(far, [[1.0, -1.0], [-1.0, 1.0]])
