"""navjax.evaluate: metric aggregation, SPL, A* optimum, runners, per-target table, baselines, plots, CLI."""

from __future__ import annotations

import dataclasses
import functools
import math
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import navjax
from navjax import checkpoint as ckpt
from navjax.controllers import go_to_goal, scripted_policy
from navjax.env import Outcome
from navjax.evaluate import (evaluate, format_per_target, format_summary, optimal_lengths, per_target_table,
                             spl_terms, summarize, wilson_interval)
from navjax.evaluate.baselines import PlannerController, StandStill
from navjax.evaluate.episodes import Episodes, World, batches, reset_worlds, rollout_host, worlds_of
from navjax.planners import OccupancyGrid, astar, occupancy_grid, polyline_length
from navjax.robot.actions import from_velocity, to_velocity
from navjax.robot.model import geometry
from navjax.world.layout import eval_keys

ROOT = Path(__file__).resolve().parents[1]
S, C_W, C_O, T = Outcome.SUCCESS, Outcome.COLLISION_WALL, Outcome.COLLISION_OBSTACLE, Outcome.TIMEOUT


pytestmark = pytest.mark.usefixtures("fast_compiles")


@functools.lru_cache(maxsize=None)
def env_of(name: str):
    """One env per scenario, so each compiles its reset/step once. footprint_offset=0 puts the
    footprint on the axle, so turning on the spot does not move it (see ExactPathDriver)."""
    return navjax.make_env(name, footprint_offset=0.0)


N = 8
"""Episodes per rollout here: one batch size, so the rollouts compile once per env."""


# -- aggregation ----------------------------------------------------------------------------------


def test_metric_aggregation_matches_hand_computed_episodes():
    outcome = np.array([S, S, C_W, C_O, T, S, C_O, T])
    ret = np.array([10.0, 12.0, -10.0, -8.0, -2.5, 9.0, -11.0, -3.5])
    length = np.array([2.0, 3.0, 1.0, 0.5, 4.0, 2.5, 0.2, 0.0])
    time_ = np.array([10.0, 14.0, 5.0, 2.0, 50.0, 12.0, 1.0, 50.0])
    clear = np.array([0.3, 0.2, -0.01, -0.02, 0.5, 0.25, -0.005, 0.4])
    gap = np.array([0.4, 0.2, 0.3, -0.02, np.inf, 0.25, -0.005, 0.6])
    optimal = np.array([2.0, 2.5, 1.5, 1.0, 3.0, np.inf, 1.0, 2.0])  # episode 5: no A* path
    s = summarize(outcome, ret, length, time_, clear, optimal_length=optimal, min_obstacle_distance=gap)
    assert s["episodes"] == 8
    assert s["success_rate"] == pytest.approx(3 / 8)
    assert s["collision_rate"] == pytest.approx(3 / 8)
    assert s["collision_wall_rate"] == pytest.approx(1 / 8) and s["collision_obstacle_rate"] == pytest.approx(2 / 8)
    assert s["timeout_rate"] == pytest.approx(2 / 8) and s["tumble_rate"] == 0.0
    assert s["path_length_success"] == pytest.approx((2.0 + 3.0 + 2.5) / 3)
    assert s["travel_time_success"] == pytest.approx((10 + 14 + 12) / 3)
    assert s["mean_return"] == pytest.approx(np.mean(ret))
    assert s["mean_min_clearance"] == pytest.approx(np.mean(clear))
    assert s["mean_min_obstacle_distance"] == pytest.approx(np.mean(gap[np.isfinite(gap)]))
    # SPL over the 7 episodes with an optimum: 1 (optimal), 2.5/3, and five zeros.
    assert s["spl"] == pytest.approx((1.0 + 2.5 / 3.0) / 7) and s["spl_episodes"] == 7
    # The Wilson score interval of 3 successes in 8, worked out by hand to four places.
    assert s["success_ci95"] == pytest.approx([0.1368, 0.6943], abs=1e-4)
    assert "success   0.375" in format_summary(s)


def test_contact_collisions_are_compared_with_the_geometric_test():
    # `contact` dynamics: episode 0 ended in an MJX contact that the geometric test never saw (its
    # clearance stayed at 2 cm), episode 2 touched by the geometric test and still succeeded.
    outcome = np.array([C_O, C_W, S, T])
    clear = np.array([0.02, -0.01, -0.003, 0.1])
    s = summarize(outcome, np.zeros(4), np.ones(4), np.ones(4), clear)
    assert s["collision_unseen_by_geometric_rate"] == pytest.approx(1 / 4)
    assert s["geometric_touch_without_collision_rate"] == pytest.approx(1 / 4)
    assert "the geometric test did not see 0.250" in format_summary(s)
    agreed = summarize(np.array([C_O, S]), np.zeros(2), np.ones(2), np.ones(2), np.array([-0.01, 0.1]))
    assert agreed["collision_unseen_by_geometric_rate"] == 0 and agreed["geometric_touch_without_collision_rate"] == 0
    assert "geometric test" not in format_summary(agreed)


def test_spl_terms_and_edge_cases():
    terms = spl_terms([True, True, False, True], [2.0, 2.0, 2.0, np.inf], [2.0, 4.0, 1.0, 3.0])
    np.testing.assert_allclose(terms[:3], [1.0, 0.5, 0.0])
    assert np.isnan(terms[3])
    # A driven path shorter than the optimum (the episode ends within goal_radius) still scores 1.
    assert spl_terms([True], [3.0], [2.8])[0] == 1.0
    assert wilson_interval(0, 0)[0] != wilson_interval(0, 0)[0]  # NaN without episodes
    lo, hi = wilson_interval(10, 10)
    assert hi == pytest.approx(1.0) and lo == pytest.approx(10 / (10 + 1.959964**2), abs=1e-6)  # n / (n + z^2)
    empty = summarize(np.array([T, T]), np.zeros(2), np.zeros(2), np.zeros(2), np.ones(2))
    assert math.isnan(empty["path_length_success"]) and empty["success_rate"] == 0.0


def test_per_target_table_counts_like_paper_001():
    goal = np.array([[0.5, 0.0]] * 4 + [[1.0, -1.0]] * 3, np.float32)
    ep = _records(outcome=np.array([S, S, C_O, T, S, C_W, S]), goal=goal,
                  path_length=np.array([1.0, 2.0, 0.1, 3.0, 4.0, 0.2, 5.0]))
    rows = per_target_table(ep, [[0.5, 0.0], [1.0, -1.0]])
    assert [r["episodes"] for r in rows] == [4, 3]
    assert (rows[0]["success"], rows[0]["collision_obstacle"], rows[0]["collision_wall"], rows[0]["timeout"]) == (2, 1, 0, 1)
    assert (rows[1]["success"], rows[1]["collision_obstacle"], rows[1]["collision_wall"], rows[1]["timeout"]) == (2, 0, 1, 0)
    assert rows[0]["path_length_success"] == pytest.approx(1.5) and rows[1]["path_length_success"] == pytest.approx(4.5)
    text = format_per_target(rows, "TD3")
    assert "[0.5, 0]" in text and "2/4" in text and "TD3" in text


def _records(outcome, goal, path_length) -> Episodes:
    n = len(outcome)
    zeros = np.zeros(n)
    return Episodes(outcome=outcome, episode_return=zeros, path_length=path_length, steps=zeros.astype(int),
                    travel_time=zeros + 1, min_clearance=zeros, min_obstacle_distance=zeros,
                    start=np.zeros((n, 2)), heading=zeros, goal=goal, obstacle_pos=np.zeros((n, 0, 2)),
                    obstacle_yaw=np.zeros((n, 0)))


# -- A* optimum -----------------------------------------------------------------------------------


def _dijkstra(occupied: np.ndarray, start, goal) -> float:
    """Brute-force shortest 8-connected path cost (no corner cutting), for checking A*."""
    import heapq

    ny, nx = occupied.shape
    dist = {tuple(start): 0.0}
    heap = [(0.0, tuple(start))]
    while heap:
        d, (x, y) = heapq.heappop(heap)
        if (x, y) == tuple(goal):
            return d
        if d > dist[(x, y)]:
            continue
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                u, v = x + dx, y + dy
                if (dx, dy) == (0, 0) or not (0 <= u < nx and 0 <= v < ny) or occupied[v, u]:
                    continue
                if dx and dy and (occupied[y, u] or occupied[v, x]):
                    continue
                nd = d + (math.sqrt(2) if dx and dy else 1.0)
                if nd < dist.get((u, v), math.inf):
                    dist[(u, v)] = nd
                    heapq.heappush(heap, (nd, (u, v)))
    return math.inf


def test_astar_finds_the_known_optimum_on_a_small_grid():
    # 6 x 5 grid (1 m cells), a U-shaped wall open to the top; from inside the U to below it.
    #   y=4  . . . . . .
    #   y=3  . # . . # .
    #   y=2  . # . . # .
    #   y=1  . # # # # .
    #   y=0  . . . . . .
    occ = np.zeros((5, 6), bool)
    occ[1, 1:5] = True
    occ[2:4, 1] = True
    occ[2:4, 4] = True
    grid = OccupancyGrid(occ, 1.0, np.zeros(2))
    start, goal = (2, 2), (2, 0)
    res = astar(grid, grid.cell_to_world(start), grid.cell_to_world(goal))
    # Out of the U and around its left arm. No corner cutting forbids every diagonal past a wall
    # corner, so by hand: up 2 to (2,4), left 2 to (0,4), down 4 to (0,0), right 2 to (2,0) = 10
    # (with corner cutting it would be 2 + 2 sqrt(2) + 2 + 2 sqrt(2) ~ 9.66).
    assert res.success
    assert res.info["grid_cost"] == pytest.approx(10.0)
    assert res.length == pytest.approx(10.0)
    assert res.info["grid_cost"] == pytest.approx(_dijkstra(occ, start, goal))
    rng = np.random.default_rng(0)
    for _ in range(20):  # and matches brute force on random grids
        occ = rng.random((9, 11)) < 0.3
        occ[0, 0] = occ[8, 10] = False
        res = astar(OccupancyGrid(occ, 1.0, np.zeros(2)), (0.5, 0.5), (10.5, 8.5))
        best = _dijkstra(occ, (0, 0), (10, 8))
        assert (res.info.get("grid_cost", math.inf) if res.success else math.inf) == pytest.approx(best)


# -- SPL end to end -------------------------------------------------------------------------------


class ExactPathDriver:
    """Drives the evaluator's own A* reference path vertex by vertex: turn on the spot, then
    straight at the next vertex, never overshooting (with footprint_offset=0 the footprint
    turns in place)."""

    name = "exact A* path"

    def __init__(self, config):
        self.config = config

    def reset(self, worlds):
        self.paths = []
        for w in worlds:
            grid = occupancy_grid(w.half_extent, w.kind, w.pos, w.yaw, w.size, 0.05, inflate=w.robot_radius)
            self.paths.append(astar(grid, w.start, w.goal, smooth=True).path)
        self.next = [1] * len(worlds)

    def act(self, xy, yaw, obs, active):
        cfg, dt = self.config, self.config.control_dt
        v, omega = np.zeros(len(xy)), np.zeros(len(xy))
        for i in np.flatnonzero(active):
            path = self.paths[i]
            while self.next[i] < len(path) - 1 and np.linalg.norm(path[self.next[i]] - xy[i]) < 1e-5:
                self.next[i] += 1
            delta = path[self.next[i]] - xy[i]
            error = math.remainder(math.atan2(delta[1], delta[0]) - float(yaw[i]), 2 * math.pi)
            if abs(error) > 1e-6:
                omega[i] = np.clip(error / dt, -cfg.robot.omega_max, cfg.robot.omega_max)
            else:
                v[i] = min(cfg.robot.v_max, float(np.linalg.norm(delta)) / dt)
        return from_velocity(v, omega, cfg.robot)


def test_spl_is_one_for_a_policy_that_drives_the_astar_path():
    env = env_of("arena")
    result = evaluate(env, ExactPathDriver(env.config), N, seed=3)
    ep = result.episodes
    success = ep.outcome == S
    assert success.sum() >= 6, ep.outcome
    terms = spl_terms(success, optimal_lengths(env, ep), ep.path_length)
    np.testing.assert_allclose(terms[success], 1.0, atol=1e-6)
    assert result.summary["spl"] == pytest.approx(success.mean(), abs=1e-6)
    # It really drove the reference path: the driven length is that path up to the goal disc.
    lopt = optimal_lengths(env, ep)[success]
    assert np.all(ep.path_length[success] <= lopt + 1e-4)
    assert np.all(ep.path_length[success] >= lopt - env.config.goal_radius - 1e-3)


def test_optimal_lengths_of_the_same_worlds_are_planned_once_and_of_other_worlds_again():
    from navjax.evaluate import metrics

    env = env_of("arena")
    ep = evaluate(env, scripted_policy(go_to_goal, env.config), N, seed=3, spl=False, timing=False).episodes
    first = optimal_lengths(env, ep)
    first[:] = -1.0  # the caller's copy: the memo keeps its own
    # A start moved in the last float32 bit (another compiled program's rounding) is the same world.
    nudged = dataclasses.replace(ep, start=np.nextafter(ep.start, np.float32(10.0)))
    planned = metrics._OPTIMAL_LENGTHS.copy()
    again = optimal_lengths(env, nudged)
    assert metrics._OPTIMAL_LENGTHS.keys() == planned.keys() and np.all(again > 0)
    # A goal 0.3 m away is another world: planned afresh, and a different length.
    moved = dataclasses.replace(ep, goal=ep.goal + np.float32(0.3) * np.sign(-ep.goal))
    other = optimal_lengths(env, moved)
    assert len(metrics._OPTIMAL_LENGTHS.keys() - planned.keys()) == 1
    assert not np.allclose(other[np.isfinite(other)], again[np.isfinite(other)])


# -- runners, baselines, targets ------------------------------------------------------------------


class HostGoToGoal:
    """go_to_goal run through the host loop, to check it against the jitted runner."""

    name = "host go_to_goal"

    def __init__(self, config):
        self.config = config

    def reset(self, worlds):
        pass

    def act(self, xy, yaw, obs, active):
        return np.asarray(go_to_goal(obs, self.config))


def test_host_loop_and_jitted_runner_agree_and_records_are_consistent():
    env = env_of("arena")
    jitted = evaluate(env, scripted_policy(go_to_goal, env.config), N, seed=1, spl=False, timing=False)
    host = evaluate(env, HostGoToGoal(env.config), N, seed=1, spl=False)
    a, b = jitted.episodes, host.episodes
    np.testing.assert_array_equal(a.outcome, b.outcome)
    np.testing.assert_array_equal(a.steps, b.steps)
    np.testing.assert_allclose(a.path_length, b.path_length, atol=1e-5)
    np.testing.assert_allclose(a.trajectory, b.trajectory, atol=1e-5)
    for i in range(len(a)):
        path = a.path(i)
        assert np.allclose(path[0], a.start[i])
        assert polyline_length(path) == pytest.approx(a.path_length[i], abs=1e-4)
        if a.outcome[i] == S:
            assert np.linalg.norm(path[-1] - a.goal[i]) <= env.config.goal_radius + 1e-6
    assert np.all(a.min_obstacle_distance >= a.min_clearance - 1e-6)
    assert np.any(a.outcome == C_O)  # go_to_goal ignores the clutter


def test_host_rollout_discounts_returns_as_a_learner_would():
    env = env_of("arena")
    keys = eval_keys(N, 2)
    moving = rollout_host(env, HostGoToGoal(env.config), keys, gamma=1.0)
    np.testing.assert_allclose(moving.info["discounted_return"], moving.episode_return, rtol=1e-5, atol=1e-5)
    # Standing still in a static world earns the same reward every step until the time limit, so
    # the discounted sum is a geometric series of the per-step reward.
    still = rollout_host(env, StandStill(env.config), keys, gamma=0.9)
    assert np.all(still.outcome == T) and np.all(still.path_length < 1e-6)
    per_step = still.episode_return / env.config.max_steps
    assert np.all(per_step < 0)
    np.testing.assert_allclose(still.info["discounted_return"], per_step * (1 - 0.9**env.config.max_steps) / 0.1,
                               rtol=1e-4)


def test_turning_to_the_goal_stands_and_turns_the_short_way():
    env = env_of("arena")
    episodes = rollout_host(env, StandStill(env.config, face_goal=True), eval_keys(N, 3), gamma=0.99)
    assert np.all(episodes.outcome == T) and np.all(episodes.path_length < 1e-6)
    controller = StandStill(env.config, face_goal=True)
    controller.goals = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    action = controller.act(np.zeros((3, 2)), np.zeros(3), None, np.ones(3, bool))
    v, omega = (np.asarray(x) for x in to_velocity(jnp.asarray(action), env.config.robot))
    np.testing.assert_allclose(v, 0.0, atol=1e-6)
    assert abs(omega[0]) < 1e-6 and omega[1] > 0 > omega[2]  # facing the first; left and right turns


def test_rollout_stops_when_every_episode_has_ended_with_what_the_full_time_limit_gives():
    # The runner stops stepping once every world's episode has ended; a reference that steps every
    # world for the whole time limit, freezing each at its end, gives the same records and path.
    env = env_of("arena")
    policy = scripted_policy(go_to_goal, env.config)
    keys = eval_keys(N, 3)
    got = evaluate(env, policy, N, seed=3, spl=False, timing=False).episodes
    assert got.steps.max() < env.config.max_steps  # every episode ends before the time limit ...
    assert len(set(got.steps)) > 3  # ... at different steps

    @jax.jit
    def reference(state):
        def step(state, _):
            new = jax.vmap(env.step)(state, policy(state.obs))
            ended = state.done > 0
            state = jax.tree.map(lambda old, fresh: jax.numpy.where(
                ended.reshape((-1,) + (1,) * (old.ndim - 1)), old, fresh), state, new)
            return state, jax.vmap(env.footprint)(state.pipeline_state)

        final, path = jax.lax.scan(step, state, None, length=env.config.max_steps)
        return final, path.swapaxes(0, 1)

    final, path = reference(reset_worlds(env, keys))
    np.testing.assert_array_equal(got.steps, np.asarray(final.pipeline_state.steps))
    np.testing.assert_array_equal(got.outcome, np.asarray(final.info["outcome"]))
    np.testing.assert_array_equal(got.episode_return, np.asarray(final.pipeline_state.episode_return))
    np.testing.assert_array_equal(got.trajectory[:, 1:], np.asarray(path))
    assert got.trajectory.shape[1] == env.config.max_steps + 1


def test_batched_evaluation_gives_the_same_episodes_in_one_program():
    # 8 episodes 3 at a time: batches of rows 0-2, 3-5 and 6, 7, 7 (the repeat's record dropped)
    assert [(list(rows), count) for rows, count in batches(8, 3)] == [([0, 1, 2], 3), ([3, 4, 5], 3), ([6, 7, 7], 2)]
    assert [(list(rows), count) for rows, count in batches(3, None)] == [([0, 1, 2], 3)]
    with pytest.raises(ValueError, match=r"^batch=0; must be >= 1"):
        list(batches(3, 0))
    env = env_of("arena")
    policy = scripted_policy(go_to_goal, env.config)
    whole = evaluate(env, policy, N, seed=2, spl=False)
    batched = evaluate(env, policy, N, seed=2, spl=False, batch=3)
    for name in ("outcome", "steps", "episode_return", "path_length", "min_clearance", "goal", "trajectory"):
        np.testing.assert_array_equal(getattr(batched.episodes, name), getattr(whole.episodes, name), err_msg=name)
    assert batched.summary["success_rate"] == whole.summary["success_rate"]
    assert batched.summary["policy_step_batch"] == whole.summary["policy_step_batch"] == N


def test_astar_and_rrt_star_baselines_succeed_on_the_true_map():
    env = env_of("arena")
    astar_run = evaluate(env, PlannerController(env.config, "astar"), N, seed=0)
    assert astar_run.summary["success_rate"] == 1.0 and astar_run.summary["spl"] > 0.9
    assert astar_run.summary["plan_failures"] == 0 and astar_run.summary["ats_ms"] > 0
    rrt = evaluate(env, PlannerController(env.config, "rrt_star", rrt_iterations=300), N, seed=0)
    assert rrt.summary["success_rate"] >= 7 / 8 and rrt.summary["spl"] > 0.75
    worlds = worlds_of(env, astar_run.episodes)
    assert isinstance(worlds[0], World) and worlds[0].kind.shape == (8,)


def test_fixed_targets_replace_the_goal_and_keep_the_start_rules():
    env = env_of("arena")
    targets = [[1.5, 1.5], [-1.0, 0.2]]
    result = evaluate(env, scripted_policy(go_to_goal, env.config), targets=targets, per_target=N // 2, seed=0,
                      spl=False)
    ep = result.episodes
    assert len(ep) == N
    np.testing.assert_allclose(ep.goal, np.repeat(targets, N // 2, axis=0), atol=1e-6)
    world = env.config.world
    distance = np.linalg.norm(ep.start - ep.goal, axis=1)
    assert np.all(distance >= world.start_goal_distance[0] - 1e-5)
    # The goal is clear of every obstacle, the start keeps its clearance.
    from navjax.planners import clearance

    for w in worlds_of(env, ep):
        assert clearance(w.goal, **w.map) >= world.goal_clearance - 1e-5
        assert clearance(w.start, **w.map) >= geometry(env.config.robot).radius + world.start_clearance - 1e-5
    assert [r["episodes"] for r in result.per_target] == [N // 2, N // 2]
    assert sum(r["success"] + r["collision_obstacle"] + r["collision_wall"] + r["timeout"]
               for r in result.per_target) == N
    with pytest.raises(ValueError, match=r"target \(2.4, 2.4\) is outside"):
        reset_worlds(env, eval_keys(1), [[2.4, 2.4]])


# -- policies from checkpoints, plots, CLI --------------------------------------------------------


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A tiny untrained TD3 checkpoint laid out as the run driver writes it, and a metrics.csv.
    (tests/test_inference.py builds one through the trainer; here the learner alone is enough.)"""
    from navjax.agents import td3
    from navjax.agents.policy import layouts_of, template
    from navjax.training.rundir import to_json

    env = navjax.make_env("empty")
    config = td3.TD3Config(actor_hidden=(8,), critic_hidden=(8,), normalize_obs=False)
    state = td3.init(jax.random.PRNGKey(0), config, 44, 2)
    bundle = template(state.network, *layouts_of(env)).replace(params=state.actor)
    path = tmp_path_factory.mktemp("evalrun")
    meta = {"algorithm": "td3", **bundle.meta(), "observation_size": 44, "action_size": 2, "seeds": 1,
            "env": {"scenario": "empty", "dynamics": "kinematic", "observation": "drlnav44"},
            "env_config": to_json(env.config)}
    ckpt.save(ckpt.manager(path), 8, state, bundle, meta)
    (path / "metrics.csv").write_text("env_steps,episode_success,episode_return,critic_loss\n"
                                      "100,0.0,-5.0,1.0\n200,0.2,-1.0,0.5\n300,nan,2.0,0.25\n")
    return path


def test_evaluate_run_cli_writes_json_and_pngs(run_dir, tmp_path):
    from navjax.evaluate.__main__ import main

    out = main([str(run_dir), "--episodes", "4", "--json", str(tmp_path / "e.json"), "--plot",
                str(tmp_path / "t.png"), "--plot-episodes", "4", "--curves", str(tmp_path / "c.png"),
                "--animate", str(tmp_path / "a.gif"), "--animate-episodes", "2", "--animate-stride", "50"])
    assert out["episodes"] == 4 and out["checkpoint_step"] == 8 and out["scenario"] == "empty"
    for key in ("success_rate", "success_ci95", "collision_wall_rate", "collision_obstacle_rate", "timeout_rate",
                "path_length_success", "spl", "policy_step_ms", "policy_latency_ms", "mean_return",
                "mean_min_clearance", "travel_time_success"):
        assert key in out
    import json

    assert json.loads((tmp_path / "e.json").read_text())["episodes"] == 4
    for png in ("t.png", "c.png"):
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from PIL import Image

    assert Image.open(tmp_path / "a.gif").n_frames >= 2
    targets = main([str(run_dir), "--targets", "1,1", "-1,0.5", "--per-target", "2", "--no-spl"])
    assert [r["episodes"] for r in targets["per_target"]] == [2, 2]


def test_cli_errors_are_one_line(tmp_path, run_dir):
    result = subprocess.run([sys.executable, "-m", "navjax.evaluate", str(tmp_path / "missing")], cwd=ROOT,
                            capture_output=True, text=True, timeout=120)
    lines = [l for l in result.stderr.strip().splitlines() if "warp" not in l]
    assert result.returncode == 2 and len(lines) == 1 and "no run directory or checkpoint" in lines[0]
    from navjax.evaluate.__main__ import main

    with pytest.raises(SystemExit) as code:
        main([str(run_dir), "--scenario", "moon"])
    assert code.value.code == 2
    with pytest.raises(SystemExit) as code:  # refused before any episode runs
        main([str(run_dir), "--animate", str(tmp_path / "a.avi")])
    assert code.value.code == 2 and not (tmp_path / "a.avi").exists()
