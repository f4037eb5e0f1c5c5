"""Reproduce the five source papers' tables on navjax and write them to `results/*.md`.

    python benchmarks/reproduce_papers.py [--papers 000 001 002 003 004] [--seeds 3] [--quick]
                                          [--rows PATTERN ...] [--out results] [--runs runs/reproduce]
                                          [--fresh] [--list] [--tables-only]

Every row is a real run: the learners train through `train/ALGO.py` (all `--seeds` side by side in
one program), are scored on held-out worlds and put beside the paper's number; the planners play
the same held-out worlds through `benchmarks/compare_planners.py` once per evaluation seed; paper
002's Table I comes from `benchmarks/grid_table.py`. Means over seeds carry the Student-t 95 %
interval of the mean (`navjax.training.summary.mean_interval`), and every row states its wall
time on this machine (compile and evaluation included; K seeds trained together).

Each finished row is recorded in `OUT/rows/ROW.json` (its command, wall time and held-out
evaluation), beside the tables and committed with them; run directories (checkpoints, metrics) go
to `--runs`. A row whose record holds the same command is reused, so an interrupted run continues
where it stopped, `--papers` can fill in one paper at a time, and a fresh clone rewrites every
table (`--tables-only`) or adds rows without rerunning the others (`--fresh` retrains). The full
run is hours on a 2-core CPU (`--list` prints every row's command); `--quick` runs one small row
per table with tiny budgets, which checks the whole pipeline in a few minutes (its numbers measure
nothing) and writes to `results/quick/`.

The papers' own numbers come from their text (`../shared/seeds/`); where a paper reports no
success rate the row says what it does report.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import fnmatch
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from navjax.scenarios import TARGET_SETS  # noqa: E402

PAPERS = {
    "000": "Paper 000: DDPG path planning against A*, RRT* and DQN (Env1 static, Env2 maze, Env3 dynamic)",
    "001": "Paper 001: DQN, DDPG and TD3 among pedestrians (Table 3, eleven targets x 25 episodes)",
    "002": "Paper 002: Q-learning, SARSA and DQN on grid worlds (Table I)",
    "003": "Paper 003: SAC against DDPG with rewards R1 and R2, empty arena, then obstacles",
    "004": "Paper 004: DDPG with the progress reward",
}
COMMON = {"--finetune-dynamics": "", "--eval-dynamics": "kinematic", "--validation-episodes": "200",
          "--eval-episodes": "1000", "--no-progress": None}
"""Flags every training row gets: one kinematic stage, 200 validation worlds, 1000 held-out ones."""
QUICK_EPISODES = {"planner": 2, "targets": 1}
QUICK_EVAL = str(len(TARGET_SETS["paper001"]) * QUICK_EPISODES["targets"])
"""Quick held-out runs have as many episodes as paper 001's per-target table (11 targets x 1), so one
compiled rollout serves both."""
QUICK_OFFPOLICY = {"--num-envs": "16", "--total-steps": "320", "--warmup-steps": "160", "--chunk-iterations": "20",
                   "--validation-episodes": "0", "--eval-episodes": QUICK_EVAL}
QUICK_PPO = {"--num-envs": "16", "--total-steps": "1024", "--chunk-iterations": "2", "--validation-episodes": "0",
             "--eval-episodes": QUICK_EVAL}
FULL_EPISODES = {"planner": 100, "targets": 25}
MAZE_STATE = {"--env": "waypoints=true"}
"""The mazes' learners get the route's next cell centre as their goal (`waypoints`); with lidar
alone a reactive state cannot solve random mazes (docs/results.md)."""
TD3_ROWS = {"--total-steps": "8192000"}
"""The TD3 rows' budget: TD3's default before the main job went to 4.1 M steps (2026-12-24)."""
PAPER000_DDPG = {"--actor-hidden": ["256", "128"], "--critic-hidden": ["256", "128"], "--batch-size": "64",
                 "--buffer-capacity": "100000", "--actor-lr": "1e-4", "--critic-lr": "1e-3", "--tau": "0.005",
                 "--gamma": "0.99"}
"""Paper 000's DDPG hyperparameters (its Table of settings); OU noise theta 0.15, sigma 0.2 is DDPG's default."""
PAPER003_NET = {"--observation": "front14", "--actor-hidden": ["512", "512", "512"],
                "--critic-hidden": ["512", "512", "512"]}
"""Paper 003: 10 rays over 180 degrees + 4 (14 inputs), three layers of 512."""
PAPER003_BUDGET = {"--num-envs": "128", "--total-steps": "256000", "--chunk-iterations": "250"}
"""2000 updates in the empty arena (4000 in the transfer): with three 512-wide layers and 3 seeds an
update costs about 0.4 s on 2 cores. 512 worlds x 500 updates left DDPG with R1 at 1 %."""


@dataclasses.dataclass(frozen=True)
class Row:
    id: str
    paper: str
    group: str
    """The paper's environment or setting, e.g. "Env1 (`cylinders`)"."""
    method: str
    kind: str
    """`train` (a learner), `targets` (a learner, then paper 001's per-target table), `planner`, `grid`."""
    paper_value: str = "-"
    algorithm: str = ""
    flags: tuple = ()
    """(flag, value) pairs for `train/ALGO.py`; value None for a switch, a list for several values."""
    parent: str = ""
    """Row whose run this one starts from (`--init-from`), e.g. paper 003's transfer."""
    planner: str = ""
    scenario: str = ""
    quick: bool = False
    """Part of `--quick`."""


def _train(id, paper, group, method, algorithm, scenario, paper_value="-", flags=None, kind="train", parent="",
           quick=False):
    options = {"--scenario": scenario, **(flags or {})}
    return Row(id, paper, group, method, kind, paper_value, algorithm, tuple(options.items()), parent,
               scenario=scenario, quick=quick)


def _planner(id, paper, group, method, planner, scenario, paper_value="-", quick=False):
    return Row(id, paper, group, method, "planner", paper_value, planner=planner, scenario=scenario, quick=quick)


ENV000 = (("env1", "Env1 (`cylinders`)", "cylinders", {}),
          ("env2", "Env2, navjax's wide maze fed a route (`maze`: 2.4 m corridors, waypoints)", "maze", MAZE_STATE),
          ("env3", "Env3, navjax's wide maze fed a route (`maze_dynamic`, waypoints)", "maze_dynamic", MAZE_STATE))
PAPER000 = {  # paper 000's comparison table: success rate (%)
    ("env1", "ddpg"): "98.0", ("env1", "dqn"): "90.0", ("env1", "astar"): "100.0",
    ("env2", "ddpg"): "94.0", ("env2", "dqn"): "70.0", ("env2", "rrt_star"): "88.0",
    ("env3", "ddpg"): "85.0", ("env3", "dqn"): "62.0", ("env3", "rrt_replanned"): "45.0",
}
LEARNERS000 = (("ddpg", "DDPG (paper 000's settings)", PAPER000_DDPG), ("td3", "TD3", TD3_ROWS), ("sac", "SAC", {}),
               ("ppo", "PPO", {}), ("dqn", "DQN (five drlnav actions)", {}))
PAPER000_METRICS = {  # paper 000's section 5.3 table: SR %, APL m, ATS ms, ACR, MOD m (None: N/A)
    ("env1", "ddpg"): (98.0, 12.5, 5.2, 892.3, 0.41), ("env1", "astar"): (100.0, 14.1, 1.1, None, 0.52),
    ("env1", "dqn"): (90.0, 13.8, 4.8, 805.7, 0.32),
    ("env2", "ddpg"): (94.0, 29.8, 5.5, 778.5, 0.28), ("env2", "rrt_star"): (88.0, 36.7, 18.3, None, 0.25),
    ("env2", "dqn"): (70.0, 34.2, 4.9, 621.4, 0.19),
    ("env3", "ddpg"): (85.0, 26.3, 5.7, 745.1, 0.25), ("env3", "dqn"): (62.0, 28.9, 5.0, 540.8, 0.18),
    ("env3", "rrt_replanned"): (45.0, 33.1, 25.7, None, 0.15),
}
PAPER000_OWN = ("000-paper-", "000-random-")
"""Row ids of paper 000's narrow mazes (the paper's setting and navjax's generalisation), tabulated first."""
PAPER000_SETTING = (("env2", "Env2, paper's setting (`maze000`: one maze, 0.6 m doors, grid state, paper reward)",
                     "maze000"),
                    ("env3", "Env3, paper's setting (`maze000_dynamic`: `maze000` and three movers)", "maze000_dynamic"))
CNN000 = {"--env": "polar_channels=implicit", "--encoder": "cnn", "--critic-encoder": "shared",
          "--encoder-channels": ["8", "16", "16"], "--encoder-features": "64"}
"""The CNN rows' network: the grid read by the CNN `train_throughput.py --cnn` times (one TD3 update at
batch 256 in about 40 ms), with the constant distance and angle channels appended by the encoder
(`polar_channels=implicit`: the same function as on the paper's 3-channel grid, a third of the floats)."""
ANNEAL = {"--total-steps": "4096000", "--lr-final-fraction": "0.1", "--exploration-final": "0.25",
          "--exploration-decay-updates": "64000"}
"""The pose-route rows' annealed last stage: 4.096 M steps from the stage before, the learning rates
falling to a tenth and the exploration noise to a quarter (over its first 64 000 updates)."""
LOW_RATES = {"--total-steps": "4096000", "--actor-lr": "1e-4", "--critic-lr": "1e-4", "--exploration-noise": "0.05"}
"""A stage after `ANNEAL`, at the rates it ended with, held constant."""
POSE_ROUTE_GROUP = ("Env2, the paper's maze (`maze000`) with navjax's state and the robot's pose, navjax's reward scored "
                    "along the route, near goals first")
POSE_ROUTE_GROUP3 = ("Env3, the paper's maze and three movers (`maze000_dynamic`) with navjax's state and the robot's "
                     "pose, navjax's reward scored along the route")
POSE_ROUTE_RANDOM_GROUP = ("random narrow mazes, held out (`maze000_random`) with navjax's state and the robot's pose "
                           "(no memory), navjax's reward scored along each maze's route")
VISITS_RANDOM_GROUP = ("random narrow mazes, held out (`maze000_random`) with navjax's state, the robot's pose and "
                       "the rooms it has entered this episode (`visit_cells=8`, an 8 x 8 memory), navjax's reward "
                       "scored along each maze's route with door-aligned legs (`door_alignment=1.5`)")
POSE_ROUTE = {"--env": ["observation_kind=lidar", "observation_tail=pose", "reward=navjax", "progress_distance=maze"],
              "--num-envs": "128", "--updates-per-step": "2", "--validate-every": "256000"}
"""The pose-and-route rows: a lidar state with the robot's pose in the map (`observation_tail=pose`) and
navjax's reward with its progress measured along the maze (`progress_distance=maze`); 128 worlds and
two updates per step (about 16 000 updates per 1 M steps). Measured by hand on 2026-12-25, one seed:
without the first stage's near goals, 3.2 M steps at these settings (or 2 M at 512 worlds and one
update per step) reached no goal; after 2 M steps with goals 1-2 rooms away, 65.8 % of 500 held-out
episodes after 4.1 M more (with the pose alone, before the tail held the goal's map position).
Goals 1-2 rooms away left one seed of three standing still (0 % after 2 M steps, with the goal's map
position in the observation too); with goals in its own room as well (`maze_path_cells=[0,2]`) that
seed reached 88.5 % in validation."""
PAPER000_VALIDATION = {"--validate-every": "50000"}
"""The paper-setting rows validate ten times in their 500 000 steps: after every 5 000-step chunk
(the default), 200 validation episodes of up to 2 000 steps in the maze cost twice the training."""
PLANNERS000_PAPER = {"env2": (("astar", "A* (true map)"), ("rrt_star", "RRT* (true map)"),
                                ("astar_seen", "A* (seen map, re-planned)")),
                     "env3": (("astar", "A* (true map, planned once)"), ("rrt_replanned", "RRT* (re-planned)"),
                              ("astar_seen", "A* (seen map, re-planned)"))}
PLANNERS000 = {"env1": (("astar", "A* (true map)"), ("rrt_star", "RRT* (true map)")),
               "env2": (("astar", "A* (true map)"), ("rrt_star", "RRT* (true map)")),
               "env3": (("astar", "A* (true map, planned once)"), ("rrt_replanned", "RRT* (re-planned)"))}
PAPER001 = {  # Table 3: successes of 25 per target, in paper001's target order; overall success
    "dqn": ((10, 25, 25, 20, 12, 2, 0, 25, 4, 25, 1), "79 %"),
    "ddpg": ((10, 25, 25, 12, 25, 25, 25, 25, 25, 25, 25), "88 %"),
    "td3": ((10, 25, 25, 25, 25, 1, 0, 25, 25, 25, 23), "92 %"),
}
PAPER001_TRIALS = (10,) + (25,) * 10
"""Paper 001's Table 3 trials per target: 10 at [0.5, 0], 25 elsewhere (260 in all)."""
PAPER001_OUTCOMES = {  # Table 3: (collision with an object, with a wall, timeout) per target
    "dqn": ((0, 0, 0, 4, 11, 10, 0, 0, 17, 0, 20), (0, 0, 0, 1, 1, 1, 0, 0, 3, 0, 0), (0, 0, 0, 0, 1, 12, 25, 0, 1, 0, 4)),
    "ddpg": ((0, 0, 0, 11, 0, 0, 0, 0, 0, 0, 0), (0, 0, 0, 2, 0, 0, 0, 0, 0, 0, 0), (0,) * 11),
    "td3": ((0,) * 10 + (2,), (0,) * 11, (0, 0, 0, 0, 0, 24, 25, 0, 0, 0, 0)),
}
PAPER001_TABLE2 = {  # Table 2: (path length m, travel duration s) per target
    "dqn": ((15.533, 0.963), (16.02, 5.567), (13.536, 4.698), (18.032, 5.394), (28.213, 5.929), (49.971, 10.791),
            (0, 0), (5.731, 1.831), (5.188, 1.621), (36, 7.056), (39.537, 6.983)),
    "ddpg": ((1.638, 0.142), (15.744, 5.488), (12.874, 4.522), (23.23, 4.017), (16.757, 4.405), (12.874, 4.522),
             (20.472, 7.057), (5.036, 1.613), (11.074, 3.723), (4.877, 1.526), (6.998, 2.467)),
    "td3": ((1.76, 0.162), (14.855, 5.511), (12.504, 4.545), (16.166, 5.503), (15.017, 4.101), (49.773, 10.867),
            (12, 3), (5.335, 1.568), (48.199, 11.346), (4.658, 1.525), (25.832, 6.414)),
}
PAPER001_TEXT = {"dqn": ("79 %", "16 %"), "ddpg": ("88 %", "9 %"), "td3": ("92 %", "5 %")}
"""Paper 001's text (success, collision rate 'in the dynamic simulation environment'), which its
Table 3 contradicts: there the successes are 149, 247 and 209 of 260 (57.3, 95.0, 80.4 %)."""
PAPER003 = {"ddpg": "learned to reach the goal in ~100 episodes (no success rate reported)",
            "sac": "learned to reach the goal in ~25 episodes (no success rate reported)"}
PAPER003_TRANSFER = {"ddpg": "trained on from the empty-arena model (no success rate reported)",
                     "sac": "converged within ~500 episodes (no success rate reported)"}


def preset_updates(name: str, updates_per_step: int) -> str:
    """The gradient updates a run of preset `name` makes at `updates_per_step`, as '15 680'."""
    import grid_table
    from navjax.agents.offpolicy import OffPolicyConfig
    from navjax.presets import PRESETS

    fields = {field.name for field in dataclasses.fields(OffPolicyConfig)}
    learner = {k: v for k, v in PRESETS[name].settings["learner"].items() if k in fields}
    updates = dataclasses.replace(OffPolicyConfig(), **{**learner, "updates_per_step": updates_per_step}).total_updates
    return grid_table.spaced(updates)


def rows() -> list[Row]:
    out = []
    for key, group, scenario, state in ENV000:
        for algorithm, name, flags in LEARNERS000:
            out.append(_train(f"000-{key}-{algorithm}", "000", group, name, algorithm, scenario,
                              PAPER000.get((key, algorithm), "-"), {**flags, **state},
                              quick=False))  # its quick learner row is paper 004's DDPG on `cylinders`
        for planner, name in PLANNERS000[key]:
            out.append(_planner(f"000-{key}-{planner}", "000", group, name, planner, scenario,
                                PAPER000.get((key, planner), "-"), quick=key == "env1" and planner == "astar"))
    for key, group, scenario in PAPER000_SETTING:  # the paper's own state, reward, maze and budget (navjax.presets)
        suffix = "-dynamic" if key == "env3" else ""
        for algorithm in ("ddpg", "td3", "sac", "ppo", "dqn"):
            out.append(_train(f"000-paper-{key}-{algorithm}", "000", group,
                              f"{algorithm.upper()} (paper's setting: `--preset paper000-{algorithm}{suffix}`)", algorithm,
                              scenario, PAPER000.get((key, algorithm), "-"),
                              {"--preset": f"paper000-{algorithm}{suffix}", **PAPER000_VALIDATION}))
        out.append(_train(f"000-paper-{key}-ddpg-navjax-reward", "000", group,
                          "DDPG (paper's setting, navjax's reward instead of `ddpg_000`)", "ddpg", scenario, "-",
                          {"--preset": f"paper000-ddpg{suffix}", "--env": "reward=navjax", **PAPER000_VALIDATION}))
        out.append(_train(f"000-paper-{key}-ddpg-near-goals", "000", group,
                          "DDPG (paper's setting with goals 1-2 rooms from the start, where `ddpg_000` pays for "
                          "arriving; the paper's APL is 29.8 m)", "ddpg", scenario, "-",
                          {"--preset": f"paper000-ddpg{suffix}", "--env": "world.maze_path_cells=[1,2]",
                           **PAPER000_VALIDATION}))
        out.append(_train(f"000-paper-{key}-ddpg-navjax-budget", "000", group,
                          "DDPG (paper's setting at navjax's budget: 256 worlds, 4.096 M steps)", "ddpg", scenario,
                          PAPER000.get((key, "ddpg"), "-"),
                          {"--preset": f"paper000-ddpg{suffix}", "--num-envs": "256", "--total-steps": "4096000",
                           "--validate-every": "409600"}))
        out.append(_train(f"000-paper-{key}-td3-cnn", "000", group,
                          "TD3, the paper's state read by a CNN (shared critic CNN; navjax's budget and TD3 defaults: "
                          "512 worlds, 4.096 M steps, 5-step returns)", "td3", scenario, "-",
                          {**CNN000, "--validate-every": "409600"}))
        out.append(_train(f"000-paper-{key}-td3-cnn-navjax-reward", "000", group,
                          "TD3 as the row above, with navjax's reward and the episode-memory grid (navjax's state "
                          "and reward in the paper's maze; still no route)", "td3", scenario, "-",
                          {**CNN000, "--env": ["polar_channels=implicit", "reward=navjax", "occupancy.memory=episode"],
                           "--validate-every": "409600"}))
        if key == "env2":  # what a learner needs in the paper's maze: where it is, and a reward along the route
            for algorithm, name, flags in (("td3", "TD3", {}), ("ddpg", "DDPG with the paper's networks, batch, replay "
                                                            "and learning rates", PAPER000_DDPG)):
                near = f"000-paper-{key}-{algorithm}-pose-route-near"
                out.append(_train(near, "000", POSE_ROUTE_GROUP, f"{name}, stage 1 of the row below: goals 0-2 rooms from the "
                                  "start (its own room included)", algorithm, scenario, "-",
                                  {**flags, **POSE_ROUTE, "--env": [*POSE_ROUTE["--env"], "world.maze_path_cells=[0,2]"],
                                   "--total-steps": "2048000"}, quick=algorithm == "td3"))
                out.append(_train(f"000-paper-{key}-{algorithm}-pose-route", "000", POSE_ROUTE_GROUP,
                                  f"{name}, navjax's state with the robot's pose (40 rays, goal, pose and goal in the "
                                  "map), navjax's reward scored along the maze's route (the true maze in the reward "
                                  "only, never in the observation), started from the stage above (goals 0-2 rooms "
                                  "away)", algorithm, scenario, PAPER000.get((key, algorithm), "-"),
                                  {**flags, **POSE_ROUTE, "--total-steps": "8192000"}, parent=near,
                                  quick=algorithm == "td3"))
            for variant, change, env, flags in (  # three stage-1 levers, measured and not taken on to stage 2
                    ("encoded-pose-route", "with the pose encoded (`pose_frequencies=6`: sin and cos of 2^j pi u, 48 "
                     "more entries); not taken on to stage 2, as it learned slower than the raw pose",
                     ["pose_frequencies=6"], {}),
                    ("pose-route-80rays", "with 80 lidar rays (4.5 degrees apart) instead of 40; not taken on to "
                     "stage 2 (no gain at stage 1, and its rays make it about 1.7 times as slow)",
                     ["lidar.num_rays=80"], {}),
                    ("wide-pose-route", "with a 256-256 actor (TD3's default is 128-128; the critics are 256-256); "
                     "not taken on to stage 2, as one seed of three stalled and it trained about 1.5 times as slow",
                     [], {"--actor-hidden": ["256", "256"]})):
                out.append(_train(f"000-paper-{key}-td3-{variant}-near", "000", POSE_ROUTE_GROUP,
                                  f"TD3 as the TD3 stage 1 above, {change}", "td3", scenario, "-",
                                  {**POSE_ROUTE, **flags, "--env": [*POSE_ROUTE["--env"], *env, "world.maze_path_cells=[0,2]"],
                                   "--total-steps": "2048000"}))
            out.append(_train(f"000-paper-{key}-td3-pose-route-anneal", "000", POSE_ROUTE_GROUP,
                              "TD3 as the pose-route row, stage 3: 4.096 M more steps from it with the learning rates "
                              "falling to a tenth and the exploration noise to a quarter", "td3", scenario,
                              PAPER000.get((key, "td3"), "-"),
                              {**POSE_ROUTE, **ANNEAL},
                              parent=f"000-paper-{key}-td3-pose-route"))
            # the three stages again, with the route's legs lined up with the doors (the annealed row's
            # collisions are with door jambs)
            aligned = {**POSE_ROUTE, "--env": [*POSE_ROUTE["--env"], "door_alignment=1.5"]}
            change = ("with the route's legs lined up with the doors (`door_alignment=1.5`: an offset across a door "
                      "counts 1.5 times in the distance to it, so progress pays most for meeting a door square on)")
            out.append(_train(f"000-paper-{key}-td3-aligned-pose-route-near", "000", POSE_ROUTE_GROUP,
                              f"TD3 as the TD3 stage 1 above, {change}", "td3", scenario, "-",
                              {**aligned, "--env": [*aligned["--env"], "world.maze_path_cells=[0,2]"],
                               "--total-steps": "2048000"}))
            out.append(_train(f"000-paper-{key}-td3-aligned-pose-route", "000", POSE_ROUTE_GROUP,
                              f"TD3 as the pose-route row (stage 2), {change}, started from the stage above", "td3",
                              scenario, PAPER000.get((key, "td3"), "-"), {**aligned, "--total-steps": "8192000"},
                              parent=f"000-paper-{key}-td3-aligned-pose-route-near"))
            out.append(_train(f"000-paper-{key}-td3-aligned-pose-route-anneal", "000", POSE_ROUTE_GROUP,
                              f"TD3 as the annealed row (stage 3), {change}, started from the stage above", "td3",
                              scenario, PAPER000.get((key, "td3"), "-"), {**aligned, **ANNEAL},
                              parent=f"000-paper-{key}-td3-aligned-pose-route"))
        if key == "env3":  # the same learner with the movers, started from the Env2 row
            out.append(_train(f"000-paper-{key}-td3-pose-route", "000", POSE_ROUTE_GROUP3,
                              "TD3, the state and reward of the Env2 pose-and-route row, trained on for 4.096 M steps "
                              "with the three movers, started from that row (seed k from its seed k)", "td3", scenario,
                              PAPER000.get((key, "td3"), "-"), {**POSE_ROUTE, "--total-steps": "4096000"},
                              parent="000-paper-env2-td3-pose-route"))
            out.append(_train(f"000-paper-{key}-td3-pose-route-anneal", "000", POSE_ROUTE_GROUP3,
                              "TD3 as the row above, stage 2: 4.096 M more steps from it with the learning rates falling "
                              "to a tenth and the exploration noise to a quarter (as the Env2 stage 3)", "td3", scenario,
                              PAPER000.get((key, "td3"), "-"), {**POSE_ROUTE, **ANNEAL},
                              parent=f"000-paper-{key}-td3-pose-route"))
        # one more stage at the rates the annealed one ended with, with and without the turn charge
        stage, stage_group = ("stage4", POSE_ROUTE_GROUP) if key == "env2" else ("stage3", POSE_ROUTE_GROUP3)
        for suffix, change, env in (
                ("", "", []),
                ("-turn", " and a charge for swinging the turn command (`turn_change_weight=0.05`: 0.05 for a "
                 "swing from one turn limit to the other; the annealed stage's time-outs end turning left and "
                 "right on alternate steps)", ["reward_overrides=[[turn_change_weight,0.05]]"])):
            out.append(_train(f"000-paper-{key}-td3-pose-route-{stage}{suffix}", "000", stage_group,
                              f"TD3 as the annealed row, {stage.replace('stage', 'stage ')}: 4.096 M more steps "
                              f"from it at the rates it ended with (learning rates 1e-4, exploration noise 0.05, "
                              f"constant){change}", "td3", scenario, PAPER000.get((key, "td3"), "-"),
                              {**POSE_ROUTE, "--env": [*POSE_ROUTE["--env"], *env], **LOW_RATES},
                              parent=f"000-paper-{key}-td3-pose-route-anneal"))
        for planner, name in PLANNERS000_PAPER[key]:
            out.append(_planner(f"000-paper-{key}-{planner}", "000", group, name, planner, scenario,
                                PAPER000.get((key, planner), "-"), quick=key == "env2" and planner == "astar_seen"))
    # navjax's generalisation: held-out random narrow mazes, no route, the episode-memory grid read by a CNN
    out.append(_train("000-random-td3-memory", "000", "random narrow mazes, held out (`maze000_random`, episode memory)",
                      "TD3, CNN encoder (shared critic CNN; navjax's TD3 defaults otherwise)", "td3", "maze000_random",
                      "- (no anchor)", {**CNN000, "--validate-every": "409600"}))
    # ... and the lidar state that learns in the fixed maze, in random ones: no memory, so each room is read afresh
    near = "000-random-td3-pose-route-near"
    out.append(_train(near, "000", POSE_ROUTE_RANDOM_GROUP, "TD3, stage 1 of the row below: goals 0-2 rooms from the "
                      "start (its own room included), 4.1 M steps (after Env2's 2.05 M, measured by hand on "
                      "2026-12-25, one seed had taken off, 92.2 % held out, and two stood at 18-20 %)", "td3",
                      "maze000_random", "- (no anchor)",
                      {**POSE_ROUTE, "--env": [*POSE_ROUTE["--env"], "world.maze_path_cells=[0,2]"],
                       "--total-steps": "4096000"}))
    out.append(_train("000-random-td3-pose-route", "000", POSE_ROUTE_RANDOM_GROUP,
                      "TD3 as the Env2 pose-and-route row (40 rays, goal, pose and goal in the map; navjax's reward "
                      "scored along each world's route, which the observation never holds), started from the stage "
                      "above", "td3", "maze000_random", "- (no anchor)", {**POSE_ROUTE, "--total-steps": "8192000"},
                      parent=near))
    # ... and with an episode memory the MLP reads: the rooms it has been through (`visit_cells=8`),
    # the route's legs lined up with the doors (what made Env2's first stage reliable)
    visits = {**POSE_ROUTE, "--env": [*POSE_ROUTE["--env"], "visit_cells=8", "door_alignment=1.5"]}
    near = "000-random-td3-visits-pose-route-near"
    out.append(_train(near, "000", VISITS_RANDOM_GROUP, "TD3, stage 1 of the row below: goals 0-2 rooms from the "
                      "start (its own room included), 4.1 M steps", "td3", "maze000_random", "- (no anchor)",
                      {**visits, "--env": [*visits["--env"], "world.maze_path_cells=[0,2]"], "--total-steps": "4096000"}))
    out.append(_train(f"{near}2", "000", VISITS_RANDOM_GROUP, "TD3, stage 2: 4.1 M more steps at goals 0-2 rooms "
                      "away, from the stage above (whose seeds still rose, at 38-52 % in validation)", "td3",
                      "maze000_random", "- (no anchor)",
                      {**visits, "--env": [*visits["--env"], "world.maze_path_cells=[0,2]"], "--total-steps": "4096000"},
                      parent=near))
    out.append(_train("000-random-td3-visits-pose-route", "000", VISITS_RANDOM_GROUP,
                      "TD3 as the pose-and-route row above, with the visit map and door-aligned route legs, started "
                      "from the stage above (started from stage 1 instead, on 2026-12-25, it validated at 0 % in all "
                      "three seeds through 2.56 M steps and was stopped)", "td3", "maze000_random", "- (no anchor)",
                      {**visits, "--total-steps": "8192000"}, parent=f"{near}2"))
    out.append(_planner("000-random-astar_seen", "000",
                        "random narrow mazes, held out (`maze000_random`, episode memory)", "A* (seen map, re-planned)",
                        "astar_seen", "maze000_random"))
    for algorithm in ("dqn", "ddpg", "td3"):
        out.append(_train(f"001-crowd-{algorithm}", "001", "`crowd`", algorithm.upper(), algorithm, "crowd",
                          PAPER001[algorithm][1], TD3_ROWS if algorithm == "td3" else {}, kind="targets",
                          quick=algorithm == "td3"))
    for algorithm in ("dqn", "ddpg", "td3"):  # the paper's own setting (navjax.presets)
        out.append(_train(f"001-paper-{algorithm}", "001", "paper's room (`paper001_room`)",
                          f"{algorithm.upper()} (paper's setting: `--preset paper001-{algorithm}`)", algorithm,
                          "paper001_room", PAPER001_TEXT[algorithm][0], {"--preset": f"paper001-{algorithm}"},
                          kind="targets"))
    for algorithm in ("dqn", "ddpg", "td3"):  # the same at eight times the updates (2000 are few for tau 3e-4)
        out.append(_train(f"001-paper-{algorithm}-16k", "001", "paper's room (`paper001_room`)",
                          f"{algorithm.upper()} (paper's setting, 8 updates per step: "
                          f"{preset_updates(f'paper001-{algorithm}', 8)} updates)", algorithm,
                          "paper001_room", PAPER001_TEXT[algorithm][0],
                          {"--preset": f"paper001-{algorithm}", "--updates-per-step": "8"}, kind="targets"))
    out.append(_train("001-paper-td3-16k-scaled", "001", "paper's room (`paper001_room`)",
                      "TD3 (paper's setting, 8 updates per step, with reward A scaled by 0.01 in the replay: "
                      f"{preset_updates('paper001-td3', 8)} updates)", "td3", "paper001_room", PAPER001_TEXT["td3"][0],
                      {"--preset": "paper001-td3", "--updates-per-step": "8", "--reward-scale": "0.01"},
                      kind="targets"))
    out.append(_train("001-paper-td3-navjax-settings", "001", "paper's room (`paper001_room`)",
                      "TD3 (the paper's room, pedestrians and reward A; navjax's TD3 settings: 512 worlds, 4.096 M "
                      "steps, 5-step returns, lr 1e-3, normalised inputs)", "td3", "paper001_room",
                      PAPER001_TEXT["td3"][0], {"--env": "reward=drlnav_a_001"}, kind="targets"))
    out.append(_train("001-paper-td3-navjax-settings-scaled", "001", "paper's room (`paper001_room`)",
                      "TD3 (as the row above, with reward A scaled by 0.01 in the replay: the critics learn values "
                      "in tens, not thousands)", "td3", "paper001_room",
                      PAPER001_TEXT["td3"][0], {"--env": "reward=drlnav_a_001", "--reward-scale": "0.01"},
                      kind="targets"))
    out.append(_train("001-paper-td3-navjax-reward", "001", "paper's room (`paper001_room`)",
                      "TD3 (the paper's room and pedestrians; navjax's reward and TD3 settings)", "td3", "paper001_room",
                      PAPER001_TEXT["td3"][0], {}, kind="targets"))
    out.append(Row("002-table1", "002", "grid worlds, navjax setting (`--setting navjax`)", "Q-learning, SARSA, DQN",
                   "grid", quick=True))
    out.append(Row("002-table1-paper", "002", "grid worlds, paper setting (`--setting paper`)",
                   "Q-learning, SARSA, DQN", "grid", flags=(("--setting", "paper"),)))
    for algorithm in ("sac", "ddpg"):
        for reward in ("r1", "r2"):
            flags = {**PAPER003_NET, **PAPER003_BUDGET, "--env": f"reward=sac_{reward}_003"}
            first = f"003-empty-{algorithm}-{reward}"
            quick = algorithm == "ddpg" and reward == "r1"
            out.append(_train(first, "003", "empty arena (`empty`)", f"{algorithm.upper()}, {reward.upper()}",
                              algorithm, "empty", PAPER003[algorithm], flags, quick=quick))
            out.append(_train(f"003-transfer-{algorithm}-{reward}", "003", "then obstacles (`cylinders`)",
                              f"{algorithm.upper()}, {reward.upper()}", algorithm, "cylinders",
                              PAPER003_TRANSFER[algorithm], {**flags, "--total-steps": "512000"}, parent=first))
        for reward in ("r1", "r2"):  # the paper's own setting: equal hyperparameters, its worlds, 10 cm goals
            first = f"003-paper-env1-{algorithm}-{reward}"
            method = f"{algorithm.upper()}, {reward.upper()} (paper's setting: `--preset paper003-{algorithm}-{reward}-env1`)"
            out.append(_train(first, "003", "paper's env1 (`paper003_env1`)", method, algorithm, "paper003_env1",
                              PAPER003[algorithm], {"--preset": f"paper003-{algorithm}-{reward}-env1"}))
            out.append(_train(f"003-paper-env2-{algorithm}-{reward}", "003", "then the paper's env2 (`paper003_env2`)",
                              method.replace("-env1", "-env2"), algorithm, "paper003_env2", PAPER003_TRANSFER[algorithm],
                              {"--preset": f"paper003-{algorithm}-{reward}-env2"}, parent=first))
            first_preset = f"paper003-{algorithm}-{reward}-env1"
            out.append(_train(f"{first}-16k", "003", "paper's env1 (`paper003_env1`)",  # 2000 updates are few for tau 1e-3
                              method.replace(": `", f" at 8 updates per step, {preset_updates(first_preset, 8)} "
                                             "updates: `"), algorithm,
                              "paper003_env1", PAPER003[algorithm],
                              {"--preset": first_preset, "--updates-per-step": "8"}))
    for key, group in (("static", "cylinders"), ("dynamic", "dynamic")):
        out.append(_train(f"004-paper-{key}-ddpg", "004", f"{key} obstacles (`{group}`)",
                          f"DDPG, progress reward (paper's setting: `--preset paper004-ddpg-{key}`: 0.7 m/s, 1.5 rad/s, lr 1e-4)",
                          "ddpg", group, "trained 36 h on a GTX 1050 (no success rate reported)",
                          {"--preset": f"paper004-ddpg-{key}"}))
        out.append(_train(f"004-{key}-ddpg", "004", f"{key} obstacles (`{group}`)", "DDPG, progress reward", "ddpg",
                          group, "trained 36 h on a GTX 1050 (no success rate reported)",
                          {"--observation": "front14", "--env": "reward=progress_004", "--total-steps": "4096000"},
                          quick=key == "static"))
    return out


def argv_of(flags: dict) -> list[str]:
    argv = []
    for flag, value in flags.items():
        argv.append(flag)
        if isinstance(value, (list, tuple)):
            argv.extend(value)
        elif value is not None:
            argv.append(value)
    return argv


def train_flags(row: Row, seeds: int, quick: bool, runs: Path) -> dict:
    flags = {**COMMON, **dict(row.flags), "--seeds": str(seeds), "--run-dir": str(runs / row.id)}
    if row.parent:
        flags["--init-from"] = str(runs / row.parent)
    if quick:
        flags.update(QUICK_PPO if row.algorithm == "ppo" else QUICK_OFFPOLICY)
    return flags


INIT_FROM = "seed k from parent seed k's kept policy, fresh optimiser"
"""What a child row takes from its parent run (docs/training.md), part of its record's key."""
KEY_RUNS = Path("RUNS")
"""Commands in a record's key name run directories under this placeholder, so a record made in one
checkout holds in another."""


def cached(path: Path, key: dict) -> dict | None:
    """The record at `path` if it was made by the same command, else None."""
    if path.exists():
        record = json.loads(path.read_text())
        if record.get("key") == key:
            return record
    return None


def run_train(row: Row, seeds: int, quick: bool, runs: Path, records: Path, fresh: bool,
              execute: bool = True) -> dict | None:
    argv = [f"train/{row.algorithm}.py", *argv_of(train_flags(row, seeds, quick, runs))]
    episodes = (QUICK_EPISODES if quick else FULL_EPISODES)["targets"] if row.kind == "targets" else 0
    trials = paper_trials(row)
    key = {"argv": [argv[0], *argv_of(train_flags(row, seeds, quick, KEY_RUNS))],
           "per_target": list(trials) if trials else episodes}
    if row.parent:  # a retrained parent invalidates its children, and so does a change of what --init-from carries
        parent = records / f"{row.parent}.json"
        key["init_from"] = INIT_FROM
        key["parent_seconds"] = json.loads(parent.read_text())["seconds"] if parent.exists() else None
    record_path = records / f"{row.id}.json"
    record = None if fresh else cached(record_path, key)
    if record is not None or not execute:
        return record
    if row.parent and key["parent_seconds"] is None:
        raise SystemExit(f"error: row {row.id} starts from row {row.parent}, which has not run; add it to --rows")
    if row.parent and not (runs / row.parent).is_dir():
        raise SystemExit(f"error: row {row.id} starts from row {row.parent}'s checkpoint, but {runs / row.parent} "
                         f"is not on this machine; rerun the parent with --rows {row.parent} --fresh")
    run_dir = runs / row.id
    if run_dir.exists():
        shutil.rmtree(run_dir)
    log = runs / f"{row.id}.log"
    print(f"[{row.id}] python {' '.join(argv)}", flush=True)
    start = time.perf_counter()
    with open(log, "w") as out:
        code = run_script(argv, out) if quick else subprocess.call([sys.executable, *argv], cwd=ROOT, stdout=out,
                                                                   stderr=subprocess.STDOUT)
    if code != 0:
        raise SystemExit(f"error: row {row.id} failed (exit {code}); its output is in {log}")
    evaluation = json.loads((run_dir / "eval.json").read_text())
    record = {"key": key, "seconds": time.perf_counter() - start, "eval": evaluation}
    if row.kind == "targets":
        record["targets"] = per_target(run_dir, seeds, trials or (episodes,) * len(TARGET_SETS["paper001"]))
        record["seconds"] = time.perf_counter() - start
    record_path.write_text(json.dumps(record, indent=1))
    return record


def run_script(argv: list[str], out) -> int:
    """Run `train/ALGO.py argv` in this process (as `python` would: `__main__`, its own sys.argv),
    output to `out`; the exit code. `--quick` does this to skip a fresh interpreter's imports."""
    import contextlib
    import runpy

    saved = sys.argv
    sys.argv = [str(ROOT / argv[0]), *argv[1:]]
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            runpy.run_path(sys.argv[0], run_name="__main__")
        return 0
    except SystemExit as stop:
        return stop.code if isinstance(stop.code, int) else 1
    finally:
        sys.argv = saved


def paper_trials(row: Row) -> tuple[int, ...] | None:
    """Episodes per target of a paper-setting row of paper 001 (its Table 3's 260); None otherwise."""
    return PAPER001_TRIALS if row.id.startswith("001-paper-") else None


def per_target(run_dir: Path, seeds: int, trials: tuple[int, ...]) -> list[list[dict]]:
    """Paper 001's per-target rows for every seed's policy, `trials[i]` episodes at target i: [seed][target]."""
    from navjax.evaluate.run_dirs import evaluate_run

    targets = TARGET_SETS["paper001"]
    groups = {}  # one rollout per episode count
    for i, count in enumerate(trials):
        groups.setdefault(count, []).append(i)
    out = []
    for k in range(seeds):
        rows = {}
        for count, indices in groups.items():
            result = evaluate_run(run_dir, targets=[targets[i] for i in indices], per_target=count, spl=False,
                                  policy_seed=k)
            rows.update(zip(indices, result.per_target))
        out.append([rows[i] for i in range(len(targets))])
    return out


def run_planner(row: Row, seeds: int, quick: bool, runs: Path, records: Path, fresh: bool,
                execute: bool = True) -> dict | None:
    import contextlib

    import compare_planners

    episodes = (QUICK_EPISODES if quick else FULL_EPISODES)["planner"]
    key = {"scenario": row.scenario, "planner": row.planner, "episodes": episodes, "seeds": seeds}
    record_path = records / f"{row.id}.json"
    record = None if fresh else cached(record_path, key)
    if record is not None or not execute:
        return record
    print(f"[{row.id}] python benchmarks/compare_planners.py --no-policy --scenario {row.scenario} "
          f"--methods {row.planner} --episodes {episodes} --seed K  (K < {seeds})", flush=True)
    start = time.perf_counter()
    with open(runs / f"{row.id}.log", "w") as log, contextlib.redirect_stdout(log):
        per_seed = [compare_planners.main(["--no-policy", "--scenario", row.scenario, "--methods", row.planner,
                                           "--episodes", str(episodes), "--seed", str(k)])["methods"][0]
                    for k in range(seeds)]
    record = {"key": key, "seconds": time.perf_counter() - start, "per_seed": per_seed}
    record_path.write_text(json.dumps(record, indent=1))
    return record


def grid_setting(row: Row) -> str:
    return dict(row.flags).get("--setting", "navjax")


def run_grid(row: Row, seeds: int, quick: bool, runs: Path, records: Path, fresh: bool,
             execute: bool = True) -> dict | None:
    import grid_table

    setting = grid_table.SETTINGS[grid_setting(row)]
    table = [r for r in grid_table.PAPER if r[0] == "T1"] if quick else grid_table.PAPER
    instances = 1 if quick or setting.placement == "paper" else 3
    key = {"seeds": seeds, "rows": [list(r[:3]) for r in table], "instances": instances,
           "dqn_iterations": 300 if quick else setting.dqn.iterations,
           "dqn": json.loads(json.dumps(dataclasses.asdict(setting.dqn)))}
    key["per_run"] = True  # one run of each algorithm timed alone (a record made before has none)
    if setting.placement == "paper":
        key.update(setting="paper", tabular=dataclasses.asdict(setting.tabular), dqn_reward=setting.dqn_reward,
                   candidates=grid_table.CANDIDATES, walk_bias=setting.walk_bias)
    record_path = records / f"{row.id}.json"
    record = None if fresh else cached(record_path, key)
    if record is not None or not execute:
        return record
    print(f"[{row.id}] python benchmarks/grid_table.py --setting {grid_setting(row)} --seeds {seeds} "
          f"--instances {instances}", flush=True)
    start = time.perf_counter()
    result = grid_table.compute(seeds=seeds, instances=instances, dqn_iterations=key["dqn_iterations"], rows=table,
                                setting=grid_setting(row))
    record = {"key": key, "seconds": time.perf_counter() - start, "table": result}
    record_path.write_text(json.dumps(record, indent=1, default=str))
    return record


RUNNERS = {"train": run_train, "targets": run_train, "planner": run_planner, "grid": run_grid}


# -- tables --------------------------------------------------------------------------------------


def interval(values: list[float]) -> dict:
    from navjax.training.summary import mean_interval

    mean, low, high = mean_interval(values)
    return {"mean": mean, "low": max(0.0, low) if math.isfinite(low) else low,
            "high": min(1.0, high) if math.isfinite(high) else high, "values": values}


def success_of(row: Row, record: dict) -> dict:
    """Success rate over seeds: each seed's held-out rate, their mean and 95 % interval."""
    if row.kind == "planner":
        return interval([s["success_rate"] for s in record["per_seed"]])
    return interval([s["success_rate"] for s in record["eval"]["per_seed"]])


def percent(summary: dict) -> str:
    if not math.isfinite(summary["low"]):
        return f"{100 * summary['mean']:.1f} %"
    return f"**{100 * summary['mean']:.1f} %** ({100 * summary['low']:.1f}–{100 * summary['high']:.1f})"


def minutes(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.1f} min"


def command_of(row: Row, seeds: int, quick: bool, runs: Path) -> str:
    if row.kind == "grid":
        return f"`python benchmarks/grid_table.py --setting {grid_setting(row)} --seeds N --instances M`"
    if row.kind == "planner":
        episodes = (QUICK_EPISODES if quick else FULL_EPISODES)["planner"]
        return (f"`python benchmarks/compare_planners.py --no-policy --scenario {row.scenario} --methods "
                f"{row.planner} --episodes {episodes} --seed K` for K < {seeds}")
    flags = {k: v for k, v in train_flags(row, seeds, quick, runs).items() if k not in COMMON}
    flags.pop("--run-dir")
    if "--init-from" in flags:
        flags["--init-from"] = f"RUNS/{row.parent}"
    return f"`python train/{row.algorithm}.py {' '.join(a or chr(34) * 2 for a in argv_of(flags))}`"


def learner_table(selected: list[tuple[Row, dict]], seeds: int, quick: bool, runs: Path) -> list[str]:
    lines = ["| setting | method | ours: held-out success, mean of seeds (95 % CI) | per seed | paper | wall time |",
             "|---|---|---|---|---|---|"]
    for row, record in selected:
        summary = success_of(row, record)
        seeds_text = " / ".join(f"{100 * v:.1f}" for v in summary["values"])
        lines.append(f"| {row.group} | {row.method} | {percent(summary)} | {seeds_text} | {row.paper_value} | "
                     f"{minutes(record['seconds'])} |")
    common = " ".join(a or '""' for a in argv_of(COMMON))
    lines += ["", f"Commands (every training row also gets `{common} --run-dir RUNS/ROW`; the planners' 95 % "
              "intervals are over evaluation seeds, each a different set of held-out worlds):", ""]
    lines += [f"- {row.group}, {row.method}: {command_of(row, seeds, quick, runs)}" for row, _ in selected]
    return lines


REWARD_OPTIMUM = {
    "000": ("maze000", ("benchmarks/reward_optimum_maze000.json", "benchmarks/reward_optimum_maze000_near.json",
                        "benchmarks/reward_optimum_maze000_navjax.json")),
    "003": ("paper003_env1", ("benchmarks/reward_optimum_paper003_env1_r1.json",
                              "benchmarks/reward_optimum_paper003_env1_r2.json"))}
"""Per paper: the scenario and the JSONs of `benchmarks/reward_optimum.py --scenario S --env ... --episodes
100 --json PATH`, each written with that scenario (its reward and `--env` items are in it): what reaching
the goal is worth there."""


def reward_optimum_runs(paper: str) -> list[dict]:
    """The paper's `reward_optimum.py` results that exist, in `REWARD_OPTIMUM`'s order."""
    return [json.loads((ROOT / path).read_text()) for path in REWARD_OPTIMUM[paper][1] if (ROOT / path).exists()]


def reward_optimum_table(paper: str, found: list[dict]) -> list[str]:
    """The discounted return of A* against standing still (and turning to the goal first), per run."""
    scenario = REWARD_OPTIMUM[paper][0]
    first = found[0]
    bins = first["by_path_length"] if len(first["by_path_length"]) > 1 else []
    lines = [f"What reaching the goal is worth to a learner in `{scenario}` (`python benchmarks/reward_optimum.py "
             f"--scenario {scenario} --env reward=R ...`, {first['episodes']} held-out worlds): the return discounted "
             f"at the learners' gamma {first['gamma']}, of A* on the true map (it always arrives), of a robot that "
             "stands still and of one that turns on the spot to face the goal and then stands, on the same worlds:",
             "", "| setting | stand still | turn to the goal and stand | A* | A* beats standing still in |"
             + "".join(f" A*, paths {b['path_m'][0]:.0f}-{b['path_m'][1]:.0f} m |" if math.isfinite(b["path_m"][1])
                       else f" A*, paths >= {b['path_m'][0]:.0f} m |" for b in bins),
             "|---|---|---|---|---|" + "---|" * len(bins)]
    for data in found:
        rows = {row["name"]: row for row in data["methods"]}
        astar = rows["A*"]
        by_length = {tuple(b["path_m"]): b for b in data["by_path_length"]}
        cells = "".join(f" {by_length[tuple(b['path_m'])]['A*']:.1f} against "
                        f"{by_length[tuple(b['path_m'])]['stand still']:.1f} |" if tuple(b["path_m"]) in by_length
                        else " - |" for b in bins)
        setting = ", ".join([f"`{data['reward']}`"] + [f"`{item}`" for item in data["env"]
                                                         if not item.startswith("reward=")])
        lines.append(f"| {setting} | {rows['stand still']['mean_discounted_return']:.1f} | "
                     f"{rows['turn to the goal and stand']['mean_discounted_return']:.1f} | "
                     f"{astar['mean_discounted_return']:.1f} | {100 * astar['beats_standing_still']:.0f} % of worlds |"
                     + cells)
    return lines


def reward_optimum_lines() -> list[str]:
    """Paper 000: why the paper-setting learners wait (the proximity term against the progress term)."""
    found = reward_optimum_runs("000")
    if not found:
        return []
    from navjax.env import make_env
    from navjax.rewards import Ddpg000Params
    from navjax.robot.model import geometry

    paper_reward = found[0]  # the scenario as it is: its own reward, goals 2-10 rooms away
    losing = [b for b in paper_reward["by_path_length"] if b["A*"] < b["stand still"]]
    still_return = next(row["mean_return"] for row in paper_reward["methods"] if row["name"] == "stand still")
    worse = (f"for paths of {losing[0]['path_m'][0]:g} m and more ({sum(b['worlds'] for b in losing)} of the "
             f"{paper_reward['episodes']} worlds) reaching the goal is worth less to a learner than waiting out the "
             "time limit") if losing else "reaching the goal pays less than it costs near the walls"
    params, config = Ddpg000Params(), make_env("maze000").config
    door_gap = config.world.maze_door / 2 - geometry(config.robot).radius
    step = config.robot.v_max * config.control_dt
    return ["", *reward_optimum_table("000", found), "", f"Under `ddpg_000` the proximity term (-{params.safety_weight:g} e^(-{params.safety_decay:g} "
            f"d) per step within {params.safety_threshold:g} m of a wall: at least "
            f"{params.safety_weight * math.exp(-params.safety_decay * params.safety_threshold):.1f} a step there, and "
            f"a {config.world.maze_door:g} m door leaves the footprint at most {door_gap:.2f} m from its sides) "
            f"outweighs the progress term (at most {params.progress_weight:g} x {step:.3f} m = "
            f"{params.progress_weight * step:.3f} a step at {config.robot.v_max:g} m/s and a "
            f"{config.control_dt:g} s control period, both unstated in the paper): {worse}, and standing still "
            f"returns {still_return:.0f} undiscounted (compare the ACR of the learners above, which time out: one "
            "that leaves the walls and waits where the proximity term is zero returns more). Their time-outs are what "
            "that reward asks for in most of this maze, not only a failure to explore. Under navjax's reward the "
            "route pays at every length."]


def paper003_reward_lines() -> list[str]:
    """Paper 003: R2 as written pays more for facing the goal than for reaching it."""
    found = reward_optimum_runs("003")
    if not found:
        return []
    from navjax.rewards import SacR2003Params

    r2 = SacR2003Params()
    return ["", *reward_optimum_table("003", found), "", f"R2 as the paper writes it pays {r2.angle_weight:g} x ({r2.angle_full_scale:g} - "
            f"|heading| in degrees) every step, up to {r2.angle_weight * r2.angle_full_scale:g}, beside "
            f"{r2.goal_reward:g} for arriving, which ends the episode: a robot that faces the goal and never arrives "
            "earns more than one that arrives, so R2's time-outs are that reward's optimum, not a failure to learn. "
            "R1 pays only for arriving."]


def _reward_of(row: Row) -> str:
    """The reward a row's `--env reward=R` item names ("" where it keeps its scenario's)."""
    items = dict(row.flags).get("--env") or []
    items = [items] if isinstance(items, str) else items
    return next((item.split("=", 1)[1] for item in items if item.startswith("reward=")), "")


def paper000_metrics_table(selected: list[tuple[Row, dict]]) -> list[str]:
    """Paper 000's five metrics per row, means over seeds, beside the paper's values (ACR under the
    row's own reward where it is not `ddpg_000`, and then marked so)."""
    def per_seed(record):
        return record["per_seed"] if "per_seed" in record else record["eval"]["per_seed"]

    def mean(values):
        values = [v for v in values if v is not None and math.isfinite(v)]
        return sum(values) / len(values) if values else float("nan")

    def fmt(value, spec):
        return "N/A" if value is None else ("-" if not math.isfinite(value) else format(value, spec))

    lines = ["Paper 000's metrics (section 5.2), means over the seeds: SR success rate, APL path length of the "
             "successes, ATS milliseconds per action (a learner: its jitted policy on one observation; a planner: "
             "planning and following per step, host Python), ACR mean episode return under `ddpg_000`, MOD the "
             "closest approach to an obstacle or wall per episode (footprint to surface), averaged:", "",
             "| setting | method | SR % ours / paper | APL m ours / paper | ATS ms ours / paper | ACR ours / paper | "
             "MOD m ours / paper |", "|---|---|---|---|---|---|---|"]
    for row, record in selected:
        seeds = per_seed(record)
        key = (row.id.split("-")[2] if row.id.startswith("000-paper-") else "random", row.algorithm or row.planner)
        # the paper's values beside the rows the main table sets beside its success rate
        paper = PAPER000_METRICS.get(key, (float("nan"),) * 5) if row.paper_value != "-" else (float("nan"),) * 5
        ours = (100 * mean([s["success_rate"] for s in seeds]), mean([s.get("path_length_success") for s in seeds]),
                mean([s.get("ats_ms") for s in seeds]), mean([s.get("mean_return") for s in seeds]),
                mean([s.get("mean_min_obstacle_distance", s.get("mean_min_clearance")) for s in seeds]))
        cells = [f"{fmt(o, spec)} / {fmt(p, spec)}" for o, p, spec in zip(ours, paper, (".1f", ".1f", ".2f", ".1f", ".2f"))]
        if _reward_of(row) not in ("", "ddpg_000"):
            cells[3] = f"{fmt(ours[3], '.1f')} under `{_reward_of(row)}`, not comparable / {fmt(paper[3], '.1f')}"
        lines.append(f"| {row.group.split(' (')[0]} | {row.method} | " + " | ".join(cells) + " |")
    return lines


def targets_table(selected: list[tuple[Row, dict]]) -> list[str]:
    """Paper 001's Table 3 (successes per target) for navjax-setting rows, then their overall success."""
    names = [row.algorithm for row, _ in selected]
    head = "| # | target | " + " | ".join(f"{n.upper()} ours | {n.upper()} paper" for n in names) + " |"
    lines = [head, "|" + "---|" * (2 + 2 * len(names))]
    totals = {n: 0.0 for n in names}
    for i, target in enumerate(TARGET_SETS["paper001"]):
        cells = []
        for row, record in selected:
            counts = [seed[i]["success"] for seed in record["targets"]]
            episodes = record["targets"][0][i]["episodes"]
            totals[row.algorithm] += sum(counts) / len(counts)
            cells.append(f"{sum(counts) / len(counts):.1f} of {episodes} ({'/'.join(str(c) for c in counts)}) | "
                         f"{PAPER001[row.algorithm][0][i]} of {PAPER001_TRIALS[i]}")
        lines.append(f"| {i + 1} | [{target[0]:g}, {target[1]:g}] | " + " | ".join(cells) + " |")
    total_cells = []
    for row, record in selected:
        episodes = sum(t["episodes"] for t in record["targets"][0])
        total_cells.append(f"{totals[row.algorithm]:.1f} of {episodes} | "
                           f"{sum(PAPER001[row.algorithm][0])} of {sum(PAPER001_TRIALS)}")
    lines.append("| | all targets | " + " | ".join(total_cells) + " |")
    lines += ["", "Per target: mean successes over the seeds (each seed's count in brackets). Overall held-out "
              "success on random worlds of the row's scenario (the paper's column is its text's figure):", "",
              "| method | ours (95 % CI of the mean over seeds) | paper | wall time |", "|---|---|---|---|"]
    for row, record in selected:
        lines.append(f"| {row.method} | {percent(success_of(row, record))} | {row.paper_value} | "
                     f"{minutes(record['seconds'])} |")
    return lines


def _mean(values) -> float:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return sum(values) / len(values) if values else float("nan")


def _label(row: Row) -> str:
    """A paper-setting row's column name: its id after `001-paper-` (DQN, TD3, DQN-16K)."""
    return row.id.removeprefix("001-paper-").upper()


def paper001_setting_tables(selected: list[tuple[Row, dict]], seeds: int, runs: Path) -> list[str]:
    """Paper 001's Tables 3 and 2 at the paper's setting: outcomes of 260 trials per seed, then the
    path length and travel time of the successful ones, beside the paper's."""
    outcomes = ("success", "collision_obstacle", "collision_wall", "timeout")
    lines = ["Table 3 at the paper's setting: outcomes per target, mean over seeds, ours / paper "
             "(success, collision with an object or pedestrian, with a wall, timeout):", "",
             "| # | target | trials | " + " | ".join(f"{_label(row)} ours | paper" for row, _ in selected) + " |",
             "|" + "---|" * (3 + 2 * len(selected))]
    totals = {row.id: [0.0] * 4 for row, _ in selected}
    for i, target in enumerate(TARGET_SETS["paper001"]):
        cells = []
        for row, record in selected:
            ours = [sum(seed[i][key] for seed in record["targets"]) / len(record["targets"]) for key in outcomes]
            success = PAPER001[row.algorithm][0][i]
            paper = (success,) + tuple(column[i] for column in PAPER001_OUTCOMES[row.algorithm])
            totals[row.id] = [t + o for t, o in zip(totals[row.id], ours)]
            cells.append(" / ".join(f"{o:.1f}" for o in ours) + " | " + " / ".join(str(x) for x in paper))
        lines.append(f"| {i + 1} | [{target[0]:g}, {target[1]:g}] | {PAPER001_TRIALS[i]} | " + " | ".join(cells) + " |")
    cells = []
    for row, record in selected:
        paper = (sum(PAPER001[row.algorithm][0]),) + tuple(sum(c) for c in PAPER001_OUTCOMES[row.algorithm])
        cells.append(" / ".join(f"{t:.1f}" for t in totals[row.id]) + " | " + " / ".join(str(x) for x in paper))
    lines.append(f"| | all targets | {sum(PAPER001_TRIALS)} | " + " | ".join(cells) + " |")
    lines += ["", "Table 2 at the paper's setting: path length (m) and travel time (s) of the successful trials, mean "
              "over seeds, ours / paper. The paper's pairs imply speeds up to 16 m/s (15.5 m in 0.96 s) for a "
              "0.22 m/s robot, so its units or clock are not those of the robot; ours are metres and simulated seconds.", "",
              "| # | target | " + " | ".join(f"{_label(row)} ours | paper" for row, _ in selected) + " |",
              "|" + "---|" * (2 + 2 * len(selected))]
    for i, target in enumerate(TARGET_SETS["paper001"]):
        cells = []
        for row, record in selected:
            length = _mean(seed[i]["path_length_success"] for seed in record["targets"])
            duration = _mean(seed[i]["travel_time_success"] for seed in record["targets"])
            ours = "-" if not math.isfinite(length) else f"{length:.2f} m, {duration:.1f} s"
            paper_length, paper_time = PAPER001_TABLE2[row.algorithm][i]
            cells.append(f"{ours} | {paper_length:g} m, {paper_time:g} s")
        lines.append(f"| {i + 1} | [{target[0]:g}, {target[1]:g}] | " + " | ".join(cells) + " |")
    lines += ["", "Overall at the paper's setting. The paper's text gives 92 / 88 / 79 % success and 5 / 9 / 16 % "
              "collisions for TD3 / DDPG / DQN, while its own Table 3 gives 209 / 247 / 149 successes of 260 "
              "(80.4 / 95.0 / 57.3 %); both are shown, neither chosen. Ours: held-out episodes in the room (random "
              "target of the eleven, pedestrians' draws unseen in training), mean over seeds (95 % CI):", "",
              "| method | ours: success | ours: collisions | ours: Table 3 success of 260 | paper text: success, collisions "
              "| paper Table 3 | wall time |", "|---|---|---|---|---|---|---|"]
    for row, record in selected:
        mean = record["eval"]["mean"]
        collision = mean["collision_rate"]
        ours_260 = totals[row.id][0]
        text_success, text_collision = PAPER001_TEXT[row.algorithm]
        paper_260 = sum(PAPER001[row.algorithm][0])
        lines.append(f"| {row.method} | {percent(success_of(row, record))} | {100 * collision:.1f} % | "
                     f"{ours_260:.1f} ({100 * ours_260 / sum(PAPER001_TRIALS):.1f} %) | {text_success}, {text_collision} "
                     f"| {paper_260} ({100 * paper_260 / sum(PAPER001_TRIALS):.1f} %) | {minutes(record['seconds'])} |")
    lines += ["", "Commands (each also gets the common flags above):", ""]
    lines += [f"- {row.method}: {command_of(row, seeds, False, runs)}" for row, _ in selected]
    from navjax.presets import PRESETS

    lines += ["", f"Where the paper is silent, navjax chose: {PRESETS['paper001-td3'].chosen}."]
    return lines


def grid_lines(row: Row, record: dict) -> list[str]:
    import grid_table

    table = record["table"]
    paper = table.get("setting") == "paper"
    lines = [f"## {row.group[0].upper()}{row.group[1:]}", "",
             f"`python benchmarks/grid_table.py --setting {grid_setting(row)} --seeds {table['seeds']} --instances "
             f"{table['instances_per_row']}`.", ""]
    if paper:
        lines += ["Where the paper is silent, this setting chose: " + grid_table.PAPER_SILENT + ".", ""]
    else:
        lines += ["navjax's setting: start top-left and goal bottom-right; Q-learning and SARSA with epsilon 0 "
                  "(exploring from optimistic zero values, so SARSA's update equals Q-learning's); \"DQN\" a linear "
                  "Q-function of the one-hot cell (`navjax.grid.learn.GRID_DQN`).", ""]
    extra = " target (paper's smallest Len) | start-goal Manhattan |" if paper else ""
    lines += ["| row | grid | obstacles | instance |" + extra + " BFS optimum | " + " | ".join(
        f"{a} ours (optimal seeds) | {a} paper Len" for a in ("SARSA", "Q-learning", "DQN")) + " |",
        "|" + "---|" * (11 + 2 * paper)]
    for r in table["rows"]:
        cells = []
        for algorithm in ("sarsa", "q_learning", "dqn"):
            entry = r[algorithm]
            values = sorted({x for x in entry["lengths"] if x is not None})
            text = "-".join(str(v) for v in values) if values else "not reached"
            if None in entry["lengths"] and values:
                text += ", not reached"
            cells.append(f"{text} ({entry['optimal_seeds']}/{table['seeds']}) | {entry['paper_len']}")
        placed = f" {r['target']} | {r['distance']} |" if paper else ""
        lines.append(f"| {r['name']} | {r['grid']} | {r['obstacles']} | {r['instance']} |{placed} {r['bfs']} | "
                     + " | ".join(cells) + " |")
    names = (("sarsa", "SARSA"), ("q_learning", "Q-learning"), ("dqn", "DQN"))
    timed_rows = [r for r in table["rows"] if "one_run_seconds" in r["sarsa"]]
    if timed_rows:
        compile_text = (f"Q-learning and SARSA, one program, {table['compile_seconds']['tabular']:.1f} s; "
                        f"DQN {table['compile_seconds']['dqn']:.1f} s")
        lines += ["", f"Time of one run (the row's instance 0, seed 0, one algorithm) alone, compile excluded "
                  f"(compile: {compile_text}), beside the paper's Time(s) per run:", "",
                  "| row | grid | obstacles | " + " | ".join(f"{n} ours | {n} paper" for _, n in names) + " |",
                  "|" + "---|" * 9]
        for r in timed_rows:
            lines.append(f"| {r['name']} | {r['grid']} | {r['obstacles']} | " + " | ".join(
                f"{r[a]['one_run_seconds']:.2f} s | {r[a]['paper_seconds']:.2f} s" for a, _ in names) + " |")
    runs = len(table["rows"]) * table["seeds"]
    lines += ["", "| algorithm | optimal runs | wall time, all runs batched (compile included) | paper, one run |",
              "|---|---|---|---|"]
    for algorithm, name in names:
        optimal = sum(r[algorithm]["optimal_seeds"] for r in table["rows"])
        paper_seconds = [r[algorithm]["paper_seconds"] for r in table["rows"]]
        lines.append(f"| {name} | {optimal} of {runs} | {table['seconds'][algorithm]:.1f} s | "
                     f"{min(paper_seconds):.1f}–{max(paper_seconds):.1f} s |")
    lines += ["", f"Whole table: {minutes(record['seconds'])}. The paper's maps are not published: its Len is for "
              "other maps of the same size and obstacle count, so the comparison is each run's length against "
              "its own map's BFS optimum.", ""]
    return lines


def write_paper(paper: str, done: list[tuple[Row, dict]], missing: list[Row], args, runs: Path, out: Path) -> Path:
    import jax

    mode = "tiny budgets: these numbers check the pipeline, they measure nothing" if args.quick else "full budgets"
    lines = [f"# {PAPERS[paper]}", "",
             f"Regenerated by `python benchmarks/reproduce_papers.py{' --quick' if args.quick else ''} --papers "
             f"{paper}` ({mode}) on {datetime.date.today().isoformat()}: {platform.machine()}, "
             f"{os.cpu_count()} CPU cores, jax {jax.__version__} on {jax.devices()[0].platform}; "
             f"{args.seeds} seeds per learner row (trained side by side, so a row's wall time covers all of them).",
             ""]
    kinds = {row.kind for row, _ in done}
    if "grid" in kinds:
        for row, record in done:
            lines += grid_lines(row, record)
    elif "targets" in kinds:
        navjax_rows = [(row, record) for row, record in done if paper_trials(row) is None]
        paper_rows = [(row, record) for row, record in done if paper_trials(row) is not None]
        if navjax_rows:
            lines += ["## navjax's setting (`crowd`: navjax's reward and defaults, pedestrians that step aside)", ""]
            lines += targets_table(navjax_rows)
        if paper_rows:
            lines += ["", "## The paper's setting (reward A, Table 1's hyperparameters, one room, pedestrians that "
                      "walk into the robot), and TD3 in the same room at navjax's settings (each row says which)", ""]
            lines += paper001_setting_tables(paper_rows, args.seeds, runs)
    elif paper == "000" and any(row.id.startswith(PAPER000_OWN) for row, _ in done):
        paper_rows = [(row, record) for row, record in done if row.id.startswith(PAPER000_OWN)]
        lines += ["## The paper's setting (one narrow maze, the occupancy-grid state, the paper's reward, no route)", "",
                  "The comparison with the paper: its state (the 40 x 40 occupancy grid of the last 10 scans, the goal "
                  "as distance, sin and cos, the last two commands), its reward `ddpg_000`, its DDPG settings and its "
                  "500 episodes (500 000 env steps), in one fixed 20 x 20 m maze whose rooms are joined by 0.6 m "
                  "doors, with random start and goal; no waypoints.", ""]
        lines += learner_table(paper_rows, args.seeds, args.quick, runs) + [""]
        lines += paper000_metrics_table(paper_rows)
        from navjax.presets import PRESETS

        lines += ["", f"Where the paper is silent, navjax chose: {PRESETS['paper000-ddpg'].chosen}."]
        lines += reward_optimum_lines() + [""]
        rest = [(row, record) for row, record in done if not row.id.startswith(PAPER000_OWN)]
        if rest:
            lines += ["## navjax's settings (Env1; Env2 and Env3 as a local planner fed a global route in wide "
                      "corridors)", "",
                      "These rows are easier than the paper's Env2 and Env3: `maze` has 2.4 m corridors and its "
                      "learners steer to the next cell of a breadth-first route through the true maze "
                      "(`waypoints`), with navjax's lidar state and reward. They measure a learned local planner "
                      "under a global one, not the paper's task.", ""]
            lines += learner_table(rest, args.seeds, args.quick, runs)
    elif done:
        lines += learner_table(done, args.seeds, args.quick, runs)
        if paper == "003":
            lines += paper003_reward_lines()
    if missing:
        lines += ["", f"Not run yet (`python benchmarks/reproduce_papers.py --papers {paper}` runs them; "
                  "rows already run are reused): " + "; ".join(f"{row.group} {row.method}" for row in missing) + "."]
    path = out / f"paper{paper}.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--papers", nargs="+", default=sorted(PAPERS), metavar="ID")
    parser.add_argument("--rows", nargs="+", default=["*"], metavar="PATTERN",
                        help="run only the rows whose id matches (shell patterns, e.g. '000-env1-*'); the tables "
                             "still show every row run before")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="one small row per table, tiny budgets")
    parser.add_argument("--out", default=None, help="where the tables go (default results/, quick: results/quick/)")
    parser.add_argument("--runs", default=None, help="run directories (default runs/reproduce[-quick]); each row's "
                                                     "record goes to OUT/rows/")
    parser.add_argument("--fresh", action="store_true", help="rerun rows even where a cached result exists")
    parser.add_argument("--list", action="store_true", help="print the rows and their commands, run nothing")
    parser.add_argument("--tables-only", action="store_true", help="rewrite the tables from the cached rows, run nothing")
    args = parser.parse_args(argv)
    unknown = [p for p in args.papers if p not in PAPERS]
    if unknown:
        parser.error(f"--papers {' '.join(unknown)}: unknown; allowed: {', '.join(sorted(PAPERS))}")
    if args.seeds < 3:
        parser.error(f"--seeds={args.seeds}; the tables need at least 3 seeds for their 95 % intervals")
    if args.quick:  # compile time dominates tiny runs (the train/ subprocesses get it from the environment)
        import jax

        jax.config.update("jax_disable_most_optimizations", True)
    out = Path(args.out or ("results/quick" if args.quick else "results"))
    runs = Path(args.runs or ("runs/reproduce-quick" if args.quick else "runs/reproduce")).resolve()
    chosen = [r for r in rows() if r.paper in args.papers and (r.quick or not args.quick)
              and any(fnmatch.fnmatch(r.id, pattern) for pattern in args.rows)]
    if not chosen:
        parser.error(f"--rows {' '.join(args.rows)}: no row of papers {' '.join(args.papers)} matches (see --list)")
    if args.list:  # with the wall time of each row's record, where one holds this command
        for row in chosen:
            record = RUNNERS[row.kind](row, args.seeds, args.quick, runs, out / "rows", False, False)
            took = minutes(record["seconds"]) if record else "not run"
            print(f"{row.id:28} {took:>9}  {command_of(row, args.seeds, args.quick, runs)}")
        return {}
    out.mkdir(parents=True, exist_ok=True)
    records = out / "rows"
    records.mkdir(parents=True, exist_ok=True)
    runs.mkdir(parents=True, exist_ok=True)
    results, written = {}, []
    for paper in sorted(PAPERS):  # reproduce.json lists every paper's recorded rows; tables only for --papers
        done, missing = [], []
        for row in (r for r in rows() if r.paper == paper and (r.quick or not args.quick)):
            execute = row in chosen and not args.tables_only
            record = RUNNERS[row.kind](row, args.seeds, args.quick, runs, records, args.fresh and execute,
                                       execute)
            if record is None:  # a row not chosen this time and not run before
                missing.append(row)
                continue
            results[row.id] = {"paper": paper, "group": row.group, "method": row.method,
                               "paper_value": row.paper_value, "seconds": record["seconds"],
                               **({} if row.kind == "grid" else {"success": success_of(row, record)})}
            done.append((row, record))
            if execute:
                print(f"[{row.id}] done in {minutes(record['seconds'])}", flush=True)
        if paper in args.papers:
            written.append(write_paper(paper, done, missing, args, runs, out))
    summary = {"quick": args.quick, "seeds": args.seeds, "date": datetime.date.today().isoformat(), "rows": results}
    (out / "reproduce.json").write_text(json.dumps(summary, indent=1))
    for path in written:
        print(f"wrote {path}")
    return summary


if __name__ == "__main__":
    main()
