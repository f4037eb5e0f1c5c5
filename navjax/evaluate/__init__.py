"""Held-out evaluation of a policy or a classical baseline: the metrics robotics papers report.

`evaluate(env, controller, episodes, seed)` plays `episodes` worlds from the evaluation key stream
(disjoint from training's) in parallel and returns an `Evaluation`: `summary` (see `summarize`),
the per-episode `Episodes` records and, with fixed `targets`, a per-target table (paper 001,
Table 3). The controller is either a deterministic JAX policy `act(obs (N, O)) -> actions (N, 2)`
(e.g. `navjax.inference.load_policy(run_dir)`) or a host controller (`navjax.evaluate.baselines`:
A* / RRT* with a path follower). `evaluate_policy(...)` returns just the summary; `evaluate_run`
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
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import jax
import numpy as np

from navjax.env import NavEnv, Outcome
from navjax.evaluate.episodes import Episodes, outcome_rates, rollout, rollout_host, run_episodes, worlds_of
from navjax.world.layout import eval_keys, validation_keys

__all__ = ["Episodes", "Evaluation", "evaluate", "evaluate_policy", "evaluate_run", "format_per_target",
           "format_summary", "optimal_lengths", "outcome_rates", "per_target_table", "run_episodes", "spl_terms",
           "summarize", "time_policy", "wilson_interval"]


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def spl_terms(success: np.ndarray, optimal: np.ndarray, driven: np.ndarray) -> np.ndarray:
    """Per-episode SPL term success * L_opt / max(L_opt, L_driven); NaN where L_opt is not finite
    (no path on the inflated grid), which `summarize` leaves out of the mean."""
    success = np.asarray(success, bool)
    optimal = np.asarray(optimal, np.float64)
    driven = np.asarray(driven, np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(success, optimal / np.maximum(optimal, driven), 0.0)
    return np.where(np.isfinite(optimal), ratio, np.nan)


def _mean(x: np.ndarray, mask: np.ndarray | None = None) -> float:
    x = np.asarray(x, np.float64)
    if mask is not None:
        x = x[np.asarray(mask, bool)]
    x = x[np.isfinite(x)]
    return float(np.mean(x)) if len(x) else float("nan")


def summarize(outcome: np.ndarray, episode_return: np.ndarray, path_length: np.ndarray,
              travel_time: np.ndarray, min_clearance: np.ndarray, *, optimal_length: np.ndarray | None = None,
              min_obstacle_distance: np.ndarray | None = None) -> dict[str, Any]:
    """Aggregate per-episode records (numpy arrays, one entry per episode)."""
    outcome = np.asarray(outcome)
    n = len(outcome)
    success = outcome == Outcome.SUCCESS
    rate = lambda o: float(np.mean(outcome == o)) if n else float("nan")  # noqa: E731
    low, high = wilson_interval(int(success.sum()), n)
    summary = {
        "episodes": n,
        "success_rate": float(success.mean()) if n else float("nan"),
        "success_ci95": [low, high],
        "collision_rate": rate(Outcome.COLLISION_WALL) + rate(Outcome.COLLISION_OBSTACLE),
        "collision_wall_rate": rate(Outcome.COLLISION_WALL),
        "collision_obstacle_rate": rate(Outcome.COLLISION_OBSTACLE),
        "timeout_rate": rate(Outcome.TIMEOUT),
        "tumble_rate": rate(Outcome.TUMBLE),
        "path_length_success": _mean(path_length, success),
        "travel_time_success": _mean(travel_time, success),
        "mean_return": float(np.mean(episode_return)) if n else float("nan"),
        "mean_min_clearance": float(np.mean(min_clearance)) if n else float("nan"),
    }
    if min_obstacle_distance is not None:
        summary["mean_min_obstacle_distance"] = _mean(min_obstacle_distance)
    if optimal_length is not None:
        terms = spl_terms(success, optimal_length, path_length)
        summary["spl"] = _mean(terms)
        summary["spl_episodes"] = int(np.isfinite(terms).sum())
        summary["optimal_path_length"] = _mean(optimal_length)
    return summary


def optimal_lengths(env: NavEnv, episodes: Episodes, resolution: float | None = None) -> np.ndarray:
    """A*-optimal start-to-goal length (m) of each episode's true map (inf where none exists).

    The grid is 0.05 m in the 4 x 4 m arenas and at most 100 x 100 cells in larger worlds."""
    from navjax.planners import optimal_path_length

    half = env.config.world.half_extent
    resolution = resolution or max(0.05, 2 * half / 100)
    return np.array([optimal_path_length(w.half_extent, w.kind, w.pos, w.yaw, w.size, w.start, w.goal,
                                         robot_radius=w.robot_radius, resolution=resolution)
                     for w in worlds_of(env, episodes)])


def time_policy(act: Callable[[Any], Any], obs: np.ndarray, repeats: int = 20,
                single_repeats: int = 300) -> dict[str, float]:
    """Median wall time (ms) of one batched call over all rows of `obs` and of one observation.

    `act` takes a batch; a `navjax.inference.Policy` is timed through its public call (shape
    check included); any other callable is jitted first."""
    from navjax.inference import Policy

    fn = act if isinstance(act, Policy) else jax.jit(act)
    obs = np.asarray(obs, np.float32)
    single = obs[:1] if not isinstance(act, Policy) else obs[0]

    def median_ms(x, n):
        jax.block_until_ready(fn(x))
        times = []
        for _ in range(n):
            tick = time.perf_counter()
            jax.block_until_ready(fn(x))
            times.append(time.perf_counter() - tick)
        return 1e3 * float(np.median(times))

    return {"policy_step_ms": median_ms(obs, repeats), "policy_step_batch": int(len(obs)),
            "policy_latency_ms": median_ms(single, single_repeats)}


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


def per_target_table(episodes: Episodes, targets: np.ndarray) -> list[dict]:
    """Outcome counts per fixed target (paper 001, Table 3), with path length and travel time."""
    rows = []
    for target in np.asarray(targets, np.float32).reshape(-1, 2):
        mask = np.all(np.isclose(episodes.goal, target, atol=1e-5), axis=1)
        outcome = episodes.outcome[mask]
        success = outcome == Outcome.SUCCESS
        count = lambda o: int(np.sum(outcome == o))  # noqa: E731
        rows.append({
            "target": [round(float(target[0]), 4), round(float(target[1]), 4)], "episodes": int(mask.sum()),
            "success": int(success.sum()), "collision_obstacle": count(Outcome.COLLISION_OBSTACLE),
            "collision_wall": count(Outcome.COLLISION_WALL), "timeout": count(Outcome.TIMEOUT),
            "tumble": count(Outcome.TUMBLE), "success_rate": float(success.mean()) if len(outcome) else float("nan"),
            "path_length_success": _mean(episodes.path_length[mask], success),
            "travel_time_success": _mean(episodes.travel_time[mask], success),
        })
    return rows


def _is_host(controller) -> bool:
    return hasattr(controller, "reset") and hasattr(controller, "act") and not callable(controller)


class _Deterministic:
    """A batched deterministic `act(obs)` as the runner's `policy(obs, key)` (jit static: by identity)."""

    def __init__(self, act):
        from navjax.inference import Policy

        self.act = act.batched if isinstance(act, Policy) else act

    def __call__(self, obs, key):
        return self.act(obs)

    def __hash__(self):  # the same policy evaluated again reuses the compiled rollout
        return hash(self.act)

    def __eq__(self, other):
        return isinstance(other, _Deterministic) and self.act == other.act


def evaluate(env: NavEnv, controller, episodes: int = 1000, seed: int = 0, *, targets: Sequence | None = None,
             per_target: int = 25, spl: bool = True, timing: bool = True, record: bool = True,
             name: str | None = None, validation: bool = False) -> Evaluation:
    """Run `controller` on held-out worlds and aggregate; see the module docstring.

    With `targets` ((T, 2) goal points) every target gets `per_target` episodes (worlds still drawn
    from the evaluation stream, the goal fixed) and `episodes` is ignored."""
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
        records = rollout(env, _Deterministic(controller), keys, seed, goals, record=record)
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
        from navjax.evaluate.episodes import reset_worlds

        obs = np.asarray(reset_worlds(env, keys[: min(episodes, 4096)], None if goals is None else goals[:4096]).obs)
        summary.update(time_policy(controller, obs))
        summary["ats_ms"] = summary["policy_latency_ms"]
    summary["rollout_seconds"] = round(records.timing.get("rollout_seconds", records.timing.get("plan_seconds", 0.0)
                                             + records.timing.get("act_seconds", 0.0)), 3)
    return Evaluation(name=name, summary=summary, episodes=records,
                      per_target=per_target_table(records, targets) if targets is not None else None)


def evaluate_policy(env: NavEnv, act: Callable[[jax.Array], jax.Array], episodes: int = 1000,
                    seed: int = 0, **options) -> dict[str, Any]:
    """The summary of `evaluate` for a deterministic batched policy `act(obs (N, O)) -> actions (N, A)`."""
    return evaluate(env, act, episodes, seed, record=False, **options).summary


# -- run directories ------------------------------------------------------------------------------


def env_for_run(meta: dict, scenario: str | None = None) -> NavEnv:
    """The env a checkpoint was trained on (its meta's `env` spec), optionally on another scenario."""
    from navjax.env import make_env

    spec = dict(meta.get("env") or {})
    name = scenario or spec.get("scenario")
    if name is None:
        raise ValueError("the checkpoint does not name its scenario; pass --scenario")
    overrides = {k: spec[k] for k in ("dynamics", "observation") if spec.get(k)}
    env = make_env(name, **overrides)
    if env.observation_size != meta["observation_size"]:
        raise ValueError(f"scenario {name!r} gives {env.observation_size} observations; "
                         f"the policy takes {meta['observation_size']}")
    return env


def evaluate_run(run_dir: str | Path, scenario: str | None = None, episodes: int = 1000, seed: int = 0, *,
                 targets: Sequence | None = None, per_target: int = 25, json_path: str | Path | None = None,
                 plot_path: str | Path | None = None, plot_episodes: int = 6, spl: bool = True) -> Evaluation:
    """Evaluate a run directory's (or checkpoint folder's) latest policy; optionally write the
    summary as JSON and a trajectory plot as PNG."""
    from navjax.inference import load_policy

    policy = load_policy(run_dir)
    env = env_for_run(policy.meta, scenario)
    result = evaluate(env, policy, episodes, seed, targets=targets, per_target=per_target, spl=spl,
                      record=plot_path is not None, name=policy.algorithm)
    result.summary = {"run_dir": str(run_dir), "checkpoint_step": policy.step, "scenario": scenario or
                      policy.meta.get("env", {}).get("scenario"), "seed": seed, **result.summary}
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(result.to_json(), indent=2))
    if plot_path:
        from navjax.evaluate.plots import plot_trajectories

        plot_trajectories({result.name: result.episodes}, env.config, plot_path, episodes=plot_episodes,
                          title=f"{result.name} on {result.summary['scenario']} (held-out worlds)")
    return result


# -- text -----------------------------------------------------------------------------------------


def format_summary(summary: dict) -> str:
    low, high = summary["success_ci95"]
    lines = [
        f"held-out evaluation over {summary['episodes']} episodes",
        f"  success   {summary['success_rate']:.3f}  (95% CI {low:.3f}-{high:.3f})",
        f"  collision {summary['collision_rate']:.3f}  (wall {summary['collision_wall_rate']:.3f}, "
        f"obstacle {summary['collision_obstacle_rate']:.3f})",
        f"  timeout   {summary['timeout_rate']:.3f}   tumble {summary['tumble_rate']:.3f}",
        f"  path length (successes) {summary['path_length_success']:.2f} m, "
        f"travel time {summary['travel_time_success']:.1f} s, return {summary['mean_return']:.2f}, "
        f"min clearance {summary['mean_min_clearance']:.3f} m",
    ]
    extra = []
    if "spl" in summary:
        extra.append(f"SPL {summary['spl']:.3f} (A*-optimal length {summary['optimal_path_length']:.2f} m)")
    if "mean_min_obstacle_distance" in summary and math.isfinite(summary["mean_min_obstacle_distance"]):
        extra.append(f"min obstacle distance {summary['mean_min_obstacle_distance']:.3f} m")
    if extra:
        lines.append("  " + ", ".join(extra))
    if "policy_latency_ms" in summary:
        lines.append(f"  policy step {summary['policy_step_ms']:.3f} ms for {summary['policy_step_batch']} worlds, "
                     f"{1e3 * summary['policy_latency_ms']:.1f} us for one observation")
    elif "ats_ms" in summary:
        lines.append(f"  controller time {summary['ats_ms']:.3f} ms per robot-step")
    return "\n".join(lines)


def format_per_target(rows: list[dict], name: str = "") -> str:
    """Paper 001 Table 3's layout: outcome counts per target, plus path length and travel time."""
    head = (f"{'#':>3} {'algorithm':<10} {'target':<14} {'success':>7} {'coll. obj':>9} {'coll. wall':>10} "
            f"{'timeout':>7} {'path (m)':>8} {'time (s)':>8}")
    lines = [head, "-" * len(head)]
    for i, r in enumerate(rows, 1):
        target = f"[{r['target'][0]:g}, {r['target'][1]:g}]"
        lines.append(f"{i:>3} {name if i == 1 else '':<10} {target:<14} {r['success']:>4}/{r['episodes']:<2} "
                     f"{r['collision_obstacle']:>9} {r['collision_wall']:>10} {r['timeout']:>7} "
                     f"{r['path_length_success']:>8.2f} {r['travel_time_success']:>8.1f}")
    return "\n".join(lines)
