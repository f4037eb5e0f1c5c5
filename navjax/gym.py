"""Gymnasium adapters: navjax worlds behind the API that SB3, CleanRL and most RL code expect.

    env = navjax.gym.make("arena")                  # one world: gymnasium.Env
    envs = navjax.gym.make_vec("arena", num_envs=64)  # N worlds: gymnasium.vector.VectorEnv

Both step the jitted JAX env and hand back NumPy arrays. Observations are navjax's (lidar ranges
/ range_max, goal distance, heading error, previous command; see `navjax.env`), actions are
[-1, 1]^2 (linear and angular command), or `actions="discrete"` for the five turtlebot3_drlnav
actions. An episode ends as `terminated` on success, collision or tumble and as `truncated` on
the time limit; `info["outcome"]` names which, `info["is_success"]` is what SB3's callbacks read.

The vector env auto-resets in the same step (Gymnasium's `AutoresetMode.SAME_STEP`): a world
whose episode ended returns the first observation of its next episode, and its final observation
and info are in `info["final_obs"]` / `info["final_info"]`, masked by `info["_final_obs"]`.
`info["episode"]` holds the finished episodes' return, length and success (masked by
`info["_episode"]`), like Gymnasium's `RecordEpisodeStatistics`.
"""

from __future__ import annotations

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from navjax.env import NavEnv, Outcome, make_env
from navjax.scenarios import DEFAULT_SCENARIO
from navjax.wrappers import VecEnv

ACTION_KINDS = ("continuous", "discrete")
OUTCOME_NAMES = {int(o): o.name.lower() for o in Outcome}


def observation_space(env: NavEnv) -> spaces.Box:
    """Bounds of navjax's observation: ranges (or the occupancy grid's occupancy and distance
    channels) and goal distance in [0, 1], the rest (the grid's angle channel too) in [-1, 1]."""
    if env.config.observation_kind == "grid40":
        cells = env.config.occupancy.cells
        leading = np.tile(np.array([0.0, 0.0, -1.0]), cells * cells)  # occupancy, distance, angle per cell
    else:
        leading = np.zeros(env.config.lidar.num_rays)
    low = np.concatenate([leading, np.zeros(1), -np.ones(3)]).astype(np.float32)
    return spaces.Box(low, np.ones(len(low), np.float32), dtype=np.float32)


def _action_space(env: NavEnv, actions: str) -> spaces.Space:
    if actions not in ACTION_KINDS:
        raise ValueError(f"actions={actions!r}; allowed: {', '.join(map(repr, ACTION_KINDS))}")
    if actions == "discrete":
        return spaces.Discrete(len(env.discrete_actions))
    return spaces.Box(-1.0, 1.0, (env.action_size,), np.float32)


def _stepper(step, env: NavEnv, actions: str):
    """`step(state, action)` jitted, with discrete action indices mapped to their commands."""
    table = jnp.asarray(env.discrete_actions)  # computed here, outside the trace

    def continuous(action):
        if actions == "discrete":
            return table[jnp.asarray(action, jnp.int32)]
        return jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0)

    return jax.jit(lambda state, action: step(state, continuous(action)))


def _seed_key(seed: int | None, rng: np.random.Generator) -> jax.Array:
    return jax.random.PRNGKey(int(rng.integers(2**31)) if seed is None else int(seed))


def _host_step(state) -> tuple:
    """(obs, reward, done, truncated, info) of one world, copied to the host in one transfer."""
    nav = state.pipeline_state
    obs, reward, done, truncation, outcome, distance, steps = jax.device_get(
        (state.obs, state.reward, state.done, state.info["truncation"], state.info["outcome"], nav.goal_distance,
         nav.steps))
    info = {"outcome": OUTCOME_NAMES[int(outcome)], "is_success": int(outcome) == Outcome.SUCCESS,
            "goal_distance": float(distance), "steps": int(steps)}
    return np.asarray(obs), float(reward), bool(done > 0), bool(truncation > 0), info


class NavGymEnv(gymnasium.Env):
    """One navigation world as a `gymnasium.Env` (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, env: NavEnv, actions: str = "continuous", render_mode: str | None = None):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode={render_mode!r}; allowed: None, 'rgb_array'")
        self.nav, self.actions, self.render_mode = env, actions, render_mode
        self.observation_space = observation_space(env)
        self.action_space = _action_space(env, actions)
        self.metadata = {**self.metadata, "render_fps": 1.0 / env.config.control_dt}
        self._reset = jax.jit(env.reset)
        self._step = _stepper(env.step, env, actions)
        self._state = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._state = self._reset(_seed_key(seed, self.np_random))
        obs, _, _, _, info = _host_step(self._state)
        return obs, info

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(np.asarray(action, self.action_space.dtype)):
            raise ValueError(f"action {action!r} is outside the action space {self.action_space}")
        self._state = self._step(self._state, action)
        obs, reward, done, truncated, info = _host_step(self._state)
        return obs, reward, done and not truncated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        from navjax.evaluate.animate import render_rgb

        nav, cfg = self._state.pipeline_state, self.nav.config
        xy = np.asarray(self.nav.footprint(nav))
        rays = cfg.lidar.num_rays
        return render_rgb(cfg, xy=xy, heading=float(self.nav.dynamics.pose(nav.robot)[2]),
                          ranges=np.asarray(self._state.obs[:rays]) * cfg.lidar.range_max,
                          obstacle_pos=np.asarray(nav.obstacles.pos), obstacle_yaw=np.asarray(nav.obstacles.yaw),
                          goal=np.asarray(nav.goal), outcome=int(self._state.info["outcome"]),
                          title=f"t={int(nav.steps) * cfg.control_dt:.1f} s")


class NavVectorEnv(VectorEnv):
    """`num_envs` worlds stepped as one jitted batch, as a `gymnasium.vector.VectorEnv` that
    auto-resets in the same step (see the module docstring)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, env: NavEnv, num_envs: int, actions: str = "continuous"):
        self.vec = VecEnv(env, num_envs)
        self.nav, self.num_envs, self.actions = env, num_envs, actions
        self.single_observation_space = observation_space(env)
        self.single_action_space = _action_space(env, actions)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self._reset = jax.jit(self.vec.reset)
        self._step = _stepper(self.vec.step, env, actions)
        self._state = None
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        if isinstance(seed, (list, tuple)):  # Gymnasium allows one seed per world; one key seeds them all
            seed = seed[0]
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            self.action_space.seed(seed)
        self._state = self._reset(_seed_key(seed, self._rng))
        return np.asarray(self._state.obs), {}

    def step(self, actions):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions, self.action_space.dtype)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions of shape {actions.shape}; this env takes {self.action_space.shape}")
        self._state = self._step(self._state, actions)
        s = jax.device_get(self._state)
        done = s.done > 0
        truncated = done & (s.info["truncation"] > 0)
        episode = s.info["episode"]
        outcome = episode["outcome"]
        info = {
            "final_obs": s.info["last_obs"], "_final_obs": done,
            "final_info": {"outcome": np.array([OUTCOME_NAMES[int(o)] for o in outcome], dtype=object),
                           "is_success": outcome == Outcome.SUCCESS, "_outcome": done, "_is_success": done},
            "_final_info": done,
            "episode": {"r": episode["return"], "l": episode["length"].astype(np.int64), "success": episode["success"]},
            "_episode": done,
        }
        return s.obs, s.reward.astype(np.float32), done & ~truncated, truncated, info

    def close_extras(self, **kwargs):
        self._state = None


def make(scenario: str = DEFAULT_SCENARIO, *, actions: str = "continuous", render_mode: str | None = None,
         **overrides) -> NavGymEnv:
    """One world of `scenario` (with `navjax.configure` overrides) as a `gymnasium.Env`."""
    return NavGymEnv(make_env(scenario, **overrides), actions, render_mode)


def make_vec(scenario: str = DEFAULT_SCENARIO, num_envs: int = 16, *, actions: str = "continuous",
             **overrides) -> NavVectorEnv:
    """`num_envs` auto-resetting worlds of `scenario` as a `gymnasium.vector.VectorEnv`."""
    return NavVectorEnv(make_env(scenario, **overrides), num_envs, actions)
