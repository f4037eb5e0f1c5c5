"""A* on an :class:`OccupancyGrid`, with optional line-of-sight smoothing.

Moves are 8-connected with costs 1 (straight) and sqrt(2) (diagonal) in cell
units; a diagonal move is allowed only if both orthogonally adjacent cells are
free (no corner cutting). The heuristic is the octile distance, which is
admissible and consistent for this move set, so the grid path is optimal.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from .grid import OccupancyGrid, occupancy_grid
from .result import PlanResult, dedupe, polyline_length

SQRT2 = math.sqrt(2.0)


def _snap_to_free(grid: OccupancyGrid, xy) -> tuple[np.ndarray | None, bool]:
    """Cell containing ``xy`` if free, else the free cell whose centre is
    nearest to ``xy``. Returns ``(cell or None, snapped)``."""
    cell = grid.world_to_cell(xy)
    if grid.is_free(cell):
        return cell, False
    free = np.argwhere(~grid.occupied)  # rows of (iy, ix)
    if len(free) == 0:
        return None, True
    cells = free[:, ::-1]
    d2 = ((grid.cell_to_world(cells) - xy) ** 2).sum(axis=1)
    return cells[int(np.argmin(d2))], True


def _search(occupied: np.ndarray, start, goal) -> tuple[list | None, int]:
    """Core A* on a boolean grid. ``start``/``goal`` are (ix, iy).

    Returns the list of (ix, iy) cells from start to goal (or None) and the
    number of expanded nodes. Works on a flat, one-cell-padded copy of the
    grid so neighbour look-ups need no bounds checks.
    """
    ny, nx = occupied.shape
    w = nx + 2
    padded = np.ones((ny + 2, w), dtype=bool)
    padded[1:-1, 1:-1] = occupied
    blocked = padded.ravel().tolist()
    n = len(blocked)

    s = (int(start[1]) + 1) * w + int(start[0]) + 1
    t = (int(goal[1]) + 1) * w + int(goal[0]) + 1
    ty, tx = divmod(t, w)
    # (offset, cost, side_a, side_b): sides must be free for diagonal moves.
    moves = [(1, 1.0, 0, 0), (-1, 1.0, 0, 0), (w, 1.0, 0, 0), (-w, 1.0, 0, 0),
             (w + 1, SQRT2, 1, w), (w - 1, SQRT2, -1, w),
             (-w + 1, SQRT2, 1, -w), (-w - 1, SQRT2, -1, -w)]

    g = [math.inf] * n
    parent = [-1] * n
    closed = bytearray(n)
    g[s] = 0.0
    sy, sx = divmod(s, w)
    dx, dy = abs(sx - tx), abs(sy - ty)
    heap = [(dx + dy + (SQRT2 - 2.0) * min(dx, dy), 0.0, s)]
    expanded = 0
    while heap:
        _, neg_g, u = heapq.heappop(heap)
        if closed[u]:
            continue
        closed[u] = 1
        expanded += 1
        if u == t:
            break
        gu = -neg_g
        for off, cost, side_a, side_b in moves:
            v = u + off
            if blocked[v] or closed[v]:
                continue
            if side_a and (blocked[u + side_a] or blocked[u + side_b]):
                continue
            gv = gu + cost
            if gv < g[v]:
                g[v] = gv
                parent[v] = u
                vy, vx = divmod(v, w)
                dx, dy = abs(vx - tx), abs(vy - ty)
                # Ties on f are broken towards larger g (deeper nodes).
                heapq.heappush(heap, (gv + dx + dy + (SQRT2 - 2.0) * min(dx, dy), -gv, v))
    if not closed[t]:
        return None, expanded
    cells = []
    u = t
    while u != -1:
        uy, ux = divmod(u, w)
        cells.append((ux - 1, uy - 1))
        u = parent[u]
    return cells[::-1], expanded


def segment_cells(grid: OccupancyGrid, p0, p1) -> np.ndarray:
    """All cells (M, 2) of ``(ix, iy)`` touched by the segment ``p0 -> p1``.

    Exact supercover: cells whose interior the segment crosses, plus all four
    cells around any grid corner it passes exactly through (consistent with
    the no-corner-cutting rule of the 8-connected search).
    """
    a = (np.asarray(p0, dtype=np.float64) - grid.origin) / grid.resolution
    b = (np.asarray(p1, dtype=np.float64) - grid.origin) / grid.resolution
    d = b - a
    crossings = []
    for k in range(2):
        if d[k] != 0.0:
            lo, hi = sorted((a[k], b[k]))
            lines = np.arange(np.floor(lo) + 1.0, np.ceil(hi))
            crossings.append((lines - a[k]) / d[k])
        else:
            crossings.append(np.zeros(0))
    ts = np.unique(np.concatenate([[0.0, 1.0], *crossings]))
    mids = 0.5 * (ts[:-1] + ts[1:]) if len(ts) > 1 else np.array([0.0])
    cells = [np.floor(a + mids[:, None] * d)]
    tx, ty = crossings
    if len(tx) and len(ty):
        hit = np.abs(tx[:, None] - ty[None, :]) < 1e-9
        if hit.any():
            corners = np.round(a + tx[hit.any(axis=1)][:, None] * d)
            for ox, oy in ((0, 0), (-1, 0), (0, -1), (-1, -1)):
                cells.append(corners + (ox, oy))
    return np.concatenate(cells).astype(np.int64)


def line_of_sight(grid: OccupancyGrid, p0, p1) -> bool:
    """True iff every cell touched by segment ``p0 -> p1`` is free."""
    return bool(grid.is_free(segment_cells(grid, p0, p1)).all())


def prune_path(grid: OccupancyGrid, path: np.ndarray) -> np.ndarray:
    """Greedy line-of-sight shortcutting of a polyline on ``grid``.

    From each kept point, jump to a far later point with a free straight
    segment to it (searched by galloping: try offsets 1, 2, 4, ... while
    visible, then halve the stride back down to 1), so long paths need only
    O(log N) visibility tests per kept point. Every accepted segment is
    checked; endpoints are kept; the result is never longer than the input.
    """
    path = np.asarray(path, dtype=np.float64)
    n = len(path)
    if n <= 2:
        return path
    out = [path[0]]
    i = 0
    while i < n - 1:
        j, stride = i + 1, 1
        while stride >= 1:
            if j + stride < n and line_of_sight(grid, path[i], path[j + stride]):
                j += stride
                stride *= 2
            else:
                stride //= 2
        out.append(path[j])
        i = j
    return np.array(out)


def astar(grid: OccupancyGrid, start_xy, goal_xy, smooth: bool = False) -> PlanResult:
    """Shortest 8-connected grid path from ``start_xy`` to ``goal_xy``.

    The returned path is ``[start_xy, cell centres..., goal_xy]`` (consecutive
    duplicates removed); ``length`` is its Euclidean length in metres and
    ``info['grid_cost']`` the optimal grid cost between the start and goal
    cells, in metres.

    If the start or goal lies in an occupied (or out-of-grid) cell it is
    snapped to the free cell with the nearest centre (``info['start_snapped']``
    / ``info['goal_snapped']``); the first/last segment then crosses occupied
    cells. If there is no free cell or no connecting path, a failed
    :class:`PlanResult` is returned.

    ``smooth=True`` applies :func:`prune_path` (line-of-sight shortcutting on
    the same grid) to the full polyline. Segments then only cross free cells;
    note a free cell only guarantees its *centre* is clear, so on an inflated
    grid the true clearance along a shortcut may dip by up to
    ``resolution / sqrt(2)`` below the inflation radius.
    """
    start_xy = np.asarray(start_xy, dtype=np.float64).reshape(2)
    goal_xy = np.asarray(goal_xy, dtype=np.float64).reshape(2)
    s_cell, s_snap = _snap_to_free(grid, start_xy)
    g_cell, g_snap = _snap_to_free(grid, goal_xy)
    info = {"start_snapped": s_snap, "goal_snapped": g_snap, "expanded": 0}
    if s_cell is None or g_cell is None:
        return PlanResult.failure(**info)
    cells, info["expanded"] = _search(grid.occupied, s_cell, g_cell)
    if cells is None:
        return PlanResult.failure(**info)
    centres = grid.cell_to_world(np.array(cells))
    info["grid_cost"] = polyline_length(centres)
    path = dedupe(np.vstack([start_xy, centres, goal_xy]))
    if smooth:
        path = prune_path(grid, path)
    return PlanResult(True, path, polyline_length(path), info)


def optimal_path_length(half_extent: float, kind, pos, yaw, size, start_xy, goal_xy,
                        robot_radius: float = 0.105, resolution: float = 0.05) -> float:
    """Reference shortest-path length (metres) for SPL.

    A* with smoothing on the grid inflated by ``robot_radius``; ``inf`` when
    the goal is unreachable.
    """
    grid = occupancy_grid(half_extent, kind, pos, yaw, size, resolution, inflate=robot_radius)
    return astar(grid, start_xy, goal_xy, smooth=True).length
