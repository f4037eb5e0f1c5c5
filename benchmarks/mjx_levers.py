"""What makes the MJX `wheels` env faster, and what it costs in accuracy.

Each variant changes one physics setting (`EnvConfig.physics_dt`, `EnvConfig.physics`) of the
`arena` env with `wheels` dynamics. For each it measures, in this process:

- `steps_per_s`: control steps (worlds x steps) per second of `VecEnv.step` with random actions
  at `--worlds` worlds (physics, lidar, reward, auto-reset), median of `--repeats`, compile
  excluded; with `--devices 2` the worlds are split over 2 host devices (one per core);
- `tracking_error`: the largest relative error of the settled forward speed and yaw rate against
  the differential-drive formula over straight, curved and spin-in-place commands (the physics
  tests allow 5 %);
- `native_gap_m`: the largest position gap between MJX and native MuJoCo (same model) over 5 s
  of random commands in 4 worlds.

(Elliptic friction cones are not a lever here: MJX does not implement them for the caster's
condim-1 contact.)

    python benchmarks/mjx_levers.py [--variants base dt40 ...] [--worlds 1024] [--devices 1|2]
                                    [--json benchmarks/mjx_levers.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys

from host_devices import child_env

VARIANTS = {
    "base": {},  # navjax's defaults: Euler at 0.04 s (5 substeps), Newton 4 / 1, tolerance 1e-6
    "dt20": {"physics_dt": 0.02},  # the timestep before (10 substeps)
    "iterations1": {"solver_iterations": 1},
    "tol3": {"tolerance": 1e-3},
    "cg": {"solver": "cg"},
    "implicit_dt50": {"physics_dt": 0.05, "integrator": "implicitfast"},
    "implicit_dt100": {"physics_dt": 0.1, "integrator": "implicitfast"},
}


def configure(variant: str):
    import navjax

    physics_dt = VARIANTS[variant].get("physics_dt")
    options = {k: v for k, v in VARIANTS[variant].items() if k != "physics_dt"}
    base = navjax.configure("arena", dynamics="wheels")
    config = dataclasses.replace(base, physics=dataclasses.replace(base.physics, **options))
    if physics_dt:
        config = dataclasses.replace(config, physics_dt=physics_dt)
    return config.validate()


def step_rate(config, worlds: int, steps: int, repeats: int) -> tuple[float, float]:
    """(control steps/s, compile seconds) of `VecEnv.step`, timed as benchmarks/env_throughput.py does."""
    import jax
    from env_throughput import compile_navjax, navjax_rate

    import navjax

    vec = navjax.VecEnv(navjax.NavEnv(config), worlds)
    state = jax.jit(vec.reset)(jax.random.PRNGKey(0))
    compiled, compile_s = compile_navjax(vec, state, steps)
    return navjax_rate(compiled, state, worlds, steps, repeats, seed=1)["steps_per_s"], compile_s


def accuracy(config) -> dict:
    """Tracking error against the formula, and the MJX-vs-native gap, of one config."""
    import jax
    import jax.numpy as jnp
    import mujoco
    import numpy as np

    from navjax.robot.actions import from_wheel_speeds, to_velocity, to_wheel_speeds
    from navjax.robot.dynamics import WheelDynamics
    from navjax.world.builder import build_model, set_pose

    dyn = WheelDynamics(config)
    cases = [(0.22, 0.0), (0.11, 0.0), (0.22, 2.0), (0.10, -1.5), (0.0, 2.0)]
    wheels = jnp.stack([to_wheel_speeds(jnp.float32(v), jnp.float32(w), config.robot) for v, w in cases])

    def settled(w):
        def body(d, _):
            d = dyn.step(d, w)
            return d, dyn.velocity(d)

        return jax.lax.scan(body, dyn.init(jnp.zeros(3)), None, length=20)[1][10:].mean(axis=0)

    measured = np.asarray(jax.jit(jax.vmap(settled))(wheels))
    expected = np.stack([np.asarray(from_wheel_speeds(w, config.robot)) for w in wheels])
    scale = np.maximum(np.abs(expected), [0.05, 0.5])
    tracking = float(np.max(np.abs(measured - expected) / scale))

    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (4, 25, 2))
    v, omega = to_velocity(jnp.asarray(actions), config.robot)
    speeds = np.asarray(to_wheel_speeds(v, omega, config.robot), np.float64)

    def mjx_path(ws):
        def body(d, w):
            d = dyn.step(d, w)
            return d, dyn.pose(d)[:2]

        return jax.lax.scan(body, dyn.init(jnp.zeros(3)), ws)[1]

    ours = np.asarray(jax.jit(jax.vmap(mjx_path))(jnp.asarray(speeds, jnp.float32)))
    model = build_model(config, lidar=False)
    gap = 0.0
    for i in range(len(actions)):
        data = mujoco.MjData(model)
        set_pose(model, data, config, 0.0, 0.0, 0.0)
        for t in range(actions.shape[1]):
            data.ctrl[:] = speeds[i, t]
            mujoco.mj_step(model, data, nstep=config.substeps)
            gap = max(gap, float(np.linalg.norm(data.qpos[:2] - ours[i, t])))
    return {"tracking_error": tracking, "native_gap_m": gap}


def measure(variants: list[str], worlds: int, steps: int, repeats: int) -> list[dict]:
    import jax

    rows = []
    for name in variants:
        config = configure(name)
        rate, compile_s = step_rate(config, worlds, steps, repeats)
        row = {"variant": name, "devices": jax.device_count(), "worlds": worlds, "settings": VARIANTS[name],
               "substeps": config.substeps, "steps_per_s": rate, "compile_s": compile_s, **accuracy(config)}
        rows.append(row)
        print(f"{name:>16} {row['devices']:>3} {config.substeps:>4} {rate:>10,.0f} {row['tracking_error']:>9.3f} "
              f"{row['native_gap_m']:>9.4f}", flush=True)
    return rows


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--worlds", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--devices", type=int, nargs="+", default=[1])
    parser.add_argument("--json", default="")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        rows = measure(args.variants, args.worlds, args.steps, args.repeats)
        print("ROWS " + json.dumps(rows))
        return {"rows": rows}

    print(f"{'variant':>16} {'dev':>3} {'sub':>4} {'steps/s':>10} {'tracking':>9} {'gap (m)':>9}", flush=True)
    rows = []
    for devices in args.devices:  # each device count needs its own process (XLA_FLAGS)
        env = child_env(devices)
        cmd = [sys.executable, __file__, "--child", "--worlds", str(args.worlds), "--steps", str(args.steps),
               "--repeats", str(args.repeats), "--variants", *args.variants]
        with subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True) as child:
            for line in child.stdout:
                if line.startswith("ROWS "):
                    rows += json.loads(line[5:])
                else:
                    print(line, end="", flush=True)
        if child.returncode:
            raise SystemExit(f"the {devices}-device run failed (exit status {child.returncode})")
    report = {"scenario": "arena", "unit": "control steps (worlds x steps) per second", "rows": rows}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
    return report


if __name__ == "__main__":
    main()
