"""Paper 000 on its own terms: the narrow maze (0.6 m doors, one fixed layout or one per world),
the paper's goal-and-motion entries, and the episode-memory occupancy grid."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import navjax
from navjax.agents.policy import layouts_of
from navjax.env import make_env
from navjax.planners import optimal_path_length
from navjax.sensors import occupancy
from navjax.world import maze
from navjax.world.layout import clearance, sample_layout, shape_arrays

pytestmark = pytest.mark.usefixtures("fast_compiles")

KEYS = jax.random.split(jax.random.PRNGKey(7), 6)


@functools.lru_cache(maxsize=None)
def _layouts(name, **overrides):
    env = make_env(name, **overrides)
    return env, jax.jit(jax.vmap(lambda k: sample_layout(k, env.config)))(KEYS)


def test_doors_are_the_minimum_passage_and_closed_edges_are_walled():
    env, layouts = _layouts("maze000")
    world = env.config.world
    obstacles = jax.tree.map(lambda x: x[0], layouts.obstacles)
    opened = np.asarray(maze.carve(jax.random.PRNGKey(world.layout_seed), world))
    centre, yaw = maze.edge_walls(world)
    half = world.maze_cell / 2 - world.maze_wall_thickness / 2  # the edge between its corner walls' faces
    # every edge's line between its corner walls' faces, sampled every 3 mm: the free length is its door
    t = np.linspace(-half, half, 801)
    along = np.stack([np.cos(yaw), np.sin(yaw)], -1)
    points = centre[:, None] + t[None, :, None] * along[:, None]
    _, gap = clearance(jnp.asarray(points, jnp.float32), obstacles, world)
    gaps = np.mean(np.asarray(gap) > 1e-6, axis=1) * 2 * half
    assert np.all(gaps[~opened] == 0.0)
    # every open edge has a door at least 0.6 m wide; where a wall meets the door's far side it is 0.6 m
    assert gaps[opened].min() == pytest.approx(world.maze_door, abs=0.01)
    assert np.all(gaps[opened] >= world.maze_door - 0.01)
    assert world.maze_door == 0.6 and world.maze_cell == 2.5 and world.half_extent == 10.0


def test_paper_maze_is_one_layout_and_the_random_variant_draws_one_per_world():
    env, fixed = _layouts("maze000")
    walls = slice(0, env.config.world.num_maze_walls + env.config.world.num_door_walls)
    pos = np.asarray(fixed.obstacles.pos)[:, walls]
    assert np.all(pos == pos[:1])
    assert len({tuple(np.round(s, 3)) for s in np.asarray(fixed.start)}) == len(KEYS)  # starts still vary
    _, drawn = _layouts("maze000_random")
    pos = np.asarray(drawn.obstacles.pos)[:, walls]
    assert len({p.tobytes() for p in pos}) == len(KEYS)
    # the dynamic variant keeps the paper maze and adds its three movers
    env, moving = _layouts("maze000_dynamic")
    assert np.all(np.asarray(moving.obstacles.pos)[:, walls] == np.asarray(fixed.obstacles.pos)[:1, walls])
    assert np.count_nonzero(np.linalg.norm(np.asarray(moving.obstacles.vel[0]), axis=-1)) == 3


@pytest.mark.parametrize("name", ["maze000", "maze000_random"])
def test_every_start_reaches_its_goal_through_the_doors(name):
    env, layouts = _layouts(name)
    world = env.config.world
    is_box, size = shape_arrays(world)
    kind = np.where(is_box, 0, 1)  # navjax.planners.grid.BOX, CAPSULE
    for i in range(3):  # A* on the true map, inflated by the robot's radius: a 0.6 m door leaves 0.39 m
        length = optimal_path_length(world.half_extent, kind, np.asarray(layouts.obstacles.pos[i]),
                                     np.asarray(layouts.obstacles.yaw[i]), size, np.asarray(layouts.start[i, :2]),
                                     np.asarray(layouts.goal[i]), resolution=0.1)
        straight = float(np.linalg.norm(layouts.goal[i] - layouts.start[i, :2]))
        assert straight <= length < 200.0


def test_paper000_tail_holds_the_goal_bearing_and_the_last_two_commands():
    env = make_env("maze000", observation_kind="lidar")
    assert env.observation_size == env.config.lidar.num_rays + 7
    step = jax.jit(env.step)
    state = jax.jit(env.reset)(KEYS[0])
    first, second = jnp.array([1.0, -0.5]), jnp.array([0.0, 1.0])
    state = step(step(state, first), second)
    tail = np.asarray(state.obs[-7:])
    robot = env.config.robot
    v1, w1 = (1.0 * (robot.v_max - robot.v_min) / 2 + (robot.v_max + robot.v_min) / 2), -0.5 * robot.omega_max
    v2, w2 = (robot.v_max + robot.v_min) / 2, robot.omega_max
    np.testing.assert_allclose(tail[3:], [v2 / robot.v_max, w2 / robot.omega_max, v1 / robot.v_max,
                                          w1 / robot.omega_max], atol=1e-6)
    nav = state.pipeline_state
    x, y, yaw = env.dynamics.pose(nav.robot)
    centre = env.footprint(nav)
    bearing = math.atan2(float(nav.goal[1] - centre[1]), float(nav.goal[0] - centre[0])) - float(yaw)
    np.testing.assert_allclose(tail[1:3], [math.sin(bearing), math.cos(bearing)], atol=1e-5)
    np.testing.assert_allclose(tail[0], float(nav.goal_distance) / env.config.distance_scale, atol=1e-6)


def _placed(env, state, xy, yaw):
    nav = state.pipeline_state
    origin, _ = env.dynamics.lidar_frame(env.dynamics.init(jnp.zeros(3)))
    c, s = math.cos(yaw), math.sin(yaw)
    axle = jnp.array([xy[0] - (c * origin[0] - s * origin[1]), xy[1] - (s * origin[0] + c * origin[1]), yaw])
    nav = nav.replace(robot=env.dynamics.init(axle.astype(jnp.float32)), goal=jnp.array([-1.7, 1.7]),
                      memory=jnp.zeros_like(nav.memory), scan_points=jnp.zeros_like(nav.scan_points))
    return state.replace(pipeline_state=nav)


def _turned(env, state, yaw):
    """`state` with the robot turned in place to `yaw`, its memory kept."""
    nav = state.pipeline_state
    x, y, _ = env.dynamics.pose(nav.robot)
    return state.replace(pipeline_state=nav.replace(robot=env.dynamics.init(jnp.stack([x, y, yaw]))))


@pytest.mark.parametrize("memory", ["scans", "episode"])
def test_episode_memory_keeps_a_wall_after_turning_away_and_marks_the_trail(memory):
    scans = 2
    env = navjax.NavEnv(navjax.configure("empty", observation_kind="grid40", num_rays=8, fov=math.pi / 3,
                                         scans=scans, memory=memory))
    cells, channels = env.config.occupancy.cells, env.config.occupancy.channels
    step, reset = jax.jit(env.step), jax.jit(env.reset)
    idle = jnp.array([-1.0, 0.0])
    # facing the east wall (x = 2) from 1.9375 m: its returns land in row 35
    state = step(_placed(env, reset(KEYS[1]), (0.0625, 0.0625), 0.0), idle)
    grid = np.asarray(state.obs[:channels * cells * cells]).reshape(cells, cells, channels)
    seen = {(int(i), int(j)) for i, j in zip(*np.nonzero(grid[..., 0]))}
    assert seen and {i for i, _ in seen} == {35}
    state = _turned(env, state, math.pi)
    for _ in range(scans + 3):  # turned away, longer than the scan window
        state = step(state, idle)
    grid = np.asarray(state.obs[:channels * cells * cells]).reshape(cells, cells, channels)
    behind = {(39 - i, 39 - j) for i, j in seen}
    kept = {(int(i), int(j)) for i, j in zip(*np.nonzero(grid[..., 0]))}
    if memory == "scans":
        assert not behind & kept and channels == 3
        return
    assert behind <= kept and channels == 4
    # visited: the cells under the footprint only (a disc of the robot's radius, 0.125 m cells)
    visited = grid[..., 1]
    assert visited[19:21, 19:21].all() and visited.sum() <= 16 and not visited[:10].any()
    # drive 1 m ahead (west): the trail stays behind the robot, in rows below the middle
    for _ in range(25):
        state = step(state, jnp.array([1.0, 0.0]))
    grid = np.asarray(state.obs[:channels * cells * cells]).reshape(cells, cells, channels)
    trail_rows = np.nonzero(grid[..., 1].any(axis=1))[0]
    assert trail_rows.min() <= 12 and trail_rows.max() >= 19 and grid[..., 1].sum() >= 24


def test_episode_memory_grid_round_trips_through_the_replay_codec():
    env = make_env("maze000_random")
    codec = occupancy.replay_codec(env)
    state = jax.jit(env.reset)(KEYS[2])
    step = jax.jit(env.step)
    obs = []
    for i in range(6):
        state = step(state, jnp.array([1.0, 0.3 * (-1) ** i]))
        obs.append(state.obs)
    obs = jnp.stack(obs)
    assert np.asarray(obs[:, 1:6400:4]).max() == 1.0  # the visited channel is set somewhere
    packed = codec.pack(obs)
    assert packed.level.dtype == jnp.uint8 and packed.visited.shape == (6, 1600)
    np.testing.assert_array_equal(np.asarray(codec.unpack(packed)), np.asarray(obs))
    assert codec.bytes_per_observation() == 1600 + 1600 + 4 * 7


def test_a_curriculum_stage_can_put_the_goal_in_the_start_room():
    env = make_env("maze000", maze_path_cells=(0, 0), progress_distance="maze")
    layouts = jax.jit(jax.vmap(lambda k: sample_layout(k, env.config)))(KEYS)
    world = env.config.world
    np.testing.assert_array_equal(np.asarray(maze.cell_of(layouts.start[:, :2], world)),
                                  np.asarray(maze.cell_of(layouts.goal, world)))
    # in its own room the route is the straight line
    np.testing.assert_allclose(np.asarray(jax.vmap(lambda p, e: maze.route_distance(p, e, world))(
        layouts.start[:, :2], layouts.exits)), np.linalg.norm(np.asarray(layouts.goal - layouts.start[:, :2]), axis=-1),
        rtol=1e-5)


def test_door_points_are_the_middles_of_the_open_passages():
    env, layouts = _layouts("maze000")
    world = env.config.world
    opened, doors, _, _ = maze.fixed_maze(world)
    _, gap = clearance(maze.door_points(world, jnp.asarray(doors)), jax.tree.map(lambda x: x[0], layouts.obstacles),
                       world)
    # half a door from the door wall's end (and at least that from the corner's walls); inside a closed edge's wall
    assert np.asarray(gap)[opened].min() == pytest.approx(world.maze_door / 2, abs=1e-3)
    assert np.all(np.asarray(gap)[~opened] < 0)


def test_route_distance_follows_the_doors_and_falls_by_the_distance_driven_along_them():
    env, layouts = _layouts("maze000", progress_distance="maze")
    world = env.config.world
    is_box, size = shape_arrays(world)
    for i in range(3):
        start, goal, exits = (np.asarray(x[i]) for x in (layouts.start[:, :2], layouts.goal, layouts.exits))
        # the route: start, then each cell's exit (the door into the next cell on the route), then the goal
        corners, cell, route = [start], int(maze.cell_of(jnp.asarray(start), world)), np.asarray(layouts.route[i])
        while route[cell] != cell:
            corners.append(exits[cell, :2])
            cell = int(route[cell])
        corners.append(goal)
        corners = np.array(corners)
        legs = np.linalg.norm(np.diff(corners, axis=0), axis=-1)
        # points along every leg: what is left of the route from each is what is left of the legs
        t = np.linspace(0.0, 1.0, 9)[:-1]
        points = (corners[:-1, None] + t[None, :, None] * np.diff(corners, axis=0)[:, None]).reshape(-1, 2)
        left = (np.cumsum(legs[::-1])[::-1][:, None] - t[None, :] * legs[:, None]).reshape(-1)
        measured = jax.vmap(lambda p: maze.route_distance(p, jnp.asarray(exits), world))(jnp.asarray(points))
        np.testing.assert_allclose(np.asarray(measured), left, atol=1e-3)
        # it is a path around the walls: longer than the straight line, within 15 % of A* on the true map
        shortest = optimal_path_length(world.half_extent, np.where(is_box, 0, 1), np.asarray(layouts.obstacles.pos[i]),
                                       np.asarray(layouts.obstacles.yaw[i]), size, start, goal, resolution=0.1)
        assert np.linalg.norm(goal - start) < left[0] and abs(left[0] - shortest) < 0.15 * shortest


def test_door_alignment_charges_the_offset_across_a_door_and_keeps_the_route_continuous_through_it():
    env, layouts = _layouts("maze000", progress_distance="maze", door_alignment=1.5)
    plain = _layouts("maze000", progress_distance="maze")[1]
    world = env.config.world
    for i in range(3):
        exits, route = np.asarray(layouts.exits[i]), np.asarray(layouts.route[i])
        cell = int(maze.cell_of(layouts.start[i, :2], world))
        assert route[cell] != cell  # maze000 draws goals 2-10 rooms away: the start's room has a door on the route
        door, centre = exits[cell, :2], np.asarray(maze.cell_centre(jnp.asarray(cell), world))
        major = np.abs(centre - door) == np.abs(centre - door).max()  # the door's wall is half a cell off the centre
        inward = np.sign(centre - door) * major  # the door's normal, into the room
        across = inward[::-1] * (1.0 if np.dot(centre - door, inward[::-1]) >= 0 else -1.0)  # toward the room's middle
        distance = jax.jit(lambda p, e=jnp.asarray(exits): maze.route_distance(p, e, world, 1.5))
        # on the door's centre line the leg is the straight one; 0.4 m to the side it counts 1.5 x 0.4
        on_axis, aside = door + 1.0 * inward, door + 1.0 * inward + 0.4 * across
        assert float(distance(aside)) - float(distance(on_axis)) == pytest.approx(
            math.hypot(1.0, 0.6) - 1.0, abs=1e-4)
        # the steepest way down from the side point turns more toward the centre line than the straight line
        slope = np.asarray(jax.grad(distance)(jnp.asarray(aside)))
        straight = (door - aside) / np.linalg.norm(door - aside)
        assert abs(np.dot(-slope, across)) / np.linalg.norm(slope) > abs(np.dot(straight, across)) + 0.1
        # through the door along its middle the distance falls (1 cm on the near side, some on the far), by
        # no more than the 2 cm driven at the steepest slope a leg has (1.5): no jump
        before, after = door + 0.01 * inward, door - 0.01 * inward
        assert int(maze.cell_of(jnp.asarray(after), world)) == route[cell]
        assert 0.01 < float(distance(before)) - float(distance(after)) <= 0.02 * 1.5 + 1e-4
        # and the route is never shorter than with the straight legs
        assert float(distance(on_axis)) >= float(maze.route_distance(jnp.asarray(on_axis), plain.exits[i], world)) - 1e-4
    with pytest.raises(ValueError, match="door_alignment=0.5; allowed: 1 or more"):
        navjax.configure("maze000", progress_distance="maze", door_alignment=0.5)
    with pytest.raises(ValueError, match="door_alignment=1.5; .*only with progress_distance='maze'"):
        navjax.configure("maze000", door_alignment=1.5)


def test_maze_progress_pays_for_the_door_not_for_pressing_toward_a_goal_behind_a_wall():
    no_safety = (("safety_weight", 0.0),)  # progress and the step cost only
    straight, by_route = (make_env("maze000", reward="ddpg_000", reward_overrides=no_safety, progress_distance=d)
                          for d in ("straight", "maze"))
    world = by_route.config.world
    for seed in range(20):  # a start whose way out is not toward the goal
        state = jax.jit(by_route.reset)(jax.random.PRNGKey(seed))
        nav = state.pipeline_state
        here = by_route.footprint(nav)
        exit_ = nav.exits[maze.cell_of(here, world)]
        toward_goal = math.atan2(*np.asarray(nav.goal - here)[::-1])
        toward_exit = math.atan2(*np.asarray(exit_[:2] - here)[::-1])
        if abs(math.remainder(toward_goal - toward_exit, 2 * math.pi)) > 1.0:
            break
    else:
        pytest.fail("every start faced its goal through its door")

    def progress(env, heading):  # return of a second at full speed from the start, turned to `heading`
        s = state.replace(pipeline_state=nav.replace(robot=nav.robot.replace(pose=nav.robot.pose.at[2].set(heading))))
        step, total = jax.jit(env.step), 0.0
        for _ in range(5):
            s = step(s, jnp.array([1.0, 0.0]))
            total += float(s.reward)
        return total

    # straight-line progress pays for heading at the goal; route progress for heading to the door
    assert progress(straight, toward_goal) > progress(straight, toward_exit)
    assert progress(by_route, toward_exit) > progress(by_route, toward_goal)


def test_visit_map_marks_each_cell_the_footprint_centre_has_entered_and_resets_with_the_episode():
    env = navjax.make_env("empty", observation_tail="pose", visit_cells=4, time_limit=20.0)
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    state, half, k = reset(jax.random.PRNGKey(3)), env.config.world.half_extent, 4
    cell = 2 * half / k  # 1 m
    entered = set()
    for t in range(100):  # straight on, then a wide arc: across several cells of the 4 x 4 m room
        centre = np.asarray(env.footprint(state.pipeline_state))
        entered.add(tuple(np.clip(np.floor((centre + half) / cell).astype(int), 0, k - 1)))
        expected = np.zeros((k, k))
        expected[tuple(np.array(sorted(entered)).T)] = 1
        np.testing.assert_array_equal(np.asarray(state.obs[-k * k:]).reshape(k, k), expected)
        if state.done:
            break
        state = step(state, jnp.array([1.0, 0.0 if t < 8 else 0.15]))
    assert len(entered) >= 5 and state.obs.shape == (env.config.lidar.num_rays + 10 + k * k,)
    # a new episode starts with only its start cell marked
    assert float(reset(jax.random.PRNGKey(5)).obs[-k * k:].sum()) == 1.0
    slices = {name: (start, stop) for name, start, stop in layouts_of(env)[0].slices}
    assert slices["visit_map"] == (env.observation_size - k * k, env.observation_size)
    assert slices["goal_distance"] == (env.observation_size - k * k - 4, env.observation_size - k * k - 3)


def test_narrow_maze_options_are_validated():
    with pytest.raises(ValueError, match="maze_door=2.4"):
        navjax.configure("maze000", maze_door=2.4)
    with pytest.raises(ValueError, match="too narrow for the robot"):
        navjax.configure("maze000", maze_door=0.15)
    with pytest.raises(ValueError, match="waypoints=True steers through cell centres"):
        navjax.configure("maze000", waypoints=True)
    with pytest.raises(ValueError, match="memory='all'; allowed"):
        navjax.configure("maze000", memory="all")
    with pytest.raises(ValueError, match="observation_tail='paper'"):
        navjax.configure("maze000", observation_tail="paper")
    with pytest.raises(ValueError, match="observation_tail='pose' holds the robot's pose and goal"):
        navjax.env.observation_vector(jnp.ones(4), 1.0, 0.0, jnp.zeros(2), navjax.configure("arena",
                                      observation_tail="pose"), 1.0)
    with pytest.raises(ValueError, match="pose_frequencies=4 encodes the pose tail; it needs observation_tail='pose'"):
        navjax.configure("maze000", pose_frequencies=4)
    with pytest.raises(ValueError, match="pose_frequencies=-1; must be >= 0"):
        navjax.configure("maze000", observation_tail="pose", pose_frequencies=-1)
    with pytest.raises(ValueError, match="visit_cells=8 maps the visited cells in the map frame; it needs "
                                         "observation_tail='pose' \\(not 'paper000'\\)"):
        navjax.configure("maze000", visit_cells=8)
    with pytest.raises(ValueError, match="visit_cells=-2; must be >= 0"):
        navjax.configure("maze000", observation_tail="pose", visit_cells=-2)
    with pytest.raises(ValueError, match="visit_cells=4 ends the observation with the visit map, 16 entries; "
                                         "visited was not given"):
        navjax.env.observation_vector(jnp.ones(4), 1.0, 0.0, jnp.zeros(2), navjax.configure(
            "arena", observation_tail="pose", visit_cells=4), 1.0, pose=jnp.zeros(3), goal=jnp.zeros(2))
    with pytest.raises(ValueError, match="progress_distance='route'; allowed: 'straight', 'maze'"):
        navjax.configure("maze000", progress_distance="route")
    with pytest.raises(ValueError, match="progress_distance='maze' needs a maze"):
        navjax.configure("cylinders", progress_distance="maze")
