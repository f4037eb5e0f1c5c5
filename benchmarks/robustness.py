"""Policies under sensor, actuator and robot perturbations (issue: deployment and robustness).

    python benchmarks/robustness.py RUN_DIR [RUN_DIR ...] [--episodes 1000] [--dynamics kinematic wheels]
                                    [--conditions clean target all ...] [--json PATH]

Every run's kept policy plays the same held-out worlds (`navjax.evaluate.evaluate`, the
evaluation key stream) on its training scenario, once per dynamics and condition. A condition
fixes the perturbation levels (`RandomizationConfig` ranges with low == high), so every world
sees exactly that level:

    clean      nothing perturbed
    noise      3 cm Gaussian range noise on every beam
    dropout    5 % of the beams return nothing (read range_max)
    latency    the scan is one control step (0.2 s) old
    lag        executed (v, omega) follows the command with a 0.1 s time constant
    accel      |dv/dt| <= 0.5 m/s^2, |domega/dt| <= 4 rad/s^2
    radius     wheels 5 % smaller than the MJCF's (commands still use the MJCF radius)
    mass       robot 20 % heavier (MJX `wheels` only; the kinematic robot has no mass)
    jitter     control period 0.2 s +- 10 %, drawn per step
    target     noise + dropout + latency together (the issue's target)
    all        every perturbation above together

It prints one table per dynamics (success % with its 95 % interval, collisions) and writes JSON
after each evaluation, so an interrupted run keeps what it measured.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from navjax.config import DYNAMICS, RandomizationConfig

CONDITIONS: dict[str, RandomizationConfig] = {
    "clean": RandomizationConfig(),
    "noise": RandomizationConfig(range_noise=(0.03, 0.03)),
    "dropout": RandomizationConfig(dropout=(0.05, 0.05)),
    "latency": RandomizationConfig(latency=(1, 1)),
    "lag": RandomizationConfig(actuator_lag=(0.1, 0.1)),
    "accel": RandomizationConfig(linear_accel=0.5, angular_accel=4.0),
    "radius": RandomizationConfig(wheel_radius_scale=(0.95, 0.95)),
    "mass": RandomizationConfig(mass_scale=(1.2, 1.2)),
    "jitter": RandomizationConfig(control_jitter=0.1),
    "target": RandomizationConfig(range_noise=(0.03, 0.03), dropout=(0.05, 0.05), latency=(1, 1)),
    "all": RandomizationConfig(range_noise=(0.03, 0.03), dropout=(0.05, 0.05), latency=(1, 1),
                               actuator_lag=(0.1, 0.1), linear_accel=0.5, angular_accel=4.0,
                               wheel_radius_scale=(0.95, 0.95), mass_scale=(1.2, 1.2), control_jitter=0.1),
}
KINEMATIC_ONLY_SKIPS = ("mass",)  # no effect without a mass: not evaluated on `kinematic`


def label(run_dir: str, meta: dict) -> str:
    from navjax.spec import RunSpec

    randomize = RunSpec.from_meta(meta).env.randomize
    return f"{Path(run_dir).name} ({'randomized: ' + randomize if randomize else 'no randomization'})"


def table(results: list[dict], dynamics: str, runs: list[str]) -> str:
    rows = [r for r in results if r["dynamics"] == dynamics]
    conditions = list(dict.fromkeys(r["condition"] for r in rows))
    head = f"{'condition':<10}" + "".join(f" {name[:34]:>36}" for name in runs)
    lines = [f"{dynamics}: success % [95 % CI] (collision %)", head, "-" * len(head)]
    for c in conditions:
        cells = []
        for name in runs:
            r = next((r for r in rows if r["condition"] == c and r["run"] == name), None)
            if r is None:
                cells.append(f" {'-':>36}")
                continue
            low, high = r["success_ci95"]
            cell = f"{100 * r['success_rate']:.1f} [{100 * low:.1f}-{100 * high:.1f}] ({100 * r['collision_rate']:.1f})"
            cells.append(f" {cell:>36}")
        lines.append(f"{c:<10}" + "".join(cells))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", nargs="+", help="trained run directories (e.g. the main job's and a --randomize robust one)")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--dynamics", nargs="+", default=["kinematic", "wheels"], choices=DYNAMICS)
    parser.add_argument("--conditions", nargs="+", default=list(CONDITIONS), choices=list(CONDITIONS))
    parser.add_argument("--json", default=None, metavar="PATH")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes={args.episodes}; must be >= 1")

    from navjax.checkpoint import CheckpointError
    from navjax.env import NavEnv
    from navjax.evaluate import evaluate
    from navjax.evaluate.run_dirs import env_for_run
    from navjax.inference import load_policy

    try:
        policies = [load_policy(run) for run in args.run_dirs]
    except CheckpointError as error:
        parser.exit(2, f"error: {str(error).splitlines()[0]}\n")
    names = [label(run, p.meta) for run, p in zip(args.run_dirs, policies)]
    results: list[dict] = []
    out = {"episodes": args.episodes, "seed": args.seed, "runs": names,
           "conditions": {c: dataclasses.asdict(CONDITIONS[c]) for c in args.conditions}, "results": results}
    started = time.perf_counter()
    for dynamics in args.dynamics:
        for condition in args.conditions:
            if dynamics == "kinematic" and condition in KINEMATIC_ONLY_SKIPS:
                continue
            envs: dict = {}  # runs with the same env config share one env, so one compiled rollout
            for name, policy in zip(names, policies):
                base = env_for_run(policy.meta, dynamics=dynamics).config
                config = dataclasses.replace(base, randomization=CONDITIONS[condition])
                env = envs.setdefault(config, NavEnv(config))
                t0 = time.perf_counter()
                summary = evaluate(env, policy.bundle, args.episodes, args.seed, record=False, spl=False,
                                   timing=False).summary
                results.append({"run": name, "dynamics": dynamics, "condition": condition,
                                "seconds": round(time.perf_counter() - t0, 1),
                                **{k: summary[k] for k in ("episodes", "success_rate", "success_ci95", "collision_rate",
                                                           "timeout_rate", "tumble_rate")}})
                r = results[-1]
                print(f"{dynamics:<9} {condition:<8} {name}: {100 * r['success_rate']:.1f} % "
                      f"({r['seconds']} s)", file=sys.stderr, flush=True)
                if args.json:
                    out["wall_seconds"] = round(time.perf_counter() - started, 1)
                    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
                    Path(args.json).write_text(json.dumps(out, indent=2))
        print(table(results, dynamics, names) + "\n", flush=True)
    out["wall_seconds"] = round(time.perf_counter() - started, 1)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
