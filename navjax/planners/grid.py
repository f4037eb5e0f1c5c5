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


def in_arena(half_extent: float, kind, pos, yaw, size) -> np.ndarray:
    """(K,) bool: which obstacles can reach into the arena ``[-half_extent, half_extent]^2``.

    An obstacle whose bounding disc lies wholly outside the arena (e.g. a maze's unused wall slots,
    parked at x >= 100 m) never changes the clearance of a point inside it: the walls are nearer.
    Dropping such slots keeps rasterising and collision checking as cheap as the visible world.
    """
    is_box, pos, yaw, size = as_geometry(kind, pos, yaw, size)
    reach = np.where(is_box, np.hypot(size[:, 0], size[:, 1]), size[:, 0])
    return (np.abs(pos) - reach[:, None] < half_extent).all(axis=1)


def visible(half_extent: float, kind, pos, yaw, size) -> tuple[np.ndarray, ...]:
    """``(kind, pos, yaw, size)`` of only the obstacles that reach into the arena (:func:`in_arena`)."""
    keep = in_arena(half_extent, kind, pos, yaw, size)
    kind, pos, yaw, size = (np.asarray(kind).reshape(-1), np.asarray(pos).reshape(-1, 2),
                            np.asarray(yaw).reshape(-1), np.asarray(size).reshape(-1, 2))
    return kind[keep], pos[keep], yaw[keep], size[keep]


def _centre_clearance(grid: "OccupancyGrid", half_extent: float, kind, pos, yaw, size,
                      chunk: int = 1 << 16) -> np.ndarray:
    """Exact clearance (ny, nx) of every cell centre, in row chunks of about ``chunk`` points
    (the (points, K) distance table of a 400 x 400 grid would otherwise take hundreds of MB)."""
    kind, pos, yaw, size = visible(half_extent, kind, pos, yaw, size)
    centres = grid.cell_centres()
    ny, nx = grid.shape
    rows = max(1, chunk // max(nx, 1))
    return np.concatenate([clearance(centres[i:i + rows], half_extent, kind, pos, yaw, size)
                           for i in range(0, ny, rows)]) if ny else np.zeros((0, nx))


def default_resolution(half_extent: float, base: float = 0.05, max_cells: int = 200) -> float:
    """``base`` (m), coarsened so that a grid over the arena has at most ``max_cells`` a side:
    5 cm in the 4 x 4 m arenas, 10 cm in the 20 x 20 m mazes."""
    return max(base, 2.0 * half_extent / max_cells)


def occupancy_grid(half_extent: float, kind, pos, yaw, size, resolution: float = 0.05,
                   inflate: float = 0.0) -> OccupancyGrid:
    """Rasterise the world onto a grid covering ``[-half_extent, half_extent]^2``.

    A cell is occupied iff the exact clearance of its centre is ``<= inflate``
    (i.e. the centre is inside an obstacle/wall or within ``inflate`` of one).
    Use ``inflate=robot_radius`` to plan for the robot's centre. Obstacles outside
    the arena are ignored (:func:`in_arena`).
    """
    n = int(np.ceil(2.0 * half_extent / resolution - 1e-9))
    grid = OccupancyGrid(np.zeros((n, n), dtype=bool), float(resolution),
                         np.array([-half_extent, -half_extent]))
    clr = _centre_clearance(grid, half_extent, kind, pos, yaw, size)
    return OccupancyGrid(clr <= inflate, grid.resolution, grid.origin)


class ClearanceField:
    """A certified lower bound on the clearance of a static world, from a raster, plus discs.

    The exact clearance is sampled once at the centres of a ``resolution`` grid over the arena;
    since clearance is 1-Lipschitz and any point is within ``resolution / sqrt(2)`` of its cell's
    centre, ``field[cell(p)] - resolution / sqrt(2)`` never exceeds the true clearance at ``p``.
    Looking that up is a gather instead of a (points, K) distance table, so the RRT* collision
    checks cost the same in a 49-wall maze as in an empty room. :meth:`with_discs` adds round
    obstacles at given centres (e.g. moving obstacles at their current poses), checked exactly.
    """

    def __init__(self, half_extent: float, kind, pos, yaw, size, resolution: float = 0.05):
        n = int(np.ceil(2.0 * half_extent / resolution - 1e-9))
        grid = OccupancyGrid(np.zeros((n, n), dtype=bool), float(resolution), np.array([-half_extent, -half_extent]))
        self.half_extent, self.resolution, self.origin, self.n = float(half_extent), float(resolution), grid.origin, n
        self.slack = float(resolution) / np.sqrt(2.0)
        self.values = _centre_clearance(grid, half_extent, kind, pos, yaw, size) - self.slack
        self.disc_centres = np.zeros((0, 2))
        self.disc_radii = np.zeros(0)

    def with_discs(self, centres, radii) -> "ClearanceField":
        """A copy (sharing the raster) with round obstacles of ``radii`` (M,) at ``centres`` (M, 2)."""
        out = object.__new__(ClearanceField)
        out.__dict__.update(self.__dict__)
        out.disc_centres = np.asarray(centres, np.float64).reshape(-1, 2)
        out.disc_radii = np.broadcast_to(np.asarray(radii, np.float64), (len(out.disc_centres),)).copy()
        return out

    def __call__(self, points) -> np.ndarray:
        """Lower bound (...,) on the clearance of points (..., 2); exact for the discs, and at most
        the (negative) wall distance outside the arena."""
        points = np.asarray(points, np.float64)
        idx = np.floor((points - self.origin) * (1.0 / self.resolution)).astype(np.intp)
        np.minimum(np.maximum(idx, 0, out=idx), self.n - 1, out=idx)
        out = np.minimum(self.values[idx[..., 1], idx[..., 0]], self.half_extent - np.abs(points).max(axis=-1))
        if len(self.disc_radii):
            rel = points[..., None, :] - self.disc_centres
            gap = np.sqrt((rel * rel).sum(axis=-1)) - self.disc_radii
            out = np.minimum(out, gap.min(axis=-1))
        return out
