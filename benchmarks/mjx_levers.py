"""What makes the MJX `wheels` env faster, and what it costs in accuracy.

Each variant changes one physics setting (`EnvConfig.physics_dt`, `EnvConfig.physics`) of the
`arena` env with `wheels` dynamics. For each it measures, in this process:

- `steps_per_s`: control steps (worlds x steps) per second of `VecEnv.step` with random actions
  at `--worlds` worlds (physics, lidar, reward, auto-reset), median of `--repeats`, compile
  excluded; with `--devices 2` the worlds are split over 2 host devices (one per core);
  `--no-timing` skips it;
- the error budget against the converged reference (`navjax.robot.reference`: native MuJoCo on
  the same MJCF at 1 ms, implicitfast, Newton to 1e-10): the variant runs in MJX over the same 8
  sequences of 10 s of random commands (full-speed straights, turns, spins and stops in each) and
  6 constant commands; reported are the median and max over the sequences of the position and
  heading error after 10 s, the largest relative error of the settled speed and yaw rate and of
  the distance driven and angle turned (`speed`), the tyres' largest sink, and whether the
  budget (2 cm, 2 degrees, 3 %) is met;
- `tracking_error`: the largest relative error of the settled forward speed and yaw rate against
  the differential-drive formula over the 6 constant commands (straight, curved, spins in place;
  the physics tests allow 5 %);
- `native_gap_m`: the largest position gap between MJX and native MuJoCo (the variant's own
  model) over the 8 sequences of 10 s.

The reference's own convergence is printed first: the same sequences at half its step (0.5 ms)
and at twice it (2 ms), and with explicit Euler at 0.5 ms.

(Elliptic friction cones are not a lever here: MJX does not implement them for the caster's
condim-1 contact.)

    python benchmarks/mjx_levers.py [--variants base dt20 ...] [--worlds 1024] [--devices 1|2]
                                    [--no-timing] [--json benchmarks/mjx_levers.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import subprocess
import sys

from host_devices import child_env

VARIANTS = {
    "base": {},  # navjax's defaults: Euler at 0.025 s (8 substeps), Newton 4 / 1, tolerance 1e-3
    "tol6": {"tolerance": 1e-6},  # the Newton tolerance before
    "dt40": {"physics_dt": 0.04},  # the default until 2026-12-24 (5 substeps)
    "dt20": {"physics_dt": 0.02},  # the timestep before (10 substeps)
    "dt10": {"physics_dt": 0.01},  # 20 substeps
    "iterations1": {"solver_iterations": 1},
    "cg": {"solver": "cg"},
    "implicit_dt40": {"integrator": "implicitfast"},
    "implicit_dt20": {"physics_dt": 0.02, "integrator": "implicitfast"},
    "implicit_dt10": {"physics_dt": 0.01, "integrator": "implicitfast"},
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


@functools.lru_cache(maxsize=1)
def reference_run():
    """The reference's run over the random and constant command sequences (native MuJoCo)."""
    from navjax.robot import reference

    config = configure("base")
    model = reference.reference_model(config)
    return _native_scores_input(model, config)


def _native_scores_input(model, config):
    from navjax.robot import reference

    random = reference.rollout(model, config, reference.command_sequences(config))
    constant = reference.rollout(model, config, reference.constant_sequences(config, reference.SECONDS))
    return random, reference.settled(constant, config)


def reference_convergence() -> list[dict]:
    """The reference against itself at half and twice its step, and with Euler at half its step."""
    from navjax.robot import reference

    config = configure("base")
    ref, ref_settled = reference_run()
    rows = []
    for name, timestep, integrator in (("reference at 0.5 ms", 5e-4, "implicitfast"),
                                       ("reference at 2 ms", 2e-3, "implicitfast"),
                                       ("Euler at 0.5 ms", 5e-4, "euler")):
        model = reference.reference_model(config, timestep=timestep, integrator=integrator)
        run, run_settled = _native_scores_input(model, config)
        rows.append({"variant": name, "timestep": timestep, "integrator": integrator,
                     "budget": reference.budget(run, ref, run_settled, ref_settled)})
    return rows


def accuracy(config) -> dict:
    """The variant in MJX (one jitted batch) over the reference's command sequences: scored against
    the reference, against the differential-drive formula, and against native MuJoCo on its own model."""
    import numpy as np

    from navjax.robot import reference
    from navjax.robot.dynamics import WheelDynamics
    from navjax.world.builder import build_model

    ref, ref_settled = reference_run()
    random = reference.command_sequences(config)
    constant = reference.constant_sequences(config, reference.SECONDS)
    dyn = WheelDynamics(config)
    run = reference.mjx_rollout(dyn, np.concatenate([random, constant]))
    n = len(random)
    mine = reference.Trajectory(run.pose[:n], run.velocity[:n], run.sink[:n])
    settled = reference.settled(reference.Trajectory(run.pose[n:], run.velocity[n:], run.sink[n:]), config)
    scores = reference.budget(mine, ref, settled, ref_settled)

    commanded = np.stack([[v, omega] for v, omega in reference.CONSTANT])
    tracking = float(np.max(reference.settled_error(settled, commanded)))
    native = reference.rollout(build_model(config, lidar=False, scene=False), config, random, spawn=dyn.spawn_height)
    gap = float(np.max(np.linalg.norm(native.pose[..., :2] - mine.pose[..., :2], axis=-1)))
    return {"tracking_error": tracking, "native_gap_m": gap, "budget": scores, "meets_budget": reference.meets(scores)}


PI_INTEGRAL_GAIN = 0.05
"""N m/rad: the PI servo's integral gain, kv / 0.5 s (an integral time of 0.5 s). A stiffer 0.25
(0.1 s) tracks no better and, without anti-windup, overshoots after every saturated spin-up: 10.6
cm and 18.9 degrees off its reference after 10 s at 0.04 s, 2.9 cm and 3.6 degrees at 0.02 s."""


def pi_servo_model(config, timestep: float, integrator: str = "euler", tolerance: float = 1e-3):
    """The `wheels` model with a PI velocity servo on each wheel, as the XL430's velocity mode has:
    the MJCF's velocity actuator (the P part, kv) plus an integrator actuator on the same joint and
    command (the I part: force PI_INTEGRAL_GAIN x (integral of the command - joint angle)), their sum
    clamped to the MJCF's forcerange by the joint's actuatorfrcrange (no anti-windup)."""
    import mujoco

    from navjax.robot.model import WHEELS
    from navjax.world.builder import build_spec

    spec = build_spec(config, lidar=False, scene=False)
    spec.option.timestep = timestep
    spec.option.integrator = {"euler": mujoco.mjtIntegrator.mjINT_EULER,
                              "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}[integrator]
    spec.option.tolerance = tolerance
    if tolerance < 1e-3:
        spec.option.iterations, spec.option.ls_iterations = 100, 50
    for name in WHEELS:
        p_part = spec.actuator(name)
        limit = float(max(abs(p_part.forcerange[0]), abs(p_part.forcerange[1])))
        p_part.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
        joint = spec.joint(name)
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.actfrcrange = [-limit, limit]
        i_part = spec.add_actuator(name=f"{name}_integral", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        i_part.dyntype = mujoco.mjtDyn.mjDYN_INTEGRATOR
        i_part.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        i_part.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        i_part.gainprm[0] = PI_INTEGRAL_GAIN
        i_part.biasprm[:3] = [0.0, -PI_INTEGRAL_GAIN, 0.0]
    return spec.compile()


def native_alternatives() -> list[dict]:
    """Alternatives that need a changed MJCF, in native MuJoCo only (MJX equals native MuJoCo on a
    converged Newton solve): the PI servo at the production step, scored against the PI model's own
    converged reference (1 ms, implicitfast), and its settled speeds against the command."""
    import numpy as np

    from navjax.robot import reference

    config = configure("base")
    ref, ref_settled = _native_scores_input(pi_servo_model(config, reference.REFERENCE_DT, "implicitfast", 1e-10), config)
    rows = []
    for name, timestep in ((f"PI servo, Euler {config.physics_dt} s", config.physics_dt), ("PI servo, Euler 0.02 s", 0.02)):
        run, settled = _native_scores_input(pi_servo_model(config, timestep), config)
        scores = reference.budget(run, ref, settled, ref_settled)
        commanded = np.stack([[v, omega] for v, omega in reference.CONSTANT])
        rows.append({"variant": name, "timestep": timestep, "integral_gain": PI_INTEGRAL_GAIN, "budget": scores,
                     "meets_budget": reference.meets(scores),
                     "tracking_error": float(np.max(reference.settled_error(settled, commanded))),
                     "reference_tracking_error": float(np.max(reference.settled_error(ref_settled, commanded)))})
    return rows


def _speed_error(scores: dict) -> float:
    return max(scores[k]["max"] for k in ("speed", "yaw_rate", "path_length", "turned"))


def _budget_cells(scores: dict) -> str:
    return (f"{scores['position_m']['median'] * 100:>5.2f} {scores['position_m']['max'] * 100:>5.2f} "
            f"{scores['heading_deg']['median']:>5.2f} {scores['heading_deg']['max']:>5.2f} "
            f"{_speed_error(scores) * 100:>6.2f} {scores['sink_m']['max'] * 1000:>6.2f}")


HEADER = (f"{'variant':>16} {'dev':>3} {'sub':>4} {'steps/s':>10} {'tracking':>9} {'gap (m)':>9} "
          f"{'pos cm':>5} {'(max)':>5} {'deg':>5} {'(max)':>5} {'speed%':>6} {'sinkmm':>6}  budget")


def measure(variants: list[str], worlds: int, steps: int, repeats: int, timing: bool = True) -> list[dict]:
    import jax

    rows = []
    for name in variants:
        config = configure(name)
        rate, compile_s = step_rate(config, worlds, steps, repeats) if timing else (float("nan"), float("nan"))
        row = {"variant": name, "devices": jax.device_count(), "worlds": worlds, "settings": VARIANTS[name],
               "substeps": config.substeps, "steps_per_s": rate, "compile_s": compile_s, **accuracy(config)}
        rows.append(row)
        met = "yes" if all(row["meets_budget"].values()) else \
            "no: " + ", ".join(k for k, ok in row["meets_budget"].items() if not ok)
        print(f"{name:>16} {row['devices']:>3} {config.substeps:>4} {rate:>10,.0f} {row['tracking_error']:>9.3f} "
              f"{row['native_gap_m']:>9.4f} {_budget_cells(row['budget'])}  {met}", flush=True)
    return rows


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--worlds", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--devices", type=int, nargs="+", default=[1])
    parser.add_argument("--no-timing", action="store_true", help="score accuracy only (no VecEnv timing)")
    parser.add_argument("--json", default="")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        rows = measure(args.variants, args.worlds, args.steps, args.repeats, timing=not args.no_timing)
        print("ROWS " + json.dumps(rows))
        return {"rows": rows}

    from navjax.robot import reference

    print(f"reference: native MuJoCo, same MJCF, {reference.REFERENCE_DT * 1e3:g} ms implicitfast, Newton to 1e-10; "
          f"budget {reference.BUDGET}")
    print(f"{'reference check':>30} {'pos cm':>5} {'(max)':>5} {'deg':>5} {'(max)':>5} {'speed%':>6} {'sinkmm':>6}")
    convergence = reference_convergence()
    for row in convergence:
        print(f"{row['variant']:>30} {_budget_cells(row['budget'])}", flush=True)
    alternatives = native_alternatives()
    print(f"{'native alternative':>30} {'pos cm':>5} {'(max)':>5} {'deg':>5} {'(max)':>5} {'speed%':>6} {'sinkmm':>6}  "
          f"tracking (its reference's)  budget")
    for row in alternatives:
        met = "yes" if all(row["meets_budget"].values()) else \
            "no: " + ", ".join(k for k, ok in row["meets_budget"].items() if not ok)
        print(f"{row['variant']:>30} {_budget_cells(row['budget'])}  {row['tracking_error']:.3f} "
              f"({row['reference_tracking_error']:.3f})  {met}", flush=True)
    print(HEADER, flush=True)
    rows = []
    for devices in args.devices:  # each device count needs its own process (XLA_FLAGS)
        env = child_env(devices)
        cmd = [sys.executable, __file__, "--child", "--worlds", str(args.worlds), "--steps", str(args.steps),
               "--repeats", str(args.repeats), "--variants", *args.variants] + (["--no-timing"] if args.no_timing else [])
        with subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True) as child:
            for line in child.stdout:
                if line.startswith("ROWS "):
                    rows += json.loads(line[5:])
                else:
                    print(line, end="", flush=True)
        if child.returncode:
            raise SystemExit(f"the {devices}-device run failed (exit status {child.returncode})")
    for row in rows:  # speed-up over the defaults on the same device count: like for like
        base = [r for r in rows if r["variant"] == "base" and r["devices"] == row["devices"]]
        row["speedup_vs_base"] = row["steps_per_s"] / base[0]["steps_per_s"] if base else None
    report = {"scenario": "arena", "unit": "control steps (worlds x steps) per second",
              "reference": {"timestep": reference.REFERENCE_DT, "integrator": "implicitfast", "tolerance": 1e-10,
                            "sequences": reference.SEQUENCES, "seconds": reference.SECONDS,
                            "budget": reference.BUDGET, "convergence": convergence},
              "native_alternatives": alternatives,
              "rows": rows}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
    return report


if __name__ == "__main__":
    main()
