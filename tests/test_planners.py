"""Tests for navjax.planners (classical baselines on the true map)."""

import math
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from navjax.planners import (
    BOX,
    CAPSULE,
    OccupancyGrid,
    PathFollower,
    astar,
    clearance,
    line_of_sight,
    occupancy_grid,
    optimal_path_length,
    rrt_star,
)
from navjax.robot import model as robot_model
from navjax.world import geometry

# Compiled without most of XLA's optimisations (conftest): compiling dominates these short runs.
pytestmark = pytest.mark.usefixtures("fast_compiles")

SQRT2 = math.sqrt(2.0)


def unit_grid(occupied):
    """Grid with 1 m cells and origin (0, 0): cell (ix, iy) centre = (ix+.5, iy+.5)."""
    return OccupancyGrid(np.asarray(occupied, dtype=bool), 1.0, np.zeros(2))


def centre(ix, iy):
    return np.array([ix + 0.5, iy + 0.5])


def assert_valid_grid_path(grid, path):
    """Interior points are free cell centres joined by legal 8-connected moves."""
    cells = grid.world_to_cell(path)
    assert grid.is_free(cells).all()
    steps = np.abs(np.diff(cells, axis=0))
    assert (steps.max(axis=1) == 1).all()
    for (ix, iy), (jx, jy) in zip(cells[:-1], cells[1:]):
        if ix != jx and iy != jy:  # diagonal: both side cells must be free
            assert not grid.occupied[iy, jx] and not grid.occupied[jy, ix]


# ---------------------------------------------------------------- A* ----------

def wall_with_gap_grid():
    # 7x7 grid, wall in column ix=3 except a single gap at iy=5.
    occ = np.zeros((7, 7), dtype=bool)
    occ[:, 3] = True
    occ[5, 3] = False
    return unit_grid(occ)


def test_astar_wall_with_single_gap_is_optimal():
    grid = wall_with_gap_grid()
    res = astar(grid, centre(0, 0), centre(6, 0))
    assert res.success
    # No corner cutting: the gap (3,5) can only be entered from (2,5) and left
    # to (4,5) horizontally (diagonals into it would clip wall cells (3,4)).
    # (0,0)->(2,5): dx=2, dy=5 -> 2 diagonals + 3 straight = 2*sqrt2 + 3
    # (2,5)->(3,5)->(4,5): 2
    # (4,5)->(6,0): symmetric, 2*sqrt2 + 3
    expected = (2 * SQRT2 + 3) + 2 + (2 * SQRT2 + 3)  # = 8 + 4*sqrt2 ~ 13.657
    assert res.length == pytest.approx(expected, abs=1e-9)
    assert res.info["grid_cost"] == pytest.approx(expected, abs=1e-9)
    # With corner cutting it would be 2*(3*sqrt2 + 2) ~ 12.49: must not happen.
    assert res.length > 2 * (3 * SQRT2 + 2) + 0.5
    assert_valid_grid_path(grid, res.path)
    assert np.array_equal(res.path[0], centre(0, 0))
    assert np.array_equal(res.path[-1], centre(6, 0))
    assert any((grid.world_to_cell(p) == (3, 5)).all() for p in res.path)


def test_astar_open_grid_octile_cost():
    grid = unit_grid(np.zeros((6, 10), dtype=bool))
    res = astar(grid, centre(1, 1), centre(8, 4))
    # dx=7, dy=3 -> 3 diagonals + 4 straight moves.
    assert res.length == pytest.approx(3 * SQRT2 + 4, abs=1e-9)


def test_astar_blocks_diagonal_squeeze_between_corners():
    # Two occupied cells touching at a corner block the diagonal between them.
    occ = np.zeros((3, 3), dtype=bool)
    occ[0, 1] = occ[1, 0] = True  # cells (1,0) and (0,1)
    occ[2, 0] = occ[0, 2] = True  # close the detours around them too
    grid = unit_grid(occ)
    assert not astar(grid, centre(0, 0), centre(1, 1)).success


def test_astar_fails_when_goal_enclosed():
    occ = np.zeros((9, 9), dtype=bool)
    occ[3:6, 3:6] = True
    occ[4, 4] = False  # free goal cell surrounded by a ring of walls
    res = astar(unit_grid(occ), centre(0, 0), centre(4, 4))
    assert not res.success
    assert res.path.shape == (0, 2)
    assert math.isinf(res.length)


def test_astar_exact_endpoints_and_snapping():
    occ = np.zeros((5, 5), dtype=bool)
    occ[2, 0] = True  # start cell (0, 2) is occupied
    grid = unit_grid(occ)
    start, goal = np.array([0.3, 2.6]), np.array([4.2, 2.1])
    res = astar(grid, start, goal)
    assert res.success and res.info["start_snapped"] and not res.info["goal_snapped"]
    assert np.array_equal(res.path[0], start) and np.array_equal(res.path[-1], goal)
    # Snapped to the nearest free centre: (0,3) at sqrt(0.2^2+0.9^2)=0.92 m beats
    # (0,1) at sqrt(0.2^2+1.1^2)=1.12 m and (1,2) at sqrt(1.2^2+0.1^2)=1.20 m.
    assert np.allclose(res.path[1], centre(0, 3))
    # No free cell at all -> clean failure.
    assert not astar(unit_grid(np.ones((3, 3))), centre(0, 0), centre(2, 2)).success


def test_astar_smoothing_shortens_and_keeps_line_of_sight():
    grid = wall_with_gap_grid()
    raw = astar(grid, centre(0, 0), centre(6, 0))
    smooth = astar(grid, centre(0, 0), centre(6, 0), smooth=True)
    # Shortcuts (0,0)->(2,5), through the gap, (4,5)->(6,0): 2*sqrt(2^2+5^2) + 2.
    assert smooth.success
    assert smooth.length == pytest.approx(2 * math.sqrt(29) + 2)
    assert smooth.length < raw.length
    for a, b in zip(smooth.path[:-1], smooth.path[1:]):
        assert line_of_sight(grid, a, b)
    # In free space smoothing gives the straight line.
    free = unit_grid(np.zeros((10, 10), dtype=bool))
    res = astar(free, (0.2, 0.7), (9.1, 5.3), smooth=True)
    assert len(res.path) == 2
    assert res.length == pytest.approx(math.hypot(8.9, 4.6))


def test_line_of_sight_detects_blocking_cell():
    occ = np.zeros((5, 5), dtype=bool)
    occ[2, 2] = True
    grid = unit_grid(occ)
    assert not line_of_sight(grid, centre(0, 2), centre(4, 2))
    assert not line_of_sight(grid, centre(0, 0), centre(4, 4))
    assert line_of_sight(grid, centre(0, 4), centre(4, 3))


def test_astar_80x80_is_fast():
    rng = np.random.default_rng(1)
    k = 25
    kind = rng.integers(0, 2, k)
    pos = rng.uniform(-1.6, 1.6, (k, 2))
    yaw = rng.uniform(0, np.pi, k)
    size = rng.uniform(0.05, 0.2, (k, 2))
    grid = occupancy_grid(2.0, kind, pos, yaw, size, resolution=0.05, inflate=0.105)
    assert grid.shape == (80, 80)
    astar(grid, (-1.85, -1.85), (1.85, 1.85))  # warm-up
    t0 = time.perf_counter()
    res = astar(grid, (-1.85, -1.85), (1.85, 1.85))
    dt = time.perf_counter() - t0
    assert res.success
    # Typically a few ms; loose bound because the test machine is shared.
    assert dt < 0.15


# ------------------------------------------------------ geometry / grid ------

def test_clearance_hand_computed():
    h = 2.0
    box = dict(kind=[0], pos=[[0.0, 0.0]], yaw=[0.0], size=[[0.5, 0.25]])
    pts = np.array([
        [1.0, 0.0],    # 0.5 right of the box face x=0.5 (wall is 1.0 away)
        [1.0, 1.0],    # nearest is corner (0.5, 0.25): sqrt(0.5^2 + 0.75^2)
        [0.1, 0.05],   # inside: max(0.1-0.5, 0.05-0.25) = -0.2
        [1.9, 0.0],    # wall x=2 at 0.1, box at 1.4
    ])
    expected = [0.5, math.sqrt(0.25 + 0.5625), -0.2, 0.1]
    got = clearance(pts, h, box["kind"], box["pos"], box["yaw"], box["size"])
    assert np.allclose(got, expected)
    # Rotated by 90 deg the box spans |x| <= 0.25, |y| <= 0.5.
    rot = clearance([[1.0, 0.0], [0.0, 1.0]], h, [0], [[0.0, 0.0]], [np.pi / 2], [[0.5, 0.25]])
    assert np.allclose(rot, [0.75, 0.5])
    # Capsule (disc) of radius 0.2 at (-1, -1); unused size[1] ignored.
    cap = clearance([[-1.0, -0.5], [-1.0, -1.1]], h, [1], [[-1.0, -1.0]], [0.0], [[0.2, 9.0]])
    assert np.allclose(cap, [0.3, -0.1])
    # Mixed layout: minimum over obstacles and walls; shape follows points.
    mixed = clearance(np.zeros((3, 4, 2)) + [-1.0, -0.5], h, [0, 1], [[0, 0], [-1, -1]],
                      [0.0, 0.0], [[0.5, 0.25], [0.2, 0.0]])
    assert mixed.shape == (3, 4)
    assert np.allclose(mixed, 0.3)  # box is sqrt(0.5^2+0.25^2)=0.559 away
    # No obstacles: distance to nearest wall.
    assert np.allclose(clearance([[1.5, -0.2]], h, [], np.zeros((0, 2)), [], np.zeros((0, 2))), 0.5)


def test_env_and_planners_share_one_signed_distance():
    """`navjax.world.geometry` gives numpy in float64 for the planners and JAX (jitted too) for the env."""
    rng = np.random.default_rng(0)
    is_box = np.array([True, False, True, False])
    pos, yaw = rng.uniform(-1.5, 1.5, (4, 2)), rng.uniform(-np.pi, np.pi, 4)
    size = rng.uniform(0.1, 0.4, (4, 2))
    pts = rng.uniform(-2.2, 2.2, (5, 40, 2))
    host = geometry.surface_distance(pts, 2.0, is_box, pos, yaw, size)
    assert isinstance(host, np.ndarray) and host.dtype == np.float64 and host.shape == (5, 40)
    np.testing.assert_array_equal(clearance(pts, 2.0, np.where(is_box, BOX, CAPSULE), pos, yaw, size), host)
    device = jax.jit(lambda p, q, r: geometry.surface_distance(p, 2.0, is_box, q, r, size))(
        jnp.asarray(pts, jnp.float32), jnp.asarray(pos, jnp.float32), jnp.asarray(yaw, jnp.float32))
    assert isinstance(device, jax.Array)
    np.testing.assert_allclose(np.asarray(device), host, atol=2e-6)
    empty = geometry.obstacle_distance(jnp.zeros((3, 2)), np.zeros(0, bool), jnp.zeros((0, 2)), jnp.zeros(0), size[:0])
    assert empty.shape == (3,) and np.all(np.isinf(np.asarray(empty)))


def cell_of(grid, xy):
    ix, iy = grid.world_to_cell(xy)
    return grid.occupied[iy, ix]


def test_occupancy_rotated_box_and_capsule():
    c, yaw = np.array([0.5, -0.3]), np.pi / 4
    u = np.array([np.cos(yaw), np.sin(yaw)])    # box long axis
    n = np.array([-np.sin(yaw), np.cos(yaw)])   # box short axis
    kind = [0, 1, 0]
    pos = [c, [-1.0, 1.0], [10.0, 10.0]]        # third slot: unused, off-arena
    yaws = [yaw, 0.0, 0.3]
    size = [[0.4, 0.1], [0.25, 0.0], [1.0, 1.0]]
    grid = occupancy_grid(2.0, kind, pos, yaws, size, resolution=0.05)
    assert grid.shape == (80, 80)
    assert np.allclose(grid.origin, [-2.0, -2.0])
    assert np.allclose(grid.cell_to_world(grid.world_to_cell([0.51, -0.29])), [0.525, -0.275])
    # Rotated box: along its long axis occupied, beyond its ends free, and the
    # point 0.3 m along world-x (inside the *unrotated* box) is free.
    assert cell_of(grid, c)
    assert cell_of(grid, c + 0.3 * u) and cell_of(grid, c - 0.3 * u)
    assert not cell_of(grid, c + 0.5 * u)
    assert not cell_of(grid, c + 0.18 * n)
    assert not cell_of(grid, c + [0.3, 0.0])
    # Capsule radius 0.25 at (-1, 1).
    assert cell_of(grid, [-1.0, 1.2]) and cell_of(grid, [-1.14, 0.86])
    assert not cell_of(grid, [-1.0, 1.3]) and not cell_of(grid, [-0.7, 1.0])
    disc_cells = (np.linalg.norm(grid.cell_centres() - [-1.0, 1.0], axis=-1) < 0.5) & grid.occupied
    assert disc_cells.sum() == pytest.approx(np.pi * 0.25 ** 2 / 0.05 ** 2, rel=0.1)
    # Walls are not occupied without inflation; the off-arena slot changes nothing.
    assert not grid.occupied[0, :].any() and not grid.occupied[:, -1].any()
    without = occupancy_grid(2.0, kind[:2], pos[:2], yaws[:2], size[:2], resolution=0.05)
    assert np.array_equal(grid.occupied, without.occupied)


def test_occupancy_inflation_grows():
    kind, pos, yaw, size = [1], [[0.0, 0.0]], [0.0], [[0.25, 0.0]]
    base = occupancy_grid(2.0, kind, pos, yaw, size, resolution=0.05)
    infl = occupancy_grid(2.0, kind, pos, yaw, size, resolution=0.05, inflate=0.1)
    assert (infl.occupied | ~base.occupied).all()  # base is a subset
    assert infl.occupied.sum() > base.occupied.sum()
    assert not cell_of(base, [0.3, 0.0]) and cell_of(infl, [0.3, 0.0])
    assert not cell_of(infl, [0.4, 0.0])
    # Walls: cell centres at x=-1.975 and -1.925 lie within 0.1 of the wall.
    assert infl.occupied[40, 0] and infl.occupied[40, 1] and not infl.occupied[40, 2]
    assert not base.occupied[40, 0]


# ---------------------------------------------------------------- RRT* -------

EASY = dict(half_extent=2.0, kind=[0, 1, 0], pos=[[0.0, 0.0], [5.0, 5.0], [0.9, -1.2]],
            yaw=[0.3, 0.0, 0.0], size=[[0.3, 0.7], [0.3, 0.0], [0.2, 0.2]])


def min_path_clearance(path, world, spacing=0.005):
    worst = np.inf
    for a, b in zip(path[:-1], path[1:]):
        n = max(int(np.linalg.norm(b - a) / spacing), 1) + 1
        pts = np.linspace(a, b, n)
        worst = min(worst, clearance(pts, world["half_extent"], world["kind"], world["pos"],
                                     world["yaw"], world["size"]).min())
    return worst


def test_rrt_star_near_astar_and_collision_free():
    start, goal = np.array([-1.5, 0.0]), np.array([1.5, 0.2])
    ref = optimal_path_length(**EASY, start_xy=start, goal_xy=goal, robot_radius=0.105)
    straight = np.linalg.norm(goal - start)
    assert np.isfinite(ref) and ref > straight + 0.2  # the box is in the way
    res = rrt_star(**EASY, start_xy=start, goal_xy=goal, robot_radius=0.105, max_iters=2000,
                   rng=np.random.default_rng(0))
    assert res.success
    assert np.array_equal(res.path[0], start) and np.array_equal(res.path[-1], goal)
    assert abs(res.length - ref) <= 0.15 * ref
    assert min_path_clearance(res.path, EASY) >= 0.105


def test_rrt_star_converges_to_straight_line_in_open_arena():
    # Only an unused, off-arena obstacle slot: the optimum is the straight line.
    open_world = dict(half_extent=2.0, kind=[1], pos=[[9.0, 9.0]], yaw=[0.0], size=[[0.1, 0.0]])
    start, goal = np.array([-1.5, -1.5]), np.array([1.5, 1.5])
    res = rrt_star(**open_world, start_xy=start, goal_xy=goal, max_iters=2000,
                   rng=np.random.default_rng(0))
    # Rewiring gets within ~0.1 %; plain choose-parent (no rewire) is ~2 % off.
    assert res.success
    assert res.length <= 1.01 * np.linalg.norm(goal - start)


def test_rrt_star_rewiring_improves_over_iterations():
    start, goal = np.array([-1.5, 0.0]), np.array([1.5, 0.2])
    short = rrt_star(**EASY, start_xy=start, goal_xy=goal, max_iters=300,
                     rng=np.random.default_rng(3))
    long = rrt_star(**EASY, start_xy=start, goal_xy=goal, max_iters=1500,
                    rng=np.random.default_rng(3))
    assert long.success
    assert (not short.success) or long.length <= short.length + 1e-9


def test_rrt_star_fails_cleanly():
    start = np.array([-1.5, 0.0])
    # Goal enclosed by four boxes.
    ring = dict(half_extent=2.0, kind=[0, 0, 0, 0],
                pos=[[1.0, 0.5], [1.0, -0.5], [0.5, 0.0], [1.5, 0.0]], yaw=[0.0] * 4,
                size=[[0.6, 0.1], [0.6, 0.1], [0.1, 0.6], [0.1, 0.6]])
    res = rrt_star(**ring, start_xy=start, goal_xy=(1.0, 0.0), max_iters=400,
                   rng=np.random.default_rng(0))
    assert not res.success and res.path.shape == (0, 2)
    # Goal inside an obstacle.
    res = rrt_star(**EASY, start_xy=start, goal_xy=(0.0, 0.0), rng=np.random.default_rng(0))
    assert not res.success


# ------------------------------------------------------ path following -------

def distance_to_L(p):
    # L path (0,0) -> (2,0) -> (2,2).
    d1 = np.linalg.norm(p - [min(max(p[0], 0.0), 2.0), 0.0])
    d2 = np.linalg.norm(p - [2.0, min(max(p[1], 0.0), 2.0)])
    return min(d1, d2)


@pytest.mark.parametrize("yaw0", [0.0, math.pi])
def test_path_follower_L_path(yaw0):
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    follower = PathFollower(path, lookahead=0.3)
    x, y, yaw, dt = 0.0, 0.0, yaw0, 0.1
    worst = 0.0
    for _ in range(600):
        v, w = follower.command(x, y, yaw)
        assert 0.0 <= v <= 0.22 and -2.0 <= w <= 2.0
        if follower.done:
            break
        x += v * math.cos(yaw) * dt
        y += v * math.sin(yaw) * dt
        yaw += w * dt
        worst = max(worst, distance_to_L(np.array([x, y])))
    assert follower.done
    assert np.linalg.norm([x - 2.0, y - 2.0]) < 0.2
    assert worst < 0.15  # it actually tracks the L, not a beeline to the end


def test_path_follower_slows_for_large_heading_error():
    follower = PathFollower([[0.0, 0.0], [2.0, 0.0]])
    v_ahead, w_ahead = follower.command(0.0, 0.0, 0.0)
    v_side, w_side = follower.command(0.0, 0.0, math.pi / 2)  # facing +y
    v_back, w_back = follower.command(0.0, 0.0, math.pi)
    assert v_ahead == pytest.approx(0.22) and abs(w_ahead) < 1e-9
    assert v_side < 0.05 and w_side < -1.0  # turn right towards +x
    assert v_back == 0.0 and abs(w_back) > 1.0


# ------------------------------------------------ field, re-planning, mazes ----

def dense(path, ds=0.01):
    """Points every <= ds along a polyline."""
    path = np.asarray(path, np.float64)
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        k = max(int(np.ceil(np.linalg.norm(b - a) / ds)), 1)
        out.append(a + (b - a) * np.linspace(0, 1, k + 1)[1:, None])
    return np.concatenate(out)


def test_clearance_field_is_a_lower_bound_and_ignores_parked_slots():
    from navjax.planners import ClearanceField, in_arena

    world = dict(EASY)
    parked = dict(half_extent=2.0, kind=np.append(world["kind"], 0), pos=np.vstack([world["pos"], [[100.0, 0.0]]]),
                  yaw=np.append(world["yaw"], 0.0), size=np.vstack([world["size"], [[1.3, 0.05]]]))
    assert in_arena(**parked).tolist() == [True, False, True, False]  # EASY's (5, 5) slot is off-arena too
    points = np.random.default_rng(0).uniform(-2.0, 2.0, (4000, 2))
    exact = clearance(points, **parked)
    field = ClearanceField(**parked, resolution=0.1)
    bound = field(points)
    assert (bound <= exact + 1e-9).all() and (exact - bound).max() <= 2 * 0.1 * SQRT2 + 1e-9
    assert np.array_equal(occupancy_grid(**parked, resolution=0.1, inflate=0.1).occupied,
                          occupancy_grid(**world, resolution=0.1, inflate=0.1).occupied)
    disc = field.with_discs([[0.0, 1.5]], 0.2)
    assert disc([0.0, 1.5]) == pytest.approx(-0.2) and field([0.0, 1.5]) > 0


def _open_world(config, movers):
    """A `dynamic`-shaped World: every static slot parked outside the arena, movers at `movers`."""
    from navjax.evaluate.episodes import World
    from navjax.world.layout import shape_arrays

    is_box, size = shape_arrays(config.world)
    moving = np.flatnonzero(config.world.moving)
    pos = np.stack([100.0 + 3.0 * np.arange(len(is_box)), np.zeros(len(is_box))], axis=1)
    pos[moving] = movers
    return World(half_extent=config.world.half_extent, kind=np.where(is_box, 0, 1), pos=pos,
                 yaw=np.zeros(len(is_box)), size=size.astype(np.float64), start=np.array([-1.5, 0.0]), heading=0.0,
                 goal=np.array([1.5, 0.0]), robot_radius=robot_model.geometry(config.robot).radius), moving


def test_replanning_rrt_star_detours_around_a_mover_that_steps_onto_its_path():
    from navjax.env import make_env
    from navjax.evaluate.baselines import ReplanningRRTStar

    config = make_env("dynamic").config
    world, moving = _open_world(config, [[0.0, 1.6], [0.8, -1.6], [-0.8, -1.6]])
    planner = ReplanningRRTStar(config, replan_every=3, rrt_iterations=800, replan_iterations=400, record=True)
    planner.reset([world])
    first = planner.plans[0]
    assert first.success and first.length < 3.1  # nearly straight: nothing in the way yet
    xy, yaw, active = world.start[None], np.zeros(1), np.ones(1, bool)
    now = world.pos.copy()
    now[moving[0]] = (-0.6, 0.0)  # a mover steps onto the path just ahead of the robot
    for _ in range(3):  # plans 2 and 3 of the episode happen at steps 3 and 6
        planner.act(xy, yaw, None, active, obstacle_pos=now[None])
    assert planner.plan_counts[0] == 1
    planner.act(xy, yaw, None, active, obstacle_pos=now[None])
    assert planner.plan_counts[0] == 2 and planner.repairs[0] == 1
    step, path, movers = planner.history[0][-1]
    assert step == 3 and np.allclose(movers[0], (-0.6, 0.0))
    gap = np.linalg.norm(dense(path)[:, None] - movers[None], axis=-1) - planner.mover_radius
    assert gap.min() >= world.robot_radius  # keeps the disc off every mover where it is now
    assert planner.plans[0] is not first and planner.plans[0].length > first.length


def test_replanning_rrt_star_replans_in_dynamic_worlds():
    from navjax.env import make_env
    from navjax.evaluate import evaluate
    from navjax.evaluate.baselines import ReplanningRRTStar

    env = make_env("dynamic")
    planner = ReplanningRRTStar(env.config, replan_every=4, rrt_iterations=600, replan_iterations=200, record=True)
    result = evaluate(env, planner, 3, seed=0, spl=False, timing=False, record=False)
    assert (planner.plan_counts > 1).all() and result.episodes.info["plans"] == planner.plan_counts.sum()
    radius = robot_model.geometry(env.config.robot).radius
    for i, (history, steps) in enumerate(zip(planner.history, result.episodes.steps)):
        scheduled = list(range(0, int(steps), 4))  # a plan at the start, then one every 4 steps
        assert set(h[0] for h in history) <= set(scheduled)
        assert len(history) + planner.replan_failures[i] == len(scheduled)  # each one either found or failed
        assert not np.allclose(history[0][2], history[-1][2])  # the movers moved between plans
        for _, path, movers in history:
            gap = np.linalg.norm(dense(path)[:, None] - movers[None], axis=-1) - planner.mover_radius
            assert gap.min() >= radius - 1e-9
    assert result.summary["success_rate"] >= 2 / 3


def _maze_route_bound(world_config, start, goal, route):
    """A lower bound on any start-to-goal path in a tree maze: the path crosses every edge of the
    unique cell route in order, so its length is at least the sum of the gaps between the start,
    those edge segments and the goal."""
    n, cell, h = world_config.maze_cells, world_config.maze_cell, world_config.half_extent

    def cell_of(p):
        c, r = np.clip(np.floor((np.asarray(p) + h) / cell), 0, n - 1).astype(int)
        return r * n + c

    cells = [cell_of(start)]
    while route[cells[-1]] != cells[-1]:
        cells.append(int(route[cells[-1]]))
    assert cells[-1] == cell_of(goal)
    segments = []
    for a, b in zip(cells[:-1], cells[1:]):
        (ra, ca), (rb, cb) = divmod(a, n), divmod(b, n)
        if ra == rb:  # east-west neighbours: a wall line along y
            x, y0 = -h + max(ca, cb) * cell, -h + ra * cell
            segments.append(np.array([[x, y0], [x, y0 + cell]]))
        else:
            x0, y = -h + ca * cell, -h + max(ra, rb) * cell
            segments.append(np.array([[x0, y], [x0 + cell, y]]))

    def point_segment(p, s):
        d = s[1] - s[0]
        t = np.clip(np.dot(p - s[0], d) / np.dot(d, d), 0, 1)
        return np.linalg.norm(p - (s[0] + t * d))

    def segment_segment(s, u):  # axis-aligned edges of one grid: touching, or apart at an endpoint
        return min(min(point_segment(p, u) for p in s), min(point_segment(p, s) for p in u))

    if not segments:
        return np.linalg.norm(goal - start), cells
    bound = point_segment(start, segments[0]) + point_segment(goal, segments[-1])
    bound += sum(segment_segment(s, u) for s, u in zip(segments[:-1], segments[1:]))
    return max(bound, np.linalg.norm(goal - start)), cells


def test_astar_in_a_maze_is_at_least_the_route_bound_and_reaches_the_goal():
    import dataclasses

    from navjax.env import NavEnv, make_env
    from navjax.evaluate import evaluate
    from navjax.evaluate.baselines import PlannerController
    from navjax.evaluate.episodes import reset_worlds
    from navjax.world.layout import eval_keys

    base = make_env("maze").config  # a tree maze (no loops): one route, crossed edge by edge
    env = NavEnv(dataclasses.replace(base, world=dataclasses.replace(base.world, maze_loops=0.0)))
    episodes = 3
    planner = PlannerController(env.config, "astar")
    result = evaluate(env, planner, episodes, seed=0, spl=False, timing=False, record=False)
    routes = np.asarray(reset_worlds(env, eval_keys(episodes, 0)).pipeline_state.route)
    assert (np.asarray(result.episodes.outcome) == 1).all()  # Outcome.SUCCESS
    assert planner.resolution == pytest.approx(0.1)  # 200 x 200 cells over the 20 m maze
    for i, plan in enumerate(planner.plans):
        start, goal = result.episodes.start[i], result.episodes.goal[i]
        bound, cells = _maze_route_bound(env.config.world, start, goal, routes[i])
        assert len(cells) >= 3  # at least two cells of corridor between start and goal
        assert plan.success and plan.length >= bound - 1e-6
        assert result.episodes.path_length[i] >= bound - 0.05
        assert plan.length <= 1.6 * bound + 2 * env.config.world.maze_cell  # not a wild detour either


# ------------------------------------------------------ A* on the seen map ----------

def test_seen_map_astar_plans_a_straight_line_in_an_empty_arena_and_arrives():
    from navjax.env import make_env
    from navjax.evaluate import evaluate
    from navjax.evaluate.baselines import SeenMapAStar

    env = make_env("empty")  # lidar observation; the only returns are the outer walls, known from the start
    planner = SeenMapAStar(env.config)
    result = evaluate(env, planner, 2, seed=0, spl=False, timing=False, record=False)
    assert (np.asarray(result.episodes.outcome) == 1).all()  # Outcome.SUCCESS
    assert planner.info["plans"] == 2 and planner.info["replans"] == 0
    for plan, start, goal in zip(planner.plans, result.episodes.start, result.episodes.goal):
        assert plan.success and np.allclose(plan.path, [start, goal])  # the first plan, a straight line
    assert result.summary["ats_ms"] > 0


def test_seen_map_astar_marks_only_true_surfaces_and_replans_in_the_narrow_maze():
    from navjax.env import make_env
    from navjax.evaluate import evaluate
    from navjax.evaluate.baselines import SeenMapAStar, planner_defaults

    env = make_env("maze000", observation_kind="lidar")
    planner = SeenMapAStar(env.config)
    assert planner.resolution == planner_defaults(env.config)["resolution"] == pytest.approx(0.1)
    result = evaluate(env, planner, 2, seed=0, spl=False, timing=False, record=False)
    assert planner.info["replans"] >= 1 and planner.info["plans"] + planner.info["replan_failures"] == 2 + planner.info["replans"]
    assert (np.asarray(result.episodes.outcome) == 1).any()  # Outcome.SUCCESS in at least one
    for i, world in enumerate(planner.worlds):
        iy, ix = np.nonzero(planner.marked[i])
        centres = planner.origin + (np.stack([ix, iy], axis=-1) + 0.5) * planner.resolution
        gap = clearance(centres, world.half_extent, world.kind, world.pos, world.yaw, world.size)
        assert gap.max() <= planner.inflation[0] + planner.resolution  # every mark lies at a true surface
        assert len(ix) > planner._empty(planner.inflation[0]).sum() + 100  # maze walls seen, not just the band


def test_seen_map_astar_refuses_a_grid_observation():
    from navjax.env import make_env
    from navjax.evaluate.baselines import SeenMapAStar

    with pytest.raises(ValueError, match="observation_kind='grid40'") as error:
        SeenMapAStar(make_env("maze000").config)
    assert "\n" not in str(error.value)
