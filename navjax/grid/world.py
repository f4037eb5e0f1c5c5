"""Grid worlds as in paper 002's environment definition, in JAX.

An H x W grid of cells holds N static obstacle cells, a start and a goal. The robot moves to a
4-connected neighbour per step (8-connected as an option; a diagonal move may not cut the
corner of an obstacle cell). Optional dynamic obstacles move on the free cells under 002's rules:
each moves to a neighbouring free cell or stays, no two share a cell, and no two swap cells in
one step (d_k(t+1) = d_l(t) implies d_l(t+1) != d_k(t)).

Instances are drawn from a key and solvable by construction: a random walk from start to goal
that drifts toward the goal is reserved free, and the N obstacle cells are drawn uniformly among
the other cells. `bfs_distances` gives every cell's optimal number of moves to the goal.

Grids of different sizes share one array shape (`GridInstance.free` is `shape`, padded with
obstacle cells), so instances of every size stack, jit and vmap together. Cells are (row, col);
a cell's index is row * shape[1] + col.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from navjax.arrays import first_accepted

UNREACHABLE = 1 << 20
"""`bfs_distances` of a cell that cannot reach the goal."""

MOVES_4 = ((-1, 0), (0, 1), (1, 0), (0, -1))
"""up, right, down, left as (d_row, d_col)."""
MOVES_8 = MOVES_4 + ((-1, 1), (1, 1), (1, -1), (-1, -1))


def moves(connectivity: int) -> np.ndarray:
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity={connectivity!r}; allowed: 4, 8")
    return np.asarray(MOVES_4 if connectivity == 4 else MOVES_8, np.int32)


@dataclasses.dataclass(frozen=True)
class GridConfig:
    """One kind of grid world (paper 002, Table I: 10 x 10 with 14-29 obstacles ... 40 x 40 with 676)."""

    height: int = 10
    width: int = 10
    obstacles: int = 20
    """Static obstacle cells."""
    dynamic: int = 0
    """Dynamic obstacles (each one cell) moving by the no-swap rules."""
    connectivity: int = 4
    corners: bool = True
    """Start in the top-left cell and goal in the bottom-right one; False: both drawn among the
    cells, at least (height + width) / 2 moves apart in Manhattan distance."""
    distance: int = 0
    """> 0: start and goal drawn exactly this Manhattan distance apart (in 1 .. height + width - 2;
    it overrides `corners`), so the BFS optimum is at least this and has its parity."""
    walk_bias: float = 0.6
    """Probability that a step of the reserved random walk moves toward the goal."""
    shape: tuple[int, int] | None = None
    """Array shape the instance is padded to (None: (height, width))."""

    @property
    def array_shape(self) -> tuple[int, int]:
        return self.shape or (self.height, self.width)

    def validate(self) -> "GridConfig":
        if self.height < 2 or self.width < 2:
            raise ValueError(f"grid {self.height} x {self.width}; both sides must be >= 2")
        rows, cols = self.array_shape
        if rows < self.height or cols < self.width:
            raise ValueError(f"shape={self.shape} is smaller than the {self.height} x {self.width} grid")
        moves(self.connectivity)
        room = self.height * self.width - (self.height + self.width - 1) - self.dynamic
        if not 0 <= self.obstacles <= room:
            raise ValueError(f"obstacles={self.obstacles} on a {self.height} x {self.width} grid with "
                             f"{self.dynamic} dynamic obstacles; allowed: 0..{room} (a start-goal path stays free)")
        check_distance(self.distance, self.height, self.width)
        if self.dynamic < 0:
            raise ValueError(f"dynamic={self.dynamic}; must be >= 0")
        if not 0.0 <= self.walk_bias <= 1.0:
            raise ValueError(f"walk_bias={self.walk_bias}; must be in [0, 1]")
        return self


def check_distance(distance: int, height: int, width: int) -> int:
    """`distance` if 0 (no exact distance) or a Manhattan distance the grid holds, else a ValueError."""
    largest = height + width - 2
    if not 0 <= distance <= largest:
        raise ValueError(f"distance={distance} on a {height} x {width} grid; allowed: 1..{largest} "
                         f"(the largest Manhattan distance), or 0 for none")
    return distance


@struct.dataclass
class GridInstance:
    free: jax.Array  # (rows, cols) bool; padding cells are not free
    start: jax.Array  # (2,) int32 cell
    goal: jax.Array  # (2,) int32 cell
    dynamic: jax.Array  # (D, 2) int32 cells of the dynamic obstacles at t = 0
    size: jax.Array  # (2,) int32: the grid's height and width inside the padded shape


def cell_index(cell: jax.Array, cols: int) -> jax.Array:
    return cell[..., 0] * cols + cell[..., 1]


def _in_grid(cell: jax.Array, size: jax.Array) -> jax.Array:
    return jnp.all((cell >= 0) & (cell < size), axis=-1)


def is_free(free: jax.Array, cell: jax.Array) -> jax.Array:
    """True where `cell` (..., 2) lies in the array and is free."""
    rows, cols = free.shape
    inside = (cell[..., 0] >= 0) & (cell[..., 0] < rows) & (cell[..., 1] >= 0) & (cell[..., 1] < cols)
    return inside & free[jnp.clip(cell[..., 0], 0, rows - 1), jnp.clip(cell[..., 1], 0, cols - 1)]


def can_move(free: jax.Array, cell: jax.Array, move: jax.Array) -> jax.Array:
    """Whether a move from `cell` lands on a free cell; a diagonal one also needs both cells it
    passes between free (no corner cutting)."""
    target = cell + move
    ok = is_free(free, target)
    diagonal = (move[..., 0] != 0) & (move[..., 1] != 0)
    beside = is_free(free, cell + move * jnp.array([1, 0])) & is_free(free, cell + move * jnp.array([0, 1]))
    return ok & (~diagonal | beside)


def bfs_distances(free: jax.Array, goal: jax.Array, connectivity: int = 4) -> jax.Array:
    """(rows, cols) int32: the fewest moves from each cell to `goal` (UNREACHABLE where none)."""
    rows, cols = free.shape
    table = jnp.asarray(moves(connectivity))
    cells = jnp.stack(jnp.meshgrid(jnp.arange(rows), jnp.arange(cols), indexing="ij"), axis=-1)
    allowed = jax.vmap(lambda m: can_move(free, cells, m))(table)  # (M, rows, cols)
    dist0 = jnp.full((rows, cols), UNREACHABLE, jnp.int32).at[goal[0], goal[1]].set(0)

    def relax(state):
        dist, _ = state
        padded = jnp.pad(dist, 1, constant_values=UNREACHABLE)
        neighbour = jnp.stack([padded[1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols] for dr, dc in moves(connectivity)])
        best = jnp.min(jnp.where(allowed, neighbour + 1, UNREACHABLE), axis=0)
        new = jnp.where(free, jnp.minimum(dist, best), UNREACHABLE).at[goal[0], goal[1]].set(0)
        return new, jnp.any(new != dist)

    dist, _ = jax.lax.while_loop(lambda s: s[1], relax, (dist0, jnp.array(True)))
    return dist


def _reserved_walk(key: jax.Array, start: jax.Array, goal: jax.Array, size: jax.Array, rows: int, cols: int,
                   bias: float) -> jax.Array:
    """(rows, cols) bool: the cells of a random walk from start to goal (4-connected, drifting
    toward the goal with probability `bias` per step), then completed straight to the goal."""
    table = jnp.asarray(MOVES_4)
    length = 3 * (rows + cols)

    def drift(cell, key):
        choice_key, pick_key = jax.random.split(key)
        targets = cell + table
        inside = _in_grid(targets, size)
        closer = inside & (jnp.sum(jnp.abs(targets - goal), -1) < jnp.sum(jnp.abs(cell - goal)))
        toward = jax.random.uniform(choice_key) < bias
        options = jnp.where(toward & jnp.any(closer), closer, inside)
        move = jax.random.categorical(pick_key, jnp.where(options, 0.0, -jnp.inf))
        new = jnp.where(jnp.all(cell == goal), cell, targets[move])
        return new, new

    _, walk = jax.lax.scan(drift, start, jax.random.split(key, length))

    def straight(cell, _):
        step = jnp.sign(goal - cell)
        step = jnp.where(step[0] != 0, step * jnp.array([1, 0]), step)  # rows first, then columns
        new = cell + step
        return new, new

    _, rest = jax.lax.scan(straight, walk[-1], None, length=rows + cols)
    path = jnp.concatenate([start[None], walk, rest])
    return jnp.zeros((rows, cols), bool).at[path[:, 0], path[:, 1]].set(True)


def random_instance(key: jax.Array, config: GridConfig) -> GridInstance:
    """A solvable instance with exactly `config.obstacles` obstacle cells (jit- and vmap-able)."""
    config.validate()
    return draw_instance(key, config.height, config.width, config.obstacles, config)


def draw_instance(key: jax.Array, height: jax.Array | int, width: jax.Array | int, obstacles: jax.Array | int,
                  config: GridConfig, distance: jax.Array | int | None = None) -> GridInstance:
    """`random_instance` with the size, obstacle count and (optional) start-goal Manhattan
    distance as (possibly traced) arrays, so one program draws grids of several sizes (all padded
    to `config.array_shape`); the rest of `config` (shape, dynamic count, corners, connectivity) is
    static. `distance` None: `config.distance`; a traced one is not checked (see `check_distance`)."""
    rows, cols = config.array_shape
    size = jnp.array([height, width], jnp.int32)
    cells = jnp.stack(jnp.meshgrid(jnp.arange(rows), jnp.arange(cols), indexing="ij"), axis=-1)
    inside = _in_grid(cells, size)
    endpoint_key, walk_key, obstacle_key, dynamic_key = jax.random.split(key, 4)
    distance = config.distance if distance is None else distance
    if not isinstance(distance, int) or distance > 0:
        start, goal = endpoints_at(endpoint_key, size, distance)
    elif config.corners:
        start, goal = jnp.array([0, 0], jnp.int32), size - 1
    else:
        start, goal = _random_endpoints(endpoint_key, size, (size[0] + size[1]) // 2)

    def attempt(k):
        reserved = _reserved_walk(k, start, goal, size, rows, cols, config.walk_bias)
        return reserved, jnp.sum(inside & ~reserved) >= obstacles + config.dynamic

    reserved, fits = first_accepted(attempt, walk_key, 16)
    # Never reached in practice; a straight path leaves room for any count `validate` allows.
    straight = _reserved_walk(walk_key, start, goal, size, rows, cols, 1.0)
    reserved = jnp.where(fits, reserved, straight)

    # The `obstacles` candidate cells of lowest random score become obstacles.
    candidate = inside & ~reserved
    scores = jnp.where(candidate, jax.random.uniform(obstacle_key, (rows, cols)), jnp.inf).reshape(-1)
    rank = jnp.zeros(rows * cols, jnp.int32).at[jnp.argsort(scores)].set(jnp.arange(rows * cols, dtype=jnp.int32))
    blocked = (rank < obstacles).reshape(rows, cols)
    free = inside & ~blocked
    # Dynamic obstacles start on distinct free cells other than the start and the goal.
    spare = free & ~(jnp.zeros((rows, cols), bool).at[start[0], start[1]].set(True).at[goal[0], goal[1]].set(True))
    spare_scores = jnp.where(spare, jax.random.uniform(dynamic_key, (rows, cols)), jnp.inf).reshape(-1)
    picked = jnp.argsort(spare_scores)[:config.dynamic]
    dynamic = jnp.stack([picked // cols, picked % cols], axis=-1).astype(jnp.int32)
    return GridInstance(free=free, start=start.astype(jnp.int32), goal=goal.astype(jnp.int32), dynamic=dynamic,
                        size=size)


def endpoints_at(key: jax.Array, size: jax.Array, distance: jax.Array | int) -> tuple[jax.Array, jax.Array]:
    """(start, goal) cells exactly `distance` apart in Manhattan distance inside a grid of `size`
    (the distance in 1 .. sum(size) - 2): its row part a is uniform among the splits the grid
    holds, the column part is distance - a, then the start is uniform among the cells where that
    offset fits and each part's sign is a coin flip."""
    split_key, row_key, col_key, sign_key = jax.random.split(key, 4)
    low, high = jnp.maximum(0, distance - (size[1] - 1)), jnp.minimum(size[0] - 1, distance)
    offset = jax.random.randint(split_key, (), low, high + 1)
    offset = jnp.stack([offset, distance - offset])
    first = jnp.stack([jax.random.randint(row_key, (), 0, size[0] - offset[0]),
                       jax.random.randint(col_key, (), 0, size[1] - offset[1])])
    second = first + offset
    flip = jax.random.bernoulli(sign_key, 0.5, (2,))
    start, goal = jnp.where(flip, second, first), jnp.where(flip, first, second)
    return start.astype(jnp.int32), goal.astype(jnp.int32)


def _random_endpoints(key: jax.Array, size: jax.Array, min_distance: int) -> tuple[jax.Array, jax.Array]:
    def draw(k):
        a, b = jax.random.split(k)
        return (jax.random.randint(a, (2,), 0, size).astype(jnp.int32),
                jax.random.randint(b, (2,), 0, size).astype(jnp.int32))

    def far(pair):
        return jnp.sum(jnp.abs(pair[0] - pair[1])) >= min_distance

    def body(state):
        k, _ = state
        k, sub = jax.random.split(k)
        return k, draw(sub)

    _, pair = jax.lax.while_loop(lambda s: ~far(s[1]), body, (key, draw(key)))
    return pair


DISTANCE_STEPS = 4
"""`aimed_instance`'s candidates cycle through this many start-goal distances."""


def candidate_distances(target: jax.Array | int, height: jax.Array | int, width: jax.Array | int,
                        count: int) -> jax.Array:
    """(count,) start-goal Manhattan distances for instances aimed at a BFS optimum `target`: the
    target, or above the grid's largest distance the largest of the target's parity (a 4-connected
    optimum has its distance's parity and is at least it, so more needs a detour), then the
    `DISTANCE_STEPS` - 1 below it of the same parity, in turn."""
    largest = height + width - 2
    top = jnp.where(target <= largest, target, largest - (largest - target) % 2)
    return jnp.maximum(top - 2 * (jnp.arange(count) % DISTANCE_STEPS), 2 - top % 2)


def aimed_instance(key: jax.Array, height: jax.Array | int, width: jax.Array | int, obstacles: jax.Array | int,
                   target: jax.Array | int, config: GridConfig, candidates: int = 64) -> GridInstance:
    """Of `candidates` instances drawn at `candidate_distances`, the first whose BFS optimum is
    nearest `target` (jit- and vmap-able; `check_target` checks a concrete target)."""
    distances = candidate_distances(target, height, width, candidates)
    keys = jax.random.split(key, candidates)
    pool = jax.vmap(lambda k, d: draw_instance(k, height, width, obstacles, config, d))(keys, distances)
    optima = jax.vmap(lambda inst: shortest_path_length(inst, config.connectivity))(pool)
    best = jnp.argmin(jnp.abs(optima - target))
    return jax.tree.map(lambda x: x[best], pool)


def check_target(target: int, candidates: int) -> None:
    if target < 1 or candidates < 1:
        raise ValueError(f"target={target}, candidates={candidates}; both must be >= 1")


def shortest_path_length(instance: GridInstance, connectivity: int = 4) -> jax.Array:
    """The optimal number of moves from start to goal."""
    return bfs_distances(instance.free, instance.goal, connectivity)[instance.start[0], instance.start[1]]


def step_dynamic(key: jax.Array, free: jax.Array, positions: jax.Array, robot: jax.Array) -> jax.Array:
    """One step of the dynamic obstacles (D, 2): in turn, each proposes a random 4-neighbour or
    staying put and takes it if the cell is free, not held by the robot, not held by another
    obstacle (at its new cell if it has moved, its old one if not), and not a swap with an
    obstacle that moved before it."""
    table = jnp.asarray(((0, 0),) + MOVES_4, jnp.int32)
    count = positions.shape[0]
    proposals = positions + table[jax.random.randint(key, (count,), 0, len(table))]

    def move_one(k, new):
        target = proposals[k]
        moved = jnp.arange(count) < k
        held = jnp.where(moved[:, None], new, positions)
        others = jnp.arange(count) != k
        taken = jnp.any(others & jnp.all(held == target, axis=-1))
        swap = jnp.any(moved & jnp.all(new == positions[k], axis=-1) & jnp.all(positions == target, axis=-1))
        ok = is_free(free, target) & ~jnp.all(target == robot) & ~taken & ~swap
        return new.at[k].set(jnp.where(ok, target, positions[k]))

    return jax.lax.fori_loop(0, count, move_one, positions)
