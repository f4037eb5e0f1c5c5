"""The `contact` dynamics: walls and obstacles in MJX, and collisions that MJX reports.

- MJX's contacts between the robot's footprint collider and the walls and obstacles call the same
  poses collisions as the geometric test (footprint disc to surface), except within 1 mm of
  touching, and MJX's penetration depth is the disc's to 1 mm.
- Driving into walls and obstacles, `contact` ends each episode in the same kind of collision
  as `wheels` (whose collisions are geometric), at the same step or the next, on the same path.
- MJX and native MuJoCo push the robot against a wall alike, and a mover (a mocap body) shoves a
  robot standing in its way.
- The chassis' floor contact bounds the pitch after a nose-down jolt.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import navjax
from navjax.env import NavEnv, Outcome
from navjax.robot.model import geometry
from navjax.world import layout as layouts
from navjax.world.builder import build_model, set_pose
from navjax.world.layout import Obstacles

pytestmark = pytest.mark.usefixtures("fast_compiles")

CONFIG = navjax.configure("arena", dynamics="contact")
AGREEMENT = 1e-3  # m: MJX's contact distance against the geometric clearance
NEAR = 0.05  # m: poses this close to touching are compared


def _axle(footprint, yaw, config):
    offset = geometry(config.robot).footprint_offset
    return jnp.stack([footprint[..., 0] - offset * jnp.cos(yaw), footprint[..., 1] - offset * jnp.sin(yaw), yaw], -1)


def test_contact_distance_is_the_geometric_clearance():
    env = NavEnv(CONFIG)
    dyn, radius = env.dynamics, geometry(CONFIG.robot).radius
    worlds, poses = 6, 400
    world_keys = jax.random.split(jax.random.PRNGKey(0), worlds)
    obstacles = jax.vmap(lambda k: layouts.sample_layout(k, CONFIG).obstacles)(world_keys)
    h = CONFIG.world.half_extent
    points = jax.random.uniform(jax.random.PRNGKey(1), (worlds, poses, 2), minval=-h - 0.05, maxval=h + 0.05)
    yaws = jax.random.uniform(jax.random.PRNGKey(2), (worlds, poses), minval=-np.pi, maxval=np.pi)

    @jax.jit
    def mjx_gaps(points, yaws, obstacles):
        def one(point, yaw, obs):
            state = dyn.init(_axle(point, yaw, CONFIG), obstacles=obs)
            return dyn.gaps(mjx.collision(dyn.model, state.data))
        return jax.vmap(lambda p, y, o: jax.vmap(lambda pp, yy: one(pp, yy, o))(p, y))(points, yaws, obstacles)

    gaps = np.asarray(mjx_gaps(points, yaws, obstacles))
    wall, obstacle = jax.vmap(lambda p, o: layouts.clearance(p, o, CONFIG.world))(points, obstacles)
    geometric = np.stack([np.asarray(wall), np.asarray(obstacle)], -1) - radius
    near = np.abs(geometric) < NEAR
    assert near[..., 0].sum() > 50 and near[..., 1].sum() > 50  # both kinds of surface are sampled
    assert (geometric[..., 0] < -NEAR / 2).sum() > 50 and (geometric[..., 1] < -NEAR / 2).sum() > 50
    # Both call the same poses collisions, except within the agreement margin ...
    disagree = (gaps < 0) != (geometric < 0)
    assert np.all(np.abs(geometric[disagree]) < AGREEMENT), geometric[disagree]
    # ... and where they overlap, MJX's penetration is the disc's depth (MJX's sphere-box test gives
    # a distance only for overlapping shapes, 1 m otherwise)
    error = np.abs(gaps - geometric)[near & (geometric < 0)]
    assert error.max() < AGREEMENT, f"MJX's contact distance is up to {error.max() * 1000:.2f} mm off the geometric one"


def _drive(config, keys, action, steps):
    env = NavEnv(config)

    @jax.jit
    def run(keys):
        def rollout(key):
            def body(state, _):
                state = jax.lax.cond(state.done > 0, lambda s: s, lambda s: env.step(s, action), state)
                return state, (state.info["outcome"], env.footprint(state.pipeline_state))
            return jax.lax.scan(body, env.reset(key), None, length=steps)[1]
        return jax.vmap(rollout)(keys)

    outcomes, footprints = run(keys)
    return np.asarray(outcomes), np.asarray(footprints)


def test_contact_collisions_are_the_geometric_ones_when_driving_into_things():
    keys = jax.random.split(jax.random.PRNGKey(7), 8)
    action, steps = jnp.array([1.0, 0.1]), 60  # full speed on a wide curve: every world ends in a collision
    geometric_outcome, geometric_path = _drive(navjax.configure("arena", dynamics="wheels"), keys, action, steps)
    contact_outcome, contact_path = _drive(CONFIG, keys, action, steps)
    collisions = (Outcome.COLLISION_OBSTACLE, Outcome.COLLISION_WALL)
    for g, c, gp, cp in zip(geometric_outcome, contact_outcome, geometric_path, contact_path):
        g_end, c_end = int(np.argmax(g > 0)), int(np.argmax(c > 0))
        assert g[g_end] in collisions and c[c_end] == g[g_end]  # the same kind of collision
        assert c_end - g_end in (0, 1)  # MJX reports it in the same step, or in the next one (stated margin)
        np.testing.assert_allclose(cp[:g_end], gp[:g_end], atol=1e-3)  # on the same path until then


def test_mjx_and_native_mujoco_push_against_a_wall_alike():
    config = navjax.configure("empty", dynamics="contact")
    env = NavEnv(config)
    dyn, h = env.dynamics, config.world.half_extent
    # facing the east wall 0.3 m from touching it, full speed ahead for 3 s
    radius, offset = geometry(config.robot).radius, geometry(config.robot).footprint_offset
    x = h - radius - 0.3 - offset
    wheels = np.full(2, config.robot.v_max / geometry(config.robot).wheel_radius)
    steps = 15

    @jax.jit
    def run():
        def body(state, _):
            state = dyn.step(state, jnp.asarray(wheels, jnp.float32))
            return state, (state.data.qpos[:2], state.touched[0])
        return jax.lax.scan(body, dyn.init(jnp.array([x, 0.0, 0.0])), None, length=steps)[1]

    mjx_xy, mjx_touch = map(np.asarray, run())
    model = build_model(config, lidar=False)
    data = mujoco.MjData(model)
    set_pose(model, data, config, x, 0.0, 0.0)  # at the resting height, as dyn.init spawns it
    mujoco.mj_forward(model, data)
    wall = model.geom("wall_east").id
    native_xy, native_touch = [], []
    for _ in range(steps):
        data.ctrl[:] = wheels
        touched = False
        for _ in range(config.substeps):
            mujoco.mj_step(model, data)
            touched |= any(wall in (c.geom1, c.geom2) and c.dist < 0 for c in data.contact[:data.ncon])
        native_xy.append(data.qpos[:2].copy())
        native_touch.append(touched)
    native_xy = np.array(native_xy)
    assert mjx_touch.any() and np.array(native_touch).any()  # the robot reached the wall
    np.testing.assert_allclose(mjx_xy, native_xy, atol=3e-3)
    # pushing, it stays at the wall: the footprint disc at most 1 cm into it
    assert native_xy[-1, 0] + offset + radius < h + 0.01 and mjx_xy[-1, 0] + offset + radius < h + 0.01


def test_a_mover_shoves_a_robot_in_its_way():
    config = navjax.configure("empty", dynamics="contact",
                              **{"world.obstacles": ({"kind": "capsule", "size": (0.15, 0.15), "speed": 0.3},)})
    dyn = NavEnv(config).dynamics
    speed, steps, dt = 0.3, 15, config.control_dt
    start = jnp.array([-0.2 - 0.15 - geometry(config.robot).radius, 0.0])  # 0.2 m west of touching
    fx = geometry(config.robot).footprint_offset

    @jax.jit
    def run():
        def body(state, i):
            obstacles = Obstacles(pos=(start + jnp.array([speed * dt, 0.0]) * (i + 1))[None],
                                  yaw=jnp.zeros(1), vel=jnp.zeros((1, 2)), target=jnp.zeros((1, 2)))
            state = dyn.step(state, jnp.zeros(2), obstacles=obstacles)
            return state, (state.data.qpos[:2], state.touched[1])
        first = Obstacles(pos=start[None], yaw=jnp.zeros(1), vel=jnp.zeros((1, 2)), target=jnp.zeros((1, 2)))
        return jax.lax.scan(body, dyn.init(jnp.array([-fx, 0.0, 0.0]), obstacles=first), jnp.arange(steps))[1]

    xy, touched = map(np.asarray, run())
    assert touched.any() and not touched[0]
    assert xy[-1, 0] > 0.3  # the mover pushed the robot (wheels held still) east by more than 30 cm
    assert abs(xy[-1, 1]) < 0.05


def _peak_tilt(model) -> float:
    data = mujoco.MjData(model)
    data.qpos[2] = geometry(navjax.configure("arena").robot).wheel_radius
    mujoco.mj_forward(model, data)
    data.qvel[4] = 6.0  # a nose-down jolt: 6 rad/s of pitch rate (body y)
    peak = 0.0
    for _ in range(int(1.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        peak = max(peak, float(np.arccos(np.clip(data.xmat[model.body("base").id][8], -1, 1))))
    return peak


def test_the_chassis_floor_contact_bounds_the_pitch():
    from navjax.robot.floor import robot_on_floor

    config = navjax.configure("arena", dynamics="wheels")
    with_chassis = robot_on_floor(config, lidar=False)
    without = robot_on_floor(config, lidar=False)
    without.delete([p for p in without.pairs if p.geomname2 == "chassis"][0])
    bounded, free = _peak_tilt(with_chassis.compile()), _peak_tilt(without.compile())
    # The front edge meets the floor near 10 degrees of pitch (1 cm under the chassis, 5.7 cm ahead
    # of the axle); the contact's softness at the 0.025 s step lets it sink a little further (12 degrees
    # measured). Without it the robot flips onto its nose (169 degrees measured).
    assert bounded < 0.3, bounded
    assert free > 1.0, free
