"""DQN (Mnih et al., 2015) with double-DQN targets (van Hasselt et al., 2016), on the off-policy
loop every learner shares (`navjax.agents.offpolicy`).

    a* = argmax_a Q(s', a)                      (the online network picks ...)
    target = r + gamma * discount * Q'(s', a*)  (... the target network scores: double DQN)
    loss = mean_i w_i * huber(Q(s_i, a_i) - target_i)

The env keeps continuous actions; a discrete learner acts on a table of them, one row per
discrete action (`env.discrete_actions`: for navjax's envs turtlebot3_drlnav's five (v, omega)
pairs, for `navjax.grid` the moves). Exploration is epsilon-greedy, epsilon falling linearly from
`epsilon_start` to `epsilon_final` over the first `exploration_fraction` of the updates. The
target network follows the online one by Polyak averaging every `target_update_every` updates
(tau = 1 with a large period is the classic periodic copy). Options: n-step returns, a dueling
head and prioritized replay (`OffPolicyConfig`). The file reads: config, state, target, acting, loss, update, training state.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from navjax.agents import offpolicy
from navjax.agents.base import Agent, optimiser_field, static_field
from navjax.agents.losses import polyak, regression
from navjax.agents.offpolicy import OffPolicyConfig
from navjax.agents.policy import NetworkSpec, PolicyBundle, build_module
from navjax.agents.replay import Transition


@dataclasses.dataclass(frozen=True)
class DQNConfig(OffPolicyConfig):
    """DQN with defaults tuned for `python train/dqn.py --num-envs 512` on `arena`."""

    num_envs: int = 512
    total_steps: int = 512 * 8_000
    warmup_steps: int = 10_240
    chunk_iterations: int = 500
    critic_hidden: tuple[int, ...] = (256, 256)
    """Q-network hidden layers."""
    critic_lr: float = 1e-3
    critic_loss: str = "huber"
    normalize_obs: bool = True
    n_step: int = 5
    double: bool = True
    """Double-DQN targets (online argmax, target value); False: max of the target network."""
    dueling: bool = False
    """Dueling head: Q = V + A - mean A."""
    target_update_every: int = 1
    """Updates between target-network updates (each moves it by `tau`; tau = 1 copies)."""
    epsilon_start: float = 1.0
    epsilon_final: float = 0.05
    exploration_fraction: float = 0.25
    """Fraction of the run's updates over which epsilon falls to `epsilon_final`."""
    cells: int = 0
    """> 0: the observation is a cell index below this (`navjax.grid`'s `cell` state) and the first
    hidden layer is an embedding of it (the same as a Dense layer on its one-hot code)."""
    initial_q: float = 0.0
    """With `cells` and no hidden layers (a Q-table): the value every entry starts at. 0 is
    optimistic under -1 per step; -1 / (1 - gamma), the value of never arriving, is pessimistic,
    so a pair the replay never held cannot look like a way to the goal."""


@struct.dataclass
class DQNState:
    q: Any
    target_q: Any
    opt: Any = optimiser_field()
    updates: jax.Array = optimiser_field()
    config: DQNConfig = static_field()
    network: NetworkSpec = static_field()
    """The Q-network's spec; its option `actions` is the table of env actions."""


def td_target(q_next_online: jax.Array, q_next_target: jax.Array, reward: jax.Array, discount: jax.Array,
              gamma: float, double: bool = True) -> jax.Array:
    """r + gamma * discount * Q'(s', a*), a* = argmax Q(s', .) (double) or argmax Q'(s', .)."""
    picker = q_next_online if double else q_next_target
    best = jnp.argmax(picker, axis=-1)
    value = jnp.take_along_axis(q_next_target, best[..., None], axis=-1)[..., 0]
    return reward + gamma * discount * value


def epsilon(config: DQNConfig, updates: jax.Array) -> jax.Array:
    decay = max(1, int(config.exploration_fraction * config.total_updates))
    progress = jnp.minimum(updates / decay, 1.0)
    return config.epsilon_start + (config.epsilon_final - config.epsilon_start) * progress


def action_table(actions: Any, action_size: int) -> tuple[tuple[float, ...], ...]:
    """(K, A) env actions as the tuple a network spec holds; a ValueError unless K >= 2 rows of `action_size`."""
    actions = np.asarray(actions, np.float32)
    if actions.ndim != 2 or actions.shape[1] != action_size or len(actions) < 2:
        raise ValueError(f"discrete actions of shape {actions.shape}; need (K >= 2, {action_size}) env actions")
    return tuple(tuple(float(x) for x in row) for row in actions)


def q_spec(config: DQNConfig, obs_size: int, action_size: int, actions: Any, observation=None) -> NetworkSpec:
    """`observation`: the env's `ObservationLayout`, where `encoder="cnn"` finds its image."""
    return NetworkSpec(kind="discrete_q_mlp", hidden=tuple(config.critic_hidden), observation_size=obs_size,
                       action_size=action_size, normalize_obs=config.normalize_obs,
                       options=tuple(sorted({"actions": action_table(actions, action_size), "dueling": config.dueling,
                                             **({"cells": config.cells} if config.cells else {}),
                                             **({"initial_q": config.initial_q} if config.initial_q else {}),
                                             **dict(offpolicy.network_options(config, observation))}.items())))


def optimizer(config: DQNConfig) -> optax.GradientTransformation:
    return config.make_optimizer(config.critic_lr, config.total_updates)


def init(key: jax.Array, config: DQNConfig, obs_size: int, action_size: int, actions: Any,
         observation=None) -> DQNState:
    """A fresh Q-network (target equal to it) on the (K, A) table `actions`, its optimiser state."""
    network = q_spec(config, obs_size, action_size, actions, observation)
    params = build_module(network).init(key, jnp.zeros((1, obs_size)))
    return DQNState(q=params, target_q=params, opt=optimizer(config).init(params), updates=jnp.zeros((), jnp.int32),
                    config=config, network=network)


def act(state: DQNState, obs: jax.Array, key: jax.Array, noise_state: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Epsilon-greedy action indices (DQN keeps no exploration noise state)."""
    explore_key, random_key = jax.random.split(key)
    greedy = jnp.argmax(build_module(state.network).apply(state.q, obs), axis=-1)
    random = jax.random.randint(random_key, greedy.shape, 0, len(state.network.option("actions")))
    explore = jax.random.uniform(explore_key, greedy.shape) < epsilon(state.config, state.updates)
    return jnp.where(explore, random, greedy), noise_state


def loss(params: Any, state: DQNState, batch: Transition, weights: jax.Array | None = None):
    """(L(Q(s, a), target), (mean Q, TD errors)), target by `td_target` (no gradient through it)."""
    config = state.config
    q_net = build_module(state.network)
    next_online = q_net.apply(params, batch.next_obs)
    next_target = q_net.apply(state.target_q, batch.next_obs)
    target = jax.lax.stop_gradient(td_target(next_online, next_target, batch.reward, batch.discount,
                                             config.gamma, config.double))
    q = jnp.take_along_axis(q_net.apply(params, batch.obs), batch.action[:, None], axis=-1)[:, 0]
    return regression(q, target, config.critic_loss, weights), (jnp.mean(q), target - q)


def gradient(state: DQNState, batch: Transition, weights: jax.Array | None = None):
    """((loss, (mean Q, TD errors)), its gradient in the Q-network's params): what `update` steps on."""
    return jax.value_and_grad(loss, has_aux=True)(state.q, state, batch, weights)


def update(state: DQNState, batch: Transition, key: jax.Array, weights: jax.Array | None = None
           ) -> tuple[DQNState, dict, jax.Array]:
    """One gradient step, then the target's Polyak step every `target_update_every` updates."""
    config = state.config
    (value, (q_mean, td_error)), grads = gradient(state, batch, weights)
    updates, opt = optimizer(config).update(grads, state.opt, state.q)
    params = optax.apply_updates(state.q, updates)
    do_target = (state.updates + 1) % config.target_update_every == 0
    target_q = jax.tree.map(lambda new, old: jnp.where(do_target, new, old),
                            polyak(state.target_q, params, config.tau), state.target_q)
    state = state.replace(q=params, target_q=target_q, opt=opt, updates=state.updates + 1)
    return state, {"q_loss": value, "q": q_mean, "epsilon": epsilon(config, state.updates)}, td_error


def discrete_actions_of(env: Any) -> np.ndarray:
    """The (K, action_size) table of env actions an env (or the env inside a batched one) offers."""
    for candidate in (env, getattr(env, "env", None)):
        table = getattr(candidate, "discrete_actions", None)
        if table is not None:
            return np.asarray(table, np.float32)
    raise ValueError(f"{type(env).__name__} has no `discrete_actions` table; DQN needs an env that lists "
                     f"its discrete actions as rows of env actions")


# ----------------------------------------------------------------------------------- training state


def start(env, config: DQNConfig, key: jax.Array) -> offpolicy.TrainState:
    """The training state on the batched `env`: fresh worlds, an empty replay, a fresh Q-network."""
    with jax.ensure_compile_time_eval():  # the env's table is a constant (it may be computed with jnp)
        table = action_table(discrete_actions_of(env), env.action_size)
    return offpolicy.init(key, env, config, functools.partial(init, actions=table), actions=table)


def train_chunk(state: offpolicy.TrainState) -> tuple[offpolicy.TrainState, dict]:
    """`chunk_iterations` iterations of the off-policy loop with DQN's `act` and `update`."""
    return offpolicy.train_chunk(state, act, update)


def policy(state: offpolicy.TrainState) -> PolicyBundle:
    """The greedy policy: the env action of the largest Q-value."""
    return offpolicy.bundle(state, state.learner.q)


def with_policy(state: offpolicy.TrainState, bundle: PolicyBundle) -> offpolicy.TrainState:
    """The bundle's Q-network as the online and the target network, and its normaliser."""
    return state.replace(learner=state.learner.replace(q=bundle.params, target_q=bundle.params), normalizer=bundle.normalizer)


def make_agent(env, config: DQNConfig = DQNConfig(), name: str = "dqn") -> Agent:
    """DQN on any brax-API env with a `discrete_actions` table, as an `Agent` for `navjax.training.train`."""
    if not 0.0 <= config.epsilon_final <= config.epsilon_start <= 1.0:
        raise ValueError(f"epsilon-start={config.epsilon_start}, epsilon-final={config.epsilon_final}; "
                         f"need 0 <= final <= start <= 1")
    if config.target_update_every < 1:
        raise ValueError(f"target-update-every={config.target_update_every}; must be >= 1")
    action_table(discrete_actions_of(env), env.action_size)
    optimizer(config)  # an unknown optimizer fails here, in one line, not inside the first trace
    return offpolicy.make_agent(name, env, config, start, train_chunk, policy, with_policy)
