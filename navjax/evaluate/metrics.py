"""The metrics of a held-out evaluation, from per-episode records (numpy arrays).

`summarize` aggregates one record per episode: success rate with a 95 % Wilson interval
(`wilson_interval`), collision (wall / obstacle), timeout and tumble rates, path length and travel
time of successes, SPL (`spl_terms`, with the A*-optimal lengths of `optimal_lengths`), mean return
and clearances. `per_target_table` counts outcomes per fixed goal (paper 001, Table 3).
"""

from __future__ import annotations

import hashlib
import math
from typing import Any

import numpy as np

from navjax.env import NavEnv, Outcome
from navjax.evaluate.episodes import Episodes, worlds_of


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
    collided = (outcome == Outcome.COLLISION_WALL) | (outcome == Outcome.COLLISION_OBSTACLE)
    min_clearance = np.asarray(min_clearance)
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
        # The two collision tests against each other (they differ only under the `contact` dynamics,
        # whose collisions are MJX's contacts): episodes that ended in a collision while the
        # geometric test never saw the footprint touch anything, and episodes in which it did but
        # that did not end in a collision.
        "collision_unseen_by_geometric_rate": float(np.mean(collided & (min_clearance > 0))) if n else float("nan"),
        "geometric_touch_without_collision_rate": float(np.mean(~collided & (min_clearance <= 0))) if n else float("nan"),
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
    worlds = worlds_of(env, episodes)
    # The same worlds come back when one policy is scored on several dynamics (the main job's
    # `kinematic` and `wheels` evaluations): their A* runs once. Poses are compared to 10 um (two
    # compiled programs may round a start differently in the last float32 bit; the grid is 5 cm).
    digest = hashlib.sha1(np.asarray([half, resolution], np.float64).tobytes())
    if worlds:  # the map's shapes and the robot's radius are the same in every world
        w = worlds[0]
        digest.update(np.asarray([w.robot_radius], np.float64).tobytes() + np.asarray(w.kind).tobytes()
                      + np.asarray(w.size, np.float64).tobytes())
    for array in (episodes.obstacle_pos, episodes.obstacle_yaw, episodes.start, episodes.goal):
        digest.update(np.round(np.asarray(array, np.float64), 5).tobytes())
    key = digest.hexdigest()
    if key not in _OPTIMAL_LENGTHS:
        if len(_OPTIMAL_LENGTHS) >= 16:
            _OPTIMAL_LENGTHS.pop(next(iter(_OPTIMAL_LENGTHS)))
        _OPTIMAL_LENGTHS[key] = np.array([optimal_path_length(w.half_extent, w.kind, w.pos, w.yaw, w.size, w.start,
                                                              w.goal, robot_radius=w.robot_radius,
                                                              resolution=resolution) for w in worlds])
    return _OPTIMAL_LENGTHS[key].copy()


_OPTIMAL_LENGTHS: dict[str, np.ndarray] = {}
"""`optimal_lengths` of the last few sets of worlds, by a digest of everything A* reads."""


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
