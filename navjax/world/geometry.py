"""The planar geometry of a world, written once for NumPy and JAX: signed distances and the walls.

The arena's free interior is the square |x|, |y| <= half_extent, closed by four wall boxes
(`arena_walls`). An obstacle is an oriented box (half sizes `size` (hx, hy) in its own frame) or a
vertical capsule, a disc of radius `size[0]` in the plane. The distance functions take numpy
arrays and return numpy arrays (the planners, in float64), or take any JAX array, traced
included, and return JAX arrays (the env and the world sampler).
"""

from __future__ import annotations

from dataclasses import dataclass

from navjax.arrays import array_namespace
from navjax.config import WorldConfig


def wall_distance(points, half_extent: float):
    """Signed distance (...,) from points (..., 2) to the nearest arena wall face; negative outside."""
    xp = array_namespace(points)
    return half_extent - xp.abs(points).max(axis=-1)


def obstacle_distances(points, is_box, pos, yaw, size):
    """Signed distance (..., K) from points (..., 2) to each of K obstacles; negative inside.

    `is_box` (K,) bool picks the exact box distance in the box's frame (rotated by `yaw` (K,) about
    its centre `pos` (K, 2)), else the distance to a disc of radius `size[:, 0]` around `pos`.
    """
    xp = array_namespace(points, pos, yaw)
    rel = points[..., None, :] - pos  # (..., K, 2)
    dx, dy = rel[..., 0], rel[..., 1]
    c, s = xp.cos(yaw), xp.sin(yaw)
    qx = xp.abs(c * dx + s * dy) - size[:, 0]
    qy = xp.abs(-s * dx + c * dy) - size[:, 1]
    outside_x, outside_y = xp.maximum(qx, 0.0), xp.maximum(qy, 0.0)
    box = xp.sqrt(outside_x**2 + outside_y**2) + xp.minimum(xp.maximum(qx, qy), 0.0)
    disc = xp.sqrt(dx**2 + dy**2) - size[:, 0]
    return xp.where(is_box, box, disc)


def obstacle_distance(points, is_box, pos, yaw, size):
    """Signed distance (...,) from points (..., 2) to the nearest obstacle; inf without obstacles."""
    xp = array_namespace(points, pos, yaw)
    if len(is_box) == 0:
        return xp.full(points.shape[:-1], xp.inf)
    return obstacle_distances(points, is_box, pos, yaw, size).min(axis=-1)


def surface_distance(points, half_extent: float, is_box, pos, yaw, size):
    """Signed distance (...,) from points (..., 2) to the nearest wall or obstacle surface."""
    xp = array_namespace(points, pos, yaw)
    return xp.minimum(wall_distance(points, half_extent), obstacle_distance(points, is_box, pos, yaw, size))


@dataclass(frozen=True)
class Wall:
    """One wall box of the arena, in world coordinates (m)."""

    name: str
    center: tuple[float, float, float]
    half: tuple[float, float, float]


def arena_walls(world: WorldConfig) -> tuple[Wall, ...]:
    """The four wall boxes (east, west, north, south) around the arena's free interior.

    Each is `wall_thickness` thick and `wall_height` high, stands on the floor and spans the
    ring's full outer width, so the corners are closed.
    """
    h, t, wh = world.half_extent, world.wall_thickness / 2, world.wall_height / 2
    across, along = (t, h + 2 * t, wh), (h + 2 * t, t, wh)
    return (Wall("wall_east", (h + t, 0.0, wh), across), Wall("wall_west", (-h - t, 0.0, wh), across),
            Wall("wall_north", (0.0, h + t, wh), along), Wall("wall_south", (0.0, -h - t, wh), along))
