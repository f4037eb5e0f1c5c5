"""Paper 002's Table I on navjax.grid: Q-learning, SARSA and DQN on grids from 10 x 10 to 40 x 40.

    python benchmarks/grid_table.py [--seeds 5] [--json benchmarks/grid_table.json]

Every row of the table (T1-T6, with its grid size and obstacle count) gets random solvable
instances (start top-left, goal bottom-right; `--instances` per row). Each algorithm trains
`--seeds` seeds on every instance, all in one jitted program per learner, and the table puts each
run's greedy path length (moves) beside the BFS optimum and the paper's Len, and our wall time
(compile included) beside the paper's Time(s) per run. The paper's instances are not published,
so its Len is for other maps of the same size and obstacle count.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import jax
import numpy as np

from navjax.grid import learn
from navjax.grid.tabular import TabularConfig
from navjax.grid.world import GridConfig, draw_instance, shortest_path_length

ALGORITHMS = ("sarsa", "q_learning", "dqn")
# Paper 002, Table I: (name, side, obstacles, {algorithm: (Len, Time s)}).
PAPER = [
    ("T1", 10, 29, {"sarsa": (19, 22.68), "q_learning": (19, 21.16), "dqn": (19, 6.28)}),
    ("T1", 10, 14, {"sarsa": (18, 22.58), "q_learning": (18, 18.15), "dqn": (18, 6.18)}),
    ("T1", 10, 24, {"sarsa": (19, 22.51), "q_learning": (19, 19.16), "dqn": (19, 5.98)}),
    ("T2", 15, 44, {"sarsa": (28, 50.07), "q_learning": (28, 40.39), "dqn": (28, 6.98)}),
    ("T2", 15, 39, {"sarsa": (29, 49.98), "q_learning": (29, 43.45), "dqn": (29, 6.98)}),
    ("T2", 15, 58, {"sarsa": (31, 50.34), "q_learning": (31, 45.01), "dqn": (31, 6.99)}),
    ("T3", 20, 118, {"sarsa": (39, 89.31), "q_learning": (39, 78.20), "dqn": (39, 8.36)}),
    ("T3", 20, 97, {"sarsa": (36, 94.89), "q_learning": (36, 73.14), "dqn": (36, 8.37)}),
    ("T3", 20, 90, {"sarsa": (34, 94.89), "q_learning": (34, 71.50), "dqn": (34, 8.51)}),
    ("T4", 25, 153, {"sarsa": (46, 90.43), "q_learning": (46, 113.91), "dqn": (46, 9.99)}),
    ("T4", 25, 135, {"sarsa": (49, 92.80), "q_learning": (49, 112.04), "dqn": (49, 9.86)}),
    ("T4", 25, 114, {"sarsa": (44, 90.43), "q_learning": (44, 120.92), "dqn": (44, 9.96)}),
    ("T5", 30, 324, {"sarsa": (75, 203.28), "q_learning": (78, 164.17), "dqn": (68, 11.98)}),
    ("T5", 30, 289, {"sarsa": (61, 204.27), "q_learning": (61, 217.27), "dqn": (61, 11.86)}),
    ("T5", 30, 267, {"sarsa": (53, 199.94), "q_learning": (51, 291.11), "dqn": (49, 11.77)}),
    ("T6", 40, 676, {"sarsa": (88, 455.68), "q_learning": (91, 344.35), "dqn": (82, 16.39)}),
]
SHAPE = (40, 40)
"""Every instance is padded to the largest grid, so one program serves all rows."""


def instances_for(rows: list, per_row: int, seed: int):
    """(labels (row, instance), stacked instances): drawn in one program for every size."""
    labels = [(r, i) for r in range(len(rows)) for i in range(per_row)]
    for name, side, obstacles, _ in rows:
        GridConfig(side, side, obstacles, shape=SHAPE).validate()
    keys = jax.numpy.stack([jax.random.fold_in(jax.random.PRNGKey(seed), 1000 * r + i) for r, i in labels])
    sides = np.array([rows[r][1] for r, _ in labels])
    counts = np.array([rows[r][2] for r, _ in labels])
    draw = jax.vmap(lambda k, side, count: draw_instance(k, side, side, count, GridConfig(shape=SHAPE)))
    return labels, jax.jit(draw)(keys, sides, counts)


def timed(fn, *args):
    start = time.perf_counter()
    out = np.asarray(jax.block_until_ready(fn(*args)))
    return out, time.perf_counter() - start


def compute(seeds: int = 5, instances: int = 1, tabular_steps: int = TabularConfig.steps,
            dqn_iterations: int = learn.GRID_DQN.iterations, seed: int = 0, rows: list | None = None) -> dict:
    """Train all three algorithms on every row's instances; the JSON that `--json` writes."""
    rows = PAPER if rows is None else rows
    total_start = time.perf_counter()
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}; drawing {len(rows) * instances} instances")
    labels, batch = instances_for(rows, instances, seed)
    optimum = np.asarray(jax.jit(jax.vmap(shortest_path_length))(batch))
    keys = jax.random.split(jax.random.PRNGKey(seed + 1), seeds)
    tabular_config = TabularConfig(steps=tabular_steps)
    (q_lengths, sarsa_lengths), tabular_seconds = timed(lambda: learn.tabular_lengths(batch, keys, tabular_config))
    print(f"Q-learning and SARSA: {tabular_seconds:.1f} s")
    dqn_config = dataclasses.replace(learn.GRID_DQN, total_steps=learn.GRID_DQN.num_envs * dqn_iterations)
    dqn_lengths, dqn_seconds = timed(lambda: learn.dqn_lengths(batch, keys, dqn_config))
    print(f"DQN: {dqn_seconds:.1f} s")
    lengths = {"q_learning": q_lengths, "sarsa": sarsa_lengths, "dqn": dqn_lengths}

    table, unreached = [], SHAPE[0] * SHAPE[1]
    for index, ((r, i), best) in enumerate(zip(labels, optimum)):
        name, side, obstacles, paper = rows[r]
        row = {"name": name, "grid": f"{side}x{side}", "obstacles": obstacles, "instance": i, "bfs": int(best)}
        for algorithm in ALGORITHMS:
            got = lengths[algorithm][index]
            row[algorithm] = {"lengths": [int(x) if x < unreached else None for x in got],
                              "optimal_seeds": int(np.sum(got == best)), "paper_len": paper[algorithm][0],
                              "paper_seconds": paper[algorithm][1]}
        table.append(row)
    return {"seeds": seeds, "instances_per_row": instances, "tabular": dataclasses.asdict(tabular_config),
            "dqn": dataclasses.asdict(dqn_config),
            "seconds": {"q_learning": tabular_seconds / 2, "sarsa": tabular_seconds / 2, "dqn": dqn_seconds},
            "tabular_seconds": tabular_seconds, "total_seconds": time.perf_counter() - total_start, "rows": table}


def print_table(result: dict) -> None:
    seeds, rows, seconds = result["seeds"], result["rows"], result["seconds"]

    def cell(entry):
        values = sorted({x for x in entry["lengths"] if x is not None})
        text = "-".join(str(v) for v in values) if values else "none"
        return f"{text} ({entry['optimal_seeds']}/{seeds})"

    head = f"{'row':4} {'grid':6} {'obs':>4} {'BFS':>4} | " + " | ".join(f"{a:^24}" for a in ALGORITHMS)
    print("greedy path length in moves (optimal seeds / seeds) [paper's Len]")
    print(head)
    print("-" * len(head))
    for row in rows:
        cells = " | ".join(f"{cell(row[a]):>17} [{row[a]['paper_len']:>3}]" for a in ALGORITHMS)
        print(f"{row['name']:4} {row['grid']:6} {row['obstacles']:>4} {row['bfs']:>4} | {cells}")
    print()
    runs = len(rows) * seeds
    print(f"{runs} runs per algorithm ({len(rows)} instances x {seeds} seeds), wall time with compile:")
    for algorithm in ALGORITHMS:
        optimal = sum(row[algorithm]["optimal_seeds"] for row in rows)
        paper_seconds = [row[algorithm]["paper_seconds"] for row in rows]
        print(f"  {algorithm:10} optimal {optimal:3}/{runs}  {seconds[algorithm]:6.1f} s for all runs "
              f"({seconds[algorithm] / runs * 1000:.0f} ms per run); paper {min(paper_seconds):.1f}-"
              f"{max(paper_seconds):.1f} s per run")
    print(f"  Q-learning and SARSA share one program ({result['tabular_seconds']:.1f} s, split evenly above)")
    print(f"whole table: {result['total_seconds']:.1f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--instances", type=int, default=1, help="random instances per row of Table I")
    parser.add_argument("--tabular-steps", type=int, default=TabularConfig.steps)
    parser.add_argument("--dqn-iterations", type=int, default=learn.GRID_DQN.iterations)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default="")
    args = parser.parse_args()
    if args.seeds < 1 or args.instances < 1:
        raise SystemExit(f"error: --seeds={args.seeds}, --instances={args.instances}; both must be >= 1")
    result = compute(args.seeds, args.instances, args.tabular_steps, args.dqn_iterations, args.seed)
    print_table(result)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1, default=str)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
