"""navjax.grid: BFS optima, solvable instances, start and goal placed at a Manhattan distance or
aimed at an optimum, the no-swap motion rules, tabular updates by hand (SARSA with epsilon > 0 on
its sampled next action), and Q-learning, SARSA, the linear and the neural DQN finding the optimal path."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from navjax.grid import learn, tabular
from navjax.grid.env import GridEnv
from navjax.agents import dqn
from navjax.grid.world import (UNREACHABLE, GridConfig, GridInstance, aimed_instance, bfs_distances,
                               candidate_distances, check_target, draw_instance, random_instance, shortest_path_length,
                               step_dynamic)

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
    with pytest.raises(ValueError, match=r"distance=-1 on a 10 x 10 grid; allowed: 1..18"):
        GridConfig(distance=-1).validate()
    with pytest.raises(ValueError, match=r"distance=19 on a 10 x 10 grid; allowed: 1..18"):
        GridConfig(distance=19).validate()
    with pytest.raises(ValueError, match="epsilon_start=0.1, epsilon_final=0.2"):
        tabular.TabularConfig(epsilon_start=0.1, epsilon_final=0.2).validate()
    with pytest.raises(ValueError, match="target=0"):
        check_target(0, 64)
    with pytest.raises(ValueError, match="step_reward=1.0"):
        GridEnv(instance_of(MAP), step_reward=1.0)


def test_start_and_goal_sit_at_the_requested_manhattan_distance():
    assert GridConfig(distance=18).validate().distance == 18  # the largest on 10 x 10 is allowed
    config = GridConfig(shape=(10, 10))
    draw = jax.jit(jax.vmap(lambda k, d: draw_instance(k, 10, 10, 20, config, d)))
    distances = np.repeat([1, 7, 18], 16)  # 18: only opposite corners of 10 x 10
    batch = draw(jax.random.split(jax.random.PRNGKey(1), len(distances)), distances)
    start, goal = np.asarray(batch.start), np.asarray(batch.goal)
    np.testing.assert_array_equal(np.abs(start - goal).sum(-1), distances)
    assert np.all((start >= 0) & (start < 10) & (goal >= 0) & (goal < 10))
    optimum = np.asarray(jax.jit(jax.vmap(shortest_path_length))(batch))
    # Solvable, never shorter than the distance, and of its parity (each move changes row + col by 1).
    assert np.all(optimum >= distances) and np.all(optimum < UNREACHABLE)
    assert np.all((optimum - distances) % 2 == 0)
    assert len({tuple(c) for c in start[16:32]}) > 4  # placed around the grid, not in one spot
    assert {tuple(c) for c in start[32:]} | {tuple(c) for c in goal[32:]} <= {(0, 0), (9, 9), (0, 9), (9, 0)}


def test_aimed_instances_hit_the_target_optimum_or_come_nearest():
    np.testing.assert_array_equal(candidate_distances(19, 10, 10, 5), [17, 15, 13, 11, 17])  # 19 > 18: a detour
    np.testing.assert_array_equal(candidate_distances(12, 10, 10, 4), [12, 10, 8, 6])
    config = GridConfig(shape=(10, 10))
    aim = jax.jit(jax.vmap(lambda k, count, t: aimed_instance(k, 10, 10, count, t, config, 32)))
    keys = jax.random.split(jax.random.PRNGKey(4), 3)
    batch = aim(keys, np.array([14, 14, 29]), np.array([9, 18, 21]))
    optimum = np.asarray(jax.jit(jax.vmap(shortest_path_length))(batch))
    np.testing.assert_array_equal(optimum[:2], [9, 18])
    np.testing.assert_array_equal(np.asarray(batch.free).sum(axis=(1, 2)), [100 - 14, 100 - 14, 100 - 29])
    # 21 is above the largest distance (18) and needs a detour; the kept one is the nearest of the 32 drawn.
    pool = jax.jit(jax.vmap(lambda k, d: shortest_path_length(draw_instance(k, 10, 10, 29, config, d))))(
        jax.random.split(keys[2], 32), candidate_distances(21, 10, 10, 32))
    assert abs(optimum[2] - 21) == np.min(np.abs(np.asarray(pool) - 21))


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


def test_sarsa_with_epsilon_bootstraps_on_its_sampled_next_action():
    inst = instance_of(["...", ".#.", "..."])
    q = jnp.zeros((9, 4)).at[1].set(jnp.array([-2.0, -1.0, -3.0, -4.0]))
    s, a, s_next = jnp.array([0]), jnp.array([1]), jnp.array([1])  # right from 0 lands on 1
    assert int(tabular.successors(inst)[0, 1]) == 1
    # epsilon 0.5 and an explore draw of 0.3 < 0.5: the random action floor(0.3 / 0.5 * 4) = 2 (down, -3);
    # a draw of 0.9 >= 0.5: the greedy action 1 (right, -1).
    explored = tabular.epsilon_greedy(q[s_next], jnp.array([0.0]), jnp.array([0.3]), jnp.array(0.5))
    greedy = tabular.epsilon_greedy(q[s_next], jnp.array([0.0]), jnp.array([0.9]), jnp.array(0.5))
    assert int(explored[0]) == 2 and int(greedy[0]) == 1
    update = lambda next_action, sarsa: float(tabular.td_update(q, s, a, -1.0, s_next, next_action, jnp.array([False]),
                                                                0.5, 0.9, sarsa)[0, 1])
    # SARSA on the explored a': 0.5 * (-1 + 0.9 * -3) = -1.85; Q-learning: 0.5 * (-1 + 0.9 * -1) = -0.95.
    assert update(explored, True) == pytest.approx(-1.85) and update(explored, False) == pytest.approx(-0.95)
    assert update(greedy, True) == pytest.approx(-0.95)  # on a greedy a' the two agree


def test_one_exploration_config_drives_both_learners_and_sarsa_values_its_epsilon_greedy_policy():
    inst = instance_of(["....", ".##.", "....", "...."])
    key = jax.random.PRNGKey(2)
    paper = dataclasses.replace(tabular.PAPER, steps=1500)
    assert paper.epsilon_final > 0 and paper.algorithm == "q_learning"  # one config; `sarsa` picks the update
    q_learning, _ = tabular.train(inst, key, paper, False)
    sarsa, _ = tabular.train(inst, key, paper, True)
    np.testing.assert_array_equal(sarsa, tabular.train(inst, key, dataclasses.replace(paper, algorithm="sarsa"))[0])
    # Q-learning learns the optimal values: 6 moves from the start, -(1 - 0.99^6) / 0.01 = -5.852.
    assert int(shortest_path_length(inst)) == 6
    assert float(jnp.max(q_learning[0])) == pytest.approx(-(1 - 0.99 ** 6) / 0.01, abs=0.05)
    # SARSA learns the values of the epsilon-greedy policy it follows: lower (an exploring move costs).
    assert float(jnp.max(sarsa[0])) < float(jnp.max(q_learning[0])) - 0.1
    # With epsilon 0 its a' is greedy and its table equals Q-learning's, draw for draw.
    greedy = dataclasses.replace(paper, epsilon_start=0.0, epsilon_final=0.0)
    np.testing.assert_array_equal(tabular.train(inst, key, greedy, True)[0], tabular.train(inst, key, greedy, False)[0])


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


def test_the_neural_dqn_is_an_mlp_and_finds_the_optimal_path():
    config = GridConfig(8, 8, 16, shape=(8, 8), distance=11)
    batch = jax.vmap(lambda k: random_instance(k, config))(jax.random.split(jax.random.PRNGKey(11), 1))
    short = dataclasses.replace(learn.PAPER_DQN, total_steps=learn.PAPER_DQN.num_envs * 250)
    inst = jax.tree.map(lambda x: x[0], batch)
    state = dqn.make_agent(GridEnv(inst), dataclasses.replace(short, cells=64)).init(jax.random.PRNGKey(0))
    kernels = [p.shape for p in jax.tree.leaves(state.learner.q) if p.ndim == 2]
    assert (64, 64) in kernels and (64, 4) in kernels  # one-hot (embedding) -> 64 -> 64 -> 4 moves
    lengths = np.asarray(learn.dqn_lengths(batch, jax.random.split(jax.random.PRNGKey(0), 2), short,
                                           step_reward=learn.PAPER_DQN_REWARD))
    optimum = np.asarray(jax.vmap(shortest_path_length)(batch))
    np.testing.assert_array_equal(lengths, np.broadcast_to(optimum[:, None], lengths.shape))
