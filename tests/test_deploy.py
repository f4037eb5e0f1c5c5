"""navjax.deploy: real-robot scans and odometry give the env's own observation; the ROS 2 node's
decisions (drive, stop at the goal, stop on a stale scan); its one-line error without ROS."""

from __future__ import annotations

import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from navjax.agents.policy import layouts_of
from navjax.deploy import Bridge, Scan, ScanResampler
from navjax.deploy.ros2 import DRIVING, REACHED, STALE, WAITING, Controller
from navjax.env import make_env
from navjax.robot.model import geometry
from navjax.sensors import lidar


_cast = jax.jit(lidar.cast_planar)


@pytest.fixture(autouse=True, scope="module")
def _fast(fast_compiles):
    """A few small programs, each run briefly."""


def synthetic_scan(env, nav, beams=360, angle_min=0.0) -> Scan:
    """An LDS-01-like sweep of the env's world at the robot's pose: exact ray casts, inf where
    nothing is within range, counter-clockwise from the lidar's forward axis."""
    increment = 2 * math.pi / beams
    origin, rot = env.dynamics.lidar_frame(nav.robot)
    yaw = float(env.dynamics.pose(nav.robot)[2])
    angles = yaw + angle_min + increment * np.arange(beams)
    directions = jnp.asarray(np.stack([np.cos(angles), np.sin(angles)], -1), jnp.float32)
    distances = np.asarray(_cast(origin, directions, lidar.make_scene(env.config, nav.obstacles)))
    cfg = env.config.lidar
    return Scan(np.where(distances <= cfg.range_max, distances, np.inf), angle_min, increment, cfg.range_min,
                cfg.range_max)


@pytest.fixture(scope="module")
def trajectory():
    """States of two arena worlds along a short drive."""
    env = make_env("arena")
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    states = []
    for seed in (0, 1):
        state = reset(jax.random.PRNGKey(seed))
        for t in range(6):
            states.append(state)
            state = step(state, jnp.array([0.8, 0.5 * math.sin(t)]))
    return env, states


@pytest.mark.parametrize("angle_min", [0.0, -math.pi])
def test_observation_from_a_synthetic_scan_equals_the_env(trajectory, angle_min):
    env, states = trajectory
    bridge = Bridge(policy=None, config=env.config)
    for state in states:
        nav = state.pipeline_state
        bridge.last_command = np.asarray(nav.command)
        pose = np.asarray(env.dynamics.pose(nav.robot))
        obs = bridge.observation(synthetic_scan(env, nav, angle_min=angle_min), pose, np.asarray(nav.goal))
        np.testing.assert_allclose(obs, np.asarray(state.obs), atol=1e-4)


@pytest.mark.parametrize("frequencies, visits", [(0, 0), (3, 0), (0, 4)])
def test_pose_tail_from_odometry_equals_the_env(frequencies, visits):
    env = make_env("arena", observation_tail="pose", pose_frequencies=frequencies, visit_cells=visits)
    bridge = Bridge(policy=None, config=env.config)
    state, step = jax.jit(env.reset)(jax.random.PRNGKey(2)), jax.jit(env.step)
    bridge.observation(synthetic_scan(env, state.pipeline_state), np.asarray(env.dynamics.pose(state.pipeline_state.robot)),
                       np.asarray(state.pipeline_state.goal))  # the start, as the env's reset marks its cell
    for t in range(4):
        state = step(state, jnp.array([0.9, 0.6]))
        nav = state.pipeline_state
        bridge.last_command = np.asarray(nav.command)
        pose = np.asarray(env.dynamics.pose(nav.robot))
        obs = bridge.observation(synthetic_scan(env, nav), pose, np.asarray(nav.goal))
        np.testing.assert_allclose(obs, np.asarray(state.obs), atol=1e-4)
    # the pose entries: the footprint centre / half_extent, the heading's cos and sin, the goal / half_extent
    centre, yaw, half = np.asarray(env.footprint(nav)), float(pose[2]), env.config.world.half_extent
    lead = env.config.lidar.num_rays
    np.testing.assert_allclose(obs[lead:lead + 6], [*(centre / half), math.cos(yaw), math.sin(yaw),
                                                    *(np.asarray(nav.goal) / half)], atol=1e-5)
    # the encoding: per coordinate u (x, y, goal x, goal y), sin and cos of pi u, 2 pi u, 4 pi u
    u = np.concatenate([centre, np.asarray(nav.goal)]) / half
    expected = [f(2**j * math.pi * c) for c in u for j in range(frequencies) for f in (math.sin, math.cos)]
    end = len(obs) - visits**2
    np.testing.assert_allclose(obs[lead + 6:end - 4], expected, atol=1e-5)
    assert len(obs) == lead + 10 + 8 * frequencies + visits**2
    slices = {name: (start, stop) for name, start, stop in layouts_of(env)[0].slices}
    assert slices["goal_distance"] == (end - 4, end - 3)
    if visits:  # the bridge's own visit map, kept across calls, and cleared by reset()
        assert obs[end:].sum() >= 1 and set(np.unique(obs[end:])) <= {0.0, 1.0}
        bridge.reset()
        fresh = bridge.observation(synthetic_scan(env, nav), pose, np.asarray(nav.goal))
        assert fresh[end:].sum() == 1.0
    if frequencies:  # the layout names each encoded entry where it is
        assert slices["sin_1pi_x"] == (lead + 6, lead + 7) and slices["cos_4pi_goal_y"] == (len(obs) - 5, len(obs) - 4)


def test_readings_follow_rep_117_and_sector_min_is_conservative(trajectory):
    env, states = trajectory
    cfg = env.config.lidar
    nearest, sector = ScanResampler(env.config), ScanResampler(env.config, "sector_min")
    raw = np.array([np.nan, np.inf, -np.inf, 0.0, 0.05, 1.0, 9.0, 3.6])
    scan = Scan(raw, 0.0, 2 * math.pi / len(raw), range_min=0.12, range_max=3.5)
    np.testing.assert_array_equal(nearest.readings(scan),
                                  [cfg.range_max, cfg.range_max, cfg.range_min, cfg.range_max, cfg.range_max, 1.0,
                                   cfg.range_max, cfg.range_max])
    for state in states:
        full = synthetic_scan(env, state.pipeline_state)
        assert np.all(sector(full) <= nearest(full)) and np.any(sector(full) < nearest(full) - 0.01)


def test_a_scan_that_misses_trained_bearings_is_refused():
    env = make_env("arena")  # 40 beams over 360 deg
    half_turn = Scan(np.ones(180), -math.pi / 2, math.pi / 180, 0.12, 3.5)
    with pytest.raises(ValueError, match="scan covers 180 deg"):
        ScanResampler(env.config)(half_turn)
    with pytest.raises(ValueError, match="rule="):
        ScanResampler(env.config, "mean")


def test_controller_drives_then_stops_at_the_goal_and_on_a_stale_scan(trajectory):
    env, states = trajectory
    nav = states[0].pipeline_state
    bridge = Bridge(policy=lambda obs: jnp.tile(jnp.array([1.0, 0.5]), (obs.shape[0], 1)), config=env.config)
    controller = Controller(bridge, stale_after=0.5)
    pose, goal = tuple(np.asarray(env.dynamics.pose(nav.robot))), np.asarray(nav.goal)
    assert controller.tick(0.0) == (0.0, 0.0, WAITING)
    controller.on_scan(synthetic_scan(env, nav), 0.0)
    controller.on_odom(pose)
    controller.on_goal(goal)
    v, omega, status = controller.tick(0.2)
    assert status == DRIVING and math.isclose(v, env.config.robot.v_max, rel_tol=1e-6) and math.isclose(
        omega, 0.5 * env.config.robot.omega_max, rel_tol=1e-6)
    np.testing.assert_allclose(bridge.last_command, [v, omega])
    assert controller.tick(0.8) == (0.0, 0.0, STALE)
    controller.on_scan(synthetic_scan(env, nav), 0.9)
    offset = geometry(env.config.robot).footprint_offset
    at_goal = (goal[0] - offset * math.cos(pose[2]), goal[1] - offset * math.sin(pose[2]), pose[2])
    controller.on_odom(at_goal)  # footprint centre on the goal
    assert controller.tick(1.0) == (0.0, 0.0, REACHED)
    assert controller.tick(1.2) == (0.0, 0.0, WAITING)  # until the next goal


def test_ros2_node_without_rclpy_exits_with_one_line(tmp_path):
    pytest.importorskip("navjax")
    try:
        import rclpy  # noqa: F401
        pytest.skip("rclpy is installed here")
    except ImportError:
        pass
    done = subprocess.run([sys.executable, "-m", "navjax.deploy.ros2", str(tmp_path)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0 and "rclpy" in done.stderr and "ROS 2" in done.stderr
