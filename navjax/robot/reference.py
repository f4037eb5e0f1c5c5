"""A converged reference for the `wheels` dynamics, and its error budget.

The `wheels` dynamics step the robot's MJCF with explicit Euler at `physics_dt` (0.025 s: 8
substeps per 0.2 s control step). That step is coarse next to the wheel servo's time constant
(wheel inertia / kv, 0.04-0.06 s), and at it MuJoCo's contact safeguard (a contact's time
constant is at least twice the timestep) softens the tyres. The reference here is native MuJoCo
on the same MJCF at a step small enough that halving it changes nothing that matters
(`tests/test_converged.py` shows it): 1 ms, implicitfast, Newton to a tolerance of 1e-10.

`command_sequences` gives the command sequences every comparison uses (10 s of random commands
with full-speed straights, turns, spins in place and stops in each), `rollout` runs one model over
them in native MuJoCo, and `budget` scores a run against the reference:

- `position_m`, `heading_deg`: the pose error after the last command (10 s);
- `path_length`, `turned`: the relative error of the distance driven and of the angle turned
  (the integral of |yaw rate|) over the sequence: speed and yaw-rate tracking under random commands;
- `speed`, `yaw_rate`: the relative error of the settled forward speed and yaw rate under
  constant commands (`CONSTANT`), against the reference's;
- `sink_m`: how far the axle sits below one wheel radius (tyre penetration), largest over the run.

`BUDGET` holds the targets: 2 cm and 2 degrees after 10 s, speeds within 3 %.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from navjax.config import EnvConfig
from navjax.robot.floor import robot_on_floor
from navjax.robot.model import geometry

REFERENCE_DT = 1e-3
"""Timestep of the reference (s); halving it moves the poses by well under a millimetre."""

BUDGET = {"position_m": 0.02, "heading_deg": 2.0, "speed": 0.03}
"""Error budget of the `wheels` dynamics against the reference, after 10 s of commands."""

SECONDS = 10.0
SEQUENCES = 8

CONSTANT = ((0.22, 0.0), (0.11, 0.0), (0.22, 2.0), (0.10, -1.5), (0.0, 2.0), (0.0, -2.0))
"""(v, omega) commands held for 4 s to measure settled speeds: straight, curves, spins in place."""
SETTLE_S = 2.0
"""Settled speeds are averaged from this time on."""


def _named_commands(config: EnvConfig) -> dict[str, tuple[float, float]]:
    r = config.robot
    return {"straight": (r.v_max, 0.0), "turn_left": (r.v_max, r.omega_max), "turn_right": (r.v_max, -r.omega_max),
            "spin_left": (0.0, r.omega_max), "spin_right": (0.0, -r.omega_max), "stop": (0.0, 0.0)}


def wheel_speeds(v, omega, config: EnvConfig) -> np.ndarray:
    """(left, right) wheel speeds (rad/s) for (v, omega), as `navjax.robot.actions.to_wheel_speeds`."""
    g = geometry(config.robot)
    half = np.asarray(omega, np.float64) * g.wheel_separation / 2
    return np.stack([v - half, v + half], axis=-1) / g.wheel_radius


def command_sequences(config: EnvConfig, count: int = SEQUENCES, seconds: float = SECONDS,
                      seed: int = 0) -> np.ndarray:
    """(count, steps, 2) wheel speeds, one command per control step.

    Each sequence is a shuffled run of segments of 0.2-1 s: every named command (full speed
    straight, full-speed turns both ways, spins in place both ways, a stop) at least once, and
    uniform random (v, omega) commands, so full-speed reversals and stops from speed occur too."""
    rng = np.random.default_rng(seed)
    steps = int(round(seconds / config.control_dt))
    r = config.robot
    named = list(_named_commands(config).values())
    out = []
    for _ in range(count):
        commands = []
        segments = named + [None] * 4
        order = rng.permutation(len(segments))
        k = 0
        while len(commands) < steps:
            segment = segments[order[k]] if k < len(segments) else None
            if segment is None:
                segment = (rng.uniform(r.v_min, r.v_max), rng.uniform(-r.omega_max, r.omega_max))
            commands += [segment] * int(rng.integers(1, 6))
            k += 1
        v, omega = np.array(commands[:steps]).T
        out.append(wheel_speeds(v, omega, config))
    return np.stack(out)


def constant_sequences(config: EnvConfig, seconds: float = 4.0) -> np.ndarray:
    """(len(CONSTANT), steps, 2) wheel speeds: each CONSTANT command held for `seconds`."""
    steps = int(round(seconds / config.control_dt))
    return np.stack([np.tile(wheel_speeds(v, w, config), (steps, 1)) for v, w in CONSTANT])


def reference_model(config: EnvConfig, timestep: float = REFERENCE_DT, integrator: str = "implicitfast",
                    tolerance: float = 1e-10) -> mujoco.MjModel:
    """The `wheels` model (robot and floor, the same MJCF) at `timestep`, solved to `tolerance`."""
    spec = robot_on_floor(config, lidar=False)
    spec.option.timestep = timestep
    spec.option.integrator = {"euler": mujoco.mjtIntegrator.mjINT_EULER,
                              "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}[integrator]
    spec.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
    spec.option.iterations, spec.option.ls_iterations, spec.option.tolerance = 100, 50, tolerance
    return spec.compile()


def resting_height(model: mujoco.MjModel, wheel_radius: float) -> float:
    """Axle height of `model`'s robot at rest on the floor (settled for 2 s with the wheels held)."""
    data = mujoco.MjData(model)
    data.qpos[2] = wheel_radius - 1e-4
    mujoco.mj_step(model, data, nstep=int(round(2.0 / model.opt.timestep)))
    return float(data.qpos[2])


@dataclasses.dataclass
class Trajectory:
    """One model's run over command sequences, sampled after each control step."""

    pose: np.ndarray  # (sequences, steps, 3) axle-midpoint x, y (m), heading (rad)
    velocity: np.ndarray  # (sequences, steps, 2) forward speed (m/s), yaw rate (rad/s)
    sink: np.ndarray  # (sequences, steps) wheel radius - axle height (m)


def rollout(model: mujoco.MjModel, config: EnvConfig, speeds: np.ndarray, model_wheel_radius: float | None = None,
            spawn: float | None = None) -> Trajectory:
    """Native MuJoCo from the origin at rest (heading 0), each command held for one control period.

    `model_wheel_radius` is the model's true wheel radius when a perturbation changed it (the spawn
    and the sink are measured against it); `spawn` the axle height to start at (default: `model`'s
    own resting height)."""
    radius = model_wheel_radius or geometry(config.robot).wheel_radius
    spawn = resting_height(model, radius) if spawn is None else spawn
    substeps = int(round(config.control_dt / model.opt.timestep))
    base = model.body("base").id
    poses, velocities, sinks = [], [], []
    for sequence in speeds:
        data = mujoco.MjData(model)
        data.qpos[2] = spawn
        mujoco.mj_forward(model, data)
        for ctrl in sequence:
            data.ctrl[:] = np.resize(ctrl, model.nu)  # more actuators (a PI servo's P and I): repeated
            mujoco.mj_step(model, data, nstep=substeps)
            rot = data.xmat[base].reshape(3, 3)
            poses.append([data.qpos[0], data.qpos[1], np.arctan2(rot[1, 0], rot[0, 0])])
            velocities.append([rot[:, 0] @ data.qvel[:3], data.qvel[5]])
            sinks.append(radius - data.qpos[2])
        if data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            raise FloatingPointError("the simulation diverged (MuJoCo reset it)")
    shape = speeds.shape[:2]
    return Trajectory(np.reshape(poses, shape + (3,)), np.reshape(velocities, shape + (2,)), np.reshape(sinks, shape))


def _heading_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(np.angle(np.exp(1j * (a - b))))


def _path(t: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Distance driven and angle turned per sequence (from the poses sampled each control step)."""
    xy = np.concatenate([np.zeros_like(t.pose[:, :1, :2]), t.pose[:, :, :2]], axis=1)
    yaw = np.concatenate([np.zeros_like(t.pose[:, :1, 2]), t.pose[:, :, 2]], axis=1)
    return (np.linalg.norm(np.diff(xy, axis=1), axis=-1).sum(axis=1),
            np.abs(np.angle(np.exp(1j * np.diff(yaw, axis=1)))).sum(axis=1))


def settled(t: Trajectory, config: EnvConfig) -> np.ndarray:
    """(cases, 2) mean forward speed and yaw rate from SETTLE_S on, of a `constant_sequences` run."""
    first = int(round(SETTLE_S / config.control_dt))
    return t.velocity[:, first:].mean(axis=1)


def settled_error(run: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """(cases, 2) relative error of settled (v, omega); a zero reference speed is scaled by
    0.05 m/s and 0.5 rad/s (a quarter of the command ranges) instead."""
    return np.abs(run - reference) / np.maximum(np.abs(reference), [0.05, 0.5])


def budget(run: Trajectory, reference: Trajectory, run_settled: np.ndarray | None = None,
           reference_settled: np.ndarray | None = None) -> dict:
    """Errors of `run` against `reference` over the same command sequences (per-sequence arrays
    and their median and max), and of the settled constant-command speeds where given."""
    position = np.linalg.norm(run.pose[:, -1, :2] - reference.pose[:, -1, :2], axis=-1)
    heading = np.degrees(_heading_error(run.pose[:, -1, 2], reference.pose[:, -1, 2]))
    run_path, run_turn = _path(run)
    ref_path, ref_turn = _path(reference)
    metrics = {
        "position_m": position,
        "position_max_over_time_m": np.linalg.norm(run.pose[..., :2] - reference.pose[..., :2], axis=-1).max(axis=1),
        "heading_deg": heading,
        "path_length": np.abs(run_path / ref_path - 1),
        "turned": np.abs(run_turn / ref_turn - 1),
        "sink_m": run.sink.max(axis=1),
        "reference_sink_m": reference.sink.max(axis=1),
    }
    if run_settled is not None:
        errors = settled_error(run_settled, reference_settled)
        metrics["speed"], metrics["yaw_rate"] = errors[:, 0], errors[:, 1]
    return {name: {"median": float(np.median(value)), "max": float(np.max(value)),
                   "values": [float(x) for x in value]} for name, value in metrics.items()}


def meets(scores: dict) -> dict[str, bool]:
    """Which BUDGET entries `budget(...)`'s scores meet (the max over sequences; speed: both
    the settled speed and yaw rate, and the distance driven and angle turned)."""
    speed = max(scores[k]["max"] for k in ("speed", "yaw_rate", "path_length", "turned") if k in scores)
    return {"position_m": scores["position_m"]["max"] <= BUDGET["position_m"],
            "heading_deg": scores["heading_deg"]["max"] <= BUDGET["heading_deg"],
            "speed": speed <= BUDGET["speed"]}


def mjx_rollout(dynamics, speeds: np.ndarray) -> Trajectory:
    """`rollout`'s run of a `navjax.robot.dynamics.WheelDynamics` (MJX, float32), all sequences
    in one jitted batch, from the origin at the dynamics' spawn height."""
    import jax
    import jax.numpy as jnp

    radius = geometry(dynamics.config.robot).wheel_radius

    def run(sequence):
        def step(data, ctrl):
            data = dynamics.step(data, ctrl)
            return data, (dynamics.pose(data), dynamics.velocity(data), data.qpos[2])

        return jax.lax.scan(step, dynamics.init(jnp.zeros(3)), sequence)[1]

    pose, velocity, height = (np.asarray(x, np.float64)
                              for x in jax.jit(jax.vmap(run))(jnp.asarray(speeds, jnp.float32)))
    return Trajectory(pose, velocity, radius - height)
