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

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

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
    """(cells, cells) int32 lidar returns per cell: the hits of `points` (M, R, 3) moved into the frame of
    a lidar at `origin` (xy) facing `yaw` and scatter-added; points outside the grid are dropped."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    rel = points[..., :2].reshape(-1, 2) - origin[:2]
    x, y = c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]
    half, n = config.extent / 2, config.cells
    i = jnp.floor((x + half) / config.resolution).astype(jnp.int32)
    j = jnp.floor((y + half) / config.resolution).astype(jnp.int32)
    inside = (i >= 0) & (i < n) & (j >= 0) & (j < n) & (points[..., 2].reshape(-1) > 0)
    index = jnp.where(inside, i * n + j, n * n)  # n * n: out of bounds, dropped
    return jnp.zeros(n * n, jnp.int32).at[index].add(1, mode="drop").reshape(n, n)


@functools.lru_cache(maxsize=None)
def levels(hit_probability: float, returns: int) -> np.ndarray:
    """(returns + 1,) float32 occupancy probability of a cell with n = 0 .. `returns` lidar returns,
    1 - (1 - hit_probability)^n: what `grid` looks its channel 0 up in (a table lookup, not a power
    per cell), and what `GridCodec` decodes the replay's compact grids with."""
    n = np.arange(returns + 1, dtype=np.float64)
    return (1.0 - (1.0 - hit_probability) ** n).astype(np.float32)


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
    returns = points.shape[0] * points.shape[1]
    occupancy = jnp.asarray(levels(config.hit_probability, returns))[counts(points, origin, yaw, config)]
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


# -- compact replay storage -----------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class GridCodec:
    """Lossless compact storage of `grid40` observations for replay buffers.

    Of a grid observation's 3 cells^2 + 4 float32 entries only the occupancy channel varies, and
    it takes one of the few values `levels` lists (1 - (1 - hit_probability)^n: 26 distinct
    float32 values for hit_probability 0.5, where n >= 25 rounds to 1). `pack` stores each cell's
    level index (uint8; uint16 if there are more than 256 levels) and the entries outside the grid
    as float32; `unpack` rebuilds the observation bit for bit: the level's value, and the distance
    and angle channels from `polar` (times the occupancy for `polar_channels="masked"`), as `grid`
    computes them. A value that is no level (an observation `grid` did not build) would be
    rounded up to the next level."""

    config: OccupancyConfig
    returns: int
    """Lidar returns the grid counts at most (scans x rays): the length of the level table - 1."""
    start: int
    """Where the grid starts in the observation vector."""
    size: int
    """Length of the observation vector."""

    @property
    def values(self) -> np.ndarray:
        """The distinct occupancy values, increasing (the table up to its first saturated entry)."""
        table = levels(self.config.hit_probability, self.returns)
        return table[:int(np.argmax(table == table[-1])) + 1]

    @property
    def dtype(self):
        return jnp.uint8 if len(self.values) <= 256 else jnp.uint16

    @property
    def stop(self) -> int:
        return self.start + 3 * self.config.cells ** 2

    def bytes_per_observation(self) -> int:
        return self.config.cells ** 2 * np.dtype(self.dtype).itemsize + 4 * (self.size - self.stop + self.start)

    def pack(self, obs: jax.Array) -> "PackedGrid":
        """(..., size) float observations -> their compact form."""
        cells = self.config.cells
        occupancy = obs[..., self.start:self.stop].reshape(obs.shape[:-1] + (cells * cells, 3))[..., 0]
        level = jnp.searchsorted(jnp.asarray(self.values), occupancy).astype(self.dtype)
        rest = jnp.concatenate([obs[..., :self.start], obs[..., self.stop:]], axis=-1)
        return PackedGrid(level=level, rest=rest, codec=self)

    def unpack(self, packed: "PackedGrid") -> jax.Array:
        """The float observations (..., size) `pack` was given."""
        cells = self.config.cells
        occupancy = jnp.asarray(self.values)[packed.level.astype(jnp.int32)]  # (..., cells^2)
        fixed = jnp.asarray(polar(self.config)).reshape(cells * cells, 2)
        if self.config.polar_channels == "masked":
            fixed = fixed * occupancy[..., None]
        fixed = jnp.broadcast_to(fixed, occupancy.shape + (2,))
        image = jnp.concatenate([occupancy[..., None], fixed], axis=-1).reshape(occupancy.shape[:-1] + (-1,))
        rest = packed.rest
        return jnp.concatenate([rest[..., :self.start], image, rest[..., self.start:]], axis=-1)


@struct.dataclass
class PackedGrid:
    """`GridCodec.pack`'s output: a pytree of the level indices (..., cells^2) and the other
    entries (..., size - 3 cells^2); the codec that unpacks it rides along as static data."""

    level: jax.Array
    rest: jax.Array
    codec: GridCodec = struct.field(pytree_node=False)

    def unpack(self) -> jax.Array:
        return self.codec.unpack(self)


def replay_codec(env) -> GridCodec | None:
    """The `GridCodec` of an env whose observation is the `grid40` occupancy grid (a NavEnv or a
    batched env around one), else None (replay stores observations as they are)."""
    inner = getattr(env, "env", env)
    config = getattr(inner, "config", None)
    if getattr(config, "observation_kind", "lidar") != "grid40":
        return None
    size = int(env.observation_size)
    if getattr(config, "observation_size", None) != size:
        return None
    return GridCodec(config=config.occupancy, returns=config.occupancy.scans * config.lidar.num_rays, start=0,
                     size=size)
