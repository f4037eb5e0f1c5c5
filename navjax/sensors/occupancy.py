"""Paper 000's egocentric occupancy grid, built from the lidar's returns (not from the map).

The grid (`OccupancyConfig`: 40 x 40 cells of 0.125 m by default, 5 x 5 m) is centred on the
lidar and turns with the robot: cell (i, j) covers, in the lidar's frame (x ahead, y left),

    x in [-E/2 + i res, -E/2 + (i + 1) res),   y in [-E/2 + j res, -E/2 + (j + 1) res),   E = cells * res

so row i = cells - 1 is the farthest ahead and column j = cells - 1 the farthest to the left; the
lidar sits on the corner shared by the four middle cells. Each cell holds three channels:

0. occupancy probability: with n lidar returns in the cell over the last `scans` scans (every
   beam of every kept scan counts once), p = 1 - (1 - hit_probability)^n, a noisy-OR of
   independent returns (equivalently, log-odds that add log(1 / (1 - hit_probability)) per return
   from a prior of 0). Beams that read `range_max` found nothing and add nothing: free and unseen
   cells are both 0 (paper 000 lists only the probability).
1. relative distance: |cell centre| / (E / sqrt 2), in [0, 1];
2. relative angle: atan2(cell centre y, x) / pi, in [-1, 1] (0 straight ahead, + to the left).

Channels 1 and 2 are fixed per cell, as in paper 000 (`polar_channels="fixed"`): they tell a
network where each cell lies (like CoordConv's coordinate channels). A per-feature observation
normaliser (`normalize_obs`) sees them constant and maps them to 0, so `polar_channels="masked"`
multiplies them by the occupancy probability instead: the distance and bearing of what is
occupied, which do vary.

Accumulation: the env keeps the world-frame hit points of the last `scans` observed scans in
`NavState.scan_points` ((scans, R, 3): x, y and 1 for a return, 0 for a miss; newest first) and
every step transforms all of them into the robot's current frame and scatter-adds them into the
grid. An obstacle seen earlier therefore stays in the grid, where it now lies relative to the
robot, for `scans` steps after the lidar last saw it, then drops out; moving obstacles leave a
trail of that length. The points are placed with the pose the lidar has when the scan is
observed: a scan delayed by `randomization.latency` is placed at the current pose, as a robot
that does not know its latency would place it.

All functions are pure JAX on one world with static shapes (the env vmaps them).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from navjax.config import OccupancyConfig

CHANNELS = ("occupancy", "distance", "angle")


def empty_points(config: OccupancyConfig, num_rays: int, used: bool = True) -> jax.Array:
    """The point history of a fresh episode: (scans, R, 3) zeros (no returns), or (0, R, 3) when
    the grid is not used."""
    return jnp.zeros((config.scans if used else 0, num_rays, 3))


def hit_points(origin: jax.Array, rot: jax.Array, beams: np.ndarray, ranges: jax.Array,
               range_max: float) -> jax.Array:
    """(R, 3) world-frame x, y of each beam's return and 1 where the beam hit something (its range
    is below `range_max`), else 0. `origin`, `rot`: the lidar's position (3,) and orientation
    (3, 3) in the world; `beams`: unit beam directions (R, 3) in the lidar's frame."""
    directions = jnp.asarray(beams) @ rot.T
    xy = origin[:2] + ranges[:, None] * directions[:, :2]
    hit = (ranges < range_max * (1.0 - 1e-6)).astype(xy.dtype)
    return jnp.concatenate([xy, hit[:, None]], axis=-1)


def push(points: jax.Array, scan: jax.Array) -> jax.Array:
    """`points` (M, R, 3) with `scan` (R, 3) as the newest entry and the oldest dropped."""
    return jnp.concatenate([scan[None], points[:-1]], axis=0)


def counts(points: jax.Array, origin: jax.Array, yaw: jax.Array, config: OccupancyConfig) -> jax.Array:
    """(cells, cells) lidar returns per cell: the hits of `points` (M, R, 3) moved into the frame of
    a lidar at `origin` (xy) facing `yaw` and scatter-added; points outside the grid are dropped."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    rel = points[..., :2].reshape(-1, 2) - origin[:2]
    x, y = c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]
    half, n = config.extent / 2, config.cells
    i = jnp.floor((x + half) / config.resolution).astype(jnp.int32)
    j = jnp.floor((y + half) / config.resolution).astype(jnp.int32)
    inside = (i >= 0) & (i < n) & (j >= 0) & (j < n) & (points[..., 2].reshape(-1) > 0)
    index = jnp.where(inside, i * n + j, n * n)  # n * n: out of bounds, dropped
    return jnp.zeros(n * n).at[index].add(1.0, mode="drop").reshape(n, n)


@functools.lru_cache(maxsize=None)
def polar(config: OccupancyConfig) -> np.ndarray:
    """(cells, cells, 2) fixed channels: each cell centre's distance / (E / sqrt 2) and angle / pi."""
    centres = (np.arange(config.cells) + 0.5) * config.resolution - config.extent / 2
    x, y = np.meshgrid(centres, centres, indexing="ij")
    distance = np.hypot(x, y) / (config.extent / np.sqrt(2))
    return np.stack([distance, np.arctan2(y, x) / np.pi], axis=-1).astype(np.float32)


def grid(points: jax.Array, origin: jax.Array, yaw: jax.Array, config: OccupancyConfig) -> jax.Array:
    """(cells, cells, 3) occupancy grid (module docstring) of the hit points `points` (M, R, 3)
    seen from a lidar at `origin` (xy) facing `yaw`."""
    occupancy = 1.0 - (1.0 - config.hit_probability) ** counts(points, origin, yaw, config)
    fixed = jnp.asarray(polar(config))
    if config.polar_channels == "masked":
        fixed = fixed * occupancy[..., None]
    return jnp.concatenate([occupancy[..., None], fixed], axis=-1)


def observe(points: jax.Array, origin: jax.Array, rot: jax.Array, beams: np.ndarray, ranges: jax.Array,
            range_max: float, config: OccupancyConfig) -> tuple[jax.Array, jax.Array]:
    """One step: the history with this scan's returns pushed in, and the grid seen from the lidar's
    current pose (`origin` (3,), `rot` (3, 3)); `ranges` are the observed readings (m)."""
    points = push(points, hit_points(origin, rot, beams, ranges, range_max))
    yaw = jnp.arctan2(rot[1, 0], rot[0, 0])
    return points, grid(points, origin, yaw, config)
