"""Per-world random layouts: obstacle poses, start pose and goal, drawn from a PRNG key.

Everything here is a pure function of its key, so the same key gives the same world. Shapes are
static (one slot per configured obstacle); rejection sampling runs in a `lax.while_loop` until
the start and the goal are both valid, so no world starts inside or too close to an obstacle.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from navjax.arrays import first_accepted
from navjax.config import EnvConfig, WorldConfig
from navjax.robot import model as robot_model
from navjax.world import geometry, maze

CANDIDATES = 32
"""Start and goal candidates drawn per attempt; the first valid one is used."""

EVAL_STREAM = 0x5EED_E7A1
"""Root of the held-out evaluation key stream (see `eval_keys`)."""

VALIDATION_STREAM = 0x7A1_DA7E
"""Root of the validation key stream: worlds used to pick a run's best policy, disjoint from both
training's and the held-out evaluation's."""


@struct.dataclass
class Obstacles:
    """Static shapes (numpy, from the config) and per-world poses (jax arrays) of the obstacles."""

    pos: jax.Array  # (K, 2) centre xy (m)
    yaw: jax.Array  # (K,) box rotation about z (rad)
    vel: jax.Array  # (K, 2) velocity (m/s); zero for static obstacles
    target: jax.Array  # (K, 2) where a pedestrian walks to (`social` motion); unused otherwise


@struct.dataclass
class Layout:
    obstacles: Obstacles
    start: jax.Array  # (3,) footprint-centre x, y and heading (rad)
    goal: jax.Array  # (2,)
    route: jax.Array  # (cells^2,) int32 next maze cell toward the goal from each cell; (0,) without a maze
    exits: jax.Array  # (cells^2, 3) each cell's exit point on the route and the route's length on from it (`maze.exits`); (0, 3) unless progress_distance="maze"


def shape_arrays(world: WorldConfig) -> tuple[np.ndarray, np.ndarray]:
    """(is_box (K,) bool, size (K, 2)) of the configured obstacles, as static numpy arrays."""
    is_box = np.array([o.kind == "box" for o in world.slots], dtype=bool)
    size = np.array([o.size for o in world.slots], dtype=np.float32).reshape(-1, 2)
    return is_box, size


def clearance(points: jax.Array, obstacles: Obstacles, world: WorldConfig) -> tuple[jax.Array, jax.Array]:
    """Distance (m) from points (..., 2) to the nearest wall face and to the nearest obstacle surface.

    Negative inside an obstacle. Returns (wall_distance, obstacle_distance), each of shape (...);
    see `navjax.world.geometry`.
    """
    points = jnp.asarray(points)
    is_box, size = shape_arrays(world)
    return (geometry.wall_distance(points, world.half_extent),
            geometry.obstacle_distance(points, is_box, obstacles.pos, obstacles.yaw, size))


def _place_obstacles(key: jax.Array, world: WorldConfig) -> Obstacles:
    """Every slot in a cell of its own, jittered in it. With `layout_seed` the static slots' cells,
    offsets and yaws come from that seed (one room for every world) and only the moving slots'
    cells among the rest, offsets and headings from `key`."""
    k = world.num_obstacles
    if k == 0:
        z = jnp.zeros((0, 2))
        return Obstacles(pos=z, yaw=jnp.zeros((0,)), vel=z, target=z)
    cell_key, offset_key, yaw_key, dir_key = jax.random.split(key, 4)
    cells = jax.random.permutation(cell_key, world.grid**2)[:k]
    offset = jax.random.uniform(offset_key, (k, 2), minval=-1.0, maxval=1.0)
    yaw = jax.random.uniform(yaw_key, (k,), minval=-math.pi, maxval=math.pi)
    if world.layout_seed >= 0:
        moving = np.array(world.moving, bool)
        room_cell, room_offset, room_yaw = jax.random.split(jax.random.PRNGKey(world.layout_seed), 3)
        room = jax.random.permutation(room_cell, world.grid**2)  # the static slots' cells lead it
        static_order, moving_order, statics = np.cumsum(~moving) - 1, np.cumsum(moving) - 1, int((~moving).sum())
        rest = room[statics:][jax.random.permutation(cell_key, world.grid**2 - statics)]
        cells = jnp.where(moving, rest[moving_order], room[static_order])
        offset = jnp.where(moving[:, None], offset, jax.random.uniform(room_offset, (k, 2), minval=-1.0, maxval=1.0))
        yaw = jnp.where(moving, yaw, jax.random.uniform(room_yaw, (k,), minval=-math.pi, maxval=math.pi))
    inner = world.half_extent - world.passage / 2
    cell = 2 * inner / world.grid
    centre = jnp.stack([cells % world.grid, cells // world.grid], axis=-1) * cell - inner + cell / 2
    radius = np.array([o.footprint_radius() for o in world.obstacles], dtype=np.float32)
    slack = (cell / 2 - radius - world.passage / 2)[:, None]
    pos = centre + offset * slack
    heading = jax.random.uniform(dir_key, (k,), minval=-math.pi, maxval=math.pi)
    speed = np.array([o.speed for o in world.obstacles], dtype=np.float32)
    vel = jnp.stack([jnp.cos(heading), jnp.sin(heading)], axis=-1) * speed[:, None]
    return Obstacles(pos=pos, yaw=yaw, vel=vel, target=pos)


def _points(key: jax.Array, world: WorldConfig, fixed: tuple) -> jax.Array:
    """(CANDIDATES, 2) candidate points: uniform in the arena; all `fixed` (x, y) if given; drawn
    from the tuple of points `fixed` if that holds several."""
    if not fixed:
        return jax.random.uniform(key, (CANDIDATES, 2), minval=-world.half_extent, maxval=world.half_extent)
    table = jnp.asarray(fixed, jnp.float32).reshape(-1, 2)
    return table[jax.random.randint(key, (CANDIDATES,), 0, table.shape[0])]


def _first_valid(valid: jax.Array, values: jax.Array) -> tuple[jax.Array, jax.Array]:
    index = jnp.argmax(valid)
    return values[index], valid[index]


def _attempt(key: jax.Array, config: EnvConfig) -> tuple[Layout, jax.Array]:
    world = config.world
    if world.maze_cells:
        return _maze_attempt(key, config)
    obstacle_key, start_key, goal_key, heading_key = jax.random.split(key, 4)
    obstacles = _place_obstacles(obstacle_key, world)
    margin = robot_model.geometry(config.robot).radius + world.start_clearance
    starts = _points(start_key, world, world.start_point)
    wall, obs = clearance(starts, obstacles, world)
    start, start_ok = _first_valid(jnp.minimum(wall, obs) >= margin, starts)

    goals = _points(goal_key, world, world.goal_set)
    wall, obs = clearance(goals, obstacles, world)
    distance = jnp.linalg.norm(goals - start, axis=-1)
    dmin, dmax = world.start_goal_distance
    goal_ok = (jnp.minimum(wall, obs) >= world.goal_clearance) & (distance >= dmin) & (distance <= dmax)
    goal, goal_ok = _first_valid(goal_ok, goals)
    heading = jax.random.uniform(heading_key, (), minval=-math.pi, maxval=math.pi)
    layout = Layout(obstacles=obstacles, start=jnp.append(start, heading), goal=goal, route=NO_ROUTE, exits=NO_EXITS)
    return layout, start_ok & goal_ok


NO_ROUTE = jnp.zeros((0,), jnp.int32)
NO_EXITS = jnp.zeros((0, 3), jnp.float32)


def _maze_attempt(key: jax.Array, config: EnvConfig) -> tuple[Layout, jax.Array]:
    """A maze world (`navjax.world.maze`; one fixed maze with `layout_seed`): start and goal in
    cells `maze_path_cells` apart along the maze, the configured obstacles at the centres of other
    cells, movers heading down an open side. `ok` is False when no cell lies at such a path length
    from the start cell."""
    world = config.world
    n, cell, half_wall = world.maze_cells, world.maze_cell, world.maze_wall_thickness / 2
    keys = jax.random.split(key, 8)
    start_cell = jax.random.randint(keys[1], (), 0, n * n)
    lo, hi = world.maze_path_cells
    if world.layout_seed >= 0:  # one maze for every world: carved and searched once, on the host
        opened, doors, table, routes = map(jnp.asarray, maze.fixed_maze(world))
        from_start = table[start_cell]
    else:
        opened, doors = maze.carve(keys[0], world), maze.door_ends(keys[0], world)
        from_start = maze.distances(opened, start_cell, n)
    reachable = (from_start >= lo) & (from_start <= hi)
    goal_cell = jax.random.choice(keys[2], n * n, p=reachable / jnp.maximum(reachable.sum(), 1))

    def jittered(k, c, margin):
        room = max(cell / 2 - half_wall - margin, 0.0)
        return maze.cell_centre(c, world) + jax.random.uniform(k, (2,), minval=-room, maxval=room)

    start = jittered(keys[3], start_cell, robot_model.geometry(config.robot).radius + world.start_clearance)
    goal = jittered(keys[4], goal_cell, world.goal_clearance)

    wall_pos, wall_yaw = maze.wall_poses(opened, world, doors)
    k = len(world.obstacles)
    taken = jnp.zeros(n * n).at[start_cell].set(2.0).at[goal_cell].set(2.0)
    cells = jnp.argsort(jax.random.uniform(keys[5], (n * n,)) + taken)[:k]
    edges = jnp.asarray(maze.neighbours(n)[1])
    open_sides = (edges[cells] >= 0) & opened[jnp.maximum(edges[cells], 0)]  # (k, 4) east, north, west, south
    side = jax.random.categorical(keys[6], jnp.where(open_sides, 0.0, -jnp.inf))
    angle = side * (jnp.pi / 2)
    speed = np.array([o.speed for o in world.obstacles], np.float32)
    vel = jnp.stack([jnp.cos(angle), jnp.sin(angle)], -1) * speed[:, None]
    pos = maze.cell_centre(cells, world)
    yaw = jax.random.uniform(keys[7], (k,), minval=-math.pi, maxval=math.pi)
    obstacles = Obstacles(pos=jnp.concatenate([wall_pos, pos]), yaw=jnp.concatenate([wall_yaw, yaw]),
                          vel=jnp.concatenate([jnp.zeros_like(wall_pos), vel]),
                          target=jnp.concatenate([wall_pos, pos]))
    if world.layout_seed >= 0:
        route = routes[goal_cell]
    else:
        route = maze.next_cells(opened, maze.distances(opened, goal_cell, n), n)
    heading = jax.random.uniform(jax.random.fold_in(key, 9), (), minval=-math.pi, maxval=math.pi)
    exits = (maze.exits(route, goal, world, doors, config.door_alignment) if config.progress_distance == "maze"
             else NO_EXITS)
    return Layout(obstacles=obstacles, start=jnp.append(start, heading), goal=goal, route=route,
                  exits=exits), reachable.any()


def check_room(config: EnvConfig) -> None:
    """A one-line ValueError where a fixed room (`layout_seed`) blocks the fixed start or a goal of
    `goal_set`: no world could ever be drawn (host-side check, run when an env is built)."""
    world = config.world
    if world.layout_seed < 0 or not (world.start_point or world.goal_set):
        return
    obstacles = _place_obstacles(jax.random.PRNGKey(0), world)
    static = ~np.array(world.moving, bool)
    room = jax.tree.map(lambda x: x[static], obstacles)
    furniture = dataclasses.replace(world, obstacles=tuple(o for o in world.obstacles if o.speed == 0))

    def gap(points):
        wall, obs = clearance(jnp.asarray(points, jnp.float32).reshape(-1, 2), room, furniture)
        return np.asarray(jnp.minimum(wall, obs))

    margin = robot_model.geometry(config.robot).radius + world.start_clearance
    if world.start_point and gap(world.start_point)[0] < margin:
        raise ValueError(f"start_point={list(world.start_point)} is within {margin:.3f} m of the room of "
                         f"layout_seed={world.layout_seed}; choose another seed or start")
    for point, g in zip(world.goal_set, gap(world.goal_set) if world.goal_set else ()):
        if g < world.goal_clearance:
            raise ValueError(f"goal {list(point)} of goal_set is within goal_clearance={world.goal_clearance} m "
                             f"of the room of layout_seed={world.layout_seed}; choose another seed or goal")


def sample_layout(key: jax.Array, config: EnvConfig) -> Layout:
    """A random valid world for `config`: the same key always gives the same layout.

    The first attempt draws from `key` itself, later ones from the splits of fold_in(key, 1). All
    attempts run in the loop's body, so the sampler is compiled once (not once before the loop
    and once in it): every reset and every auto-resetting step contains it."""

    def body(carry):
        attempt, later_keys, _, _ = carry
        next_keys, sub = jax.random.split(later_keys)
        first = attempt == 0
        layout, ok = _attempt(jnp.where(first, key, sub), config)
        return attempt + 1, jnp.where(first, later_keys, next_keys), layout, ok

    blank = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(lambda k: _attempt(k, config)[0], key))
    start = (jnp.zeros((), jnp.int32), jax.random.fold_in(key, 1), blank, jnp.zeros((), bool))
    return jax.lax.while_loop(lambda c: ~c[3], body, start)[2]


GOAL_ATTEMPTS = 64
"""World draws `sample_layout_with_goal` tries before it reports that a fixed goal never fits."""


def goal_fits_arena(goal, world: WorldConfig) -> bool:
    """Whether a fixed goal point keeps `goal_clearance` from the walls (host-side check)."""
    return float(np.max(np.abs(np.asarray(goal, dtype=np.float64)))) <= world.half_extent - world.goal_clearance


def sample_layout_with_goal(key: jax.Array, config: EnvConfig, goal: jax.Array) -> tuple[Layout, jax.Array]:
    """A random world whose goal is the fixed point `goal` (2,): (layout, ok).

    Obstacles and start are drawn as in `sample_layout`, under the same rules: the start keeps
    `geometry(config.robot).radius + start_clearance` (the footprint disc of the MJCF) from obstacles and walls and lies `start_goal_distance` from the
    goal; the obstacles are redrawn until the goal keeps `goal_clearance` from them. `ok` is False
    when no such world came up in `GOAL_ATTEMPTS` draws (e.g. a goal outside the arena).
    """
    world = config.world
    goal = jnp.asarray(goal, jnp.float32)
    margin = robot_model.geometry(config.robot).radius + world.start_clearance
    dmin, dmax = world.start_goal_distance

    def attempt(k):
        obstacle_key, start_key, heading_key = jax.random.split(k, 3)
        obstacles = _place_obstacles(obstacle_key, world)
        wall, obs = clearance(goal, obstacles, world)
        goal_ok = jnp.minimum(wall, obs) >= world.goal_clearance
        starts = _points(start_key, world, world.start_point)
        wall, obs = clearance(starts, obstacles, world)
        distance = jnp.linalg.norm(starts - goal, axis=-1)
        start, start_ok = _first_valid((jnp.minimum(wall, obs) >= margin) & (distance >= dmin) & (distance <= dmax),
                                       starts)
        heading = jax.random.uniform(heading_key, (), minval=-math.pi, maxval=math.pi)
        return (Layout(obstacles=obstacles, start=jnp.append(start, heading), goal=goal, route=NO_ROUTE, exits=NO_EXITS),
                goal_ok & start_ok)

    layout, ok = first_accepted(attempt, key, GOAL_ATTEMPTS)
    return layout, ok


def eval_keys(num_episodes: int, seed: int = 0) -> jax.Array:
    """Keys of the held-out evaluation worlds: a stream disjoint from training's.

    Training draws every world from `jax.random.PRNGKey(seed)`'s descendants; evaluation episode i
    uses fold_in(fold_in(PRNGKey(EVAL_STREAM), seed), i), a different root, so the two never share a
    layout except by a 2^-64 collision.
    """
    return _stream_keys(EVAL_STREAM, num_episodes, seed)


def validation_keys(num_episodes: int, seed: int = 0) -> jax.Array:
    """Keys of the validation worlds (model selection during training), another disjoint stream."""
    return _stream_keys(VALIDATION_STREAM, num_episodes, seed)


def _stream_keys(stream: int, num_episodes: int, seed: int) -> jax.Array:
    root = jax.random.fold_in(jax.random.PRNGKey(stream), seed)
    return jax.vmap(lambda i: jax.random.fold_in(root, i))(jnp.arange(num_episodes))
