"""Common result type returned by the planners."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class PlanResult:
    """Outcome of a planning query.

    ``path`` is an (N, 2) world-frame polyline from start to goal (first and
    last points exactly the requested start/goal) when ``success``; an empty
    (0, 2) array and ``length = inf`` otherwise. ``info`` holds
    planner-specific diagnostics (expansions, iterations, snapping, ...).
    """

    success: bool
    path: np.ndarray
    length: float
    info: dict = field(default_factory=dict)

    @staticmethod
    def failure(**info) -> "PlanResult":
        return PlanResult(False, np.zeros((0, 2)), float("inf"), dict(info))


def polyline_length(path: np.ndarray) -> float:
    """Total Euclidean length of an (N, 2) polyline."""
    path = np.asarray(path, dtype=np.float64)
    if len(path) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def dedupe(path: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Drop consecutive (near-)duplicate points, keeping the exact endpoints."""
    path = np.asarray(path, dtype=np.float64)
    if len(path) < 2:
        return path
    out = [path[0]]
    for p in path[1:-1]:
        if np.linalg.norm(p - out[-1]) > tol:
            out.append(p)
    if len(out) > 1 and np.linalg.norm(path[-1] - out[-1]) <= tol:
        out[-1] = path[-1]
    else:
        out.append(path[-1])
    return np.array(out)
