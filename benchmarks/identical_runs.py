"""Are two checkouts' default runs identical? The main job, PPO's and DQN's defaults, seed 0.

    python benchmarks/identical_runs.py --before REV [--after PATH] --out DIR   # train both, compare
    python benchmarks/identical_runs.py --compare DIR_A DIR_B                    # compare existing runs

A behaviour-preserving change (a refactor) must leave every number a run writes unchanged: each
job's `metrics.csv` without its wall-clock columns and its `eval.json` without timings must be
equal, entry for entry, as text (no tolerance). `--before REV` checks out REV in a temporary git
worktree and trains there with the same interpreter; `--after` is this checkout by default. The
comparison prints a table and writes JSON (`--json`, default benchmarks/identical_runs.json).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

JOBS = {
    "td3 main job": ["train/td3.py", "--num-envs", "512"],
    "ppo default": ["train/ppo.py"],
    "dqn default": ["train/dqn.py", "--num-envs", "512"],
}
"""The README's commands, as a user runs them (seed 0)."""

WALL_CLOCK_COLUMNS = ("wall_time", "steps_per_second")
TIMED_SUFFIXES = ("_seconds", "_ms", "_us")
"""eval.json keys that time something (training, policy latency) rather than score the policy."""


def untimed(value):
    """eval.json without its timings and the run's own path, recursively."""
    if isinstance(value, dict):
        return {k: untimed(v) for k, v in value.items() if not k.endswith(TIMED_SUFFIXES) and k != "run_dir"}
    if isinstance(value, list):
        return [untimed(v) for v in value]
    return value


def metrics(run: Path) -> list[dict]:
    with open(run / "metrics.csv") as f:
        return [{k: v for k, v in row.items() if k not in WALL_CLOCK_COLUMNS} for row in csv.DictReader(f)]


def first_difference(a, b, where: str = "") -> str | None:
    """Where `a` and `b` first differ (a path into them), or None."""
    if type(a) is not type(b):
        return f"{where or 'top'}: {a!r} vs {b!r}"
    if isinstance(a, dict):
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b:
                return f"{where}.{key}: only on one side"
            found = first_difference(a[key], b[key], f"{where}.{key}")
            if found:
                return found
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{where}: {len(a)} vs {len(b)} entries"
        for i, (x, y) in enumerate(zip(a, b)):
            found = first_difference(x, y, f"{where}[{i}]")
            if found:
                return found
        return None
    return None if a == b else f"{where}: {a!r} vs {b!r}"


def compare(before: Path, after: Path) -> dict:
    results = {}
    for job in JOBS:
        a, b = before / slug(job), after / slug(job)
        rows_a, rows_b = metrics(a), metrics(b)
        eval_a, eval_b = (untimed(json.loads((d / "eval.json").read_text())) for d in (a, b))
        results[job] = {"metrics_rows": [len(rows_a), len(rows_b)],
                        "metrics_difference": first_difference(rows_a, rows_b),
                        "eval_difference": first_difference(eval_a, eval_b),
                        "success_rate": [eval_a.get("success_rate"), eval_b.get("success_rate")]}
        results[job]["identical"] = results[job]["metrics_difference"] is None and results[job]["eval_difference"] is None
    return results


def slug(job: str) -> str:
    return job.replace(" ", "-")


def train_all(checkout: Path, out: Path) -> dict:
    """Train every job from `checkout` into `out`/JOB; return each job's wall time."""
    seconds = {}
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    for job, argv in JOBS.items():
        run = out / slug(job)
        start = time.perf_counter()
        with open(out / f"{slug(job)}.log", "w") as log:
            subprocess.run([sys.executable, str(checkout / argv[0]), *argv[1:], "--run-dir", str(run),
                            "--no-progress"], cwd=checkout, env=env, stdout=log, stderr=subprocess.STDOUT, check=True)
        seconds[job] = round(time.perf_counter() - start, 1)
    return seconds


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", help="git revision to compare against (trained in a temporary worktree)")
    parser.add_argument("--after", default=str(ROOT), help="checkout to compare (default: this one)")
    parser.add_argument("--out", help="where both sides' runs go (default: a temporary folder)")
    parser.add_argument("--compare", nargs=2, metavar=("DIR_A", "DIR_B"), help="compare runs made before")
    parser.add_argument("--json", default=str(ROOT / "benchmarks" / "identical_runs.json"))
    args = parser.parse_args(argv)
    if bool(args.compare) == bool(args.before):
        parser.error("give either --before REV or --compare DIR_A DIR_B")
    seconds = {}
    if args.compare:
        before, after = (Path(p) for p in args.compare)
        labels = args.compare
    else:
        out = Path(args.out or tempfile.mkdtemp(prefix="navjax-identical-"))
        before, after = out / "before", out / "after"
        worktree = out / "checkout-before"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(worktree), args.before], check=True)
        try:
            for side, checkout in ((before, worktree), (after, Path(args.after))):
                side.mkdir(parents=True, exist_ok=True)
                seconds[side.name] = train_all(checkout, side)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(worktree)], check=False)
        labels = [args.before, str(args.after)]
    results = compare(before, after)
    print(f"{'job':14} {'metrics rows':>13} {'success (before / after)':>26}  identical")
    for job, r in results.items():
        rates = " / ".join(f"{100 * s:.1f} %" if s is not None else "-" for s in r["success_rate"])
        rows = "/".join(map(str, r["metrics_rows"]))
        print(f"{job:14} {rows:>13} {rates:>26}  {'yes' if r['identical'] else 'NO: ' + (r['metrics_difference'] or r['eval_difference'])}")
    summary = {"before": labels[0], "after": labels[1], "jobs": results, "train_seconds": seconds,
               "compared": {"metrics.csv": f"every column but {', '.join(WALL_CLOCK_COLUMNS)}",
                            "eval.json": f"every key but those ending in {', '.join(TIMED_SUFFIXES)} and run_dir"}}
    Path(args.json).write_text(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main()
