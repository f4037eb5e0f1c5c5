"""Random mazes (navjax.world.maze): connected, routed by exact shortest paths, solvable from every start."""

import collections

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import navjax
from navjax.controllers import rollout_success
from navjax.env import make_env
from navjax.robot.model import geometry
from navjax.world import maze
from navjax.world.layout import clearance, sample_layout

# Compiled without most of XLA's optimisations (conftest): compiling dominates these short runs.
pytestmark = pytest.mark.usefixtures("fast_compiles")

KEYS = jax.random.split(jax.random.PRNGKey(11), 16)


@pytest.fixture(scope="module")
def mazes():
    """The maze scenario's env, 16 layouts, and each layout's open edges read back from its walls."""
    env = make_env("maze")
    world = env.config.world
    layouts = jax.jit(jax.vmap(lambda k: sample_layout(k, env.config)))(KEYS)
    centre, _ = maze.edge_walls(world)
    walls = np.asarray(layouts.obstacles.pos)[:, : world.num_maze_walls]
    closed = np.linalg.norm(centre[None, :, None] - walls[:, None], axis=-1).min(axis=-1) < 1e-4  # (16, E)
    return env, ~closed, layouts


def _bfs(opened: np.ndarray, n: int, source: int) -> np.ndarray:
    """Textbook breadth-first search over the open edges, in plain Python."""
    adjacent = collections.defaultdict(list)
    for (a, b), is_open in zip(maze.edge_cells(n), opened):
        if is_open:
            adjacent[int(a)].append(int(b))
            adjacent[int(b)].append(int(a))
    dist = np.full(n * n, -1)
    dist[source] = 0
    queue = collections.deque([source])
    while queue:
        c = queue.popleft()
        for d in adjacent[c]:
            if dist[d] < 0:
                dist[d] = dist[c] + 1
                queue.append(d)
    return dist


def test_carving_gives_a_spanning_tree_and_loops_only_add_passages():
    world = make_env("maze").config.world
    n = world.maze_cells
    for loops, keys in ((0.0, KEYS[:8]), (world.maze_loops, KEYS[8:])):
        config = navjax.configure("maze", maze_loops=loops).world
        for o in np.asarray(jax.vmap(lambda k: maze.carve(k, config))(keys)):
            assert np.all(_bfs(o, n, 0) >= 0)  # every cell reachable from every other
            if loops == 0:
                assert o.sum() == n * n - 1  # connected with n^2 - 1 edges: a tree
            else:
                assert o.sum() > n * n - 1


def test_every_maze_is_connected_and_unused_wall_slots_are_parked(mazes):
    env, opened, layouts = mazes
    world = env.config.world
    pos = np.asarray(layouts.obstacles.pos)[:, : world.num_maze_walls]
    for o, p in zip(opened, pos):
        assert np.all(_bfs(o, world.maze_cells, 0) >= 0)
        inside = np.all(np.abs(p) <= world.half_extent, axis=-1)
        assert inside.sum() == (~o).sum()  # one slot per closed edge, the rest outside the arena
        assert np.all(p[~inside, 0] > 50)


def test_routes_are_shortest_paths_through_open_edges(mazes):
    env, opened, layouts = mazes
    world = env.config.world
    n = world.maze_cells
    for i, (o, route, goal) in enumerate(zip(opened, np.asarray(layouts.route), np.asarray(layouts.goal))):
        obstacles = jax.tree.map(lambda x: x[i], layouts.obstacles)
        goal_cell = int(maze.cell_of(jnp.asarray(goal), world))
        to_goal = _bfs(o, n, goal_cell)
        np.testing.assert_array_equal(np.asarray(maze.distances(jnp.asarray(o), goal_cell, n)), to_goal)
        for cell in range(n * n):
            nxt = route[cell]
            assert to_goal[nxt] == max(to_goal[cell] - 1, 0)
            if cell != goal_cell:
                # The straight segment between the two centres stays clear of every wall.
                ends = np.asarray(maze.cell_centre(jnp.array([cell, nxt]), world))
                points = ends[0] + np.linspace(0, 1, 11)[:, None] * (ends[1] - ends[0])
                _, gap = clearance(jnp.asarray(points), obstacles, world)
                assert float(gap.min()) >= world.maze_cell / 2 - world.maze_wall_thickness / 2 - 1e-3


def test_start_and_goal_are_clear_and_the_configured_path_length_apart(mazes):
    env, opened, layouts = mazes
    world, robot = env.config.world, env.config.robot
    lo, hi = world.maze_path_cells
    for i, o in enumerate(opened):
        start, goal = np.asarray(layouts.start[i, :2]), np.asarray(layouts.goal[i])
        path = _bfs(o, world.maze_cells, int(maze.cell_of(jnp.asarray(start), world)))
        assert lo <= path[int(maze.cell_of(jnp.asarray(goal), world))] <= hi
        obstacles = jax.tree.map(lambda x: x[i], layouts.obstacles)
        wall, obs = clearance(jnp.asarray(np.stack([start, goal])), obstacles, world)
        gaps = np.minimum(np.asarray(wall), np.asarray(obs))
        assert gaps[0] >= geometry(robot).radius + world.start_clearance - 1e-5
        assert gaps[1] >= world.goal_clearance - 1e-5


def test_waypoints_make_the_maze_solvable_by_a_scripted_controller():
    """Steering at the waypoint solves every maze; steering straight at the goal mostly does not."""
    routed = rollout_success("maze", 32, waypoints=True)
    reactive = rollout_success("maze", 32)
    assert routed["success_rate"] == 1.0
    assert reactive["success_rate"] < 0.5


def test_maze_options_are_validated():
    with pytest.raises(ValueError, match="maze_cells=1"):
        navjax.configure("maze", maze_cells=1)
    with pytest.raises(ValueError, match="waypoints=True needs a maze"):
        navjax.configure("arena", waypoints=True)
    with pytest.raises(ValueError, match="maze_path_cells"):
        navjax.configure("maze", maze_path_cells=(5, 2))
    with pytest.raises(ValueError, match="maze corridors"):
        navjax.configure("maze", maze_cells=40)
