"""N worlds in one batched env with auto-reset that keeps the true last observation.

`VecEnv.step` steps every world; a world whose episode ended is reset at once, from its own key,
to a freshly drawn layout. Before the reset its final observation goes to `info['last_obs']` and
its episode statistics to `info['episode']`, so a learner can bootstrap a time-out from the
real last state (`info['truncation']` is 1 there) instead of from the next episode's first one.

A world whose state went non-finite (NaN or inf in its observation, reward or physics state) is
reset the same way and flagged in `info['nan_reset']`: its step reports the previous observation
as `last_obs`, reward 0 and a time-out, and it counts as no episode. Learners drop flagged steps
(`navjax.agents.base.finite_rows`), so a diverged world never reaches a replay buffer or a gradient.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State

from navjax.env import NavEnv, Outcome


def finite_world(obs: jax.Array, reward: jax.Array, physics) -> jax.Array:
    """True where one world's observation, reward and physics state (any pytree) are all finite."""
    leaves = [x for x in jax.tree.leaves((obs, reward, physics)) if jnp.issubdtype(x.dtype, jnp.inexact)]
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves]))


def _quarantine(state: State, previous_obs: jax.Array, bad: jax.Array) -> State:
    """A diverged world's step as a finite time-out: reward 0, done, the previous observation."""
    info = dict(state.info)
    info["truncation"] = jnp.where(bad, 1.0, info["truncation"])
    info["nan_reset"] = bad.astype(jnp.float32)
    obs = jnp.where(bad[:, None], previous_obs, state.obs)
    return state.replace(obs=obs, reward=jnp.where(bad, 0.0, state.reward), done=jnp.where(bad, 1.0, state.done),
                         info=info)


def _select(done: jax.Array, fresh, old):
    def pick(a, b):
        return jnp.where(done.reshape(done.shape + (1,) * (a.ndim - done.ndim)), a, b)

    return jax.tree.map(pick, fresh, old)


class VecEnv(Env):
    """`num_envs` independent copies of a `NavEnv`, batched with vmap, auto-resetting.

    Drawing a fresh world costs several times a step, and only a few worlds finish per step, so
    finished worlds are gathered into a fixed-size batch of `reset_slots` (static shapes), reset
    and scattered back; a step in which more worlds finish runs further rounds until every
    finished world is reset.
    """

    def __init__(self, env: NavEnv, num_envs: int, reset_slots: int | None = None):
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r}; must be a positive integer")
        self.env = env
        self.num_envs = num_envs
        self.reset_slots = min(num_envs, reset_slots or max(8, num_envs // 16))
        self._reset = jax.vmap(env.reset)
        self._step = jax.vmap(env.step)

    # Equal batches of equal envs are one env: a learner's state holds its env as static jit data.
    def __eq__(self, other):
        return type(other) is type(self) and (other.env, other.num_envs, other.reset_slots) == (
            self.env, self.num_envs, self.reset_slots)

    def __hash__(self):
        return hash((type(self), self.env, self.num_envs, self.reset_slots))

    @property
    def observation_size(self) -> int:
        return self.env.observation_size

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def backend(self) -> str:
        return self.env.backend

    @property
    def config(self):
        return self.env.config

    def reset(self, rng: jax.Array) -> State:
        state = self._reset(jax.random.split(rng, self.num_envs))
        state.info["last_obs"] = state.obs
        state.info["episode"] = _episode_stats(state, self.env)
        state.info["nan_reset"] = jnp.zeros(self.num_envs)
        return state

    def step(self, state: State, action: jax.Array) -> State:
        previous_obs = state.obs
        state = self._step(state, action)
        bad = ~jax.vmap(finite_world)(state.obs, state.reward, state.pipeline_state.robot)
        state = _quarantine(state, previous_obs, bad)
        done = state.done > 0
        nav = state.pipeline_state
        episode = {k: jnp.where(bad, jnp.zeros_like(v), v) for k, v in _episode_stats(state, self.env).items()}
        reset_keys, world_keys = jax.vmap(lambda k: tuple(jax.random.split(k)))(nav.key)
        state = state.replace(pipeline_state=nav.replace(key=world_keys))
        carried = (state.pipeline_state, state.obs)

        def reset_round(loop):
            # Reset up to `reset_slots` of the finished worlds not yet reset; one compiled reset.
            pending, worlds = loop
            (index,) = jnp.nonzero(pending, size=self.reset_slots, fill_value=self.num_envs)
            fresh = self._reset(reset_keys[jnp.minimum(index, self.num_envs - 1)])
            worlds = jax.tree.map(lambda old, f: old.at[index].set(f, mode="drop"),
                                  worlds, (fresh.pipeline_state, fresh.obs))
            return pending.at[index].set(False, mode="drop"), worlds

        _, (nav, obs) = jax.lax.while_loop(lambda loop: jnp.any(loop[0]), reset_round, (done, carried))
        new = state.replace(pipeline_state=nav, obs=obs)
        new.info.update(last_obs=state.obs, episode=episode)
        return new


def _episode_stats(state: State, env: NavEnv) -> dict[str, jax.Array]:
    """Per-world statistics of the episode that ended this step (valid where `done`)."""
    nav = state.pipeline_state
    outcome = state.info["outcome"]
    return {
        "done": state.done,
        "outcome": outcome,
        "success": (outcome == Outcome.SUCCESS).astype(jnp.float32),
        "return": nav.episode_return,
        "length": nav.steps.astype(jnp.float32),
        "path_length": nav.path_length,
        "min_clearance": nav.min_clearance,
        "travel_time": nav.steps.astype(jnp.float32) * env.config.control_dt,
        "initial_goal_distance": nav.initial_goal_distance,
    }


def make_vec_env(name: str = "arena", num_envs: int = 1024, **overrides) -> VecEnv:
    """`num_envs` auto-resetting worlds of scenario `name`: `reset(key)`, `step(state, actions)`."""
    from navjax.env import make_env

    return VecEnv(make_env(name, **overrides), num_envs)


class BraxVecEnv(Env):
    """Any single-world brax `Env`, batched and auto-reset the way `VecEnv` does it.

    Each world keeps its own key in `info['world_key']` and is reset from it when done, so
    episodes start from fresh `reset` draws; `info['last_obs']` holds the true final observation.

    `info['truncation']` marks time-outs, brax's `EpisodeWrapper` convention: 1 where the episode
    hit `episode_length` steps and the env did not end it by itself on that step (a real
    termination on the last allowed step stays a termination, `truncation` 0), or where the env
    itself set `info['truncation']` on a done step. As brax's `AutoResetWrapper` does, the env
    sees `done` and `info['truncation']` as 0 at every step, so the flags reported for one step
    never carry into the next (an env that only ever sets `done` to 1 when it terminates, or
    never, as brax's `fast`, is done exactly when it says so or the limit is hit).

    `info['episode']['success']` is the wrapped env's own success flag at the episode's final
    step: `info['success']` if its states have one, else `metrics['success']`, else 0 (brax's
    `State` has no standard success field; an env without one reports no successes).
    """

    def __init__(self, env: Env, num_envs: int, episode_length: int = 1000):
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r}; must be a positive integer")
        self.env, self.num_envs, self.episode_length = env, num_envs, episode_length

    def __eq__(self, other):
        return type(other) is type(self) and (other.env, other.num_envs, other.episode_length) == (
            self.env, self.num_envs, self.episode_length)

    def __hash__(self):
        return hash((type(self), self.env, self.num_envs, self.episode_length))

    observation_size = property(lambda self: self.env.observation_size)
    action_size = property(lambda self: self.env.action_size)
    backend = property(lambda self: self.env.backend)

    def _reset_one(self, key):
        key, sub = jax.random.split(key)
        state = self.env.reset(sub)
        zero = jnp.zeros(())
        state.info.update(world_key=key, steps=zero, episode_return=zero,
                          truncation=jnp.asarray(state.info.get("truncation", zero), jnp.float32))
        return state

    def reset(self, rng: jax.Array) -> State:
        state = jax.vmap(self._reset_one)(jax.random.split(rng, self.num_envs))
        zero = jnp.zeros(self.num_envs)
        state.info.update(last_obs=state.obs, episode={"done": zero, "success": zero, "return": zero, "length": zero},
                          nan_reset=zero)
        return state

    def step(self, state: State, action: jax.Array) -> State:
        def one(s, a):
            info = s.info
            env_info = {k: v for k, v in info.items()
                        if k not in ("world_key", "steps", "episode_return", "last_obs", "episode", "nan_reset")}
            env_info["truncation"] = jnp.zeros_like(info["truncation"])  # only the env's own flag comes back
            previous_obs = s.obs
            s = self.env.step(s.replace(info=env_info, done=jnp.zeros_like(s.done)), a)
            bad = ~finite_world(s.obs, s.reward, s.pipeline_state)  # reset as a time-out, as VecEnv does
            s = s.replace(obs=jnp.where(bad, previous_obs, s.obs), reward=jnp.where(bad, 0.0, s.reward))
            steps, ret = info["steps"] + 1, info["episode_return"] + s.reward
            zero = jnp.zeros(())
            terminated = (s.done > 0).astype(jnp.float32) * (1.0 - bad)
            env_truncation = (s.info.get("truncation", zero) > 0) * terminated
            limit = jnp.maximum((steps >= self.episode_length).astype(jnp.float32), bad.astype(jnp.float32))
            done = jnp.maximum(terminated, limit)
            truncation = jnp.maximum(env_truncation, limit * (1.0 - terminated))
            s.info.update(world_key=info["world_key"], steps=steps, episode_return=ret, truncation=truncation)
            success = s.info.get("success", s.metrics.get("success", zero))
            episode = {"done": done * (1.0 - bad), "success": jnp.asarray(success, jnp.float32) * (1.0 - bad),
                       "return": jnp.where(bad, 0.0, ret), "length": steps}
            fresh = self._reset_one(info["world_key"])
            out = _select(done > 0, fresh, s.replace(done=done))
            out.info.update(last_obs=s.obs, episode=episode, truncation=truncation, nan_reset=bad.astype(jnp.float32))
            return out.replace(done=done, reward=s.reward)

        return jax.vmap(one)(state, action)


def as_vec_env(env: Env, num_envs: int) -> Env:
    """A batched, auto-resetting env of `num_envs` worlds from a NavEnv, a VecEnv or any brax Env."""
    if isinstance(env, VecEnv) or isinstance(env, BraxVecEnv):
        if env.num_envs != num_envs:
            raise ValueError(f"env has {env.num_envs} worlds but num_envs={num_envs}")
        return env
    if isinstance(env, NavEnv):
        return VecEnv(env, num_envs)
    return BraxVecEnv(env, num_envs)
