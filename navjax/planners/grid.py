"""Exact 2-D geometry of a navjax world and its occupancy-grid rasterisation.

The world layout (shared with the rest of navjax) is given as plain arrays:

* a square arena whose free interior is ``x, y in [-half_extent, half_extent]``;
* ``K`` obstacles: ``kind`` (K,) int, 0 = box, 1 = vertical capsule (a disc in
  the plane); ``pos`` (K, 2) centre; ``yaw`` (K,) box rotation about z;
  ``size`` (K, 2): box half-extents ``(hx, hy)`` in the box frame, or
  ``size[0]`` = capsule radius (``size[1]`` unused).

Obstacles lying (partly) outside the arena are handled naturally: only what is
inside matters, since everything outside is already wall.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BOX = 0
CAPSULE = 1


def _as_layout(kind, pos, yaw, size):
    kind = np.asarray(kind, dtype=np.int64).reshape(-1)
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    yaw = np.asarray(yaw, dtype=np.float64).reshape(-1)
    size = np.asarray(size, dtype=np.float64).reshape(-1, 2)
    return kind, pos, yaw, size


def obstacle_sdf(points, kind, pos, yaw, size) -> np.ndarray:
    """Exact signed distance from ``points`` (..., 2) to each obstacle.

    Returns an array (..., K): positive outside the obstacle, negative inside.
    Boxes use the standard exact box SDF in the box frame; capsules are discs.
    """
    kind, pos, yaw, size = _as_layout(kind, pos, yaw, size)
    p = np.asarray(points, dtype=np.float64)
    d = p[..., None, :] - pos  # (..., K, 2)
    # Box: rotate into the box frame (by -yaw), then exact box SDF.
    c, s = np.cos(yaw), np.sin(yaw)
    lx = np.abs(c * d[..., 0] + s * d[..., 1]) - size[:, 0]
    ly = np.abs(-s * d[..., 0] + c * d[..., 1]) - size[:, 1]
    outside = np.hypot(np.maximum(lx, 0.0), np.maximum(ly, 0.0))
    inside = np.minimum(np.maximum(lx, ly), 0.0)
    box = outside + inside
    disc = np.hypot(d[..., 0], d[..., 1]) - size[:, 0]
    return np.where(kind == CAPSULE, disc, box)


def wall_sdf(points, half_extent: float) -> np.ndarray:
    """Signed distance (...,) from ``points`` to the arena walls.

    Exact inside the arena (distance to the nearest side); negative outside.
    """
    p = np.asarray(points, dtype=np.float64)
    return half_extent - np.maximum(np.abs(p[..., 0]), np.abs(p[..., 1]))


def clearance(points, half_extent: float, kind, pos, yaw, size) -> np.ndarray:
    """Signed distance (...,) from ``points`` (..., 2) to the nearest surface.

    The minimum over all obstacles and the walls; negative inside an obstacle
    or outside the arena. A disc robot of radius ``r`` centred at ``p`` is
    collision-free iff ``clearance(p) >= r``.
    """
    walls = wall_sdf(points, half_extent)
    kind, pos, yaw, size = _as_layout(kind, pos, yaw, size)
    if kind.size == 0:
        return walls
    return np.minimum(walls, obstacle_sdf(points, kind, pos, yaw, size).min(axis=-1))


@dataclass(frozen=True)
class OccupancyGrid:
    """Boolean occupancy grid, indexed ``occupied[iy, ix]``.

    Cell ``(ix, iy)`` covers ``origin + [ix, ix+1) x [iy, iy+1)`` times
    ``resolution``; its centre is ``origin + (i + 0.5) * resolution``.
    """

    occupied: np.ndarray
    resolution: float
    origin: np.ndarray  # world xy of the lower-left corner of cell (0, 0)

    def __post_init__(self):
        object.__setattr__(self, "occupied", np.asarray(self.occupied, dtype=bool))
        object.__setattr__(self, "origin", np.asarray(self.origin, dtype=np.float64).reshape(2))

    @property
    def shape(self) -> tuple[int, int]:
        """``(ny, nx)``."""
        return self.occupied.shape

    def world_to_cell(self, xy) -> np.ndarray:
        """Integer cell indices ``[..., (ix, iy)]`` containing ``xy`` (unclipped)."""
        xy = np.asarray(xy, dtype=np.float64)
        return np.floor((xy - self.origin) / self.resolution).astype(np.int64)

    def cell_to_world(self, cells) -> np.ndarray:
        """World xy ``[..., 2]`` of the centres of cells ``[..., (ix, iy)]``."""
        cells = np.asarray(cells, dtype=np.float64)
        return self.origin + (cells + 0.5) * self.resolution

    def in_bounds(self, cells) -> np.ndarray:
        """Whether cells ``[..., (ix, iy)]`` lie inside the grid."""
        cells = np.asarray(cells)
        ny, nx = self.shape
        return (cells[..., 0] >= 0) & (cells[..., 0] < nx) & (cells[..., 1] >= 0) & (cells[..., 1] < ny)

    def is_free(self, cells) -> np.ndarray:
        """Whether cells ``[..., (ix, iy)]`` are in bounds and not occupied."""
        cells = np.asarray(cells, dtype=np.int64)
        ok = self.in_bounds(cells)
        ny, nx = self.shape
        ix = np.clip(cells[..., 0], 0, nx - 1)
        iy = np.clip(cells[..., 1], 0, ny - 1)
        return ok & ~self.occupied[iy, ix]

    def cell_centres(self) -> np.ndarray:
        """World xy of every cell centre, shape (ny, nx, 2)."""
        ny, nx = self.shape
        iy, ix = np.mgrid[0:ny, 0:nx]
        return self.cell_to_world(np.stack([ix, iy], axis=-1))


def occupancy_grid(half_extent: float, kind, pos, yaw, size, resolution: float = 0.05,
                   inflate: float = 0.0) -> OccupancyGrid:
    """Rasterise the world onto a grid covering ``[-half_extent, half_extent]^2``.

    A cell is occupied iff the exact clearance of its centre is ``<= inflate``
    (i.e. the centre is inside an obstacle/wall or within ``inflate`` of one).
    Use ``inflate=robot_radius`` to plan for the robot's centre.
    """
    n = int(np.ceil(2.0 * half_extent / resolution - 1e-9))
    grid = OccupancyGrid(np.zeros((n, n), dtype=bool), float(resolution),
                         np.array([-half_extent, -half_extent]))
    clr = clearance(grid.cell_centres(), half_extent, kind, pos, yaw, size)
    return OccupancyGrid(clr <= inflate, grid.resolution, grid.origin)
