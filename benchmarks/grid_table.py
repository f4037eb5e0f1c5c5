"""Paper 002's Table I on navjax.grid: Q-learning, SARSA and DQN on grids from 10 x 10 to 40 x 40.

    python benchmarks/grid_table.py [--setting navjax|paper] [--seeds 5] [--json benchmarks/grid_table.json]

Every row of the table (T1-T6, with its grid size and obstacle count) gets random solvable
instances (`--instances` per row). Each algorithm trains `--seeds` seeds on every instance, all
in one jitted program per learner, and the table puts each run's greedy path length (moves)
beside the BFS optimum and the paper's Len. Then one run per row and algorithm (the row's first
instance, seed 0) is timed by itself, compile excluded, beside the paper's Time(s) per run.
The paper's instances are not published, so its Len is for other maps of the same size and
obstacle count.

Two settings (`SETTINGS`):
- `navjax` (the default): start top-left, goal bottom-right; Q-learning and SARSA with epsilon 0
  (exploring from optimistic zero values, so SARSA's update equals Q-learning's); "DQN" a linear
  Q-function of the one-hot cell (`learn.GRID_DQN`).
- `paper`: start and goal placed so the BFS optimum is the paper's smallest Len of the row (or as
  near as `CANDIDATES` draws get); Q-learning and SARSA epsilon-greedy with the same epsilon,
  beta, gamma and steps (`tabular.PAPER`); DQN a 64-64 ReLU network with Adam
  (`learn.PAPER_DQN`). `PAPER_SILENT` lists what the paper does not say and what this setting chose.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import jax
import numpy as np

from navjax.agents.dqn import DQNConfig
from navjax.grid import learn, tabular
from navjax.grid.tabular import TabularConfig
from navjax.grid.world import GridConfig, aimed_instance, check_target, draw_instance, shortest_path_length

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


@dataclasses.dataclass(frozen=True)
class Setting:
    """How one table is run: the learners' configs and where start and goal go."""

    tabular: TabularConfig
    """Q-learning and SARSA alike (one program runs both)."""
    dqn: DQNConfig
    dqn_reward: float
    """DQN's reward per move (`GridEnv.step_reward`)."""
    placement: str
    """`corners`: start top-left, goal bottom-right; `paper`: BFS optimum near the row's target."""
    walk_bias: float
    """`GridConfig.walk_bias` of the drawn instances."""


SETTINGS = {
    "navjax": Setting(TabularConfig(), learn.GRID_DQN, -1.0, "corners", GridConfig.walk_bias),
    "paper": Setting(tabular.PAPER, learn.PAPER_DQN, learn.PAPER_DQN_REWARD, "paper", 0.3),
}
CANDIDATES = 128
"""Instances drawn per placed instance in the `paper` setting (`aimed_instance`); the one whose
BFS optimum is nearest the target is kept."""


def spaced(number: int) -> str:
    """`number` with a space between thousands: 15 680."""
    return f"{number:,}".replace(",", " ")


_T, _D = tabular.PAPER, learn.PAPER_DQN
PAPER_SILENT = (
    f"epsilon: {_T.epsilon_start:g}, constant, for both (Algorithm 1 asks for epsilon > 0); step size beta: "
    f"{_T.beta:g} for both (Algorithm 1: beta in (0, 1]); epsilon {_T.epsilon_start:g} and beta {_T.beta:g} are "
    f"Sutton and Barto's grid-world examples'; gamma: {_T.gamma:g}; reward: -1 per move (DQN: "
    f"{learn.PAPER_DQN_REWARD:g}, the same greedy path), a blocked move stays put; start values: 0; episodes: "
    f"{_T.walkers} walkers share a table for {spaced(_T.steps)} steps, restarting at the start on reaching the "
    f"goal or after {_T.max_episode_steps} moves; DQN's network: one-hot cell -> "
    f"{' -> '.join(str(width) for width in _D.critic_hidden)} ReLU -> 4 moves, Adam {_D.critic_lr:g} falling to "
    f"{_D.critic_lr * _D.lr_final_fraction:g}, replay {spaced(_D.buffer_capacity)}, Polyak target {_D.tau:g}, "
    f"batch {_D.batch_size}, {_D.num_envs} worlds x {spaced(_D.iterations)} iterations of {_D.updates_per_step} "
    f"updates, uniformly random exploring {learn.DQN_EPISODE}-move episodes from random free cells; start and goal: "
    f"placed so the BFS optimum is the row's smallest Len (as near as {CANDIDATES} random instances get); "
    f"obstacles: uniform among the cells off a random start-goal walk (walk bias {SETTINGS['paper'].walk_bias:g}); "
    f"the grid is {_T.connectivity}-connected; path length: the greedy policy's moves from the start; Time(s): one "
    "run timed alone, compile excluded, on this machine's CPU")
"""Every place where paper 002 is silent about Table I and what the `paper` setting chose."""


def target_length(row: tuple) -> int:
    """The smallest of the paper's three Len values for the row: no optimum can exceed it."""
    return min(length for length, _ in row[3].values())


def instances_for(rows: list, per_row: int, seed: int, setting: Setting = SETTINGS["navjax"],
                  candidates: int = CANDIDATES):
    """(labels (row, instance), stacked instances, targets): drawn in one program for every size.
    With `paper` placement each instance is the best of `candidates` draws (nearest BFS optimum)."""
    labels = [(r, i) for r in range(len(rows)) for i in range(per_row)]
    for name, side, obstacles, _ in rows:
        GridConfig(side, side, obstacles, shape=SHAPE).validate()
    config = GridConfig(shape=SHAPE, walk_bias=setting.walk_bias)
    keys = jax.numpy.stack([jax.random.fold_in(jax.random.PRNGKey(seed), 1000 * r + i) for r, i in labels])
    sides = np.array([rows[r][1] for r, _ in labels])
    counts = np.array([rows[r][2] for r, _ in labels])
    targets = np.array([target_length(rows[r]) for r, _ in labels])
    if setting.placement == "corners":
        draw = jax.vmap(lambda k, side, count: draw_instance(k, side, side, count, config))
        return labels, jax.jit(draw)(keys, sides, counts), targets
    for target in targets:
        check_target(int(target), candidates)
    aim = jax.vmap(lambda k, side, count, target: aimed_instance(k, side, side, count, target, config, candidates))
    return labels, jax.jit(aim)(keys, sides, counts, targets), targets


def timed(fn, *args):
    start = time.perf_counter()
    out = np.asarray(jax.block_until_ready(fn(*args)))
    return out, time.perf_counter() - start


def one_run_seconds(batch, index: list[int], key: jax.Array, setting: Setting, tabular_config: TabularConfig,
                    dqn_config: DQNConfig) -> dict:
    """Each algorithm's single run (one instance, one seed) timed alone on the instances at `index`:
    {algorithm: [seconds per instance]}, compile excluded, and {"compile": {"tabular" (Q-learning
    and SARSA: one program, `sarsa` an argument), "dqn": seconds}}."""
    def tabular_run(instance, k, sarsa):
        q, _ = tabular.train(instance, k, tabular_config, sarsa)
        return tabular.greedy_path(instance, q, tabular_config.connectivity)[0]

    def dqn_run(instance, k):
        one = jax.tree.map(lambda x: x[None], instance)
        return learn.dqn_lengths(one, k[None], dqn_config, step_reward=setting.dqn_reward)[0, 0]

    pick = lambda i: jax.tree.map(lambda x: x[i], batch)
    compile_seconds, compiled = {}, {}
    for name, fn, extra in (("tabular", tabular_run, (jax.numpy.asarray(False),)), ("dqn", dqn_run, ())):
        start = time.perf_counter()
        compiled[name] = jax.jit(fn).lower(pick(index[0]), key, *extra).compile()
        compile_seconds[name] = time.perf_counter() - start
    seconds = {algorithm: [timed(compiled[program], pick(i), key, *extra)[1] for i in index]
               for algorithm, program, extra in (("q_learning", "tabular", (jax.numpy.asarray(False),)),
                                                 ("sarsa", "tabular", (jax.numpy.asarray(True),)),
                                                 ("dqn", "dqn", ()))}
    return {**seconds, "compile": compile_seconds}


def compute(seeds: int = 5, instances: int = 1, tabular_steps: int | None = None, dqn_iterations: int | None = None,
            seed: int = 0, rows: list | None = None, setting: str = "navjax", per_run: bool = True) -> dict:
    """Train all three algorithms on every row's instances; the JSON that `--json` writes."""
    if setting not in SETTINGS:
        raise ValueError(f"setting={setting!r}; allowed: {', '.join(SETTINGS)}")
    chosen = SETTINGS[setting]
    rows = PAPER if rows is None else rows
    total_start = time.perf_counter()
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}; setting {setting}; drawing "
          f"{len(rows) * instances} instances")
    labels, batch, targets = instances_for(rows, instances, seed, chosen)
    optimum = np.asarray(jax.jit(jax.vmap(shortest_path_length))(batch))
    keys = jax.random.split(jax.random.PRNGKey(seed + 1), seeds)
    tabular_config = dataclasses.replace(chosen.tabular, steps=tabular_steps or chosen.tabular.steps)
    (q_lengths, sarsa_lengths), tabular_seconds = timed(lambda: learn.tabular_lengths(batch, keys, tabular_config))
    print(f"Q-learning and SARSA: {tabular_seconds:.1f} s")
    iterations = dqn_iterations or chosen.dqn.iterations
    dqn_config = dataclasses.replace(chosen.dqn, total_steps=chosen.dqn.num_envs * iterations)
    dqn_lengths, dqn_seconds = timed(lambda: learn.dqn_lengths(batch, keys, dqn_config,
                                                               step_reward=chosen.dqn_reward))
    print(f"DQN: {dqn_seconds:.1f} s")
    lengths = {"q_learning": q_lengths, "sarsa": sarsa_lengths, "dqn": dqn_lengths}
    firsts = [index for index, (r, i) in enumerate(labels) if i == 0]
    single = one_run_seconds(batch, firsts, keys[0], chosen, tabular_config, dqn_config) if per_run else None
    if single:
        print("one run alone, compile excluded: " + ", ".join(
            f"{a} {min(single[a]):.2f}-{max(single[a]):.2f} s" for a in ALGORITHMS)
            + f"; compile: Q-learning and SARSA {single['compile']['tabular']:.1f} s, DQN {single['compile']['dqn']:.1f} s")

    table, unreached = [], SHAPE[0] * SHAPE[1]
    distance = np.abs(np.asarray(batch.start) - np.asarray(batch.goal)).sum(-1)
    for index, ((r, i), best) in enumerate(zip(labels, optimum)):
        name, side, obstacles, paper = rows[r]
        row = {"name": name, "grid": f"{side}x{side}", "obstacles": obstacles, "instance": i, "bfs": int(best),
               "target": int(targets[index]), "distance": int(distance[index])}
        for algorithm in ALGORITHMS:
            got = lengths[algorithm][index]
            row[algorithm] = {"lengths": [int(x) if x < unreached else None for x in got],
                              "optimal_seeds": int(np.sum(got == best)), "paper_len": paper[algorithm][0],
                              "paper_seconds": paper[algorithm][1]}
            if single and i == 0:
                row[algorithm]["one_run_seconds"] = single[algorithm][firsts.index(index)]
        table.append(row)
    return {"setting": setting, "seeds": seeds, "instances_per_row": instances,
            "tabular": dataclasses.asdict(tabular_config), "dqn": dataclasses.asdict(dqn_config),
            "dqn_reward": chosen.dqn_reward, "placement": chosen.placement,
            "seconds": {"q_learning": tabular_seconds / 2, "sarsa": tabular_seconds / 2, "dqn": dqn_seconds},
            "compile_seconds": single["compile"] if single else None,
            "tabular_seconds": tabular_seconds, "total_seconds": time.perf_counter() - total_start, "rows": table}


def print_table(result: dict) -> None:
    seeds, rows, seconds = result["seeds"], result["rows"], result["seconds"]

    def cell(entry):
        values = sorted({x for x in entry["lengths"] if x is not None})
        text = "-".join(str(v) for v in values) if values else "none"
        return f"{text} ({entry['optimal_seeds']}/{seeds})"

    head = (f"{'row':4} {'grid':6} {'obs':>4} {'dist':>4} {'BFS':>4} {'aim':>4} | "
            + " | ".join(f"{a:^24}" for a in ALGORITHMS))
    print(f"setting {result['setting']}: greedy path length in moves (optimal seeds / seeds) [paper's Len]; "
          "dist: start-goal Manhattan distance, aim: the paper's smallest Len")
    print(head)
    print("-" * len(head))
    for row in rows:
        cells = " | ".join(f"{cell(row[a]):>17} [{row[a]['paper_len']:>3}]" for a in ALGORITHMS)
        print(f"{row['name']:4} {row['grid']:6} {row['obstacles']:>4} {row['distance']:>4} {row['bfs']:>4} "
              f"{row['target']:>4} | {cells}")
    print()
    runs = len(rows) * seeds
    print(f"{runs} runs per algorithm ({len(rows)} instances x {seeds} seeds), batched wall time with compile:")
    for algorithm in ALGORITHMS:
        optimal = sum(row[algorithm]["optimal_seeds"] for row in rows)
        paper_seconds = [row[algorithm]["paper_seconds"] for row in rows]
        alone = [row[algorithm]["one_run_seconds"] for row in rows if "one_run_seconds" in row[algorithm]]
        program = "dqn" if algorithm == "dqn" else "tabular"
        one = (f"; one run alone {min(alone):.2f}-{max(alone):.2f} s (compile "
               f"{result['compile_seconds'][program]:.1f} s)") if alone else ""
        print(f"  {algorithm:10} optimal {optimal:3}/{runs}  {seconds[algorithm]:6.1f} s for all runs{one}; "
              f"paper {min(paper_seconds):.1f}-{max(paper_seconds):.1f} s per run")
    print(f"  Q-learning and SARSA share one program ({result['tabular_seconds']:.1f} s, split evenly above)")
    print(f"whole table: {result['total_seconds']:.1f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--setting", default="navjax", choices=sorted(SETTINGS),
                        help="navjax: corners, epsilon 0, linear DQN; paper: see PAPER_SILENT")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--instances", type=int, default=1, help="random instances per row of Table I")
    parser.add_argument("--tabular-steps", type=int, default=0, help="0: the setting's")
    parser.add_argument("--dqn-iterations", type=int, default=0, help="0: the setting's")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-per-run", action="store_true", help="skip timing one run of each alone")
    parser.add_argument("--json", default="")
    args = parser.parse_args()
    if args.seeds < 1 or args.instances < 1:
        raise SystemExit(f"error: --seeds={args.seeds}, --instances={args.instances}; both must be >= 1")
    if args.tabular_steps < 0 or args.dqn_iterations < 0:
        raise SystemExit(f"error: --tabular-steps={args.tabular_steps}, --dqn-iterations={args.dqn_iterations}; "
                         f"both must be >= 0 (0: the setting's)")
    result = compute(args.seeds, args.instances, args.tabular_steps, args.dqn_iterations, args.seed,
                     setting=args.setting, per_run=not args.no_per_run)
    print_table(result)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1, default=str)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
