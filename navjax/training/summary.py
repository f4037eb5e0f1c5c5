"""The held-out result of K seeds: each seed's summary and their mean with a 95 % interval."""

from __future__ import annotations

import math

import numpy as np

MEAN_FIELDS = ("success_rate", "collision_rate", "collision_wall_rate", "collision_obstacle_rate", "timeout_rate",
               "tumble_rate", "path_length_success", "travel_time_success", "mean_return", "spl")


def mean_interval(values: list[float], confidence: float = 0.95) -> tuple[float, float, float]:
    """(mean, low, high): Student-t interval of the mean across seeds (NaN bounds for one seed)."""
    from scipy import stats

    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], np.float64)
    if len(x) == 0:
        return float("nan"), float("nan"), float("nan")
    mean = float(x.mean())
    if len(x) < 2:
        return mean, float("nan"), float("nan")
    half = float(stats.t.ppf(0.5 + confidence / 2, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))
    return mean, mean - half, mean + half


def combine_seeds(summaries: list[dict]) -> dict:
    """`{'seeds': [...], 'per_seed': summaries, 'mean': {...}}` plus the mean success at top level."""
    mean = {}
    for field in MEAN_FIELDS:
        if all(field in s for s in summaries):
            value, low, high = mean_interval([s[field] for s in summaries])
            if (field.endswith("_rate") or field == "spl") and math.isfinite(low):  # a proportion stays in [0, 1]
                low, high = max(0.0, low), min(1.0, high)
            mean[field] = value
            mean[f"{field}_ci95"] = [low, high]
    return {"seeds": [s["seed"] for s in summaries], "episodes": summaries[0]["episodes"],
            "success_rate": mean["success_rate"], "success_rate_ci95": mean["success_rate_ci95"],
            "mean": mean, "per_seed": summaries}


def format_seeds(combined: dict) -> str:
    lines = [f"held-out evaluation over {combined['episodes']} episodes per seed"]
    for s in combined["per_seed"]:
        low, high = s["success_ci95"]
        lines.append(f"  seed {s['seed']:<4} success {s['success_rate']:.3f} ({low:.3f}-{high:.3f})  "
                     f"collision {s['collision_rate']:.3f}  timeout {s['timeout_rate']:.3f}")
    low, high = combined["success_rate_ci95"]
    lines.append(f"  mean of {len(combined['per_seed'])} seeds: success {combined['success_rate']:.3f} "
                 f"(95% CI of the mean {low:.3f}-{high:.3f})")
    return "\n".join(lines)
