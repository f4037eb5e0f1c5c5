"""Physics of the robot dynamics.

- `wheels` (MJX): constant wheel speeds give the differential-drive speeds within 5 %.
- `kinematic`: the same to 1e-5, and the pose follows the closed-form circular arc.
- Random commands at the control rate never blow up or tip the `wheels` robot: 10 000 steps in
  native MuJoCo (same model) and a shorter batch in MJX.
- MJX and native MuJoCo give the same trajectory, and the solver settings chosen for speed give
  the same trajectory as a fully converged solve.
- The compiled model has the TurtleBot3 Burger's mass and the configured wheel geometry, and the
  `wheels` robot spawns at rest, level on both wheels and the caster.

All MJX work is one jitted batch (`wheels_run`), so the module compiles MJX once. These tests
compare MJX with native MuJoCo on the same 0.04 s model; `tests/test_converged.py` compares that
model with a converged reference (1 ms).
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from navjax.env import make_env
from navjax.robot.actions import to_velocity, to_wheel_speeds
from navjax.robot.model import geometry
from navjax.world.builder import build_model, set_pose

# The MJX batch compiles without most of XLA's optimisations (conftest): it runs 25 steps, and its
# trajectories agree with native MuJoCo to the same tolerances either way.
pytestmark = pytest.mark.usefixtures("fast_compiles")

# (v, omega) commands: straight, curves both ways, spin in place both ways.
CASES = [(0.22, 0.0), (0.11, 0.0), (0.22, 2.0), (0.10, -1.5), (0.05, 1.0), (0.0, 2.0), (0.0, -2.0), (0.0, 0.0)]
STILL = CASES.index((0.0, 0.0))  # wheels held still: the robot must stay at its spawn height
RANDOM_WORLDS = 9
STEPS = 25  # control steps (5 s at 0.2 s)
SETTLED = 10  # speeds are measured from this control step on (after 2 s of spin-up)
TRACKING = 0.05  # relative speed tolerance of `wheels`


def _wheel_speeds(v, omega, robot) -> np.ndarray:
    """(left, right) wheel speeds (rad/s) for (v, omega): the inverse of the formula below."""
    half = omega * geometry(robot).wheel_separation / 2
    return np.array([v - half, v + half]) / geometry(robot).wheel_radius


def _expected(wheels, robot) -> tuple[float, float]:
    """Differential-drive forward kinematics: v = r (wr + wl) / 2, omega = r (wr - wl) / L."""
    left, right = wheels
    r = geometry(robot).wheel_radius
    return r * (right + left) / 2, r * (right - left) / geometry(robot).wheel_separation


def _random_wheel_speeds(rng, steps, config, max_hold=3) -> np.ndarray:
    """Wheel speeds (steps, 2) of uniform random actions in [-1, 1]^2, each held 1..max_hold steps."""
    actions = np.repeat(rng.uniform(-1, 1, (steps, 2)), rng.integers(1, max_hold + 1, steps), axis=0)[:steps]
    v, omega = to_velocity(jnp.asarray(actions), config.robot)
    return np.asarray(to_wheel_speeds(v, omega, config.robot), np.float64)


def _tilt(data, base) -> float:
    return float(np.arccos(np.clip(data.xmat[base][8], -1.0, 1.0)))


def _native_rollout(model, config, start, wheel_speeds) -> np.ndarray:
    """Native MuJoCo from `start` (x, y, yaw) at rest: (steps, 3) pose after each control step."""
    data = mujoco.MjData(model)
    set_pose(model, data, config, *start)
    mujoco.mj_forward(model, data)
    base = model.body("base").id
    poses = []
    for ctrl in wheel_speeds:
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data, nstep=config.substeps)
        rot = data.xmat[base].reshape(3, 3)
        poses.append([data.qpos[0], data.qpos[1], np.arctan2(rot[1, 0], rot[0, 0])])
    assert data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0
    return np.array(poses)


@pytest.fixture(scope="module")
def wheels_env():
    return make_env("empty", dynamics="wheels")


@pytest.fixture(scope="module")
def wheels_run(wheels_env):
    """One MJX batch: the CASES held constant, then RANDOM_WORLDS random command sequences."""
    cfg, dyn = wheels_env.config, wheels_env.dynamics
    rng = np.random.default_rng(0)
    constant = [np.tile(_wheel_speeds(v, w, cfg.robot), (STEPS, 1)) for v, w in CASES]
    random = [_random_wheel_speeds(rng, STEPS, cfg) for _ in range(RANDOM_WORLDS)]
    ctrl = np.stack(constant + random)
    starts = np.column_stack([rng.uniform(-1, 1, (len(ctrl), 2)), rng.uniform(-np.pi, np.pi, len(ctrl))])

    def rollout(start, wheel_speeds):
        def step(data, speeds):
            data = dyn.step(data, speeds)
            out = {"pose": dyn.pose(data), "velocity": dyn.velocity(data), "tilt": dyn.tilt(data), "height": data.qpos[2],
                   "finite": jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))}
            return data, out

        data = dyn.init(start)
        return jax.lax.scan(step, data, wheel_speeds)[1]

    out = jax.jit(jax.vmap(rollout))(jnp.asarray(starts, jnp.float32), jnp.asarray(ctrl, jnp.float32))
    return {"ctrl": ctrl, "starts": starts, **jax.tree.map(np.asarray, out)}


@pytest.mark.parametrize("case", range(len(CASES)), ids=[f"v{v}_w{w}" for v, w in CASES])
def test_wheels_track_commanded_wheel_speeds(wheels_env, wheels_run, case):
    robot = wheels_env.config.robot
    v_cmd, omega_cmd = _expected(wheels_run["ctrl"][case, 0], robot)
    v, omega = wheels_run["velocity"][case, SETTLED:].mean(axis=0)
    if abs(v_cmd) > 1e-9:
        assert abs(v - v_cmd) <= TRACKING * abs(v_cmd), (v, v_cmd)
    else:  # spin in place: the axle midpoint stays put
        assert abs(v) <= 0.01, v
    if abs(omega_cmd) > 1e-9:
        assert abs(omega - omega_cmd) <= TRACKING * abs(omega_cmd), (omega, omega_cmd)
    else:
        assert abs(omega) <= 0.01, omega
    # Steady: the speed does not wander once spun up.
    assert np.ptp(wheels_run["velocity"][case, SETTLED:, 0]) <= 0.01


def test_kinematic_speeds_and_closed_form_arc():
    env = make_env("empty", dynamics="kinematic")
    cfg, dyn = env.config, env.dynamics
    start = np.array([0.3, -0.2, 0.7])
    ctrl = jnp.asarray(np.stack([_wheel_speeds(v, w, cfg.robot) for v, w in CASES]), jnp.float32)

    def rollout(speeds):
        def step(state, _):
            state = dyn.step(state, speeds)
            return state, (dyn.pose(state), dyn.velocity(state))

        return jax.lax.scan(step, dyn.init(jnp.asarray(start, jnp.float32)), None, length=STEPS)[1]

    poses, velocities = map(np.asarray, jax.jit(jax.vmap(rollout))(ctrl))
    t = cfg.control_dt * np.arange(1, STEPS + 1)
    x0, y0, yaw0 = start
    for i, speeds in enumerate(np.asarray(ctrl, np.float64)):
        v, omega = _expected(speeds, cfg.robot)
        np.testing.assert_allclose(velocities[i], np.tile([v, omega], (STEPS, 1)), atol=1e-5)
        yaw = yaw0 + omega * t
        if abs(omega) > 1e-9:
            x = x0 + v / omega * (np.sin(yaw) - np.sin(yaw0))
            y = y0 - v / omega * (np.cos(yaw) - np.cos(yaw0))
        else:
            x, y = x0 + v * t * np.cos(yaw0), y0 + v * t * np.sin(yaw0)
        np.testing.assert_allclose(poses[i, :, 0], x, atol=1e-5)
        np.testing.assert_allclose(poses[i, :, 1], y, atol=1e-5)
        yaw_error = np.angle(np.exp(1j * (poses[i, :, 2] - yaw)))
        np.testing.assert_allclose(yaw_error, 0.0, atol=1e-5)


def test_wheels_random_commands_native_10k_steps():
    """10 000 control steps of random commands in native MuJoCo on the `wheels` model."""
    cfg = make_env("empty", dynamics="wheels").config
    model = build_model(cfg, lidar=False)
    data = mujoco.MjData(model)
    base = model.body("base").id
    set_pose(model, data, cfg, 0.0, 0.0, 0.0)
    rng = np.random.default_rng(1)
    # First half: a new action every step; second half: each held for 1..5 steps.
    ctrl = np.concatenate([_random_wheel_speeds(rng, 5000, cfg, max_hold=1),
                           _random_wheel_speeds(rng, 5000, cfg, max_hold=5)])
    tilt = np.empty(len(ctrl))
    height = np.empty(len(ctrl))
    for k, speeds in enumerate(ctrl):
        data.ctrl[:] = speeds
        mujoco.mj_step(model, data, nstep=cfg.substeps)
        tilt[k], height[k] = _tilt(data, base), data.qpos[2]
    # MuJoCo resets a diverged simulation by itself and only counts a warning: check that too.
    assert data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    assert tilt.max() < cfg.tumble_angle / 5, tilt.max()
    # The robot stays on its wheels: the axle rests at about one wheel radius (tyre compression < 2 mm).
    assert np.all(np.abs(height - geometry(cfg.robot).wheel_radius) < 2e-3), (height.min(), height.max())


def test_wheels_random_commands_mjx(wheels_env, wheels_run):
    random = slice(len(CASES), None)
    assert wheels_run["finite"].all()
    assert wheels_run["tilt"][random].max() < wheels_env.config.tumble_angle / 5
    assert np.all(wheels_run["velocity"][random, :, 0] < 1.2 * wheels_env.config.robot.v_max)


def test_wheels_spawn_at_rest(wheels_env, wheels_run):
    """`init` puts the robot at its resting height: with the wheels held still it neither drops
    nor bounces (a spawn exactly at wheel radius fell ~2 mm in float32)."""
    dyn = wheels_env.dynamics
    assert dyn.spawn_height < geometry(wheels_env.config.robot).wheel_radius
    np.testing.assert_allclose(wheels_run["height"][STILL], dyn.spawn_height, atol=2e-5)


def test_wheels_mjx_matches_native(wheels_env, wheels_run):
    """The same model, start and commands, over 1 s, in MJX (float32) and native MuJoCo."""
    cfg, dyn = wheels_env.config, wheels_env.dynamics
    steps = int(round(1.0 / cfg.control_dt))
    for world in range(len(wheels_run["ctrl"])):  # every constant and random command sequence
        native = _native_rollout(dyn.mj_model, cfg, wheels_run["starts"][world], wheels_run["ctrl"][world, :steps])
        mjx_pose = wheels_run["pose"][world, :steps]
        np.testing.assert_allclose(mjx_pose[:, :2], native[:, :2], atol=1e-4)  # 0.1 mm
        np.testing.assert_allclose(np.angle(np.exp(1j * (mjx_pose[:, 2] - native[:, 2]))), 0.0, atol=1e-4)


def test_wheels_solver_settings_are_converged():
    """The truncated solver (few iterations, tolerance 1e-3) changes next to nothing: 5 s of
    full-speed reversals give the poses of 100 Newton iterations at tolerance 1e-12 to 1 mm (0.2 mm
    measured; at 1e-6 they agree to 10 um, for 1.2x the MJX time), a 200th of the goal radius."""
    cfg = make_env("empty", dynamics="wheels").config
    fast = build_model(cfg, lidar=False)
    exact = build_model(cfg, lidar=False)
    exact.opt.iterations, exact.opt.ls_iterations, exact.opt.tolerance = 100, 50, 1e-12
    rng = np.random.default_rng(2)
    v, omega = to_velocity(jnp.asarray(np.sign(rng.uniform(-1, 1, (STEPS, 2)))), cfg.robot)
    ctrl = np.asarray(to_wheel_speeds(v, omega, cfg.robot), np.float64)
    start = (0.1, 0.2, -0.5)
    np.testing.assert_allclose(_native_rollout(fast, cfg, start, ctrl), _native_rollout(exact, cfg, start, ctrl),
                               atol=1e-3)


def test_explicit_wheel_servo_is_stable():
    """Euler integrates the velocity servo explicitly: timestep * kv over the wheel's own inertia
    must stay below 1 (no overshoot, half the stability limit of 2) even with the wheel lifted."""
    cfg = make_env("empty", dynamics="wheels").config
    model = build_model(cfg, lidar=False)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass)
    for name in ("wheel_left", "wheel_right"):
        dof = model.jnt_dofadr[model.joint(name).id]
        kv = -model.actuator_biasprm[model.actuator(name).id, 2]
        assert model.opt.timestep * kv / mass[dof, dof] < 1.0


@pytest.mark.parametrize("dynamics", ["wheels", "kinematic"])
def test_model_mass_and_wheel_geometry(dynamics):
    cfg = make_env("empty", dynamics=dynamics).config
    robot = cfg.robot
    model = build_model(cfg, lidar=True)
    data = mujoco.MjData(model)
    set_pose(model, data, cfg, 0.0, 0.0, 0.0)
    mujoco.mj_forward(model, data)
    base = model.body("base").id
    # TurtleBot3 Burger: about 1 kg in total (REFERENCE.md).
    assert model.body_subtreemass[base] == pytest.approx(1.0, abs=0.05)
    left, right = (model.body(n).id for n in ("wheel_left", "wheel_right"))
    for name in ("wheel_left", "wheel_right"):
        assert model.geom_size[model.geom(name).id][0] == pytest.approx(geometry(robot).wheel_radius, abs=1e-9)
        np.testing.assert_allclose(model.jnt_axis[model.joint(name).id], [0, 1, 0])  # rolls forward
    # Wheels on the axle, L apart, symmetric about the body frame (the axle midpoint).
    np.testing.assert_allclose(data.xpos[left] - data.xpos[right], [0, geometry(robot).wheel_separation, 0], atol=1e-9)
    np.testing.assert_allclose((data.xpos[left] + data.xpos[right]) / 2, data.xpos[base], atol=1e-9)
    # The caster's bottom level with the tyres' bottoms, one wheel radius below the axle: the robot
    # stands level on all three. The lidar's scan plane where the config says, above the tyres' bottoms.
    caster = model.geom("caster").id
    tyre_bottom = data.xpos[base][2] - geometry(robot).wheel_radius
    assert data.geom_xpos[caster][2] - model.geom_size[caster][0] == pytest.approx(tyre_bottom, abs=1e-6)
    np.testing.assert_allclose(data.site_xpos[model.site("beam_0").id],
                               [geometry(robot).footprint_offset, 0, tyre_bottom + geometry(robot).lidar_height], atol=1e-6)
    if dynamics == "kinematic":  # no vertical freedom: the model itself holds the axle one radius up
        assert data.xpos[base][2] == pytest.approx(geometry(robot).wheel_radius, abs=1e-9)
        return
    # `wheels`: gravity and contacts decide the height. Spawned at rest: with the wheels held
    # still, 2 s of native MuJoCo neither drop nor lift the base (< 10 um); in its first step it
    # pitches by ~0.2 degrees (the caster, carrying less of the weight, sinks less than the
    # tyres), which moves the axle a tenth of a millimetre, and within 0.6 s stands still, its tyres
    # compressed by under 2 mm, level to 0.6 degrees, with both wheels and the caster on the floor.
    spawn = data.qpos[:3].copy()
    data.ctrl[:] = 0.0
    poses = []
    for _ in range(int(round(2.0 / cfg.control_dt))):
        mujoco.mj_step(model, data, nstep=cfg.substeps)
        poses.append(data.qpos[:3].copy())
    poses = np.array(poses)
    np.testing.assert_allclose(poses[:, 2], spawn[2], atol=1e-5)
    assert np.abs(poses[:, :2] - spawn[:2]).max() < 2e-4
    assert np.abs(poses[3:] - poses[-1]).max() < 1e-6  # at rest after the first 0.6 s
    assert 0.0 < geometry(robot).wheel_radius - data.qpos[2] < 2e-3
    assert _tilt(data, base) < 0.01
    floor = model.geom("floor").id
    touching = {model.geom(int(g)).name for c in data.contact[:data.ncon] for g in (c.geom1, c.geom2)
                if floor in (c.geom1, c.geom2) and c.dist < 1e-6}
    assert touching == {"floor", "wheel_left", "wheel_right", "caster"}, touching
