"""Held-out success / collision / timeout rates of the scripted go-to-goal controller.

The controller ignores obstacles, so its success rate says how much a scenario's clutter is in
the way. The default `arena` is meant to defeat it in at least 40 % of episodes.

    python benchmarks/scripted_baseline.py [--episodes 1000] [--seed 0] [--scenarios NAME ...] [--json]

A name `NAME+waypoints` runs the controller on NAME with `waypoints=True`: it then steers at the
maze route's next waypoint instead of the goal (the global planner alone, no obstacle avoidance).
"""

from __future__ import annotations

import argparse
import json
import time

from navjax.controllers import go_to_goal, rollout_success

SCENARIOS = ("empty", "cylinders", "arena", "dynamic", "maze", "maze+waypoints", "maze_dynamic",
             "maze_dynamic+waypoints", "crowd", "paper001_room", "maze000", "maze000_dynamic", "maze000_random")
ARENA_MAX_SUCCESS = 0.6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = parser.parse_args()

    results = {}
    for name in args.scenarios:
        start = time.perf_counter()
        scenario, _, option = name.partition("+")
        overrides = {"waypoints": True} if option == "waypoints" else {}
        if option not in ("", "waypoints"):
            parser.error(f"scenario {name!r}: the only option after '+' is 'waypoints'")
        results[name] = rollout_success(scenario, args.episodes, args.seed, go_to_goal, **overrides)
        results[name]["seconds"] = round(time.perf_counter() - start, 2)
    if "arena" in results:
        results["arena_cluttered_enough"] = results["arena"]["success_rate"] <= ARENA_MAX_SUCCESS

    if args.json:
        print(json.dumps({"controller": "go_to_goal", "episodes": args.episodes, "seed": args.seed,
                          "results": results}, indent=2))
        return
    print(f"go_to_goal, {args.episodes} held-out episodes per scenario (seed {args.seed})")
    print(f"{'scenario':<23} {'success':>8} {'wall':>8} {'obstacle':>9} {'timeout':>8} {'steps':>7} {'s':>6}")
    for name in args.scenarios:
        r = results[name]
        print(f"{name:<23} {r['success_rate']:>8.3f} {r['collision_wall_rate']:>8.3f} "
              f"{r['collision_obstacle_rate']:>9.3f} {r['timeout_rate']:>8.3f} {r['mean_length']:>7.1f} "
              f"{r['seconds']:>6.1f}")
    if "arena" in results:
        verdict = "holds" if results["arena_cluttered_enough"] else "FAILS"
        print(f"arena success <= {ARENA_MAX_SUCCESS:.0%}: {verdict}")


if __name__ == "__main__":
    main()
