"""navjax's batched ray caster against MuJoCo's own rangefinders and mj_ray."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from navjax.env import make_env
from navjax.robot.model import geometry
from navjax.sensors import lidar
from navjax.world.layout import clearance
from navjax.world.builder import build_model, set_obstacles, set_pose

# Compiled without most of XLA's optimisations (conftest): compiling dominates these short runs.
pytestmark = pytest.mark.usefixtures("fast_compiles")


def _native_ranges(env, model, data, layout_obstacles, goal):
    set_obstacles(model, data, np.asarray(layout_obstacles.pos), np.asarray(layout_obstacles.yaw), np.asarray(goal))
    mujoco.mj_forward(model, data)
    return data.sensordata.copy()


@pytest.mark.parametrize("scenario", ["arena", "cylinders", "maze000"])
def test_rangefinders_match_mujoco(scenario):
    env = make_env(scenario, num_rays=36)
    cfg = env.config
    model = build_model(cfg)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    reset = jax.jit(env.reset)
    scan = jax.jit(env.scan)
    compared = 0
    poses = attempts = 0
    while poses < 20:
        attempts += 1
        state = reset(jax.random.PRNGKey(attempts))
        nav = state.pipeline_state
        # A random legal pose: anywhere the robot's footprint does not overlap an obstacle or wall.
        x, y = rng.uniform(-cfg.world.half_extent, cfg.world.half_extent, 2)
        yaw = rng.uniform(-np.pi, np.pi)
        nav = nav.replace(robot=nav.robot.replace(pose=jnp.array([x, y, yaw], jnp.float32)))
        if min(clearance(env.footprint(nav), nav.obstacles, cfg.world)) < geometry(cfg.robot).radius:
            continue
        poses += 1
        ours = np.asarray(scan(nav))
        mujoco.mj_resetData(model, data)
        set_pose(model, data, cfg, x, y, yaw)
        native = _native_ranges(env, model, data, nav.obstacles, nav.goal)
        hit = native >= 0
        expected = np.clip(np.where(hit & (native <= cfg.lidar.range_max), native, cfg.lidar.range_max),
                           cfg.lidar.range_min, cfg.lidar.range_max)
        np.testing.assert_allclose(ours, expected, atol=1e-4)
        compared += int(np.sum(hit & (native < cfg.lidar.range_max)))
    assert compared > 200  # most beams hit something inside the range


def test_tilted_beams_match_mj_ray():
    """A tilted lidar (the `wheels` robot on a bump) is cast in 3D: beams can reach the floor."""
    env = make_env("arena", num_rays=24)
    cfg = env.config
    model = build_model(cfg)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    state = jax.jit(env.reset)(jax.random.PRNGKey(3))
    nav = state.pipeline_state
    set_obstacles(model, data, np.asarray(nav.obstacles.pos), np.asarray(nav.obstacles.yaw), np.asarray(nav.goal))
    set_pose(model, data, cfg, 30.0, 0.0, 0.0)  # park the robot: these rays come from elsewhere
    mujoco.mj_forward(model, data)
    scene = lidar.make_scene(cfg, nav.obstacles)
    cast = jax.jit(lidar.cast)
    floor_hits = 0
    for _ in range(30):
        origin = np.array([*rng.uniform(-1.8, 1.8, 2), rng.uniform(0.05, 0.45)])
        if clearance(jnp.asarray(origin[:2]), nav.obstacles, cfg.world)[1] < 0.01:
            continue  # inside an obstacle: the env never casts from there
        dirs = rng.normal(size=(24, 3))
        dirs[:, 2] = rng.uniform(-0.4, 0.4, 24)
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        ours = np.asarray(cast(jnp.asarray(origin, jnp.float32), jnp.asarray(dirs, jnp.float32), scene))
        geomid = np.zeros(1, np.int32)
        for k in range(24):
            dist = mujoco.mj_ray(model, data, origin, dirs[k], None, 1, -1, geomid)
            if dist < 0:
                assert np.isinf(ours[k])
                continue
            floor_hits += geomid[0] == model.geom("floor").id
            assert ours[k] == pytest.approx(dist, abs=1e-4)
    assert floor_hits > 10


def test_planar_cast_equals_3d_cast_at_any_height():
    """The kinematic robot's horizontal-beam caster agrees with the 3D one, also where a beam
    crosses a capsule's rounded top or passes over every obstacle."""
    env = make_env("arena", num_rays=60)
    cfg = env.config
    nav = jax.jit(env.reset)(jax.random.PRNGKey(5)).pipeline_state
    scene = lidar.make_scene(cfg, nav.obstacles)
    planar, full = jax.jit(lidar.cast_planar), jax.jit(lidar.cast)
    angles = np.asarray(cfg.lidar.angles())
    rng = np.random.default_rng(2)
    top = cfg.world.obstacle_height
    heights = np.concatenate([rng.uniform(0.02, top, 10), rng.uniform(top, top + 0.27, 10), [top + 0.3]])
    finite = 0
    for z in heights:
        origin = np.array([*rng.uniform(-1.8, 1.8, 2), z], np.float32)
        if clearance(jnp.asarray(origin[:2]), nav.obstacles, cfg.world)[1] < 0.01:
            continue
        yaw = rng.uniform(-np.pi, np.pi)
        cos_sin = np.stack([np.cos(angles + yaw), np.sin(angles + yaw)], -1).astype(np.float32)
        dirs = np.concatenate([cos_sin, np.zeros((len(angles), 1), np.float32)], -1)
        ours = np.asarray(planar(jnp.asarray(origin), jnp.asarray(cos_sin), scene))
        expected = np.asarray(full(jnp.asarray(origin), jnp.asarray(dirs), scene))
        np.testing.assert_array_equal(np.isinf(ours), np.isinf(expected))
        np.testing.assert_allclose(ours[np.isfinite(ours)], expected[np.isfinite(expected)], atol=1e-4)
        finite += int(np.sum(np.isfinite(ours) & (ours < 3.5)))
    assert finite > 300


def test_noise_and_clipping():
    env = make_env("empty", num_rays=8, noise_std=0.05)
    distances = jnp.array([0.05, 1.0, 3.4, jnp.inf, 10.0, 2.0, 2.0, 2.0])
    clean = lidar.ranges(distances, env.config.lidar)
    np.testing.assert_allclose(clean, [0.12, 1.0, 3.4, 3.5, 3.5, 2.0, 2.0, 2.0], atol=1e-6)
    noisy = np.asarray(lidar.ranges(jnp.full(4000, 2.0), env.config.lidar, jax.random.PRNGKey(0)))
    assert noisy.std() == pytest.approx(0.05, rel=0.1)
    assert noisy.min() >= 0.12 and noisy.max() <= 3.5
