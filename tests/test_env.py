"""NavEnv and VecEnv: world sampling, outcomes, auto-reset, observations, actions, input checks."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from navjax.config import ObstacleConfig, RobotConfig
from navjax.controllers import go_to_goal
from navjax.env import NavEnv, Outcome, make_env
from navjax.robot.actions import DISCRETE_ACTIONS, discrete_to_continuous, to_velocity
from navjax.robot.model import geometry
from navjax.scenarios import SCENARIOS, configure
from navjax.world.layout import clearance, eval_keys, validation_keys
from navjax.wrappers import VecEnv, make_vec_env

DRIVE = jnp.array([1.0, 0.0])  # full speed straight ahead
IDLE = jnp.array([-1.0, 0.0])  # v = v_min = 0, no turn


N = 256
"""Batch size of every vmapped reset/step here, so each env compiles them once (compiles dominate)."""


@pytest.fixture(autouse=True, scope="module")
def _fast_compiles():
    """XLA's CPU optimisation passes triple the compile time of these small programs (the world
    sampler's many threefry calls above all); numerics are unchanged up to float rounding."""
    previous = jax.config.read("jax_disable_most_optimizations")
    jax.config.update("jax_disable_most_optimizations", True)
    yield
    jax.config.update("jax_disable_most_optimizations", previous)


@functools.lru_cache(maxsize=None)
def _env(config):
    return NavEnv(config)


def env_of(name: str, **overrides):
    """One env per distinct config (e.g. `arena` and `arena` + drlnav44 are the same), compiled once."""
    return _env(configure(name, **overrides))


@functools.lru_cache(maxsize=None)
def jitted(env, what: str):
    fns = {"reset": env.reset, "step": env.step, "vreset": jax.vmap(env.reset), "vstep": jax.vmap(env.step)}
    return jax.jit(fns[what])


def keys(n: int, seed: int = 0) -> jax.Array:
    return jax.random.split(jax.random.PRNGKey(seed), n)


def footprint(env, nav) -> np.ndarray:
    """Footprint centre (..., 2) computed from the axle pose, independently of env.footprint."""
    pose = np.asarray(nav.robot.pose)
    off = geometry(env.config.robot).footprint_offset
    return pose[..., :2] + off * np.stack([np.cos(pose[..., 2]), np.sin(pose[..., 2])], -1)


def placed(env, state, xy, yaw, goal, obstacle_pos=None, obstacle_yaw=None):
    """`state` (one world or a batch) with the robot's footprint centre at xy facing yaw, the goal
    (and the obstacles, if given) moved there."""
    nav = state.pipeline_state
    batch = nav.goal.shape[:-1]
    off = geometry(env.config.robot).footprint_offset
    axle = jnp.array([xy[0] - off * math.cos(yaw), xy[1] - off * math.sin(yaw), yaw], jnp.float32)
    goal = jnp.asarray(goal, jnp.float32)
    distance = jnp.linalg.norm(goal - jnp.asarray(xy, jnp.float32))
    obstacles = nav.obstacles
    if obstacle_pos is not None:
        k = env.config.world.num_obstacles
        obstacles = obstacles.replace(pos=jnp.broadcast_to(jnp.asarray(obstacle_pos, jnp.float32), batch + (k, 2)),
                                      yaw=jnp.broadcast_to(jnp.asarray(obstacle_yaw, jnp.float32), batch + (k,)))
    nav = nav.replace(robot=nav.robot.replace(pose=jnp.broadcast_to(axle, batch + (3,))),
                      goal=jnp.broadcast_to(goal, batch + (2,)), goal_distance=jnp.broadcast_to(distance, batch),
                      initial_goal_distance=jnp.broadcast_to(distance, batch), obstacles=obstacles)
    return state.replace(pipeline_state=nav)


def numpy(tree):
    return jax.tree.map(np.asarray, tree)


# ------------------------------------------------------------------ world sampling


def test_same_key_same_world_different_keys_different_worlds():
    env = env_of("arena")
    k = keys(N)
    k = k.at[-1].set(k[0])
    state = numpy(jitted(env, "vreset")(k))
    nav = state.pipeline_state
    for leaf in jax.tree.leaves(jax.tree.map(lambda a: a[0] == a[-1], nav)):
        assert np.all(leaf)
    np.testing.assert_array_equal(state.obs[0], state.obs[-1])
    distinct = N - 1
    for values in (nav.goal[:distinct], nav.obstacles.pos[:distinct].reshape(distinct, -1),
                   footprint(env, nav)[:distinct], nav.obstacles.yaw[:distinct]):
        assert len({tuple(v) for v in values.round(6)}) == distinct


@pytest.mark.parametrize("scenario", ["empty", "cylinders", "arena", "dynamic"])
def test_start_goal_clearance_and_distance(scenario):
    env = env_of(scenario)
    cfg, world = env.config, env.config.world
    nav = jitted(env, "vreset")(keys(N, 1)).pipeline_state
    start, goal = footprint(env, nav), np.asarray(nav.goal)
    wall, obstacle = map(np.asarray, clearance(jnp.asarray(start), nav.obstacles, world))
    assert np.min(np.minimum(wall, obstacle)) >= geometry(cfg.robot).radius + world.start_clearance - 1e-5
    wall, obstacle = map(np.asarray, clearance(jnp.asarray(goal), nav.obstacles, world))
    assert np.min(np.minimum(wall, obstacle)) >= world.goal_clearance - 1e-5
    distance = np.linalg.norm(goal - start, axis=-1)
    lo, hi = world.start_goal_distance
    assert np.all(distance >= lo - 1e-5) and np.all(distance <= hi + 1e-5)
    np.testing.assert_allclose(np.asarray(nav.initial_goal_distance), distance, atol=1e-5)
    # The env's own record of the start clearance agrees.
    assert np.asarray(nav.min_clearance).min() >= world.start_clearance - 1e-5
    # Goal sampling uses the whole range, not just one end of it.
    assert distance.min() < lo + 0.3 * (hi - lo) and distance.max() > hi - 0.3 * (hi - lo)


@pytest.mark.parametrize("scenario", ["cylinders", "arena", "dynamic"])
def test_obstacles_separated_by_passage(scenario):
    env = env_of(scenario)
    world = env.config.world
    pos = np.asarray(jitted(env, "vreset")(keys(N, 1)).pipeline_state.obstacles.pos)  # (N, K, 2)
    radius = np.array([o.footprint_radius() for o in world.obstacles])
    # Bounding discs are separated by >= passage, hence so are the shapes inside them.
    gaps = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1) - radius[:, None] - radius[None]
    gaps[:, np.arange(len(radius)), np.arange(len(radius))] = np.inf
    assert gaps.min() >= world.passage - 1e-5
    wall_gap = world.half_extent - np.abs(pos).max(axis=-1) - radius
    assert wall_gap.min() >= world.passage - 1e-5


def test_held_out_worlds_are_fixed_distinct_and_never_training_worlds():
    """The held-out evaluation worlds are fixed (the same on every call; episode i's world does not
    depend on how many episodes are asked for), every episode has its own world, and no world is
    shared, in any part (goal, start or obstacle layout), with the held-out worlds of the adjacent
    seeds, with the validation worlds, or with the worlds training draws from the same seeds.

    The keys of neighbouring episodes and seeds are derived from one another (fold_in of the same
    root with adjacent integers), so an index or seed that a derivation drops or offsets shows up
    as repeated worlds; training's first worlds, `VecEnv.reset(PRNGKey(seed))`, are
    `vmap(reset)(split(PRNGKey(seed), N))` (see test_vec_env_auto_reset_last_obs_and_episode_stats).
    """
    env = env_of("arena")
    reset = jitted(env, "vreset")

    def worlds(key_batch):
        nav = numpy(reset(key_batch).pipeline_state)
        return {"goal": nav.goal, "start": footprint(env, nav),
                "obstacles": np.concatenate([nav.obstacles.pos.reshape(N, -1), nav.obstacles.yaw], -1)}

    held_out = worlds(eval_keys(N, 0))
    for again in (worlds(eval_keys(N, 0)), worlds(jnp.concatenate([eval_keys(10, 0), eval_keys(N, 0)[10:]]))):
        for part in held_out:
            np.testing.assert_array_equal(again[part], held_out[part])
    streams = {"held-out seed 0": held_out, "held-out seed 1": worlds(eval_keys(N, 1)),
               "held-out seed 2": worlds(eval_keys(N, 2)), "validation seed 0": worlds(validation_keys(N, 0)),
               "training seed 0": worlds(keys(N, 0)), "training seed 1": worlds(keys(N, 1))}
    for part in held_out:
        rows = np.concatenate([w[part] for w in streams.values()]).round(6)
        _, first, counts = np.unique(rows, axis=0, return_index=True, return_counts=True)
        repeated = sorted({list(streams)[i // N] for i in first[counts > 1]})
        assert counts.max() == 1, f"{part}: {np.sum(counts > 1)} values repeated, first seen in {repeated}"


def test_dynamic_obstacles_move_at_speed_and_bounce_inside():
    env = env_of("dynamic")
    world, dt = env.config.world, env.config.control_dt
    speed = np.array([o.speed for o in world.obstacles])
    radius = np.array([o.footprint_radius() for o in world.obstacles])
    moving = speed > 0
    assert moving.sum() == 3
    state = jax.tree.map(lambda a: a[:32], jitted(env, "vreset")(keys(N, 3)))
    step = jax.vmap(env.step)
    idle = jnp.broadcast_to(IDLE, (32, 2))

    def body(s, _):
        s = step(s, idle)  # the robot idles; worlds keep stepping whatever happens to it
        return s, (s.pipeline_state.obstacles.pos, s.pipeline_state.obstacles.vel)

    _, (pos, vel) = jax.jit(lambda s: jax.lax.scan(body, s, None, length=240))(state)
    start = state.pipeline_state.obstacles
    pos = np.concatenate([np.asarray(start.pos)[None], np.asarray(pos)])  # (T+1, 32, K, 2)
    vel = np.concatenate([np.asarray(start.vel)[None], np.asarray(vel)])
    np.testing.assert_allclose(np.linalg.norm(vel, axis=-1), np.broadcast_to(speed, vel.shape[:-1]), atol=1e-5)
    np.testing.assert_array_equal(pos[:, :, ~moving], np.broadcast_to(pos[:1, :, ~moving], pos[:, :, ~moving].shape))
    assert np.all(np.abs(pos).max(axis=-1) + radius <= world.half_extent + 1e-5)
    flipped = np.any(np.sign(vel[1:]) != np.sign(vel[:-1]), axis=-1)  # (T, 32, K): bounced this step
    assert flipped[:, :, moving].sum() > 50  # 4.8 m of travel in a 4 m arena: nearly every one bounces
    step_length = np.linalg.norm(pos[1:] - pos[:-1], axis=-1)
    straight = ~flipped & moving
    np.testing.assert_allclose(step_length[straight], np.broadcast_to(speed * dt, step_length.shape)[straight],
                               atol=1e-5)
    np.testing.assert_allclose((pos[1:] - pos[:-1])[straight], (vel[:-1] * dt)[straight], atol=1e-5)


# ------------------------------------------------------------------ outcomes


# The hand-made worlds below reuse `arena`'s compiled batched reset and step (no new compile): every
# world of the batch gets the same hand-placed robot, goal and obstacles, so all must agree.
BOX, ROUND = 0, 4  # arena obstacles: its first box and its first round one


def far_obstacles(env) -> np.ndarray:
    k = env.config.world.num_obstacles
    return np.stack([50.0 + 2 * np.arange(k), np.full(k, 50.0)], -1)


def hand_made(xy, yaw, goal, obstacle_pos=None, obstacle_yaw=None):
    env = env_of("arena")
    k = env.config.world.num_obstacles
    pos = far_obstacles(env) if obstacle_pos is None else obstacle_pos
    yaws = np.zeros(k) if obstacle_yaw is None else obstacle_yaw
    return env, placed(env, jitted(env, "vreset")(keys(N, 9)), xy, yaw, goal, pos, yaws)


def drive_until_done(env, state, action, max_steps=20):
    """Step the batch with one action until done; the outcomes per step (all worlds agree)."""
    step = jitted(env, "vstep")
    action = jnp.broadcast_to(action, (N, 2))
    outcomes = []
    for _ in range(max_steps):
        state = step(state, action)
        outcome = np.asarray(state.info["outcome"])
        assert np.all(outcome == outcome[0])
        outcomes.append(int(outcome[0]))
        if float(state.done[0]):
            break
    return jax.tree.map(lambda a: a[0], state), outcomes


def test_drive_into_wall_is_wall_collision():
    gap = 0.1  # footprint edge to the east wall; 0.044 m per step -> contact on the 3rd step
    x = 2.0 - 0.113 - gap
    env, state = hand_made((x, 0.0), 0.0, (-1.0, 0.0))
    state, outcomes = drive_until_done(env, state, DRIVE)
    assert outcomes == [Outcome.RUNNING, Outcome.RUNNING, Outcome.COLLISION_WALL]
    assert float(state.done) == 1 and float(state.info["truncation"]) == 0
    assert float(state.reward) < -5  # the collision penalty


_ARENA_SIZES = [o.size for o in SCENARIOS["arena"].world.obstacles]


@pytest.mark.parametrize("target,yaw,face", [(BOX, 0.0, _ARENA_SIZES[BOX][0]), (BOX, math.pi / 2, _ARENA_SIZES[BOX][1]),
                                             (ROUND, 0.0, _ARENA_SIZES[ROUND][0])])
def test_drive_into_obstacle_is_obstacle_collision(target, yaw, face):
    """Robot at y=0 heading +x toward obstacle `target` at (0.5, 0); `face` is its near face's distance.

    0.1 m of free space, 0.044 m per step: contact on the 3rd step (a box whose yaw were ignored
    would be hit at once).
    """
    env = env_of("arena")
    pos, yaws = far_obstacles(env), np.zeros(env.config.world.num_obstacles)
    pos[target], yaws[target] = (0.5, 0.0), yaw
    x = 0.5 - face - geometry(env.config.robot).radius - 0.1
    env, state = hand_made((x, 0.0), 0.0, (-1.5, -1.5), pos, yaws)
    state, outcomes = drive_until_done(env, state, DRIVE)
    assert outcomes == [Outcome.RUNNING, Outcome.RUNNING, Outcome.COLLISION_OBSTACLE]
    assert float(state.done) == 1 and float(state.info["truncation"]) == 0


def test_reaching_goal_is_success():
    # 0.3 m to the goal, goal radius 0.2, 0.044 m per step: reached on the 3rd step.
    env, state = hand_made((0.0, 0.0), 0.0, (0.3, 0.0))
    state, outcomes = drive_until_done(env, state, DRIVE)
    assert outcomes == [Outcome.RUNNING, Outcome.RUNNING, Outcome.SUCCESS]
    assert float(state.done) == 1 and float(state.info["truncation"]) == 0
    assert float(state.reward) > 5  # the goal reward
    np.testing.assert_allclose(float(state.pipeline_state.path_length), 3 * 0.22 * 0.2, atol=1e-5)


def test_idling_times_out_with_truncation():
    env = env_of("arena")
    assert env.config.max_steps == 250
    step = jitted(env, "vstep")
    state = jitted(env, "vreset")(keys(N, 6))
    idle = jnp.broadcast_to(IDLE, (N, 2))
    for t in range(1, env.config.max_steps + 1):
        state = step(state, idle)
        done, truncation, outcome = (np.asarray(a) for a in (state.done, state.info["truncation"],
                                                               state.info["outcome"]))
        if t < env.config.max_steps:
            assert not done.any() and not truncation.any() and np.all(outcome == Outcome.RUNNING), t
    assert np.all(done == 1) and np.all(truncation == 1) and np.all(outcome == Outcome.TIMEOUT)


def test_env_applies_command():
    env, state = hand_made((0.0, 0.0), 0.0, (1.5, 1.5))
    state = jitted(env, "vstep")(state, jnp.broadcast_to(jnp.array([0.0, 0.5]), (N, 2)))
    state = jax.tree.map(lambda a: a[0], state)
    np.testing.assert_allclose(np.asarray(state.pipeline_state.command), [0.11, 1.0], atol=1e-6)
    np.testing.assert_allclose(np.asarray(state.obs[-2:]), [0.5, 0.5], atol=1e-6)
    # The exact arc: radius v / omega = 0.11 m, turned by omega * dt = 0.2 rad, from the axle at x = 0.032.
    axle0 = -geometry(env.config.robot).footprint_offset
    np.testing.assert_allclose(np.asarray(state.pipeline_state.robot.pose),
                               [axle0 + 0.11 * math.sin(0.2), 0.11 * (1 - math.cos(0.2)), 0.2], atol=1e-6)


# ------------------------------------------------------------------ VecEnv


def test_vec_env_auto_reset_last_obs_and_episode_stats():
    """VecEnv against plain envs on the same worlds: identical until each world's first episode ends,
    then the true final obs in last_obs, right episode stats, and a fresh world in obs.

    With 4 reset slots, steps where more worlds finish take the reset-all fallback, the others the
    gather/scatter path; both must reset every finished world (and only those).
    """
    env = env_of("arena")
    cfg = env.config
    vec = VecEnv(env, N, reset_slots=4)
    assert vec.reset_slots == 4
    policy = jax.jit(lambda obs: go_to_goal(obs, cfg))
    rng = jax.random.PRNGKey(5)
    state = jax.jit(vec.reset)(rng)
    ref = jitted(env, "vreset")(jax.random.split(rng, N))  # plain envs, same worlds, no auto-reset
    np.testing.assert_array_equal(np.asarray(state.obs), np.asarray(ref.obs))
    vstep, ref_step = jax.jit(vec.step), jitted(env, "vstep")
    dt, v_max = cfg.control_dt, cfg.robot.v_max
    # The footprint sits behind the axle, so turning moves it too.
    max_speed = math.hypot(v_max, cfg.robot.omega_max * geometry(cfg.robot).footprint_offset)

    ref_return, ref_path = np.zeros(N), np.zeros(N)
    ref_done = np.zeros(N, bool)
    first_end = np.zeros(N, int)
    finished_per_step = []
    for t in range(1, 121):
        old = numpy(state)
        before = footprint(env, ref.pipeline_state)
        state, ref = vstep(state, policy(state.obs)), ref_step(ref, policy(ref.obs))
        s, r = numpy(state), numpy(ref)
        nav, ep = s.pipeline_state, s.info["episode"]
        done = s.done > 0
        finished_per_step.append(done.sum())
        # Every finished world restarts, the others step on.
        np.testing.assert_array_equal(nav.steps[done], 0)
        np.testing.assert_array_equal(nav.steps[~done], old.pipeline_state.steps[~done] + 1)
        assert np.all(np.linalg.norm(nav.goal[done] - old.pipeline_state.goal[done], axis=-1) > 1e-3)
        np.testing.assert_array_equal(nav.goal[~done], old.pipeline_state.goal[~done])
        np.testing.assert_array_equal(ep["done"], s.done)
        np.testing.assert_array_equal(ep["length"][done], old.pipeline_state.steps[done] + 1)

        running = ~ref_done
        ref_return[running] += r.reward[running]
        ref_path[running] += np.linalg.norm(footprint(env, r.pipeline_state) - before, axis=-1)[running]
        np.testing.assert_allclose(s.reward[running], r.reward[running], atol=1e-6)
        now = running & (r.done > 0)
        np.testing.assert_array_equal(done[running], now[running])
        ref_done |= now
        first_end[now] = t
        if now.any():
            # The true final observation is kept, the episode's stats are right ...
            np.testing.assert_allclose(s.info["last_obs"][now], r.obs[now], atol=1e-6)
            np.testing.assert_array_equal(ep["length"][now], t)
            np.testing.assert_array_equal(ep["outcome"][now], r.info["outcome"][now])
            np.testing.assert_allclose(ep["return"][now], ref_return[now], rtol=1e-5, atol=1e-5)
            np.testing.assert_allclose(ep["path_length"][now], ref_path[now], rtol=1e-5, atol=1e-6)
            assert np.all(ref_path[now] > 0) and np.all(ref_path[now] <= t * max_speed * dt + 1e-5)
            # ... and obs starts a fresh episode in a new, valid world.
            assert np.all(np.abs(s.obs[now] - r.obs[now]).max(axis=-1) > 1e-3)
            assert np.all(nav.path_length[now] == 0) and np.all(nav.episode_return[now] == 0)
            np.testing.assert_array_equal(s.obs[now][:, -2:], 0.0)  # no command yet
            np.testing.assert_allclose(s.obs[now][:, -4] * env.distance_scale, nav.initial_goal_distance[now],
                                       atol=1e-5)
            assert np.all(nav.min_clearance[now] >= cfg.world.start_clearance - 1e-5)
            lo, hi = cfg.world.start_goal_distance
            assert np.all((nav.initial_goal_distance[now] >= lo - 1e-5) & (nav.initial_goal_distance[now] <= hi + 1e-5))
            assert np.all(np.abs(nav.obstacles.pos[now] - old.pipeline_state.obstacles.pos[now]).max(axis=(-2, -1))
                          > 1e-3)
        # Worlds still in their first episode carry on exactly as the plain envs.
        still = ~ref_done
        np.testing.assert_allclose(s.obs[still], r.obs[still], atol=1e-5)
        np.testing.assert_array_equal(nav.steps[still], t)
    assert ref_done.mean() > 0.9
    assert len(set(first_end[ref_done])) >= 10  # worlds finished at many different steps
    finished_per_step = np.array(finished_per_step)
    assert np.sum(finished_per_step > vec.reset_slots) >= 3  # the reset-all fallback ran
    assert np.sum((finished_per_step > 0) & (finished_per_step <= vec.reset_slots)) >= 3  # and the scatter path


# ------------------------------------------------------------------ observations and actions


@pytest.mark.parametrize("preset,size,fov", [("drlnav44", 44, 2 * math.pi), ("front14", 14, math.pi)])
def test_observation_layout_and_ranges(preset, size, fov):
    env = env_of("arena", observation=preset)
    cfg = env.config
    assert env.observation_size == size == cfg.observation_size
    assert math.isclose(cfg.lidar.fov, fov)
    state = jitted(env, "vreset")(keys(N, 4))
    vstep = jitted(env, "vstep")
    rng = np.random.default_rng(0)
    for t in range(4):
        if t:
            state = vstep(state, jnp.asarray(rng.uniform(-1, 1, (N, 2)), jnp.float32))
        obs = np.asarray(state.obs)
        assert obs.shape == (N, size)
        rays = obs[:, : cfg.lidar.num_rays]
        assert rays.min() >= cfg.lidar.range_min / cfg.lidar.range_max - 1e-6 and rays.max() <= 1 + 1e-6
        assert rays.min() < 0.9 and rays.max() == 1.0  # near things and out-of-range beams both occur
        assert np.all((obs[:, -4] >= 0) & (obs[:, -4] <= 1))
        assert np.all(np.abs(obs[:, -3]) <= 1) and np.all((obs[:, -2] >= 0) & (obs[:, -2] <= 1))
        assert np.all(np.abs(obs[:, -1]) <= 1)
        # Goal distance and heading error against the pose.
        nav = state.pipeline_state
        to_goal = np.asarray(nav.goal) - footprint(env, nav)
        np.testing.assert_allclose(obs[:, -4], np.minimum(np.linalg.norm(to_goal, axis=-1) / env.distance_scale, 1),
                                   atol=1e-5)
        error = np.arctan2(to_goal[:, 1], to_goal[:, 0]) - np.asarray(nav.robot.pose)[:, 2]
        np.testing.assert_allclose(np.cos(obs[:, -3] * np.pi), np.cos(error), atol=1e-4)
        np.testing.assert_allclose(np.sin(obs[:, -3] * np.pi), np.sin(error), atol=1e-4)
    assert np.abs(obs[:, -3]).max() > 0.5 and np.abs(obs[:, -1]).max() > 0.5
    # Beam order: the robot at the centre, obstacles far away, so each beam reads the square wall.
    heading = 0.4
    k = cfg.world.num_obstacles
    state = placed(env, state, (0.0, 0.0), heading, (1.0, 1.0), np.full((k, 2), 50.0), np.zeros(k))
    obs = np.asarray(vstep(state, jnp.broadcast_to(IDLE, (N, 2))).obs)
    angles = np.asarray(cfg.lidar.angles()) + heading
    expected = cfg.world.half_extent / np.maximum(np.abs(np.cos(angles)), np.abs(np.sin(angles)))
    np.testing.assert_allclose(obs[:, : cfg.lidar.num_rays], np.broadcast_to(expected / cfg.lidar.range_max,
                               (N, cfg.lidar.num_rays)), atol=1e-4)
    np.testing.assert_array_equal(obs[:, -2:], 0.0)


@pytest.mark.parametrize("robot", [RobotConfig(), RobotConfig(v_min=-0.1, v_max=0.5, omega_max=1.5)])
def test_action_mapping(robot):
    actions = jnp.array([[-1.0, -1.0], [1.0, 1.0], [0.0, 0.0], [0.5, -0.5], [3.0, -7.0]])
    v, omega = map(np.asarray, to_velocity(actions, robot))
    mid = (robot.v_min + robot.v_max) / 2
    np.testing.assert_allclose(v, [robot.v_min, robot.v_max, mid, mid + (robot.v_max - mid) / 2, robot.v_max],
                               atol=1e-6)
    np.testing.assert_allclose(omega, np.array([-1, 1, 0, -0.5, -1]) * robot.omega_max, atol=1e-6)


def test_discrete_actions():
    robot = RobotConfig()  # v_max 0.22, omega_max 2.0
    expected = [(0.066, -2.0), (0.066, -1.0), (0.22, 0.0), (0.066, 1.0), (0.066, 2.0)]
    assert DISCRETE_ACTIONS.shape == (5, 2)
    cont = np.asarray(discrete_to_continuous(jnp.arange(5), robot))
    assert cont.shape == (5, 2) and np.all(np.abs(cont) <= 1 + 1e-6)
    v, omega = map(np.asarray, to_velocity(jnp.asarray(cont), robot))
    np.testing.assert_allclose(np.stack([v, omega], -1), expected, atol=1e-6)
    other = RobotConfig(v_min=0.05, v_max=0.5, omega_max=1.0)
    v, omega = map(np.asarray, to_velocity(discrete_to_continuous(jnp.arange(5), other), other))
    np.testing.assert_allclose(v, [0.15, 0.15, 0.5, 0.15, 0.15], atol=1e-6)
    np.testing.assert_allclose(omega, [-1.0, -0.5, 0.0, 0.5, 1.0], atol=1e-6)


# ------------------------------------------------------------------ input checks


@pytest.mark.parametrize("build,match", [
    (lambda: make_env("nowhere"), "'nowhere'"),
    (lambda: make_env("arena", warp_speed=3), "'warp_speed'"),
    (lambda: make_env("arena", num_rays=0), "num_rays=0"),
    (lambda: make_vec_env("empty", num_envs=0), "num_envs=0"),
    (lambda: make_env("arena", grid=2), "grid=2"),
    (lambda: make_env("empty", obstacles=(ObstacleConfig("capsule", (2.0, 0.0)),)), "obstacle 0"),
])
def test_bad_inputs_raise_one_line_value_errors(build, match):
    with pytest.raises(ValueError, match=match) as err:
        build()
    assert "\n" not in str(err.value)


def test_every_scenario_builds():
    grids = {"maze000": 3 * 1600 + 7, "maze000_dynamic": 3 * 1600 + 7, "maze000_random": 4 * 1600 + 7}
    for name in SCENARIOS:
        assert env_of(name).observation_size == grids.get(name, 44), name


def test_go_to_goal_controller():
    cfg = env_of("arena").config
    obs = np.zeros((5, cfg.observation_size), np.float32)
    obs[:, -3] = np.array([0.0, 0.1, -0.1, 0.5, -2.5]) / np.pi  # heading errors (rad) / pi
    action = np.asarray(go_to_goal(jnp.asarray(obs), cfg))
    assert action.shape == (5, 2) and np.all(np.abs(action) <= 1)
    v, omega = map(np.asarray, to_velocity(jnp.asarray(action), cfg.robot))
    np.testing.assert_allclose(v[:3], cfg.robot.v_max)  # roughly aligned: full speed
    assert 0 < v[3] < cfg.robot.v_max and v[4] == 0  # slower when off, stopped when facing away
    # Turn toward the goal, by the heading error within one step where omega_max allows.
    np.testing.assert_allclose(omega[:3] * cfg.control_dt, [0.0, 0.1, -0.1], atol=1e-6)
    np.testing.assert_allclose(omega[3:], [cfg.robot.omega_max, -cfg.robot.omega_max])
    np.testing.assert_allclose(np.asarray(go_to_goal(jnp.asarray(obs[1]), cfg)), action[1])
