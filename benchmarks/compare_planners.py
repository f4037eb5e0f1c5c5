"""A trained policy next to A*, RRT* and go-to-goal on the same held-out worlds (paper 000's table).

    python benchmarks/compare_planners.py RUN_DIR [--scenario NAME] [--episodes 200] [--seed 0]
                                          [--json PATH] [--plot PATH] [--rrt-iterations 1500]

Every method plays the same `eval_keys` worlds through the same env and evaluator
(`navjax.evaluate.evaluate`), so outcomes and metrics are computed identically:
SR success rate (%), APL mean path length of successes (m), ATS time per action (ms), ACR mean
cumulative reward (the env's reward, also for the planners), MOD mean over episodes of the
smallest gap between the robot and an obstacle or wall (m), SPL success weighted by path length.

A* and RRT* plan once on the true map (perfect knowledge of every obstacle) and follow the path
with pure pursuit: in static worlds they are an upper reference, not a competitor that sees only
its lidar; moving obstacles are planned at their start poses and never re-planned.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path


def _fmt(x: float, spec: str) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def table(rows: list[dict], scenario: str, episodes: int) -> str:
    head = (f"{'Environment':<12} {'Algorithm':<16} {'SR (%)':>7} {'95% CI':>12} {'APL (m)':>8} {'ATS (ms)':>9} "
            f"{'ACR':>7} {'MOD (m)':>8} {'SPL':>6} {'coll.':>6} {'timeout':>7}")
    lines = [f"{episodes} held-out episodes per method on the same worlds", head, "-" * len(head)]
    for i, r in enumerate(rows):
        low, high = r["success_ci95"]
        lines.append(
            f"{scenario if i == 0 else '':<12} {r['name']:<16} {100 * r['success_rate']:>7.1f} "
            f"{f'{100 * low:.0f}-{100 * high:.0f}':>12} {_fmt(r['path_length_success'], '.2f'):>8} "
            f"{_fmt(r['ats_ms'], '.3f'):>9} {_fmt(r['mean_return'], '.2f'):>7} {_fmt(r['mean_min_clearance'], '.3f'):>8} "
            f"{_fmt(r['spl'], '.3f'):>6} {100 * r['collision_rate']:>5.1f}% {100 * r['timeout_rate']:>6.1f}%")
    lines += [
        "A* and RRT* (*) plan on the true map, which the policy never sees: an upper reference in static worlds"
        + (", planned at the obstacles' start poses and not re-planned here" if scenario == "dynamic" else "") + ".",
        "ATS: policy and go-to-goal = median latency of one observation through the jitted function; "
        "planners = (planning + path following) time per robot-step, host NumPy.",
        "MOD: smallest gap between the robot's disc and any obstacle or wall over an episode, averaged. "
        "SPL: success * L_A* / max(L_A*, L_driven).",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", help="trained run directory (e.g. runs/main-td3)")
    parser.add_argument("--scenario", default=None, help="default: the scenario the run trained on")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rrt-iterations", type=int, default=1500)
    parser.add_argument("--json", default=None, metavar="PATH", help="write all summaries as JSON")
    parser.add_argument("--plot", default=None, metavar="PATH", help="PNG: the methods' paths on the same worlds")
    parser.add_argument("--plot-episodes", type=int, default=6)
    args = parser.parse_args(argv)

    from navjax.checkpoint import CheckpointError
    from navjax.controllers import go_to_goal, scripted_policy
    from navjax.evaluate import env_for_run, evaluate
    from navjax.evaluate.baselines import PlannerController
    from navjax.inference import load_policy

    try:
        policy = load_policy(args.run_dir)
        env = env_for_run(policy.meta, args.scenario)
    except (ValueError, CheckpointError) as error:
        print(f"error: {str(error).splitlines()[0]}", file=sys.stderr)
        raise SystemExit(2)
    scenario = args.scenario or policy.meta.get("env", {}).get("scenario")
    methods = [
        (f"{policy.algorithm.upper()} (policy)", policy),
        ("A* (*)", PlannerController(env.config, "astar", seed=args.seed)),
        ("RRT* (*)", PlannerController(env.config, "rrt_star", rrt_iterations=args.rrt_iterations, seed=args.seed)),
        ("go-to-goal", scripted_policy(go_to_goal, env.config)),
    ]
    rows, runs = [], {}
    for name, controller in methods:
        tick = time.perf_counter()
        result = evaluate(env, controller, args.episodes, args.seed, record=args.plot is not None, name=name)
        rows.append({"name": name, **result.summary, "seconds": round(time.perf_counter() - tick, 1)})
        runs[name] = result.episodes
        print(f"  {name}: {rows[-1]['seconds']} s", file=sys.stderr)
    print(table(rows, scenario, args.episodes))
    out = {"run_dir": str(args.run_dir), "checkpoint_step": policy.step, "scenario": scenario,
           "episodes": args.episodes, "seed": args.seed, "methods": rows}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    if args.plot:
        from navjax.evaluate.plots import plot_trajectories

        plot_trajectories(runs, env.config, args.plot, episodes=args.plot_episodes,
                          title=f"{scenario}: same held-out worlds, every method")
    return out


if __name__ == "__main__":
    main()
