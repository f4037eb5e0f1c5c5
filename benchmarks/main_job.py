"""The main job end to end, as a new user meets it: the README's command in a fresh process, twice.

    python benchmarks/main_job.py [--json benchmarks/main_job.json] [--repeats 1] [--caches cold warm]
                                  [--keep DIR] [-- extra train flags]

Each repeat runs `python train/td3.py --num-envs 512` (plus any flags after `--`) in a new Python
process, first with an empty XLA compilation cache (what the first run in a fresh clone gets),
then again with the cache the first run filled (every later run). For each run the table gives:

- `total`: the process's wall time, from launch to exit (imports, compiling, training, evaluation);
- per stage (`kinematic`, then `wheels`) and for the final evaluation: wall time, and how much of it
  was compiling (JAX's own trace, lowering and XLA compile spans, from `jax.monitoring`, merged so
  that nested traces count once), from the run directory's `timeline.json`;
- held-out success on each dynamics with its 95 % interval, from `eval.json`;
- below it, the XLA compile (or persistent-cache load) seconds of the largest programs, summed
  over the programs of one name (both stages' training chunks are `_train_chunk`).

The run directories are temporary (`--keep DIR` copies them); the JSON keeps every run's numbers.
`--caches cold` runs the first run only.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
COMMAND = ["train/td3.py", "--num-envs", "512"]
COMPILE_EVENTS = ("/jax/core/compile/jaxpr_trace_duration", "/jax/core/compile/jaxpr_to_mlir_module_duration",
                  "/jax/core/compile/backend_compile_duration")

# Runs in the child process: record JAX's compile spans, then run the train script as `__main__`.
CHILD = """
import json, runpy, sys
from jax import monitoring
spans = []
monitoring.register_event_time_span_listener(
    lambda event, start, end, fun_name="", **_: spans.append((event, start, end, fun_name)))
out, sys.argv = sys.argv[1], sys.argv[2:]
try:
    runpy.run_path(sys.argv[0], run_name="__main__")
finally:
    with open(out, "w") as f:
        json.dump(spans, f)
"""


def union(intervals: list[tuple[float, float]]) -> list[tuple[float, float]]:
    merged: list[list[float]] = []
    for start, end in sorted(intervals):
        if merged and start <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], end)
        else:
            merged.append([start, end])
    return [(a, b) for a, b in merged]


def overlap(a: list[tuple[float, float]], b: list[tuple[float, float]]) -> float:
    return sum(max(0.0, min(e1, e2) - max(s1, s2)) for s1, e1 in a for s2, e2 in b)


def run_once(cache: Path, extra: list[str], keep: Path | None = None) -> dict:
    with tempfile.TemporaryDirectory(prefix="navjax-main-job-") as tmp:
        run_dir, spans_file = Path(tmp) / "run", Path(tmp) / "spans.json"
        argv = [sys.executable, "-c", CHILD, str(spans_file), *COMMAND, "--run-dir", str(run_dir), "--no-progress",
                "--compile-cache", str(cache), *extra]
        launched = time.time()
        done = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True)
        total = time.time() - launched
        if done.returncode != 0:
            sys.exit(f"the main job failed ({done.returncode}):\n{done.stderr[-3000:]}")
        timeline = json.loads((run_dir / "timeline.json").read_text())
        summary = json.loads((run_dir / "eval.json").read_text())
        if keep is not None:
            shutil.copytree(run_dir, keep, dirs_exist_ok=True)
        spans = [span for span in json.loads(spans_file.read_text()) if span[0] in COMPILE_EVENTS]
    compiling = union([(s, e) for _, s, e, _ in spans])
    programs: dict[str, float] = {}  # XLA compile (or cache load) seconds per jitted function
    for event, s, e, name in spans:
        if event == COMPILE_EVENTS[-1]:
            programs[name] = programs.get(name, 0.0) + e - s
    phases: dict[str, dict[str, float]] = {}
    for span in timeline["spans"]:
        key = "evaluation" if span["phase"] == "evaluate" else span["stage"]
        row = phases.setdefault(key, {"wall": 0.0, "compile": 0.0})
        row["wall"] += span["end"] - span["start"]
        row["compile"] += overlap([(span["start"], span["end"])], compiling)
    first_span = min(s["start"] for s in timeline["spans"])
    phases["imports"] = {"wall": first_span - launched, "compile": overlap([(launched, first_span)], compiling)}
    by_dynamics = summary.get("by_dynamics", {summary.get("dynamics", "?"): summary})
    return {"total_seconds": round(total, 1),
            "compile_seconds": round(sum(e - s for s, e in compiling), 1),
            "phases": {k: {m: round(v, 1) for m, v in row.items()} for k, row in phases.items()},
            "phase_seconds": timeline["seconds"],
            "program_compile_seconds": {k: round(v, 2) for k, v in sorted(programs.items(), key=lambda kv: -kv[1])},
            "success": {d: {"rate": s["success_rate"], "ci95": s.get("success_ci95")} for d, s in by_dynamics.items()},
            "stdout_tail": done.stdout[-1500:]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", default="", help="write the runs here")
    parser.add_argument("--repeats", type=int, default=1, help="cold+warm pairs, each with its own empty cache")
    parser.add_argument("--caches", nargs="+", default=["cold", "warm"], choices=["cold", "warm"],
                        help="which runs of each repeat (warm reuses the cold run's cache)")
    parser.add_argument("--keep", default="", help="copy each run directory to KEEP/<repeat>-<cache>")
    parser.add_argument("extra", nargs="*", help="flags for train/td3.py, after `--`")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats={args.repeats}; must be >= 1")

    runs = []
    for repeat in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="navjax-cache-") as cache:
            for cache_state in ("cold", "warm"):
                if cache_state not in args.caches:
                    continue
                print(f"repeat {repeat + 1}, {cache_state} compile cache ...", flush=True)
                keep = Path(args.keep) / f"{repeat}-{cache_state}" if args.keep else None
                runs.append({"repeat": repeat, "cache": cache_state, **run_once(Path(cache), args.extra, keep)})
                print(f"  {runs[-1]['total_seconds']:.1f} s", flush=True)

    phases = [p for p in ("imports", "kinematic", "wheels", "evaluation") if any(p in r["phases"] for r in runs)]
    head = "".join(f"{p + ' (s)':>22}" for p in phases)
    print(f"\n{'run':<10}{'total (s)':>10}{head}   held-out success")
    print(f"{'':<10}{'':>10}" + "".join(f"{'wall / compile':>22}" for _ in phases))
    for r in runs:
        cells = "".join(f"{r['phases'][p]['wall']:>13.1f} / {r['phases'][p]['compile']:<6.1f}" if p in r["phases"]
                        else f"{'-':>22}" for p in phases)
        success = ", ".join(f"{d} {s['rate']:.3f}" + (f" ({s['ci95'][0]:.3f}-{s['ci95'][1]:.3f})" if s["ci95"] else "")
                            for d, s in r["success"].items())
        print(f"{r['cache']:<10}{r['total_seconds']:>10.1f}{cells}   {success}")
    print("\nXLA compile (or cache load) per program, seconds, largest first:")
    names = list(runs[0]["program_compile_seconds"])[:8]
    print(f"{'program':<34}" + "".join(f"{r['cache']:>10}" for r in runs))
    for name in names:
        print(f"{name:<34}" + "".join(f"{r['program_compile_seconds'].get(name, 0.0):>10.1f}" for r in runs))
    if args.json:
        Path(args.json).write_text(json.dumps({"command": "python " + " ".join(COMMAND + args.extra),
                                               "date": time.strftime("%Y-%m-%d"), "runs": runs}, indent=1))


if __name__ == "__main__":
    main()
