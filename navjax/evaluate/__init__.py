"""Held-out evaluation of a policy or a classical baseline: the metrics robotics papers report.

`evaluate(env, controller, episodes, seed)` plays `episodes` worlds from the evaluation key stream
(disjoint from training's) in parallel and returns an `Evaluation`: `summary` (see `summarize`),
the per-episode `Episodes` records and, with fixed `targets`, a per-target table (paper 001,
Table 3). The controller is either a `navjax.policies.Policy` (a `PolicyBundle` or a plain
deterministic `act(obs (N, O)) -> actions (N, 2)`, e.g. `navjax.inference.load_policy(run_dir)`)
or a host controller (`navjax.evaluate.baselines`: A* / RRT* with a path follower).
`evaluate_policy(...)` returns just the summary; `evaluate_run`
(and `python -m navjax.evaluate RUN_DIR`) evaluates a run directory's checkpoint.

Metrics (paper 000's SR, APL, ATS, ACR, MOD and paper 001's outcome split):
- success rate with a 95 % Wilson interval; collision rate, split into wall and obstacle;
  timeout and tumble rates;
- path length and travel time of successful episodes (APL, travel time);
- SPL: mean over episodes of success * L_opt / max(L_opt, L_driven), L_opt the A* length on the
  true map inflated by the robot radius (`navjax.planners.optimal_path_length`) from the start to
  the goal point (episodes end within `goal_radius` of it, so a path that follows the optimum
  scores 1);
- mean cumulative reward (ACR); mean over episodes of the smallest gap between the robot's
  collision disc and any obstacle or wall (MOD), and to obstacles alone;
- time per action (ATS): for a JAX policy the median latency of one observation through the
  jitted policy, plus the median time of one batched step over all evaluation worlds; for a host
  controller its planning plus control time per robot-step.

Modules: `held_out` (`evaluate`, `evaluate_policy`, `Evaluation`), `metrics` (`summarize`,
`wilson_interval`, `spl_terms`, `optimal_lengths`, `per_target_table`), `timing` (`time_policy`),
`report` (`format_summary`, `format_per_target`), `run_dirs` (`evaluate_run`, `env_for_run`),
`episodes` (the batched runners and per-episode records), `baselines` (A* / RRT* controllers),
`plots`.
"""

from navjax.evaluate.episodes import Episodes, outcome_rates, run_episodes
from navjax.evaluate.held_out import Evaluation, evaluate, evaluate_policy
from navjax.evaluate.metrics import optimal_lengths, per_target_table, spl_terms, summarize, wilson_interval
from navjax.evaluate.report import format_per_target, format_summary
from navjax.evaluate.run_dirs import env_for_run, evaluate_run
from navjax.evaluate.timing import time_policy

__all__ = ["Episodes", "Evaluation", "env_for_run", "evaluate", "evaluate_policy", "evaluate_run", "format_per_target",
           "format_summary", "optimal_lengths", "outcome_rates", "per_target_table", "run_episodes", "spl_terms",
           "summarize", "time_policy", "wilson_interval"]
