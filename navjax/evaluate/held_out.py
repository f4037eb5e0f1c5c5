"""Held-out evaluation of a policy or a classical baseline: `evaluate` and `evaluate_policy`.

`evaluate(env, controller, episodes, seed)` plays `episodes` worlds from the evaluation key stream
(disjoint from training's) in parallel and returns an `Evaluation`: `summary` (the metrics of
`navjax.evaluate.metrics.summarize`, with the time per action of `navjax.evaluate.timing`), the
per-episode `Episodes` records and, with fixed `targets`, a per-target table (paper 001, Table 3).
The controller is a `navjax.policies.Policy` (a `PolicyBundle`, what every learner's
`policy(state)` returns and `load_policy(run_dir).bundle` restores, or a plain deterministic
`act(obs (N, O)) -> actions (N, 2)`) or a host controller (`navjax.evaluate.baselines`: A* / RRT*
with a path follower). The metrics are listed in `navjax.evaluate`'s docstring.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import numpy as np

from navjax.env import NavEnv
from navjax.evaluate.episodes import Episodes, HostController, batches, reset_worlds, rollout, rollout_host
from navjax.evaluate.metrics import optimal_lengths, per_target_table, summarize
from navjax.evaluate.timing import time_policy
from navjax.policies import Policy
from navjax.world.layout import eval_keys, validation_keys


@dataclasses.dataclass
class Evaluation:
    """What `evaluate` found: the summary, the per-episode records and the per-target table."""

    name: str
    summary: dict
    episodes: Episodes
    per_target: list[dict] | None = None

    def to_json(self) -> dict:
        out = {"name": self.name, **self.summary}
        if self.per_target is not None:
            out["per_target"] = self.per_target
        return out


def _is_host(controller) -> bool:
    return hasattr(controller, "reset") and hasattr(controller, "act") and not callable(controller)


def evaluate(env: NavEnv, controller: Policy | HostController, episodes: int = 1000, seed: int = 0, *,
             targets: Sequence | None = None, per_target: int = 25, spl: bool = True, timing: bool = True, record: bool = True,
             name: str | None = None, validation: bool = False, batch: int | None = None) -> Evaluation:
    """Run `controller` on held-out worlds and aggregate; see the module docstring.

    With `targets` ((T, 2) goal points) every target gets `per_target` episodes (worlds still drawn
    from the evaluation stream, the goal fixed) and `episodes` is ignored. With `batch`, a JAX
    policy plays at most `batch` worlds at once (`episodes.rollout`), so that evaluations of any
    size share one compiled program."""
    goals = None
    if targets is not None:
        targets = np.asarray(targets, np.float32).reshape(-1, 2)
        goals = np.repeat(targets, per_target, axis=0)
        episodes = len(goals)
    if episodes < 1:
        raise ValueError(f"episodes={episodes}; must be >= 1")
    keys = validation_keys(episodes, seed) if validation else eval_keys(episodes, seed)
    if _is_host(controller):
        records = rollout_host(env, controller, keys, goals, record=record)
        name = name or getattr(controller, "name", "controller")
    else:
        records = rollout(env, controller, keys, goals, record=record, batch=batch)
        name = name or getattr(controller, "algorithm", "policy")
    summary = summarize(records.outcome, records.episode_return, records.path_length, records.travel_time,
                        records.min_clearance, min_obstacle_distance=records.min_obstacle_distance,
                        optimal_length=optimal_lengths(env, records) if spl else None)
    if _is_host(controller):
        t = records.timing
        summary["ats_ms"] = 1e3 * (t["plan_seconds"] + t["act_seconds"]) / max(t["active_steps"], 1)
        summary["plan_ms_per_episode"] = 1e3 * t["plan_seconds"] / episodes
        summary.update({k: v for k, v in records.info.items() if k == "plan_failures"})
    elif timing:
        timed = min(episodes, 4096)  # the first `timed` worlds' observations, reset `batch` at a time
        obs = np.concatenate([np.asarray(reset_worlds(env, keys[rows], None if goals is None else goals[rows]).obs)[:count]
                              for rows, count in batches(timed, batch)])
        summary.update(time_policy(controller, obs))
        summary["ats_ms"] = summary["policy_latency_ms"]
    summary["rollout_seconds"] = round(records.timing.get("rollout_seconds", records.timing.get("plan_seconds", 0.0)
                                             + records.timing.get("act_seconds", 0.0)), 3)
    return Evaluation(name=name, summary=summary, episodes=records,
                      per_target=per_target_table(records, targets) if targets is not None else None)


def evaluate_policy(env: NavEnv, policy: Policy, episodes: int = 1000, seed: int = 0, **options) -> dict[str, Any]:
    """The summary of `evaluate` for a `Policy` (a bundle or a plain `act(obs (N, O)) -> actions (N, A)`)."""
    return evaluate(env, policy, episodes, seed, record=False, **options).summary
