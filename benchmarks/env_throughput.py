"""Env throughput: navjax's batched env against native MuJoCo on the same MJCF.

For each dynamics and world count this measures control steps per second (one step = one
0.2 s control period of one world) of:

- navjax: `VecEnv.step` (physics, lidar, observation, reward, auto-reset) with uniform random
  actions, `--steps` steps in one jitted `lax.scan`. Compile time is excluded.
- rollout (fair): native MuJoCo on the same scene (`build_model(config, lidar=True)`: the same
  rays as rangefinder sensors), doing the same work as navjax: the rangefinders are evaluated
  once per control step (sensors disabled in the first `substeps - 1` mj_steps, enabled in the
  last), stepped by `mujoco.rollout.rollout` on all cores (one MjData per thread), the same
  number of worlds and as many threads as navjax has devices (`--native-threads`), each world
  with its own navjax layout: the
  robot's start in the initial state (`mj_getState`, full physics) and the obstacles and goal in
  the mocap part of the control vectors. Wheel speeds from random actions are held for `substeps`
  mujoco steps of the same timestep (`kinematic`: one step of control_dt per control step). The
  `kinematic` model's base is on contactless planar joints, so wheel speeds do not move it; it
  starts with a random planar velocity instead, which costs the same per step. `contact`: the
  scene's walls and obstacles have contact pairs with the robot's footprint collider in both
  (`navjax.world.builder`); the native worlds keep their mocap obstacles where the layout put them.
- rollout, rays every substep: the same, but with the rangefinders evaluated in every mj_step
  (`substeps` times per control step; the baseline this benchmark used before, kept for
  comparison: it does more work than navjax).
- python: a Gymnasium-style Python loop over ONE native env (`mj_step` substeps, `mj_multiRay`
  for the beams, numpy observation, reward and reset; collisions from the geometric test under
  every dynamics).

Times are the median of `--repeats` runs. Example:

    python benchmarks/env_throughput.py --worlds 64 1024 --dynamics kinematic --json out.json
    python benchmarks/env_throughput.py --worlds 1024 --dynamics wheels --devices 2   # worlds over both cores

`--observation-kinds lidar grid40 grid40-implicit` measures navjax alone (no native baselines)
once per observation kind (`EnvConfig.observation_kind`): the lidar observation against paper
000's occupancy grid (`navjax.sensors.occupancy`), with its constant distance and angle channels
and without them (`polar_channels="implicit"`), the kinds timed in turn, e.g.

    python benchmarks/env_throughput.py --worlds 512 --dynamics kinematic \
        --observation-kinds lidar grid40 grid40-implicit --json benchmarks/env_throughput_grid40.json

and with `--scenario maze000` (paper 000's maze, whose walls make the lidar dearer) into
`benchmarks/env_throughput_grid40_maze000.json`.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import json
import math
import os
import platform
import statistics
import sys
import time

import jax
import mujoco
import mujoco.rollout
import numpy as np

import navjax
from navjax.config import DYNAMICS, EnvConfig
from navjax.robot.model import geometry
from navjax.sensors import lidar
from navjax.world.builder import build_model, set_obstacles, set_pose
from navjax.world.layout import shape_arrays

from host_devices import child_env  # noqa: E402  (benchmarks/host_devices.py)

STATE = mujoco.mjtState
CONTROL_SPEC = STATE.mjSTATE_CTRL | STATE.mjSTATE_MOCAP_POS | STATE.mjSTATE_MOCAP_QUAT
AUTO_WORK = {"kinematic": 50_000, "wheels": 5_000, "contact": 5_000}
"""Default env steps per timed run (worlds x steps), before clipping steps to [5, 200]."""


def auto_steps(dynamics: str, worlds: int) -> int:
    return int(np.clip(math.ceil(AUTO_WORK[dynamics] / worlds), 5, 200))


# -- numpy kinematics shared by the native baselines ------------------------------------------

def wheel_speeds(actions: np.ndarray, config: EnvConfig) -> np.ndarray:
    """Actions in [-1, 1]^2 (..., 2) to (left, right) wheel speeds, as navjax.robot.actions."""
    r = config.robot
    v = r.v_min + (actions[..., 0] + 1) / 2 * (r.v_max - r.v_min)
    half = actions[..., 1] * r.omega_max * geometry(r).wheel_separation / 2
    return np.stack([v - half, v + half], axis=-1) / geometry(r).wheel_radius


def planar_velocity(actions: np.ndarray, yaw: np.ndarray, config: EnvConfig) -> np.ndarray:
    """qvel of the kinematic model's (x, y, yaw) joints for the command of each action."""
    r = config.robot
    v = r.v_min + (actions[..., 0] + 1) / 2 * (r.v_max - r.v_min)
    return np.stack([v * np.cos(yaw), v * np.sin(yaw), actions[..., 1] * r.omega_max], axis=-1)


def navjax_worlds(env: navjax.NavEnv, state) -> dict[str, np.ndarray]:
    """Robot start (axle x, y, yaw), obstacle poses and goal of each world of a batched state."""
    nav = state.pipeline_state
    pose = jax.vmap(env.dynamics.pose)(nav.robot)
    return {"pose": np.asarray(pose, np.float64), "obstacle_pos": np.asarray(nav.obstacles.pos, np.float64),
            "obstacle_yaw": np.asarray(nav.obstacles.yaw, np.float64), "goal": np.asarray(nav.goal, np.float64)}


def load_world(model, data, config: EnvConfig, worlds: dict, i: int) -> None:
    mujoco.mj_resetData(model, data)
    set_pose(model, data, config, *worlds["pose"][i])
    set_obstacles(model, data, worlds["obstacle_pos"][i], worlds["obstacle_yaw"][i], worlds["goal"][i])


# -- navjax -----------------------------------------------------------------------------------

def world_shardings(state, worlds: int):
    """(state shardings, replicated): the world axis split over `jax.devices()` (one per core with
    --devices), the rest replicated."""
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    mesh = Mesh(jax.devices(), ("worlds",))
    split = lambda x: PartitionSpec("worlds") if x.ndim and x.shape[0] == worlds and x.size else PartitionSpec()  # noqa: E731
    return jax.tree.map(lambda x: NamedSharding(mesh, split(x)), state), NamedSharding(mesh, PartitionSpec())


def compile_navjax(vec: navjax.VecEnv, state, steps: int):
    """`run(state, key) -> state`: `steps` VecEnv steps with uniform random actions, compiled, the
    worlds split over the devices."""
    n = vec.num_envs
    shardings, replicated = world_shardings(state, n)

    def run(state, key):
        def body(s, k):
            return vec.step(s, jax.random.uniform(k, (n, 2), minval=-1.0, maxval=1.0)), None

        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    start = time.perf_counter()
    compiled = jax.jit(run, in_shardings=(shardings, replicated), out_shardings=shardings).lower(
        state, jax.random.PRNGKey(0)).compile()
    return compiled, time.perf_counter() - start


def navjax_rate(run, state, worlds: int, steps: int, repeats: int, seed: int, warm_up: bool = True) -> dict:
    state = jax.device_put(state, world_shardings(state, worlds)[0])
    if warm_up:
        state = jax.block_until_ready(run(state, jax.random.PRNGKey(seed)))  # not timed
    runs, cpu = [], []
    for r in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        state = jax.block_until_ready(run(state, jax.random.PRNGKey(seed + 1 + r)))
        runs.append(worlds * steps / (time.perf_counter() - start))
        cpu.append(worlds * steps / (time.process_time() - start_cpu))
    return {"steps_per_s": statistics.median(runs), "runs": runs, "steps_per_cpu_s": statistics.median(cpu)}


# -- native MuJoCo through mujoco.rollout -----------------------------------------------------

def rollout_rate(config: EnvConfig, worlds: dict, steps: int, repeats: int, seed: int,
                 rays_every_substep: bool = False, threads: int = 1) -> dict:
    model = build_model(config, lidar=True)
    quiet = build_model(config, lidar=True)  # the same scene with sensors off: the substeps between scans
    quiet.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    nthread = threads
    datas = [mujoco.MjData(model) for _ in range(nthread)]
    n = len(worlds["pose"])
    substeps = 1 if config.dynamics == "kinematic" else config.substeps
    silent = 0 if rays_every_substep else substeps - 1  # mj_steps per control step without rangefinders
    rng = np.random.default_rng(seed)
    nstate = mujoco.mj_stateSize(model, STATE.mjSTATE_FULLPHYSICS)
    nmocap = mujoco.mj_stateSize(model, STATE.mjSTATE_MOCAP_POS | STATE.mjSTATE_MOCAP_QUAT)
    initial, mocap = np.empty((n, nstate)), np.empty((n, nmocap))
    data = datas[0]
    for i in range(n):
        load_world(model, data, config, worlds, i)
        if config.dynamics == "kinematic":
            data.qvel[:3] = planar_velocity(rng.uniform(-1, 1, 2), worlds["pose"][i, 2], config)
        mujoco.mj_forward(model, data)
        mujoco.mj_getState(model, data, initial[i], STATE.mjSTATE_FULLPHYSICS)
        mujoco.mj_getState(model, data, mocap[i], STATE.mjSTATE_MOCAP_POS | STATE.mjSTATE_MOCAP_QUAT)
    sensed = substeps - silent
    silent_out = np.empty((n, max(silent, 1), nstate))
    state_out, sensor_out = np.empty((n, sensed, nstate)), np.empty((n, sensed, model.nsensordata))

    def run():
        state = initial.copy()
        start, start_cpu = time.perf_counter(), time.process_time()
        for _ in range(steps):
            control = np.concatenate([wheel_speeds(rng.uniform(-1, 1, (n, 2)), config), mocap], axis=1)[:, None, :]
            if silent:
                mujoco.rollout.rollout(quiet, datas, state, control, control_spec=CONTROL_SPEC, nstep=silent,
                                       state=silent_out, persistent_pool=True)
                state[:] = silent_out[:, -1]
            mujoco.rollout.rollout(model, datas, state, control, control_spec=CONTROL_SPEC, nstep=sensed,
                                   state=state_out, sensordata=sensor_out, persistent_pool=True)
            state[:] = state_out[:, -1]
        return n * steps / (time.perf_counter() - start), n * steps / (time.process_time() - start_cpu)

    run()  # warm the thread pool
    runs, cpu = zip(*[run() for _ in range(repeats)])
    assert np.all(sensor_out != 0), "rangefinders did not run"  # a reading is a distance or -1 (no hit)
    return {"steps_per_s": statistics.median(runs), "runs": runs, "steps_per_cpu_s": statistics.median(cpu),
            "threads": nthread, "mj_steps_per_control_step": substeps, "rangefinder_evaluations_per_control_step": sensed}


def mj_step_cost(config: EnvConfig, worlds: dict, nstep: int = 2000) -> dict:
    """Microseconds per native mj_step with the rangefinders on and with sensors disabled."""
    out = {}
    for name, flags in [("rangefinders_on_us", 0), ("sensors_disabled_us", mujoco.mjtDisableBit.mjDSBL_SENSOR)]:
        model = build_model(config, lidar=True)
        model.opt.disableflags |= flags
        data = mujoco.MjData(model)
        load_world(model, data, config, worlds, 0)
        data.ctrl[:] = wheel_speeds(np.array([0.5, 0.3]), config)
        mujoco.mj_step(model, data, nstep=10)
        start = time.perf_counter()
        mujoco.mj_step(model, data, nstep=nstep)
        out[name] = (time.perf_counter() - start) / nstep * 1e6
    return out


# -- a Gymnasium-style single native env ------------------------------------------------------

class GymStyleEnv:
    """One native MuJoCo world, written the way a Gymnasium env is: reset() and step(action)."""

    def __init__(self, config: EnvConfig, layouts: dict, seed: int = 0):
        self.config = config
        self.model = build_model(config, lidar=False)
        self.data = mujoco.MjData(self.model)
        self.layouts = layouts
        self.lidar_site = self.model.site("lidar").id
        self.lidar_body = self.model.site_bodyid[self.lidar_site]
        self.beams = lidar.beam_directions(config.lidar).astype(np.float64)
        self.dist = np.empty(len(self.beams))
        self.geomid = np.empty(len(self.beams), np.int32)
        self.is_box, self.size = shape_arrays(config.world)
        self.substeps = 1 if config.dynamics == "kinematic" else config.substeps
        self.scale = config.goal_distance_scale or 2 * math.sqrt(2) * config.world.half_extent
        self.next_layout = 0

    def reset(self) -> np.ndarray:
        i = self.next_layout % len(self.layouts["pose"])
        self.next_layout += 1
        load_world(self.model, self.data, self.config, self.layouts, i)
        mujoco.mj_kinematics(self.model, self.data)  # what navjax's reset computes (WheelDynamics.init)
        self.obstacle_pos, self.obstacle_yaw = self.layouts["obstacle_pos"][i], self.layouts["obstacle_yaw"][i]
        self.goal = self.layouts["goal"][i]
        self.command = np.zeros(2)
        self.steps = 0
        obs, self.goal_distance, _ = self._observe()
        return obs

    def step(self, action: np.ndarray):
        cfg, r, d = self.config, self.config.robot, self.data
        action = np.clip(action, -1, 1)
        if cfg.dynamics != "kinematic":
            d.ctrl[:] = wheel_speeds(action, cfg)
        else:
            d.qvel[:3] = planar_velocity(action, d.qpos[2], cfg)
        mujoco.mj_step(self.model, d, nstep=self.substeps)
        self.command = np.array([r.v_min + (action[0] + 1) / 2 * (r.v_max - r.v_min), action[1] * r.omega_max])
        self.steps += 1
        obs, distance, clearance = self._observe()
        reached, collided = distance <= cfg.goal_radius, clearance <= 0
        tilted = d.xmat[self.lidar_body][8] < math.cos(cfg.tumble_angle)
        reward = 0.2 * (self.goal_distance - distance) / (r.v_max * cfg.control_dt) - 0.01
        reward += 10.0 * reached - 10.0 * (collided and not reached)
        self.goal_distance = distance
        done = reached or collided or tilted or self.steps >= cfg.max_steps
        return obs, reward, done

    def _observe(self):
        cfg, d = self.config, self.data
        origin = d.site_xpos[self.lidar_site]
        rot = d.site_xmat[self.lidar_site].reshape(3, 3)
        mujoco.mj_multiRay(self.model, d, origin, (self.beams @ rot.T).ravel(), None, 1, self.lidar_body,
                           self.geomid, self.dist, None, len(self.beams), cfg.lidar.range_max)
        ranges = np.clip(np.where(self.dist < 0, cfg.lidar.range_max, self.dist), cfg.lidar.range_min,
                         cfg.lidar.range_max)
        centre = origin[:2]
        wall = cfg.world.half_extent - np.max(np.abs(centre))
        rel = centre - self.obstacle_pos
        c, s = np.cos(self.obstacle_yaw), np.sin(self.obstacle_yaw)
        local = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], axis=-1)
        q = np.abs(local) - self.size
        box = np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(np.max(q, axis=-1), 0)
        disc = np.linalg.norm(rel, axis=-1) - self.size[:, 0]
        obstacle = np.min(np.where(self.is_box, box, disc), initial=np.inf)
        to_goal = self.goal - centre
        distance = float(np.linalg.norm(to_goal))
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        heading = math.remainder(math.atan2(to_goal[1], to_goal[0]) - yaw, 2 * math.pi)
        obs = np.concatenate([ranges / cfg.lidar.range_max,
                              [min(distance / self.scale, 1.0), heading / math.pi,
                               self.command[0] / cfg.robot.v_max, self.command[1] / cfg.robot.omega_max]])
        return obs, distance, min(wall, obstacle) - geometry(cfg.robot).radius


def python_loop_rate(config: EnvConfig, layouts: dict, steps: int, repeats: int, seed: int) -> dict:
    env = GymStyleEnv(config, layouts, seed)
    rng = np.random.default_rng(seed)
    env.reset()

    def run():
        start, start_cpu = time.perf_counter(), time.process_time()
        for _ in range(steps):
            _, _, done = env.step(rng.uniform(-1, 1, 2))
            if done:
                env.reset()
        return steps / (time.perf_counter() - start), steps / (time.process_time() - start_cpu)

    run()
    runs, cpu = zip(*[run() for _ in range(repeats)])
    return {"steps_per_s": statistics.median(runs), "runs": runs, "steps_per_cpu_s": statistics.median(cpu),
            "episodes_started": env.next_layout}


# -- observation kinds ------------------------------------------------------------------------

OBSERVATION_KINDS = {"lidar": {"observation_kind": "lidar"}, "grid40": {"observation_kind": "grid40"},
                     "grid40-implicit": {"observation_kind": "grid40", "polar_channels": "implicit"}}
"""`--observation-kinds` names and the env overrides each stands for (`grid40-implicit`: the grid
without its two constant channels, `OccupancyConfig.polar_channels="implicit"`)."""


def observation_rates(args) -> dict:
    """navjax steps/s for each dynamics x world count x observation kind (no native baselines); the
    kinds of one dynamics and world count are compiled first, then timed in turn, one run each per
    repeat, so that the machine's drifts hit them alike."""
    rows = []
    print(f"{'worlds':>7} {'dynamics':>9} {'observation':>16} {'obs size':>9} {'navjax/s':>10} {'vs lidar':>9} "
          f"{'compile s':>9}", flush=True)
    for dynamics in args.dynamics:
        for n in args.worlds:
            steps = args.steps or auto_steps(dynamics, n)
            runs = {}
            for kind in args.observation_kinds:
                env = navjax.make_env(args.scenario, dynamics=dynamics, **OBSERVATION_KINDS[kind])
                vec = navjax.VecEnv(env, n)
                state = jax.jit(vec.reset)(jax.random.PRNGKey(args.seed))
                compiled, compile_s = compile_navjax(vec, state, steps)
                state = jax.device_put(state, world_shardings(state, n)[0])
                state = jax.block_until_ready(compiled(state, jax.random.PRNGKey(args.seed)))  # warm-up
                runs[kind] = (env, compiled, state, compile_s, [])
            for r in range(args.repeats):
                for kind, (_, compiled, state, _, rates) in runs.items():
                    rates.append(navjax_rate(compiled, state, n, steps, 1, args.seed + r, warm_up=False)["runs"][0])
            base = statistics.median(runs["lidar"][4]) if "lidar" in runs else None
            for kind, (env, _, _, compile_s, rates) in runs.items():
                rate = statistics.median(rates)
                row = {"worlds": n, "dynamics": dynamics, "observation_kind": kind, "steps": steps,
                       "observation_size": env.observation_size, "navjax_steps_per_s": rate,
                       "relative_to_lidar": rate / base if base else None, "compile_s": compile_s,
                       "navjax": {"steps_per_s": rate, "runs": rates}}
                rows.append(row)
                rel = f"{row['relative_to_lidar']:>9.2f}" if base else f"{'-':>9}"
                print(f"{n:>7} {dynamics:>9} {kind:>16} {env.observation_size:>9} {rate:>10.0f} {rel} "
                      f"{compile_s:>9.1f}", flush=True)
    return {"scenario": args.scenario, "repeats": args.repeats, "navjax_devices": jax.device_count(),
            "unit": "control steps (worlds x steps) per second",
            "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(), "jax": jax.__version__,
                        "jax_backend": jax.default_backend(), "load_average_end": list(os.getloadavg())},
            "occupancy": dataclasses.asdict(navjax.configure(args.scenario).occupancy), "results": rows}


# -- driver -----------------------------------------------------------------------------------

def _row(row: dict) -> str:
    return (f"{row['worlds']:>7} {row['dynamics']:>9} {row['navjax_steps_per_s']:>10.0f} "
            f"{row['rollout_steps_per_s']:>10.0f} {row['rollout_all_substeps_steps_per_s']:>10.0f} "
            f"{row['python_loop_steps_per_s']:>10.0f} "
            f"{row['ratio_navjax_rollout']:>10.2f} {row['ratio_navjax_rollout_all_substeps']:>10.2f} "
            f"{row['ratio_navjax_python']:>10.1f}   "
            f"({row['steps']} steps; {row['navjax_devices']} navjax devices, {row['native_threads']} native threads; "
            f"navjax compile {row['navjax']['compile_s']:.0f} s)")


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--worlds", type=int, nargs="+", default=[64, 256, 1024, 4096])
    parser.add_argument("--steps", type=int, default=None,
                        help="control steps per timed run; default: about "
                             f"{AUTO_WORK['kinematic']} (kinematic) or {AUTO_WORK['wheels']} (wheels) "
                             "env steps per run, 5..200 steps")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--dynamics", nargs="+", choices=DYNAMICS, default=["kinematic", "wheels"])
    parser.add_argument("--scenario", default="arena")
    parser.add_argument("--python-steps", type=int, default=1000, help="steps per timed run of the Python loop")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None, help="write all numbers to this file")
    parser.add_argument("--devices", type=int, default=1,
                        help="host devices the navjax worlds are split over (XLA_FLAGS="
                             "--xla_force_host_platform_device_count; 2 = one per core of this machine)")
    parser.add_argument("--native-threads", type=int, default=0,
                        help="threads of the native rollout (default: as many as navjax's devices, so both "
                             "sides use the same number of cores)")
    parser.add_argument("--observation-kinds", nargs="+", choices=list(OBSERVATION_KINDS), default=None,
                        help="measure navjax alone, once per observation kind (no native baselines)")
    args = parser.parse_args(argv)
    if jax.device_count() != args.devices:
        if os.environ.get("NAVJAX_BENCH_CHILD"):
            raise SystemExit(f"--devices={args.devices}, but jax sees {jax.device_count()} devices")
        env = child_env(args.devices, NAVJAX_BENCH_CHILD="1")
        os.execve(sys.executable, [sys.executable, __file__, *(sys.argv[1:] if argv is None else argv)], env)
    if args.observation_kinds:
        report = observation_rates(args)
        if args.json:
            with open(args.json, "w") as f:
                json.dump(report, f, indent=2)
        return report

    results, native_step = [], {}
    print(f"{'worlds':>7} {'dynamics':>9} {'navjax/s':>10} {'fair/s':>10} {'allsub/s':>10} {'python/s':>10} "
          f"{'nj/fair':>10} {'nj/allsub':>10} {'nj/python':>10}", flush=True)
    print("(fair: native rollout with rangefinders once per control step, as navjax; allsub: in every substep)")
    for dynamics in args.dynamics:
        env = navjax.make_env(args.scenario, dynamics=dynamics)
        cfg = env.config
        layouts = navjax_worlds(env, jax.jit(jax.vmap(env.reset))(
            jax.random.split(jax.random.PRNGKey(args.seed + 999), 256)))
        python = python_loop_rate(cfg, layouts, args.python_steps, args.repeats, args.seed)
        native_step[dynamics] = mj_step_cost(cfg, layouts)
        # One reset of the largest batch; smaller batches take its first worlds (one compile).
        first = jax.jit(navjax.VecEnv(env, max(args.worlds)).reset)(jax.random.PRNGKey(args.seed))
        states = {n: jax.tree.map(lambda x: x[:n], first) for n in args.worlds}
        steps_of = {n: args.steps or auto_steps(dynamics, n) for n in args.worlds}
        # Compile every world count first, two at a time (XLA compiles a module on one core).
        with concurrent.futures.ThreadPoolExecutor(2) as pool:
            compiled = dict(zip(args.worlds, pool.map(
                lambda n: compile_navjax(navjax.VecEnv(env, n), states[n], steps_of[n]), args.worlds)))
        for n in args.worlds:
            steps, state = steps_of[n], states[n]
            ours = navjax_rate(compiled[n][0], state, n, steps, args.repeats, args.seed)
            ours["compile_s"] = compiled[n][1]
            threads = args.native_threads or jax.device_count()
            native = rollout_rate(cfg, navjax_worlds(env, state), steps, args.repeats, args.seed, threads=threads)
            every = rollout_rate(cfg, navjax_worlds(env, state), steps, args.repeats, args.seed, rays_every_substep=True,
                                 threads=threads)
            row = {
                "worlds": n, "dynamics": dynamics, "steps": steps, "navjax_devices": jax.device_count(),
                "native_threads": threads,
                "navjax_steps_per_s": ours["steps_per_s"], "rollout_steps_per_s": native["steps_per_s"],
                "rollout_all_substeps_steps_per_s": every["steps_per_s"],
                "python_loop_steps_per_s": python["steps_per_s"],
                "ratio_navjax_rollout": ours["steps_per_s"] / native["steps_per_s"],
                "ratio_navjax_rollout_all_substeps": ours["steps_per_s"] / every["steps_per_s"],
                "ratio_navjax_python": ours["steps_per_s"] / python["steps_per_s"],
                "navjax": ours, "rollout": native, "rollout_all_substeps": every, "python_loop": python,
            }
            results.append(row)
            print(_row(row), flush=True)

    report = {
        "scenario": args.scenario, "repeats": args.repeats, "navjax_devices": jax.device_count(), "unit": "control steps (worlds x steps) per second",
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(), "jax": jax.__version__,
                    "jax_backend": jax.default_backend(), "mujoco": mujoco.__version__},
        "physics": {d: {"physics_dt": navjax.configure(args.scenario, dynamics=d).physics_dt,
                        "control_dt": navjax.configure(args.scenario, dynamics=d).control_dt,
                        "num_rays": navjax.configure(args.scenario, dynamics=d).lidar.num_rays}
                    for d in args.dynamics},
        "native_mj_step": native_step,
        "results": results,
    }
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
    return report


if __name__ == "__main__":
    main()
