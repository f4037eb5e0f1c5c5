"""Pure-pursuit path following for a differential-drive (unicycle) robot."""

from __future__ import annotations

import math

import numpy as np


class PathFollower:
    """Follow a polyline with pure pursuit.

    Each :meth:`command` call:

    1. updates the progress along the path (arc length of the closest point,
       searched only a little ahead of the previous progress, never backwards,
       so self-crossing or U-shaped paths are followed in order);
    2. takes the lookahead point ``lookahead`` metres further along the path
       (clamped to the end);
    3. with heading error ``alpha`` to that point and distance ``L_d`` to it,
       turns at the pure-pursuit rate for nominal speed,
       ``omega = 2 v_max sin(alpha) / L_d`` (``alpha`` saturated at +-pi/2 so
       a point behind the robot still gives a full turn), clipped to
       ``[-omega_max, omega_max]``;
    4. drives at ``v = v_max * max(cos(alpha), 0)`` (so it slows and turns
       nearly in place for large heading errors), also scaled down to no less
       than 25 % near the end of the path.

    Once within ``goal_tolerance`` of the final point it outputs ``(0, 0)``
    and :attr:`done` becomes True.
    """

    def __init__(self, path, lookahead: float = 0.3, v_max: float = 0.22,
                 omega_max: float = 2.0, goal_tolerance: float = 0.05):
        path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
        if len(path) == 0:
            raise ValueError("empty path")
        if len(path) == 1:
            path = np.vstack([path, path])
        self.path = path
        self.lookahead = float(lookahead)
        self.v_max = float(v_max)
        self.omega_max = float(omega_max)
        self.goal_tolerance = float(goal_tolerance)
        seg = np.diff(path, axis=0)
        self._seg = seg
        self._seg_len = np.linalg.norm(seg, axis=1)
        self._cum = np.concatenate([[0.0], np.cumsum(self._seg_len)])
        self.progress = 0.0
        self.done = False

    @property
    def length(self) -> float:
        return float(self._cum[-1])

    def point_at(self, s: float) -> np.ndarray:
        """Point at arc length ``s`` along the path (clamped to its ends)."""
        s = min(max(s, 0.0), self.length)
        i = int(np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, len(self._seg) - 1))
        if self._seg_len[i] == 0.0:
            return self.path[i].copy()
        return self.path[i] + self._seg[i] * ((s - self._cum[i]) / self._seg_len[i])

    def remaining(self) -> np.ndarray:
        """The part of the path still ahead, (M, 2): from the current progress point to the end."""
        ahead = self.path[1:][self._cum[1:] > self.progress]
        return np.vstack([self.point_at(self.progress), ahead])

    def _update_progress(self, p: np.ndarray) -> None:
        # Closest point on segments that start within one lookahead ahead.
        window = self._cum[:-1] <= self.progress + self.lookahead
        window &= self._cum[1:] >= self.progress
        idx = np.flatnonzero(window)
        seg, seg_len = self._seg[idx], self._seg_len[idx]
        rel = p - self.path[idx]
        t = np.where(seg_len > 0, (rel * seg).sum(axis=1) / np.maximum(seg_len, 1e-12) ** 2, 0.0)
        t = np.clip(t, 0.0, 1.0)
        d = np.linalg.norm(rel - t[:, None] * seg, axis=1)
        k = int(np.argmin(d))
        self.progress = max(self.progress, float(self._cum[idx[k]] + t[k] * seg_len[k]))

    def command(self, x: float, y: float, yaw: float) -> tuple[float, float]:
        """Return ``(v, omega)`` for the robot pose ``(x, y, yaw)``."""
        p = np.array([x, y], dtype=np.float64)
        to_end = float(np.linalg.norm(self.path[-1] - p))
        if self.done or to_end <= self.goal_tolerance:
            self.done = True
            return 0.0, 0.0
        self._update_progress(p)
        target = self.point_at(self.progress + self.lookahead)
        dx, dy = target - p
        dist = math.hypot(dx, dy)
        if dist < 1e-9:  # on the lookahead point but not yet at the goal
            target, dist = self.path[-1], to_end
            dx, dy = target - p
        alpha = math.atan2(dy, dx) - yaw
        alpha = math.atan2(math.sin(alpha), math.cos(alpha))
        sat = max(-math.pi / 2, min(math.pi / 2, alpha))
        omega = 2.0 * self.v_max * math.sin(sat) / max(dist, 1e-6)
        omega = max(-self.omega_max, min(self.omega_max, omega))
        v = self.v_max * max(math.cos(alpha), 0.0)
        v *= min(1.0, max(0.25, to_end / self.lookahead))
        return v, omega
