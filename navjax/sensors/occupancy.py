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
occupied, which do vary. `polar_channels="implicit"` leaves them out of the observation (the
grid is then (cells, cells, 1), or 2 with episode memory), and the CNN encoder appends `polar` to
every image itself (`navjax.agents.networks.CNNEncoder.implicit_polar`).

Accumulation: the env keeps the world-frame hit points of the last `scans` observed scans in
`NavState.scan_points` ((scans, R, 3): x, y and 1 for a return, 0 for a miss; newest first) and
every step transforms all of them into the robot's current frame and scatter-adds them into the
grid. An obstacle seen earlier therefore stays in the grid, where it now lies relative to the
robot, for `scans` steps after the lidar last saw it, then drops out; moving obstacles leave a
trail of that length. The points are placed with the pose the lidar has when the scan is
observed: a scan delayed by `randomization.latency` is placed at the current pose, as a robot
that does not know its latency would place it.

Episode memory (`memory="episode"`): instead of the last scans, the env keeps a world-frame map
of the whole arena in `NavState.memory` ((2, M, M) uint8: the arena at `resolution` and a border):
channel 0 counts every lidar return of the episode per map cell (capped at `MEMORY_CAP`), channel
1 marks the cells the robot's footprint disc has covered. The egocentric grid then samples the map
at each of its cell centres: occupancy from the count (as above), a fourth channel `visited` (0 or
1) after it, then distance and angle. A policy reading it can tell a corridor it has explored, or
a dead end it has seen, from one it has not.

All functions are pure JAX on one world with static shapes (the env vmaps them).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from navjax.config import OccupancyConfig

CHANNELS = ("occupancy", "distance", "angle")
MEMORY_CHANNELS = ("occupancy", "visited", "distance", "angle")
MEMORY_CAP = 255
"""Returns an episode-memory map cell counts at most (uint8)."""


def channel_names(config: OccupancyConfig) -> tuple[str, ...]:
    """The observation's channels per cell, in order."""
    names = MEMORY_CHANNELS if config.memory == "episode" else CHANNELS
    return names[:-2] if config.polar_channels == "implicit" else names


def max_returns(config: OccupancyConfig, num_rays: int) -> int:
    """The most lidar returns one grid cell can count: every beam of every kept scan, or the map's cap."""
    return MEMORY_CAP if config.memory == "episode" else config.scans * num_rays


def empty_points(config: OccupancyConfig, num_rays: int, used: bool = True) -> jax.Array:
    """The point history of a fresh episode: (scans, R, 3) zeros (no returns), or (0, R, 3) when
    the grid is not used or keeps an episode map instead."""
    return jnp.zeros((config.scans if used and config.memory == "scans" else 0, num_rays, 3))


MAP_BORDER = 2
"""Cells the episode map reaches beyond the arena's walls on each side (returns from the walls'
faces land on the wall line itself)."""


def _map_reach(config: OccupancyConfig, half_extent: float) -> float:
    return half_extent + MAP_BORDER * config.resolution


def map_cells(config: OccupancyConfig, half_extent: float) -> int:
    """Cells per side M of the episode map: the arena [-half_extent, half_extent]^2 and a border."""
    return int(math.ceil(2 * _map_reach(config, half_extent) / config.resolution - 1e-9))


def empty_map(config: OccupancyConfig, half_extent: float, used: bool = True) -> jax.Array:
    """The episode map of a fresh episode, (2, M, M) uint8 zeros, or (0, 0, 0) without it."""
    m = map_cells(config, half_extent) if used and config.memory == "episode" else 0
    return jnp.zeros((2 if m else 0, m, m), jnp.uint8)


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
def _centres(config: OccupancyConfig) -> tuple[np.ndarray, np.ndarray]:
    """float64 x, y (cells, cells) of each grid cell's centre in the lidar's frame (m)."""
    centres = (np.arange(config.cells) + 0.5) * config.resolution - config.extent / 2
    return np.meshgrid(centres, centres, indexing="ij")


@functools.lru_cache(maxsize=None)
def polar_centres(config: OccupancyConfig) -> np.ndarray:
    """(cells, cells, 2) x, y of each grid cell's centre in the lidar's frame (m)."""
    return np.stack(_centres(config), -1).astype(np.float32)


def polar(config: OccupancyConfig) -> np.ndarray:
    """(cells, cells, 2) fixed channels: each cell centre's distance / (E / sqrt 2) and angle / pi."""
    return polar_cells(config.cells, config.cells)


@functools.lru_cache(maxsize=None)
def polar_cells(height: int, width: int) -> np.ndarray:
    """(height, width, 2) float32 distance of each cell centre from the grid's centre / half the
    grid's diagonal, and its angle / pi (row i along x, column j along y): `polar` of any grid, in
    cell units, so it needs the cell counts alone (a CNN encoder rebuilds the channels from them)."""
    x, y = np.meshgrid(np.arange(height) + 0.5 - height / 2, np.arange(width) + 0.5 - width / 2, indexing="ij")
    distance = np.hypot(x, y) / (np.hypot(height, width) / 2)
    return np.stack([distance, np.arctan2(y, x) / np.pi], axis=-1).astype(np.float32)


def grid(points: jax.Array, origin: jax.Array, yaw: jax.Array, config: OccupancyConfig) -> jax.Array:
    """(cells, cells, 3) occupancy grid (module docstring) of the hit points `points` (M, R, 3)
    seen from a lidar at `origin` (xy) facing `yaw`."""
    returns = points.shape[0] * points.shape[1]
    occupancy = jnp.asarray(levels(config.hit_probability, returns))[counts(points, origin, yaw, config)]
    return jnp.concatenate([occupancy[..., None], *polar_part(occupancy, config)], axis=-1)


def polar_part(occupancy: jax.Array, config: OccupancyConfig, flat: bool = False) -> list[jax.Array]:
    """The distance and angle channels the observation holds beside these occupancies ((cells, cells),
    or (..., cells^2) with `flat`): [`polar`], times the occupancy with `masked`; [] with `implicit`."""
    if config.polar_channels == "implicit":
        return []
    fixed = jnp.asarray(polar(config))
    fixed = fixed.reshape(config.cells ** 2, 2) if flat else fixed
    if config.polar_channels == "masked":
        fixed = fixed * occupancy[..., None]
    return [jnp.broadcast_to(fixed, occupancy.shape + (2,))]


def observe(points: jax.Array, origin: jax.Array, rot: jax.Array, beams: np.ndarray, ranges: jax.Array,
            range_max: float, config: OccupancyConfig) -> tuple[jax.Array, jax.Array]:
    """One step: the history with this scan's returns pushed in, and the grid seen from the lidar's
    current pose (`origin` (3,), `rot` (3, 3)); `ranges` are the observed readings (m)."""
    points = push(points, hit_points(origin, rot, beams, ranges, range_max))
    yaw = jnp.arctan2(rot[1, 0], rot[0, 0])
    return points, grid(points, origin, yaw, config)


# -- episode memory ---------------------------------------------------------------------------------


def _map_index(xy: jax.Array, m: int, config: OccupancyConfig, half_extent: float) -> tuple[jax.Array, jax.Array]:
    """Flat map index (...,) of points (..., 2) and whether each lies on the map."""
    ab = jnp.floor((xy + _map_reach(config, half_extent)) / config.resolution).astype(jnp.int32)
    inside = jnp.all((ab >= 0) & (ab < m), axis=-1)
    return ab[..., 0] * m + ab[..., 1], inside


@functools.lru_cache(maxsize=None)
def _footprint_offsets(radius: float, resolution: float) -> np.ndarray:
    """(K, 2) offsets (m) of the map cells a footprint disc of `radius` touches around its centre's
    cell: every cell within one cell's reach of the disc, so the marked trail has no holes."""
    reach = int(math.ceil(radius / resolution))
    k = np.arange(-reach, reach + 1)
    grid_ = np.stack(np.meshgrid(k, k, indexing="ij"), -1).reshape(-1, 2)
    keep = np.hypot(*grid_.T) * resolution <= radius + resolution / 2
    return (grid_[keep] * resolution).astype(np.float32)


def remember(memory: jax.Array, hits: jax.Array, centre: jax.Array, radius: float, config: OccupancyConfig,
             half_extent: float) -> jax.Array:
    """The episode map with this scan's returns `hits` ((R, 3), `hit_points`) counted and the cells
    of the footprint disc at `centre` (2,) marked visited."""
    m = memory.shape[-1]
    index, inside = _map_index(hits[:, :2], m, config, half_extent)
    index = jnp.where(inside & (hits[:, 2] > 0), index, m * m)
    count = memory[0].reshape(-1).astype(jnp.int32).at[index].add(1, mode="drop")
    count = jnp.minimum(count, MEMORY_CAP).astype(jnp.uint8)
    cells, on_map = _map_index(centre + jnp.asarray(_footprint_offsets(radius, config.resolution)), m, config,
                               half_extent)
    visited = memory[1].reshape(-1).at[jnp.where(on_map, cells, m * m)].set(1, mode="drop")
    return jnp.stack([count, visited]).reshape(memory.shape)


def mark_visit(visited: jax.Array, centre: jax.Array, half_extent: float) -> jax.Array:
    """The visit map of `EnvConfig.visit_cells` (k^2,) float32, row-major over (x, y) on the arena
    [-half_extent, half_extent]^2, with the cell holding the footprint centre `centre` (2,) set to 1
    (a centre on the arena's edge counts in the edge cell)."""
    k = math.isqrt(visited.shape[-1])
    ij = jnp.clip(jnp.floor((centre + half_extent) * (k / (2 * half_extent))).astype(jnp.int32), 0, k - 1)
    return visited.at[ij[0] * k + ij[1]].set(1.0)


def recall(memory: jax.Array, origin: jax.Array, yaw: jax.Array, config: OccupancyConfig,
           half_extent: float) -> jax.Array:
    """(cells, cells, 4) grid of the episode map seen from a lidar at `origin` (xy) facing `yaw`:
    each grid cell takes the map cell under its centre (nothing off the map)."""
    m = memory.shape[-1]
    centres = jnp.asarray(polar_centres(config))  # (cells, cells, 2) in the lidar's frame
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    world = origin[:2] + jnp.stack([c * centres[..., 0] - s * centres[..., 1],
                                    s * centres[..., 0] + c * centres[..., 1]], -1)
    index, inside = _map_index(world, m, config, half_extent)
    flat = memory.reshape(2, -1)[:, jnp.where(inside, index, 0)]
    count = jnp.where(inside, flat[0], 0).astype(jnp.int32)
    visited = jnp.where(inside, flat[1], 0).astype(jnp.float32)
    occupancy = jnp.asarray(levels(config.hit_probability, MEMORY_CAP))[count]
    return jnp.concatenate([occupancy[..., None], visited[..., None], *polar_part(occupancy, config)], axis=-1)


def observe_memory(memory: jax.Array, origin: jax.Array, rot: jax.Array, beams: np.ndarray, ranges: jax.Array,
                   range_max: float, centre: jax.Array, radius: float, config: OccupancyConfig,
                   half_extent: float) -> tuple[jax.Array, jax.Array]:
    """`observe` with episode memory: the map with this scan and the footprint at `centre` added,
    and the grid recalled from it at the lidar's current pose."""
    memory = remember(memory, hit_points(origin, rot, beams, ranges, range_max), centre, radius, config,
                      half_extent)
    return memory, recall(memory, origin, jnp.arctan2(rot[1, 0], rot[0, 0]), config, half_extent)


# -- compact replay storage -----------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class GridCodec:
    """Lossless compact storage of `grid40` observations for replay buffers.

    Of a grid observation's channels only the occupancy (and, with episode memory, the visited
    mark) vary, and the occupancy takes one of the few values `levels` lists (1 - (1 -
    hit_probability)^n: 26 distinct float32 values for hit_probability 0.5, where n >= 25 rounds to
    1). `pack` stores each cell's level index (uint8; uint16 if there are more than 256 levels),
    its visited mark (uint8) and the entries outside the grid as float32; `unpack` rebuilds the
    observation bit for bit: the level's value, the mark, and the distance and angle channels from
    `polar` (times the occupancy for `polar_channels="masked"`), as `grid` computes them. A value
    that is no level (an observation `grid` did not build) would be rounded up to the next level."""

    config: OccupancyConfig
    returns: int
    """Lidar returns the grid counts at most (`max_returns`): the length of the level table - 1."""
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
    def memory(self) -> bool:
        return self.config.memory == "episode"

    @property
    def stop(self) -> int:
        return self.start + self.config.channels * self.config.cells ** 2

    def bytes_per_observation(self) -> int:
        cells = self.config.cells ** 2
        return cells * np.dtype(self.dtype).itemsize + cells * self.memory + 4 * (self.size - self.stop + self.start)

    def pack(self, obs: jax.Array) -> "PackedGrid":
        """(..., size) float observations -> their compact form."""
        cells, channels = self.config.cells, self.config.channels
        image = obs[..., self.start:self.stop].reshape(obs.shape[:-1] + (cells * cells, channels))
        level = jnp.searchsorted(jnp.asarray(self.values), image[..., 0]).astype(self.dtype)
        visited = image[..., 1].astype(jnp.uint8) if self.memory else None
        rest = jnp.concatenate([obs[..., :self.start], obs[..., self.stop:]], axis=-1)
        return PackedGrid(level=level, visited=visited, rest=rest, codec=self)

    def unpack(self, packed: "PackedGrid") -> jax.Array:
        """The float observations (..., size) `pack` was given."""
        occupancy = jnp.asarray(self.values)[packed.level.astype(jnp.int32)]  # (..., cells^2)
        varying = [occupancy[..., None]] + ([packed.visited[..., None].astype(occupancy.dtype)] if self.memory else [])
        image = jnp.concatenate(varying + polar_part(occupancy, self.config, flat=True), axis=-1)
        image = image.reshape(occupancy.shape[:-1] + (-1,))
        rest = packed.rest
        return jnp.concatenate([rest[..., :self.start], image, rest[..., self.start:]], axis=-1)


@struct.dataclass
class PackedGrid:
    """`GridCodec.pack`'s output: a pytree of the level indices (..., cells^2), the visited marks
    (..., cells^2; None without episode memory) and the other entries (..., size - grid); the
    codec that unpacks it rides along as static data."""

    level: jax.Array
    visited: jax.Array | None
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
    return GridCodec(config=config.occupancy, returns=max_returns(config.occupancy, config.lidar.num_rays), start=0,
                     size=size)
