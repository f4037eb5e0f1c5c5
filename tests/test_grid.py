"""navjax.grid: BFS optima, solvable instances, the no-swap motion rules, tabular updates by hand,
and Q-learning, SARSA and DQN finding the optimal path."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from navjax.grid import learn, tabular
from navjax.grid.env import GridEnv
from navjax.grid.world import (UNREACHABLE, GridConfig, GridInstance, bfs_distances, random_instance,
                               shortest_path_length, step_dynamic)

# Compiled without most of XLA's optimisations (conftest): compiling dominates these small runs.
pytestmark = pytest.mark.usefixtures("fast_compiles")

MAP = np.array([  # '#' obstacle
    "..#.",
    ".##.",
    "....",
])


def instance_of(rows, start=(0, 0), goal=None, dynamic=()):
    free = np.array([[c != "#" for c in row] for row in rows])
    goal = goal or (free.shape[0] - 1, free.shape[1] - 1)
    return GridInstance(free=jnp.asarray(free), start=jnp.array(start, jnp.int32), goal=jnp.array(goal, jnp.int32),
                        dynamic=jnp.asarray(np.array(dynamic, np.int32).reshape(-1, 2)),
                        size=jnp.array(free.shape, jnp.int32))


def test_bfs_distances_on_a_hand_drawn_map():
    inst = instance_of(MAP, goal=(0, 3))
    d = np.asarray(bfs_distances(inst.free, inst.goal))
    expected = np.array([[7, 8, -1, 0], [6, -1, -1, 1], [5, 4, 3, 2]])
    np.testing.assert_array_equal(np.where(expected < 0, UNREACHABLE, expected), d)
    # 8-connected: every diagonal shortcut here cuts an obstacle's corner, so nothing gets shorter;
    # on an open 3 x 3 grid the corner is 2 diagonal moves from the opposite one.
    np.testing.assert_array_equal(np.asarray(bfs_distances(inst.free, inst.goal, connectivity=8)), d)
    open_grid = instance_of(["...", "...", "..."])
    assert int(shortest_path_length(open_grid, connectivity=8)) == 2
    assert int(shortest_path_length(open_grid)) == 4


def test_unreachable_goal():
    inst = instance_of(["..#.", "..#.", "..#."], goal=(0, 3))
    assert int(shortest_path_length(inst)) == UNREACHABLE


@pytest.mark.parametrize("side, obstacles", [(40, 676)])
def test_random_instances_have_the_exact_obstacle_count_and_are_solvable(side, obstacles):
    config = GridConfig(side, side, obstacles, shape=(40, 40))
    draw = jax.jit(jax.vmap(lambda k: random_instance(k, config)))
    batch = draw(jax.random.split(jax.random.PRNGKey(side), 8))
    free = np.asarray(batch.free)
    assert np.all(side * side - free[:, :side, :side].sum(axis=(1, 2)) == obstacles)
    assert not free[:, side:].any() and not free[:, :, side:].any()  # the padding is blocked
    lengths = np.asarray(jax.vmap(shortest_path_length)(batch))
    assert np.all(lengths >= 2 * (side - 1)) and np.all(lengths < UNREACHABLE)
    assert len({free[i].tobytes() for i in range(8)}) == 8  # different keys, different maps


def test_bad_grid_configs_are_refused():
    with pytest.raises(ValueError, match="obstacles=90"):
        GridConfig(10, 10, 90).validate()
    with pytest.raises(ValueError, match="connectivity=6"):
        GridConfig(connectivity=6).validate()
    with pytest.raises(ValueError, match="algorithm='td'"):
        tabular.TabularConfig(algorithm="td").validate()


def test_dynamic_obstacles_follow_the_no_swap_rules():
    config = GridConfig(8, 8, 12, dynamic=6, corners=False)
    inst = random_instance(jax.random.PRNGKey(3), config)
    free = np.asarray(inst.free)
    robot = jnp.asarray(inst.start)

    def body(positions, key):
        new = step_dynamic(key, inst.free, positions, robot)
        return new, new

    _, path = jax.lax.scan(body, inst.dynamic, jax.random.split(jax.random.PRNGKey(0), 3_000))
    path = np.concatenate([np.asarray(inst.dynamic)[None], np.asarray(path)])
    assert free[path[..., 0], path[..., 1]].all()  # only on free cells
    assert not np.any(np.all(path == np.asarray(robot), axis=-1))  # never onto the robot
    flat = path[..., 0] * 8 + path[..., 1]
    assert all(len(set(row)) == 6 for row in flat)  # d_k(t) != d_l(t)
    step = np.abs(path[1:] - path[:-1]).sum(-1)
    assert step.max() == 1 and step.mean() > 0.3  # 4-neighbour moves or staying, and they do move
    before, after = flat[:-1], flat[1:]
    for k in range(6):
        for m in range(6):
            if k != m:  # d_k(t+1) = d_m(t) implies d_m(t+1) != d_k(t)
                assert not np.any((after[:, k] == before[:, m]) & (after[:, m] == before[:, k]))


def test_tabular_updates_equal_hand_computed_values_on_a_3x3_grid():
    inst = instance_of(["...", ".#.", "..."])
    succ = np.asarray(tabular.successors(inst))
    up, right, down, left = range(4)
    assert succ[0, right] == 1 and succ[0, up] == 0 and succ[1, down] == 1 and succ[7, right] == 8
    q = jnp.zeros((9, 4)).at[1].set(jnp.array([-2.0, -1.0, -3.0, -4.0]))
    s, a = jnp.array([0]), jnp.array([right])
    s_next = jnp.asarray(succ[0, right])[None]
    # Q-learning: 0 + 0.5 * (-1 + 0.9 * max(-2, -1, -3, -4) - 0) = -0.95
    got = tabular.td_update(q, s, a, -1.0, s_next, jnp.array([down]), jnp.array([False]), 0.5, 0.9, False)
    assert float(got[0, right]) == pytest.approx(-0.95)
    # SARSA with a' = down (into the obstacle): 0.5 * (-1 + 0.9 * -3) = -1.85
    got = tabular.td_update(q, s, a, -1.0, s_next, jnp.array([down]), jnp.array([False]), 0.5, 0.9, True)
    assert float(got[0, right]) == pytest.approx(-1.85)
    changed = np.asarray(got) != np.asarray(q)
    assert changed.sum() == 1 and changed[0, right]  # nothing else moved
    # Into the goal: no bootstrap, 0.5 * (-1 - 0) = -0.5 for either algorithm.
    for sarsa in (False, True):
        got = tabular.td_update(q, jnp.array([7]), jnp.array([right]), -1.0, jnp.array([8]), jnp.array([up]),
                                jnp.array([True]), 0.5, 0.9, sarsa)
        assert float(got[7, right]) == pytest.approx(-0.5)


def test_q_learning_and_sarsa_find_the_bfs_optimum():
    config = GridConfig(12, 12, 40, shape=(12, 12))
    batch = jax.vmap(lambda k: random_instance(k, config))(jax.random.split(jax.random.PRNGKey(7), 3))
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    lengths = np.asarray(learn.tabular_lengths(batch, keys, tabular.TabularConfig(steps=1500)))
    optimum = np.asarray(jax.vmap(shortest_path_length)(batch))
    np.testing.assert_array_equal(lengths, np.broadcast_to(optimum[None, :, None], lengths.shape))


def test_grid_env_steps_blocks_and_collides():
    inst = instance_of(["...", ".#.", "..."], dynamic=[(2, 0)])
    env = GridEnv(inst, observation="coords", max_steps=5)
    state = env.reset(jax.random.PRNGKey(0))
    np.testing.assert_allclose(state.obs, [0.0, 0.0])
    state = env.step(state, jnp.array([-1.0, 0.0]))  # up, off the grid: stays, -1
    np.testing.assert_array_equal(state.pipeline_state.cell, [0, 0])
    assert float(state.reward) == -1.0 and float(state.done) == 0.0
    assert env.discrete_actions.shape == (4, 2)
    with pytest.raises(ValueError, match="observation='pixels'"):
        GridEnv(inst, observation="pixels")


def test_dqn_learns_the_optimal_path_on_small_grids():
    config = GridConfig(8, 8, 16, shape=(8, 8))
    batch = jax.vmap(lambda k: random_instance(k, config))(jax.random.split(jax.random.PRNGKey(11), 1))
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    short = dataclasses.replace(learn.GRID_DQN, total_steps=learn.GRID_DQN.num_envs * 300)
    lengths = np.asarray(learn.dqn_lengths(batch, keys, short))
    optimum = np.asarray(jax.vmap(shortest_path_length)(batch))
    np.testing.assert_array_equal(lengths, np.broadcast_to(optimum[:, None], lengths.shape))


def test_exploring_starts_cover_the_free_cells_and_nothing_else():
    inst = instance_of(["..#", ".#.", "..."], dynamic=[(2, 0)])
    env = GridEnv(inst, exploring_starts=True)
    starts = jax.vmap(lambda k: env.reset(k).pipeline_state.cell)(jax.random.split(jax.random.PRNGKey(3), 400))
    seen = {tuple(int(v) for v in cell) for cell in np.asarray(starts)}
    # free cells minus the goal (bottom-right) and the dynamic obstacle's cell
    assert seen == {(0, 0), (0, 1), (1, 0), (1, 2), (2, 1)}
    fixed = GridEnv(inst).reset(jax.random.PRNGKey(3)).pipeline_state.cell
    np.testing.assert_array_equal(fixed, inst.start)
