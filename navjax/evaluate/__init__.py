"""Held-out evaluation of a policy: the metrics robotics papers report.

`evaluate_policy(env, act, episodes, seed)` plays `episodes` worlds from the evaluation key stream
(disjoint from training's) in parallel with a deterministic policy and returns `summarize`'s
dictionary: success rate with a 95 % Wilson interval, collision rate split into wall and
obstacle, timeout and tumble rates, path length and travel time of successful episodes, return,
minimum obstacle clearance.
"""

from __future__ import annotations

import math
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from navjax.controllers import run_episodes
from navjax.env import NavEnv, Outcome
from navjax.world.layout import eval_keys


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarize(outcome: np.ndarray, episode_return: np.ndarray, path_length: np.ndarray,
              travel_time: np.ndarray, min_clearance: np.ndarray) -> dict[str, float]:
    """Aggregate per-episode records (numpy arrays, one entry per episode)."""
    outcome = np.asarray(outcome)
    n = len(outcome)
    success = outcome == Outcome.SUCCESS
    rate = lambda o: float(np.mean(outcome == o)) if n else float("nan")  # noqa: E731
    low, high = wilson_interval(int(success.sum()), n)
    mean_if = lambda x, mask: float(np.mean(x[mask])) if mask.any() else float("nan")  # noqa: E731
    return {
        "episodes": n,
        "success_rate": float(success.mean()) if n else float("nan"),
        "success_ci95": [low, high],
        "collision_rate": rate(Outcome.COLLISION_WALL) + rate(Outcome.COLLISION_OBSTACLE),
        "collision_wall_rate": rate(Outcome.COLLISION_WALL),
        "collision_obstacle_rate": rate(Outcome.COLLISION_OBSTACLE),
        "timeout_rate": rate(Outcome.TIMEOUT),
        "tumble_rate": rate(Outcome.TUMBLE),
        "path_length_success": mean_if(np.asarray(path_length), success),
        "travel_time_success": mean_if(np.asarray(travel_time), success),
        "mean_return": float(np.mean(episode_return)) if n else float("nan"),
        "mean_min_clearance": float(np.mean(min_clearance)) if n else float("nan"),
    }


def evaluate_policy(env: NavEnv, act: Callable[[jax.Array], jax.Array], episodes: int = 1000,
                    seed: int = 0) -> dict[str, float]:
    """Run the deterministic batched policy `act(obs (N, O)) -> actions (N, A)` on held-out worlds."""
    final = run_episodes(env, _Deterministic(act), eval_keys(episodes, seed), seed)
    nav = final.pipeline_state
    steps = np.asarray(nav.steps)
    return summarize(np.asarray(final.info["outcome"]), np.asarray(nav.episode_return), np.asarray(nav.path_length),
                     steps * env.config.control_dt, np.asarray(nav.min_clearance))


class _Deterministic:
    def __init__(self, act):
        self.act = act

    def __call__(self, obs, key):
        return self.act(obs)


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
    return "\n".join(lines)
