"""Does a scenario's reward pay for reaching the goal? The discounted return of a robot that reaches
it against one that stands still, on the same held-out worlds.

    python benchmarks/reward_optimum.py --scenario maze000 [--env reward=navjax] [--gamma 0.99]
                                        [--episodes 100] [--seed 0] [--json PATH]

A learner maximises sum_t gamma^t r_t from its start, not the undiscounted episode return the
tables report (ACR). When a planner that reaches the goal earns less of that objective than a robot
that never moves, the reward's optimum at that discount is to stay, and a learner that stays has
found it rather than failed to learn. The rows:

- `stand still`: v = 0, omega = 0 for the whole episode (a time-out);
- `turn to the goal and stand`: the same after turning on the spot to face the goal (the optimum
  of a reward that pays for facing the goal every step, as paper 003's R2);
- `A*`: A* on the true map followed by pure pursuit, as in `compare_planners.py` (0.06 m margin);
- `A*, wide berth`: the same with `--wide-margin` (default 0.15 m) of inflation, a route that keeps
  further from the walls (less of a proximity penalty, where the reward has one).

Per row: success, the mean undiscounted and discounted return, and the share of worlds whose
discounted return beats standing still's there. The breakdown by A*'s path length shows from which
goal distance on moving stops paying.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

LENGTH_BINS = (0.0, 5.0, 10.0, 20.0, float("inf"))
"""Edges (m) of the path-length breakdown."""


def _row(name: str, episodes, reference: np.ndarray | None) -> dict:
    from navjax.env import Outcome

    discounted = episodes.info["discounted_return"]
    row = {"name": name, "success_rate": float(np.mean(episodes.outcome == Outcome.SUCCESS)),
           "mean_return": float(np.mean(episodes.episode_return)),
           "mean_discounted_return": float(np.mean(discounted))}
    if reference is not None:
        row["beats_standing_still"] = float(np.mean(discounted > reference))
    return row


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--env", nargs="*", default=[], metavar="KEY=VALUE",
                        help="env overrides, as the training scripts' --env (e.g. reward=navjax)")
    parser.add_argument("--gamma", type=float, default=0.99, help="the learner's discount (default 0.99)")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--wide-margin", type=float, default=0.15, help="inflation (m) of the wide-berth A* row")
    parser.add_argument("--json", default=None, metavar="PATH")
    args = parser.parse_args(argv)
    if not 0.0 < args.gamma <= 1.0:
        parser.error(f"--gamma {args.gamma}; need 0 < gamma <= 1")
    if args.episodes < 1:
        parser.error(f"--episodes {args.episodes}; need >= 1")

    from navjax.env import Outcome, make_env
    from navjax.evaluate.baselines import PlannerController, StandStill
    from navjax.evaluate.episodes import rollout_host
    from navjax.world.layout import eval_keys
    from navjax.spec import env_options

    try:
        env = make_env(args.scenario, **env_options(args.env))
    except ValueError as error:
        print(f"error: {str(error).splitlines()[0]}", file=sys.stderr)
        raise SystemExit(2)
    keys = eval_keys(args.episodes, args.seed)
    methods = [("stand still", StandStill(env.config)),
               ("turn to the goal and stand", StandStill(env.config, face_goal=True)),
               ("A*", PlannerController(env.config, "astar", seed=args.seed)),
               (f"A*, wide berth ({args.wide_margin} m)",
                PlannerController(env.config, "astar", margin=args.wide_margin, seed=args.seed))]
    rows, runs, reference = [], {}, None
    for name, controller in methods:
        episodes = rollout_host(env, controller, keys, record=True, gamma=args.gamma)
        rows.append(_row(name, episodes, reference))
        runs[name] = episodes
        if reference is None:
            reference = episodes.info["discounted_return"]
        print(f"  {name}: done", file=sys.stderr)

    length = runs["A*"].path_length
    breakdown = []
    for low, high in zip(LENGTH_BINS[:-1], LENGTH_BINS[1:]):
        mask = (length >= low) & (length < high) & (runs["A*"].outcome == Outcome.SUCCESS)
        if not mask.any():
            continue
        breakdown.append({"path_m": [low, high], "worlds": int(mask.sum()),
                          **{name: float(np.mean(run.info["discounted_return"][mask])) for name, run in runs.items()}})

    reward = env.config.reward
    print(f"\n{args.scenario} (reward {reward}), {args.episodes} held-out worlds, discount {args.gamma}\n")
    print(f"{'method':<28} {'success':>8} {'return':>10} {'discounted':>11} {'beats standing':>15}")
    for row in rows:
        beats = f"{100 * row['beats_standing_still']:.0f} %" if "beats_standing_still" in row else "-"
        print(f"{row['name']:<28} {100 * row['success_rate']:>7.0f}% {row['mean_return']:>10.1f} "
              f"{row['mean_discounted_return']:>11.1f} {beats:>15}")
    print("\ndiscounted return by A*'s path length (successful A* worlds)")
    names = list(runs)
    print(f"{'path (m)':<12} {'worlds':>6} " + " ".join(f"{n[:22]:>22}" for n in names))
    for b in breakdown:
        low, high = b["path_m"]
        label = f"{low:.0f}-{high:.0f}" if np.isfinite(high) else f">= {low:.0f}"
        print(f"{label:<12} {b['worlds']:>6} " + " ".join(f"{b[n]:>22.1f}" for n in names))
    out = {"scenario": args.scenario, "env": args.env, "reward": reward, "gamma": args.gamma,
           "episodes": args.episodes, "seed": args.seed, "methods": rows, "by_path_length": breakdown}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
