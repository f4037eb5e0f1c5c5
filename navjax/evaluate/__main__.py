"""Evaluate a trained run on held-out worlds.

    python -m navjax.evaluate RUN_DIR [--scenario NAME] [--dynamics kinematic|wheels|contact] [--episodes 1000] [--seed S]
                              [--json PATH] [--plot PATH] [--curves PATH]
                              [--targets X,Y [X,Y ...] | paper001 [--per-target 25]]
                              [--animate PATH.gif|PATH.mp4 [--animate-episodes 3] [--animate-stride 1]]

Prints the summary (success rate with its 95 % interval, collisions split into wall and obstacle,
timeouts, path length and travel time of successes, SPL, reward, clearance, policy step time);
with `--targets`, also the per-target outcome table of paper 001 (Table 3). `--plot` draws
trajectories of several episodes over their maps, `--curves` the run's learning curves, and
`--animate` plays the first held-out episodes step by step (GIF, or MP4 where ffmpeg exists).
Bad input ends with one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys

from navjax.config import DYNAMICS


def _target(text: str) -> list[tuple[float, float]]:
    from navjax.scenarios import TARGET_SETS

    if text.strip() in TARGET_SETS:
        return list(TARGET_SETS[text.strip()])
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"target {text!r} is not X,Y (e.g. 0.5,-1.0) nor a target set "
                                         f"({', '.join(TARGET_SETS)})") from None
    return [(x, y)]


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m navjax.evaluate", description=__doc__.splitlines()[0])
    p.add_argument("run_dir", help="run directory (or its checkpoints/ folder)")
    p.add_argument("--scenario", default=None, help="scenario to evaluate on (default: the one trained on)")
    p.add_argument("--dynamics", default=None, choices=DYNAMICS,
                   help="robot dynamics to evaluate on (default: the one the policy trained on last)")
    p.add_argument("--episodes", type=int, default=1000, help="held-out episodes (without --targets)")
    p.add_argument("--seed", type=int, default=0, help="evaluation stream seed")
    p.add_argument("--json", default=None, metavar="PATH", help="write the summary as JSON")
    p.add_argument("--plot", default=None, metavar="PATH", help="PNG of trajectories over the map")
    p.add_argument("--plot-episodes", type=int, default=6)
    p.add_argument("--curves", default=None, metavar="PATH", help="PNG of the run's learning curves")
    p.add_argument("--targets", nargs="+", type=_target, default=None, metavar="X,Y",
                   help="fixed goal points, or `paper001` for paper 001's eleven targets; each gets "
                        "--per-target episodes and a row in a per-target table")
    p.add_argument("--per-target", type=int, default=25)
    p.add_argument("--animate", default=None, metavar="PATH",
                   help="GIF (or MP4, with ffmpeg) of the first held-out episodes, step by step")
    p.add_argument("--animate-episodes", type=int, default=3, help="episodes side by side in --animate (1-8)")
    p.add_argument("--animate-stride", type=int, default=1, help="draw every N-th control step in --animate")
    p.add_argument("--no-spl", action="store_true", help="skip the A*-optimal path lengths (SPL)")
    p.add_argument("--compile-cache", default=None, metavar="DIR",
                   help="persistent XLA compilation cache (default: $JAX_COMPILATION_CACHE_DIR, else "
                        "~/.cache/navjax/xla; '' turns it off)")
    return p


def _protect_negative_targets(argv: list[str]) -> list[str]:
    """argparse reads '-1,0.5' as an option; a leading space keeps it a value (float() ignores it)."""
    return [" " + a if re.fullmatch(r"-[\d.]+,-?[\d.]+", a) else a for a in argv]


def main(argv: list[str] | None = None) -> dict:
    args = parser().parse_args(_protect_negative_targets(sys.argv[1:] if argv is None else list(argv)))
    from navjax import compile_cache
    from navjax.checkpoint import CheckpointError
    from navjax.evaluate import evaluate_run, format_per_target, format_summary

    try:
        compile_cache.use(args.compile_cache)
        if args.episodes < 1 or args.per_target < 1:
            raise ValueError(f"--episodes={args.episodes}, --per-target={args.per_target}; both must be >= 1")
        if args.animate:
            from navjax.evaluate.animate import check_path

            check_path(args.animate)
        result = evaluate_run(args.run_dir, args.scenario, args.episodes, args.seed, dynamics=args.dynamics,
                              targets=None if args.targets is None else [t for group in args.targets for t in group],
                              per_target=args.per_target, json_path=args.json, plot_path=args.plot,
                              plot_episodes=args.plot_episodes, spl=not args.no_spl)
        if args.curves:
            from navjax.evaluate.plots import plot_learning_curves

            plot_learning_curves(args.run_dir, args.curves)
        if args.animate:
            from navjax.evaluate.run_dirs import animate_run

            animate_run(args.run_dir, args.animate, args.scenario, args.animate_episodes, args.seed,
                        dynamics=args.dynamics, stride=args.animate_stride)
    except (ValueError, CheckpointError, FileNotFoundError) as error:
        if os.environ.get("NAVJAX_DEBUG"):
            raise
        print(f"error: {str(error).splitlines()[0]}", file=sys.stderr)
        raise SystemExit(2)
    s = result.summary
    print(f"{result.name} checkpoint step {s['checkpoint_step']} on {s['scenario']}, {s['dynamics']} dynamics "
          f"(seed {s['seed']})")
    print(format_summary(s))
    if result.per_target is not None:
        print()
        print(format_per_target(result.per_target, result.name))
    for what, path in (("summary", args.json), ("trajectories", args.plot), ("learning curves", args.curves),
                       ("animation", args.animate)):
        if path:
            print(f"{what}: {path}")
    return json.loads(json.dumps(result.to_json()))


if __name__ == "__main__":
    main()
