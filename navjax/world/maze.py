"""Random mazes drawn per world from a key (paper 000's Env2 and Env3), and routes through them.

The arena is cut into `maze_cells x maze_cells` square cells. Neighbouring cells share an edge;
the maze opens the edges of a random spanning tree of this grid (Kruskal's algorithm over random
edge weights), so every cell is reachable from every other, then opens each remaining edge with
probability `maze_loops`. Every closed edge is a wall slot: a box one cell long and
`maze_wall_thickness` thick, overlapping its neighbours at the corners. A spanning tree keeps
exactly (cells - 1)^2 of the 2 * cells * (cells - 1) internal edges closed, so that is the number
of wall slots; the slots of walls that loops opened are parked far outside the arena.

Doors (`maze_door` > 0, paper 000's narrow maze): an open edge is not fully open but keeps a wall
one cell less the door long, leaving a gap of `maze_door` at one end of the edge (`door_ends`,
drawn with the maze). Where a wall meets that end, the passage is exactly the door wide; any edge
may be open, so every edge has a door-wall slot, parked while the edge is closed.

Cells are numbered row * cells + column from the south-west corner. Edge e < cells * (cells - 1)
joins cell (row, col) to its east neighbour (a wall along y); the rest join a cell to its north
neighbour (a wall along x).

Routes: `distances` is a breadth-first search over the open edges (exact shortest paths in a grid
graph with unit edges, the same as A* with any admissible heuristic), and `next_cells` the next
cell on a shortest path to the goal from every cell; `waypoint` turns that into the look-ahead
point the `waypoints` observation steers to, and `exits` / `route_distance` into the distance along
that route (through the doors) that `progress_distance="maze"` scores progress by.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from navjax.config import WorldConfig
from navjax.world.builder import PARKED


def edge_cells(n: int) -> np.ndarray:
    """(E, 2) the two cells each internal edge of an n x n grid joins (E = 2 n (n - 1))."""
    east = [(r * n + c, r * n + c + 1) for r in range(n) for c in range(n - 1)]
    north = [(r * n + c, (r + 1) * n + c) for r in range(n - 1) for c in range(n)]
    return np.array(east + north, dtype=np.int32).reshape(-1, 2)


def edge_walls(world: WorldConfig) -> tuple[np.ndarray, np.ndarray]:
    """Centre (E, 2) and yaw (E,) of the wall box on each internal edge."""
    n, cell, h = world.maze_cells, world.maze_cell, world.half_extent
    centre, yaw = [], []
    for a, b in edge_cells(n):
        ra, ca = divmod(int(a), n)
        rb, cb = divmod(int(b), n)
        centre.append((-h + (ca + cb + 1) / 2 * cell, -h + (ra + rb + 1) / 2 * cell))
        yaw.append(math.pi / 2 if ra == rb else 0.0)  # east edge: the wall runs along y
    return np.array(centre, np.float32).reshape(-1, 2), np.array(yaw, np.float32)


def neighbours(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(n*n, 4) neighbour cell of every cell to the east, north, west and south (the cell itself
    beyond the border) and (n*n, 4) the edge between them (-1 beyond the border)."""
    index = {tuple(map(int, e)): i for i, e in enumerate(edge_cells(n))}
    cells, edges = np.zeros((n * n, 4), np.int32), np.full((n * n, 4), -1, np.int32)
    for r in range(n):
        for c in range(n):
            i = r * n + c
            for k, (dr, dc) in enumerate(((0, 1), (1, 0), (0, -1), (-1, 0))):
                rr, cc = r + dr, c + dc
                cells[i, k] = rr * n + cc if 0 <= rr < n and 0 <= cc < n else i
                if 0 <= rr < n and 0 <= cc < n:
                    edges[i, k] = index[(min(i, rr * n + cc), max(i, rr * n + cc))]
    return cells, edges


def carve(key: jax.Array, world: WorldConfig) -> jax.Array:
    """(E,) bool: which internal edges of this world's maze are open."""
    n = world.maze_cells
    ends = jnp.asarray(edge_cells(n))
    tree_key, loop_key = jax.random.split(key)
    order = jnp.argsort(jax.random.uniform(tree_key, (len(ends),)))

    def join(i, carry):  # Kruskal: open an edge if it joins two components, then merge them
        component, opened = carry
        e = order[i]
        a, b = component[ends[e, 0]], component[ends[e, 1]]
        joins = a != b
        component = jnp.where(joins & (component == b), a, component)
        return component, opened.at[e].set(joins)

    _, tree = jax.lax.fori_loop(0, len(ends), join, (jnp.arange(n * n), jnp.zeros(len(ends), bool)))
    return tree | (jax.random.uniform(loop_key, (len(ends),)) < world.maze_loops)


def door_ends(key: jax.Array, world: WorldConfig) -> jax.Array:
    """(E,) +1 or -1: at which end of each internal edge its door lies (+1: the end with the larger
    coordinate along the edge). Drawn from the maze's key, so one key gives one maze."""
    edges = 2 * world.maze_cells * (world.maze_cells - 1)
    return jnp.where(jax.random.bernoulli(jax.random.fold_in(key, 1), 0.5, (edges,)), 1.0, -1.0)


def distances(opened: jax.Array, source: jax.Array, n: int) -> jax.Array:
    """(n*n,) int32 path length in cells from `source` to every cell through the open edges."""
    cells, edges = neighbours(n)
    passable = (edges >= 0) & opened[jnp.maximum(edges, 0)]  # (n*n, 4)
    far = n * n

    def relax(_, dist):
        through = jnp.where(passable, dist[cells] + 1, far)
        return jnp.minimum(dist, through.min(axis=-1))

    start = jnp.full(n * n, far, jnp.int32).at[source].set(0)
    return jax.lax.fori_loop(0, n * n - 1, relax, start)


def next_cells(opened: jax.Array, to_goal: jax.Array, n: int) -> jax.Array:
    """(n*n,) int32 the neighbour one step closer to the goal from each cell (the goal: itself)."""
    cells, edges = map(jnp.asarray, neighbours(n))
    passable = (edges >= 0) & opened[jnp.maximum(edges, 0)]
    through = jnp.where(passable, to_goal[cells], n * n + 1)
    best = cells[jnp.arange(n * n), jnp.argmin(through, axis=-1)]
    return jnp.where(to_goal == 0, jnp.arange(n * n), best)


@functools.lru_cache(maxsize=None)
def fixed_maze(world: WorldConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The one maze of `world.layout_seed`, computed once on the host: its open edges (E,), door
    ends (E,), path lengths between all cells (n*n, n*n) and next cells toward every goal
    (goal, cell). A fixed maze's reset then looks these up instead of carving and searching."""
    n = world.maze_cells
    with jax.ensure_compile_time_eval():
        key = jax.random.PRNGKey(world.layout_seed)
        opened = carve(key, world)
        doors = door_ends(key, world)
        table = jax.vmap(lambda cell: distances(opened, cell, n))(jnp.arange(n * n))
        routes = jax.vmap(lambda to_goal: next_cells(opened, to_goal, n))(table)
        return tuple(np.asarray(x) for x in (opened, doors, table, routes))


def cell_of(points: jax.Array, world: WorldConfig) -> jax.Array:
    """Index (...,) of the maze cell holding each point (..., 2); points outside go to the border cell."""
    n = world.maze_cells
    rc = jnp.clip(jnp.floor((points + world.half_extent) / world.maze_cell), 0, n - 1).astype(jnp.int32)
    return rc[..., 1] * n + rc[..., 0]


def cell_centre(cell: jax.Array, world: WorldConfig) -> jax.Array:
    """Centre (..., 2) of maze cell(s) `cell` (...,)."""
    row, col = jnp.divmod(cell, world.maze_cells)
    return (jnp.stack([col, row], axis=-1) + 0.5) * world.maze_cell - world.half_extent


def waypoint(position: jax.Array, goal: jax.Array, route: jax.Array, world: WorldConfig) -> jax.Array:
    """The look-ahead point (2,) from `position` (2,) toward `goal` along `route` (next_cells).

    In the goal's cell it is the goal; elsewhere the centre of the next cell on the route. The
    straight line from anywhere in a cell to a neighbour's centre crosses their shared edge in its
    middle third, so following waypoints never cuts a corner into a wall.
    """
    cell = cell_of(position, world)
    ahead = route[cell]
    return jnp.where(ahead == cell, goal, cell_centre(ahead, world))


def door_points(world: WorldConfig, doors: jax.Array | None = None) -> jax.Array:
    """(E, 2) the middle of the passage through each internal edge when it is open: the middle of
    its door (`maze_door` > 0, at the end `doors` says), or of the edge (fully open edges)."""
    centre, yaw = map(jnp.asarray, edge_walls(world))
    if not world.maze_door:
        return centre
    along = jnp.stack([jnp.cos(yaw), jnp.sin(yaw)], -1)
    reach = (world.maze_cell - world.maze_wall_thickness - world.maze_door) / 2
    return centre + reach * doors[:, None] * along


def exits(route: jax.Array, goal: jax.Array, world: WorldConfig, doors: jax.Array | None = None,
          alignment: float = 1.0) -> jax.Array:
    """(n*n, 3) for each cell the point (x, y) it is left by on the route to `goal` (the passage
    into `route`'s next cell; in the goal's cell the goal) and the route's length from that point
    to the goal: the passages' middles joined by straight lines, each of which stays inside one
    cell (a room is convex), each measured as `route_distance` measures it (with `alignment`).
    `route_distance` reads it."""
    n = world.maze_cells
    cells, edges = map(jnp.asarray, neighbours(n))
    here = jnp.arange(n * n)
    side = jnp.argmax(cells == route[:, None], axis=-1)
    edge = edges[here, side]
    at_goal = route == here
    point = jnp.where(at_goal[:, None], goal, door_points(world, doors)[jnp.maximum(edge, 0)])
    leg = jax.vmap(lambda o, p, c: _leg(o, p, c, world, alignment))(point - point[route], point[route], route)
    hop = jnp.where(at_goal, 0.0, leg)

    def relax(_, remaining):
        return hop + jnp.where(at_goal, 0.0, remaining[route])

    remaining = jax.lax.fori_loop(0, n * n - 1, relax, jnp.zeros(n * n))
    return jnp.concatenate([point, remaining[:, None]], -1)


def _leg(offset: jax.Array, exit_point: jax.Array, cell: jax.Array, world: WorldConfig, alignment: float) -> jax.Array:
    """Length of `offset` (2,) from `cell`'s exit `exit_point`, its part across a door (along the
    door's wall) stretched by `alignment`; the goal, inside its cell, keeps the straight line."""
    if alignment == 1.0:
        return jnp.linalg.norm(offset)
    from_centre = exit_point - cell_centre(cell, world)
    on_wall = jnp.max(jnp.abs(from_centre)) > world.maze_cell / 2 - 1e-3
    wall_along_x = jnp.abs(from_centre[0]) < jnp.abs(from_centre[1])  # a north or south door
    stretch = jnp.where(on_wall, alignment, 1.0)
    scale = jnp.where(wall_along_x, jnp.stack([stretch, 1.0]), jnp.stack([1.0, stretch]))
    return jnp.linalg.norm(offset * scale)


def route_distance(position: jax.Array, exits_: jax.Array, world: WorldConfig, alignment: float = 1.0) -> jax.Array:
    """Length (m) of the route from `position` (2,) to the goal of `exits_` (`exits`, built with
    the same `alignment`): straight to its cell's exit, then on along the route. Continuous along
    a route's door middles; it jumps where the robot leaves a cell by a passage off the route.

    `alignment` > 1 stretches the offset across a door (along its wall) by that factor in the leg
    to it, sqrt(along^2 + (alignment * across)^2): the distance then falls fastest on a path that
    meets the door square on (across ~ along^(alignment^2)), not on the straight line that clips
    its jamb. Going through a door off its middle, the distance drops by up to twice
    `alignment` times the offset: the approach paid that back first, so a route's total is kept."""
    cell = cell_of(position, world)
    exit_ = exits_[cell]
    return _leg(position - exit_[:2], exit_[:2], cell, world, alignment) + exit_[2]


def _parked(count: int, first: int = 0) -> jax.Array:
    return jnp.stack([PARKED + 2.0 * (first + jnp.arange(count)), jnp.zeros(count)], -1)


def wall_poses(opened: jax.Array, world: WorldConfig, doors: jax.Array | None = None) -> tuple[jax.Array, jax.Array]:
    """(W, 2) centres and (W,) yaws of the wall slots (`WorldConfig.slots`: full walls, then door
    walls) for a maze whose open edges are `opened`; `doors`: `door_ends`, with `maze_door` > 0."""
    centre, yaw = map(jnp.asarray, edge_walls(world))
    (closed,) = jnp.nonzero(~opened, size=world.num_maze_walls, fill_value=-1)
    used = closed >= 0
    pos = jnp.where(used[:, None], centre[jnp.maximum(closed, 0)], _parked(world.num_maze_walls))
    yaws = jnp.where(used, yaw[jnp.maximum(closed, 0)], 0.0)
    if not world.num_door_walls:
        return pos, yaws
    # a door at the +1 end moves the wall toward the -1 end by (door + thickness) / 2: it then
    # spans from the far corner's overlap to the door's near side
    along = jnp.stack([jnp.cos(yaw), jnp.sin(yaw)], -1)  # each edge wall's long axis
    shift = -(world.maze_door + world.maze_wall_thickness) / 2 * doors[:, None] * along
    door_pos = jnp.where(opened[:, None], centre + shift, _parked(world.num_door_walls, world.num_maze_walls))
    return jnp.concatenate([pos, door_pos]), jnp.concatenate([yaws, jnp.where(opened, yaw, 0.0)])
