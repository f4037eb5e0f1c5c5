"""A navjax world as plain NumPy arrays: exact signed distances and the occupancy-grid rasterisation.

The world layout (shared with the rest of navjax) is given as plain arrays:

* a square arena whose free interior is ``x, y in [-half_extent, half_extent]``;
* ``K`` obstacles: ``kind`` (K,) int, 0 = box, 1 = vertical capsule (a disc in
  the plane); ``pos`` (K, 2) centre; ``yaw`` (K,) box rotation about z;
  ``size`` (K, 2): box half-extents ``(hx, hy)`` in the box frame, or
  ``size[0]`` = capsule radius (``size[1]`` unused).

Obstacles lying (partly) outside the arena are handled naturally: only what is
inside matters, since everything outside is already wall. The distances are
:mod:`navjax.world.geometry`'s, the env's own, evaluated in float64.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navjax.world import geometry

BOX = 0
CAPSULE = 1


def as_geometry(kind, pos, yaw, size) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The layout in :mod:`navjax.world.geometry`'s terms, in float64: ``(is_box, pos, yaw, size)``."""
    kind = np.asarray(kind, dtype=np.int64).reshape(-1)
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    yaw = np.asarray(yaw, dtype=np.float64).reshape(-1)
    size = np.asarray(size, dtype=np.float64).reshape(-1, 2)
    return kind != CAPSULE, pos, yaw, size


def obstacle_sdf(points, kind, pos, yaw, size) -> np.ndarray:
    """Exact signed distance (..., K) from ``points`` (..., 2) to each obstacle, in float64.

    Positive outside the obstacle, negative inside; see
    :func:`navjax.world.geometry.obstacle_distances`.
    """
    return geometry.obstacle_distances(np.asarray(points, dtype=np.float64), *as_geometry(kind, pos, yaw, size))


def wall_sdf(points, half_extent: float) -> np.ndarray:
    """Signed distance (...,) from ``points`` to the arena walls: exact inside, negative outside."""
    return geometry.wall_distance(np.asarray(points, dtype=np.float64), half_extent)


def clearance(points, half_extent: float, kind, pos, yaw, size) -> np.ndarray:
    """Signed distance (...,) from ``points`` (..., 2) to the nearest surface.

    The minimum over all obstacles and the walls; negative inside an obstacle
    or outside the arena. A disc robot of radius ``r`` centred at ``p`` is
    collision-free iff ``clearance(p) >= r``.
    """
    return geometry.surface_distance(np.asarray(points, dtype=np.float64), half_extent,
                                     *as_geometry(kind, pos, yaw, size))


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
