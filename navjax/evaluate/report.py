"""Text reports of an evaluation: the summary and paper 001's per-target table."""

from __future__ import annotations

import math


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
    unseen, untouched = (summary.get(k, 0.0) for k in ("collision_unseen_by_geometric_rate",
                                                        "geometric_touch_without_collision_rate"))
    if unseen or untouched:  # `contact` dynamics: MJX's collisions against the geometric test
        lines.append(f"  collisions the geometric test did not see {unseen:.3f}, "
                     f"geometric touches that were no collision {untouched:.3f}")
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
