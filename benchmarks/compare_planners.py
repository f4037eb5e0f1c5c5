"""A trained policy next to A*, RRT* and go-to-goal on the same held-out worlds (paper 000's table).

    python benchmarks/compare_planners.py [RUN_DIR] [--scenario NAME] [--episodes 200] [--seed 0]
                                          [--json PATH] [--plot PATH] [--rrt-iterations N]
                                          [--replan-every STEPS] [--methods LIST]

Without RUN_DIR (or with --no-policy) only the planners and the scripted rows run, on
`--scenario` (required then): a table for a scenario no policy has been trained on yet.

Every method plays the same `eval_keys` worlds through the same env and evaluator
(`navjax.evaluate.evaluate`), so outcomes and metrics are computed identically:
SR success rate (%), APL mean path length of successes (m), ATS time per action (ms), ACR mean
cumulative reward (the env's reward, also for the planners), MOD mean over episodes of the
smallest gap between the robot and an obstacle or wall (m), SPL success weighted by path length.

A* and RRT* plan once on the true map (perfect knowledge of every obstacle) and follow the path
with pure pursuit: in static worlds they are an upper reference, not a competitor that sees only
its lidar; moving obstacles are planned at their start poses and never re-planned. In worlds with
moving obstacles "RRT* (re-planned)" (`navjax.evaluate.baselines.ReplanningRRTStar`, paper 000's
Env3 baseline) plans again every --replan-every control steps (default 1 s of sim time) from the
robot's current position, around the moving obstacles' current poses.

"A* (seen map, re-planned)" (`navjax.evaluate.baselines.SeenMapAStar`, method `astar_seen`) knows
only the arena's outer walls: it marks its lidar's returns on a grid of the arena (inflated like
A*'s), treats every unseen cell as free, and re-plans A* from the robot's position whenever a newly
seen cell lies on the rest of its path: the classical counterpart of a learner with memory. It
reads the ranges from the observation, so it plays the same worlds through a copy of the env with
`observation_kind="lidar"` (same worlds, reward and limits). It runs by default in static worlds
(in worlds with moving obstacles only when named in --methods: a mover's returns stay on its map).

In mazes "go-to-waypoint (maze route)" is go-to-goal on the same worlds with `waypoints=True`: it
steers to the next cell centre on the maze's shortest route (`navjax.world.maze.waypoint`), i.e.
it is given a global route on the static map; its ACR is the waypoint reward's (progress toward
the waypoint), not comparable with the other rows'.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path


METHODS = ("policy", "astar", "astar_seen", "rrt_star", "rrt_replanned", "go_to_goal", "go_to_waypoint")


def _fmt(x: float, spec: str) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def table(rows: list[dict], scenario: str, episodes: int, moving: bool | None = None) -> str:
    """The text table; `moving`: whether the worlds have moving obstacles (default: `dynamic`)."""
    moving = scenario == "dynamic" if moving is None else moving
    names = {r["name"] for r in rows}
    head = (f"{'Environment':<12} {'Algorithm':<27} {'SR (%)':>7} {'95% CI':>12} {'APL (m)':>8} {'ATS (ms)':>9} "
            f"{'ACR':>7} {'MOD (m)':>8} {'SPL':>6} {'coll.':>6} {'timeout':>7}")
    lines = [f"{episodes} held-out episodes per method on the same worlds", head, "-" * len(head)]
    for i, r in enumerate(rows):
        low, high = r["success_ci95"]
        lines.append(
            f"{scenario if i == 0 else '':<12} {r['name']:<27} {100 * r['success_rate']:>7.1f} "
            f"{f'{100 * low:.0f}-{100 * high:.0f}':>12} {_fmt(r['path_length_success'], '.2f'):>8} "
            f"{_fmt(r['ats_ms'], '.3f'):>9} {_fmt(r['mean_return'], '.2f'):>7} {_fmt(r['mean_min_clearance'], '.3f'):>8} "
            f"{_fmt(r['spl'], '.3f'):>6} {100 * r['collision_rate']:>5.1f}% {100 * r['timeout_rate']:>6.1f}%")
    lines += [
        "A* and RRT* (*) plan on the true map, which the policy never sees: an upper reference in static worlds"
        + (", planned once at the obstacles' start poses" if moving else "") + ".",
    ]
    if any(n.startswith("RRT* (re-planned)") for n in names):
        lines.append("RRT* (re-planned): re-plans from the robot's pose around the moving obstacles' current poses "
                     "every few control steps (see the JSON's replan_every).")
    if any(n.startswith("A* (seen map") for n in names):
        lines.append("A* (seen map, re-planned): A* on the lidar returns seen so far (unseen cells free, outer walls "
                     "known), re-planned when a newly seen cell blocks its path; ATS includes the re-plans.")
    if any(n.startswith("go-to-waypoint") for n in names):
        lines.append("go-to-waypoint: go-to-goal steering to the next cell of the maze's shortest route (a global "
                     "route on the static map); its ACR is the waypoint reward's.")
    lines += [
        "ATS: policy and go-to-goal = median latency of one observation through the jitted function; "
        "planners = (planning + path following) time per robot-step, host NumPy.",
        "MOD: smallest gap between the robot's disc and any obstacle or wall over an episode, averaged. "
        "SPL: success * L_A* / max(L_A*, L_driven).",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", nargs="?", default=None,
                        help="trained run directory (e.g. runs/main-td3); leave out for the planner and scripted rows only")
    parser.add_argument("--no-policy", action="store_true", help="skip the policy row even with a RUN_DIR")
    parser.add_argument("--scenario", default=None, help="default: the scenario the run trained on")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rrt-iterations", type=int, default=None,
                        help="RRT* iterations per plan (default: 1500 in the small arenas, 3000 in the 20 m mazes)")
    parser.add_argument("--rrt-step", type=float, default=None, help="RRT* step (m; default 0.3, 0.5 in the mazes)")
    parser.add_argument("--replan-every", type=int, default=None, metavar="STEPS",
                        help="control steps between re-plans of RRT* (re-planned); default: 1 s of sim time")
    parser.add_argument("--replan-iterations", type=int, default=None,
                        help="RRT* iterations of a re-plan whose old path is blocked (default: rrt_iterations // 10)")
    parser.add_argument("--mover-margin", type=float, default=None,
                        help="m added to the moving obstacles' radius when re-planning "
                             "(default: the farthest a mover travels between re-plans)")
    parser.add_argument("--methods", default=None,
                        help=f"comma-separated subset of {','.join(METHODS)} (default: all that apply)")
    parser.add_argument("--json", default=None, metavar="PATH", help="write all summaries as JSON")
    parser.add_argument("--plot", default=None, metavar="PATH", help="PNG: the methods' paths on the same worlds")
    parser.add_argument("--plot-episodes", type=int, default=6)
    args = parser.parse_args(argv)

    import dataclasses

    import numpy as np

    from navjax.checkpoint import CheckpointError
    from navjax.controllers import go_to_goal, scripted_policy
    from navjax.env import NavEnv, make_env
    from navjax.evaluate import env_for_run, evaluate
    from navjax.spec import RunSpec
    from navjax.evaluate.baselines import PlannerController, ReplanningRRTStar, SeenMapAStar

    wanted = set(METHODS if args.methods is None else args.methods.split(","))
    if wanted - set(METHODS):
        parser.error(f"--methods: unknown {', '.join(sorted(wanted - set(METHODS)))}; allowed: {', '.join(METHODS)}")
    policy = None
    try:
        if args.run_dir is not None and not args.no_policy and "policy" in wanted:
            from navjax.inference import load_policy

            policy = load_policy(args.run_dir)
            env = env_for_run(policy.meta, args.scenario)
        elif args.scenario is None:
            parser.error("without a policy (no RUN_DIR, or --no-policy) --scenario is required")
        else:
            env = make_env(args.scenario)
    except (ValueError, CheckpointError) as error:
        print(f"error: {str(error).splitlines()[0]}", file=sys.stderr)
        raise SystemExit(2)
    scenario = args.scenario or RunSpec.from_meta(policy.meta).env.scenario
    world = env.config.world
    moving = any(world.moving)
    rrt = dict(rrt_iterations=args.rrt_iterations, rrt_step=args.rrt_step, seed=args.seed)
    methods = []  # (key, name, controller, env)
    if policy is not None:
        methods.append(("policy", f"{policy.algorithm.upper()} (policy)", policy.bundle, env))
    methods += [
        ("astar", "A* (*)", PlannerController(env.config, "astar", seed=args.seed), env),
    ]
    if not moving or (args.methods is not None and "astar_seen" in wanted):
        seen_env = env if env.config.observation_kind == "lidar" else NavEnv(
            dataclasses.replace(env.config, observation_kind="lidar"))
        methods.append(("astar_seen", "A* (seen map, re-planned)", SeenMapAStar(seen_env.config, seed=args.seed),
                        seen_env))
    methods.append(("rrt_star", "RRT* (*)", PlannerController(env.config, "rrt_star", **rrt), env))
    replanner = None
    if moving:
        replanner = ReplanningRRTStar(env.config, replan_every=args.replan_every, mover_margin=args.mover_margin,
                                      replan_iterations=args.replan_iterations, **rrt)
        methods.append(("rrt_replanned", "RRT* (re-planned) (*)", replanner, env))
    methods.append(("go_to_goal", "go-to-goal", scripted_policy(go_to_goal, env.config), env))
    if world.maze_cells and not world.maze_door:  # the waypoint route runs through cell centres, not doors
        route_env = NavEnv(dataclasses.replace(env.config, waypoints=True))
        methods.append(("go_to_waypoint", "go-to-waypoint (maze route)", scripted_policy(go_to_goal, route_env.config),
                        route_env))
    methods = [m for m in methods if m[0] in wanted]
    rows, runs, reference = [], {}, None
    for key, name, controller, method_env in methods:
        tick = time.perf_counter()
        result = evaluate(method_env, controller, args.episodes, args.seed, record=args.plot is not None, name=name)
        row = {"name": name, **result.summary, "seconds": round(time.perf_counter() - tick, 1)}
        for extra in ("plans", "repairs", "replans", "replan_failures", "stuck", "astar_seconds"):
            if extra in result.episodes.info:
                row[extra] = result.episodes.info[extra]
        rows.append(row)
        runs[name] = result.episodes
        worlds = (result.episodes.start, result.episodes.goal)
        if reference is None:
            reference = worlds
        elif not all(np.allclose(a, b, atol=1e-5) for a, b in zip(reference, worlds)):
            raise RuntimeError(f"{name} did not play the same worlds as {rows[0]['name']}")
        print(f"  {name}: {row['seconds']} s", file=sys.stderr)
    print(table(rows, scenario, args.episodes, moving))
    planner = PlannerController(env.config, "rrt_star", **rrt)
    settings = {"astar_resolution": planner.resolution, "rrt_iterations": planner.rrt_iterations,
                "rrt_step": planner.rrt_step}
    if replanner is not None:
        settings.update(replan_every=replanner.replan_every, replan_seconds=replanner.replan_every * env.config.control_dt,
                        replan_iterations=replanner.replan_iterations, improve_iterations=replanner.improve_iterations,
                        mover_margin=replanner.mover_margin,
                        path_bias=replanner.path_bias)
    out = {"run_dir": None if policy is None else str(args.run_dir),
           "checkpoint_step": None if policy is None else policy.step, "scenario": scenario,
           "episodes": args.episodes, "seed": args.seed, "planner_settings": settings, "methods": rows}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    if args.plot:
        from navjax.evaluate.plots import plot_trajectories

        plot_trajectories(runs, env.config, args.plot, episodes=args.plot_episodes,
                          title=f"{scenario}: same held-out worlds, every method")
    return out


if __name__ == "__main__":
    main()
