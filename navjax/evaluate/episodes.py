"""Batched held-out episodes: one episode per reset key, all worlds in parallel.

Two runners play the same worlds (`eval_keys`), with the same freezing rule (a world stops at the
step its episode ends, so the final state holds every episode's terminal step):

* `run_episodes(env, policy, keys)` / `rollout(...)`: a `navjax.policies.Policy` (a `PolicyBundle`
  or a plain `act(obs (N, O)) -> actions (N, 2)`), the whole episode in one jitted `lax.scan`;
* `rollout_host(env, controller, keys)`: a host-side controller (the A* / RRT* planners with a
  path follower, in NumPy) that reads poses and observations every step while the jitted, vmapped
  env steps all worlds.

`rollout*` return `Episodes`: per-episode numpy records (outcome, return, path length, ...), the
world each episode ran in (start, goal, obstacle poses) and the footprint trajectory, which the
metrics (`navjax.evaluate.summarize`, SPL) and plots (`navjax.evaluate.plots`) read. `goals` (N, 2)
replaces the random goal by a fixed one per episode (`sample_layout_with_goal`).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import Any, Protocol

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import State

from navjax.env import NavEnv, Outcome
from navjax.policies import Policy, check_policy, jit_parts, play
from navjax.robot.model import geometry
from navjax.world.layout import clearance, goal_fits_arena, sample_layout_with_goal, shape_arrays

# -- resets ---------------------------------------------------------------------------------------


@functools.partial(jax.jit, static_argnums=0)
def _reset(env: NavEnv, keys: jax.Array) -> State:
    return jax.vmap(env.reset)(keys)


@functools.partial(jax.jit, static_argnums=0)
def _reset_to_goals(env: NavEnv, keys: jax.Array, goals: jax.Array) -> tuple[State, jax.Array]:
    def one(key, goal):
        layout_key, noise_key, world_key = jax.random.split(key, 3)
        layout, ok = sample_layout_with_goal(layout_key, env.config, goal)
        return env.reset_from_layout(layout, noise_key, world_key), ok

    return jax.vmap(one)(keys, goals)


def reset_worlds(env: NavEnv, keys: jax.Array, goals: Any = None) -> State:
    """The first states of the worlds of `keys` (N, 2); with `goals` (N, 2), those goals.

    A goal that cannot be reached by the world sampler's rules (outside the arena, too close to a
    wall, or covered by obstacles in every draw) raises a one-line ValueError."""
    if goals is None:
        return _reset(env, keys)
    goals = np.asarray(goals, np.float32).reshape(-1, 2)
    if len(goals) != len(keys):
        raise ValueError(f"{len(goals)} goals for {len(keys)} episodes")
    for goal in np.unique(goals, axis=0):
        if not goal_fits_arena(goal, env.config.world):
            limit = env.config.world.half_extent - env.config.world.goal_clearance
            raise ValueError(f"target ({goal[0]:g}, {goal[1]:g}) is outside the reachable arena |x|, |y| <= {limit:g}")
    state, ok = _reset_to_goals(env, keys, jnp.asarray(goals))
    ok = np.asarray(ok)
    if not ok.all():
        goal = goals[int(np.argmin(ok))]
        raise ValueError(f"target ({goal[0]:g}, {goal[1]:g}): no world keeps it clear of obstacles with a valid start")
    return state


# -- stepping -------------------------------------------------------------------------------------


def _pose(env: NavEnv, state: State) -> tuple[jax.Array, jax.Array]:
    """Footprint xy (N, 2) and heading (N,) of every world."""
    nav = state.pipeline_state
    return jax.vmap(env.footprint)(nav), jax.vmap(lambda r: env.dynamics.pose(r)[2])(nav.robot)


def _obstacle_gap(env: NavEnv, state: State) -> jax.Array:
    """Gap (N,) between the robot's collision disc and the nearest obstacle (walls excluded)."""
    xy, _ = _pose(env, state)
    _, obstacle = jax.vmap(lambda p, o: clearance(p, o, env.config.world))(xy, state.pipeline_state.obstacles)
    return obstacle - geometry(env.config.robot).radius


def _advance(env: NavEnv, state: State, action: jax.Array, gap: jax.Array) -> tuple[State, jax.Array]:
    """Step every world; worlds whose episode already ended stay as they were."""
    new = jax.vmap(env.step)(state, action)
    finished = state.done > 0
    state = jax.tree.map(
        lambda old, fresh: jnp.where(finished.reshape((-1,) + (1,) * (old.ndim - 1)), old, fresh), state, new)
    return state, jnp.minimum(gap, _obstacle_gap(env, state))


def playable(env: NavEnv, policy: Policy) -> Policy:
    """`policy`, or a one-line ValueError if it does not map this env's observations to actions."""
    check_policy(policy, env.observation_size, env.action_size)
    return policy


def run_episodes(env: NavEnv, policy: Policy, keys: jax.Array) -> State:
    """Play one episode per reset key (num_episodes, 2), at most `env.config.max_steps` steps.

    Every world is frozen at the step its episode ends, so the returned batched State holds the
    terminal step of each episode: `info['outcome']`, `pipeline_state.steps`, `.episode_return`,
    `.path_length`, `.min_clearance`. Jitted (also callable inside other jitted code).
    """
    return _scan(env, *jit_parts(playable(env, policy)), _reset(env, keys), False)[0]


@functools.partial(jax.jit, static_argnums=(0, 1, 4))
def _scan(env: NavEnv, act, bundle, state: State, record: bool):
    """Step every world until all their episodes have ended, at most `max_steps` times; with
    `record`, the footprint's path (N, max_steps + 1, 2).

    A world whose episode has ended stays frozen (`_advance`), so stopping once every episode has
    ended returns exactly what `max_steps` steps would, and the path's remaining rows repeat each
    world's last pose. That saves most of an evaluation's steps: a trained policy's longest
    episode is usually far shorter than the time limit."""
    max_steps = env.config.max_steps
    start = _pose(env, state)[0]
    path = jnp.zeros((max_steps,) + start.shape, start.dtype) if record else None

    def running(carry):
        t, state, _, _ = carry
        return (t < max_steps) & ~jnp.all(state.done > 0)

    def body(carry):
        t, state, gap, path = carry
        state, gap = _advance(env, state, play(act, bundle, state.obs), gap)
        if record:
            path = path.at[t].set(_pose(env, state)[0])
        return t + 1, state, gap, path

    t, state, gap, path = jax.lax.while_loop(running, body, (jnp.int32(0), state, _obstacle_gap(env, state), path))
    trajectory = None
    if record:  # rows from t on: the final pose, where every world has stayed since its end
        path = jnp.where((jnp.arange(max_steps) < t)[:, None, None], path, _pose(env, state)[0][None])
        trajectory = jnp.concatenate([start[None], path], axis=0).swapaxes(0, 1)
    return state, gap, trajectory


def outcome_rates(state: State) -> dict[str, float]:
    """Fractions of episodes per outcome, plus mean length and path length, from `run_episodes`."""
    outcome = state.info["outcome"]
    rate = lambda o: float(jnp.mean(outcome == o))  # noqa: E731
    nav = state.pipeline_state
    return {
        "episodes": int(outcome.shape[0]),
        "success_rate": rate(Outcome.SUCCESS),
        "collision_rate": rate(Outcome.COLLISION_WALL) + rate(Outcome.COLLISION_OBSTACLE),
        "collision_wall_rate": rate(Outcome.COLLISION_WALL),
        "collision_obstacle_rate": rate(Outcome.COLLISION_OBSTACLE),
        "timeout_rate": rate(Outcome.TIMEOUT),
        "tumble_rate": rate(Outcome.TUMBLE),
        "unfinished_rate": rate(Outcome.RUNNING),
        "mean_length": float(jnp.mean(nav.steps)),
        "mean_path_length": float(jnp.mean(nav.path_length)),
    }


# -- per-episode records --------------------------------------------------------------------------


@dataclasses.dataclass
class World:
    """One episode's world in the planners' terms (see `navjax.planners`): true map, start, goal."""

    half_extent: float
    kind: np.ndarray  # (K,) 0 box, 1 capsule
    pos: np.ndarray  # (K, 2)
    yaw: np.ndarray  # (K,)
    size: np.ndarray  # (K, 2)
    start: np.ndarray  # (2,) footprint centre
    heading: float
    goal: np.ndarray  # (2,)
    robot_radius: float

    @property
    def map(self) -> dict[str, Any]:
        return dict(half_extent=self.half_extent, kind=self.kind, pos=self.pos, yaw=self.yaw, size=self.size)


@dataclasses.dataclass
class Episodes:
    """Host-side records of N episodes (numpy, one row per episode)."""

    outcome: np.ndarray  # (N,) Outcome
    episode_return: np.ndarray
    path_length: np.ndarray  # m driven by the footprint centre
    steps: np.ndarray  # control steps taken
    travel_time: np.ndarray  # s
    min_clearance: np.ndarray  # smallest gap to any obstacle or wall over the episode (m)
    min_obstacle_distance: np.ndarray  # smallest gap to an obstacle (inf without obstacles)
    start: np.ndarray  # (N, 2) footprint start
    heading: np.ndarray  # (N,)
    goal: np.ndarray  # (N, 2)
    obstacle_pos: np.ndarray  # (N, K, 2) at the start
    obstacle_yaw: np.ndarray  # (N, K)
    trajectory: np.ndarray | None = None  # (N, T + 1, 2) footprint xy; frozen after the end
    timing: dict = dataclasses.field(default_factory=dict)
    info: dict = dataclasses.field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.outcome)

    def path(self, i: int) -> np.ndarray:
        """The driven footprint polyline of episode i, start to end."""
        if self.trajectory is None:
            raise ValueError("episodes were run without recording trajectories")
        return self.trajectory[i, : int(self.steps[i]) + 1]

    def subset(self, index) -> "Episodes":
        def pick(x):
            return x[index] if isinstance(x, np.ndarray) else x

        return dataclasses.replace(self, **{f.name: pick(getattr(self, f.name)) for f in dataclasses.fields(self)})


def worlds_of(env: NavEnv, episodes: Episodes) -> list[World]:
    """The true map, start and goal of each episode."""
    is_box, size = shape_arrays(env.config.world)
    kind = np.where(is_box, 0, 1).astype(np.int64)
    return [World(half_extent=env.config.world.half_extent, kind=kind, pos=episodes.obstacle_pos[i],
                  yaw=episodes.obstacle_yaw[i], size=size, start=episodes.start[i], heading=float(episodes.heading[i]),
                  goal=episodes.goal[i], robot_radius=geometry(env.config.robot).radius) for i in range(len(episodes))]


def _records(env: NavEnv, first: State, final: State, gap, trajectory) -> Episodes:
    xy, heading = _pose(env, first)
    nav, nav0 = jax.device_get(final.pipeline_state), jax.device_get(first.pipeline_state)
    steps = np.asarray(nav.steps)
    return Episodes(
        outcome=np.asarray(final.info["outcome"]), episode_return=np.asarray(nav.episode_return),
        path_length=np.asarray(nav.path_length), steps=steps, travel_time=steps * env.config.control_dt,
        min_clearance=np.asarray(nav.min_clearance), min_obstacle_distance=np.asarray(gap),
        start=np.asarray(xy), heading=np.asarray(heading), goal=np.asarray(nav0.goal),
        obstacle_pos=np.asarray(nav0.obstacles.pos), obstacle_yaw=np.asarray(nav0.obstacles.yaw),
        trajectory=None if trajectory is None else np.asarray(trajectory))


def rollout(env: NavEnv, policy: Policy, keys: jax.Array, goals: Any = None, record: bool = True,
            batch: int | None = None) -> Episodes:
    """Run a JAX policy on the worlds of `keys` (optionally to fixed `goals`); per-episode records.

    With `batch`, at most `batch` worlds run at once (the last batch filled up with repeats of the
    last world, whose records are dropped), so that one compiled program serves any number of
    episodes: a training run's final evaluation reuses the program its validations compiled."""
    parts = jit_parts(playable(env, policy))
    pieces, tick = [], time.perf_counter()
    for rows, count in batches(len(keys), batch):
        first = reset_worlds(env, keys[rows], None if goals is None else np.asarray(goals)[rows])
        final, gap, trajectory = _scan(env, *parts, first, record)
        jax.block_until_ready(final)
        pieces.append((_records(env, first, final, gap, trajectory), count))
    episodes = pieces[0][0] if len(pieces) == 1 else _concatenate(pieces)
    episodes.timing["rollout_seconds"] = time.perf_counter() - tick
    return episodes


def batches(n: int, batch: int | None):
    """(rows, count) per batch of at most `batch` of n episodes (None: one batch): `rows` the
    episode indices of a full batch, the last one filled up with repeats of episode n - 1, and
    `count` how many of them are real."""
    if batch is not None and batch < 1:
        raise ValueError(f"batch={batch}; must be >= 1 (or None: every episode at once)")
    size = n if batch is None or batch >= n else batch
    for low in range(0, n, size):
        yield np.minimum(np.arange(low, low + size), n - 1), min(size, n - low)


def _concatenate(pieces: list[tuple[Episodes, int]]) -> Episodes:
    """The first `count` episodes of each piece, in order, as one record."""
    def joined(name):
        if getattr(pieces[0][0], name) is None:
            return None
        return np.concatenate([getattr(episodes, name)[:count] for episodes, count in pieces])

    names = [f.name for f in dataclasses.fields(Episodes) if f.name not in ("timing", "info")]
    return Episodes(**{name: joined(name) for name in names})


# -- host-side controllers ------------------------------------------------------------------------


class HostController(Protocol):
    """A controller that runs on the host, one world at a time (e.g. a planner + path follower)."""

    name: str
    wants_obstacles: bool
    """Optional (default False): when True, `act` also gets `obstacle_pos=` (N, K, 2), every
    obstacle slot's current centre in every world (moving obstacles where they are this step)."""

    def reset(self, worlds: list[World]) -> None:
        """Prepare for these episodes (plan); called once before the first step."""

    def act(self, xy: np.ndarray, yaw: np.ndarray, obs: np.ndarray, active: np.ndarray, **world) -> np.ndarray:
        """Actions (N, 2) in [-1, 1]^2 from footprint xy (N, 2), heading (N,), observations (N, O);
        rows where `active` is False are ignored (their episode has ended). `world` holds
        `obstacle_pos` for a controller that `wants_obstacles`, and is empty otherwise."""


@functools.partial(jax.jit, static_argnums=0)
def _host_step(env: NavEnv, state: State, action: jax.Array, gap: jax.Array):
    state, gap = _advance(env, state, action, gap)
    xy, yaw = _pose(env, state)
    return state, gap, xy, yaw


@functools.partial(jax.jit, static_argnums=0)
def _host_start(env: NavEnv, state: State):
    xy, yaw = _pose(env, state)
    return _obstacle_gap(env, state), xy, yaw


def rollout_host(env: NavEnv, controller: HostController, keys: jax.Array, goals: Any = None,
                 record: bool = True, gamma: float | None = None) -> Episodes:
    """Run a host controller on the worlds of `keys`: the jitted, vmapped env steps all worlds while
    the controller computes each world's action in NumPy. `timing` holds the controller's own time
    (planning in `reset`, control in `act`, re-planning included), excluding the env. A controller
    that `wants_obstacles` also reads every obstacle's current centre each step (moving ones).
    With `gamma`, `info["discounted_return"]` (N,) is each episode's sum_t gamma^t r_t: the
    objective a learner at that discount maximises, where `episode_return` is undiscounted."""
    first = reset_worlds(env, keys, goals)
    gap, xy, yaw = _host_start(env, first)
    probe = _records(env, first, first, gap, None)
    tick = time.perf_counter()
    controller.reset(worlds_of(env, probe))
    plan_seconds = time.perf_counter() - tick
    state, act_seconds, path = first, 0.0, [np.asarray(xy)]
    active_steps, discounted = 0, np.zeros(len(keys))
    wants_obstacles = bool(getattr(controller, "wants_obstacles", False))
    for t in range(env.config.max_steps):
        active = np.asarray(state.done) == 0
        if not active.any():
            path.extend([path[-1]] * (env.config.max_steps + 1 - len(path)))
            break
        obs = np.asarray(state.obs)
        world = {"obstacle_pos": np.asarray(state.pipeline_state.obstacles.pos)} if wants_obstacles else {}
        tick = time.perf_counter()
        action = np.asarray(controller.act(np.asarray(xy), np.asarray(yaw), obs, active, **world), np.float32)
        act_seconds += time.perf_counter() - tick
        active_steps += int(active.sum())
        state, gap, xy, yaw = _host_step(env, state, jnp.asarray(action), gap)
        path.append(np.asarray(xy))
        if gamma is not None:
            discounted += gamma**t * np.where(active, np.asarray(state.reward, np.float64), 0.0)
    trajectory = np.stack(path, axis=1) if record else None
    episodes = _records(env, first, state, gap, trajectory)
    episodes.timing.update(plan_seconds=plan_seconds, act_seconds=act_seconds, active_steps=active_steps)
    info = getattr(controller, "info", None)
    if info:
        episodes.info.update(info)
    if gamma is not None:
        episodes.info["discounted_return"] = discounted
    return episodes
