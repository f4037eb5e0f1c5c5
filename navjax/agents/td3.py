"""TD3 (Fujimoto et al., 2018): twin critics, clipped double-Q targets, target-policy smoothing,
delayed actor and target updates. DDPG (`navjax.agents.ddpg`) is the same update with one critic,
no smoothing and no delay, which is why both live on these functions.

    target = r + gamma * discount * min_i Q'_i(s', clip(pi'(s') + clip(eps, -c, c), -1, 1))
    critic loss = sum_i L(Q_i(s, a), target);  actor loss = -mean Q_1(s, pi(s))

Every `policy_delay`-th critic update also updates the actor and then moves both targets toward
the networks just updated: pi' <- (1 - tau) pi' + tau pi_new, Q' <- (1 - tau) Q' + tau Q_new
(Fujimoto et al.'s order). The file reads: config, state, networks, acting, losses, update, and
the training state (the off-policy loop of `navjax.agents.offpolicy`, which collects, replays and
forms the n-step returns, called with `act` and `update`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from navjax.agents import exploration, offpolicy
from navjax.agents.base import Agent, optimiser_field, static_field
from navjax.agents.losses import polyak, regression
from navjax.agents.offpolicy import ActorCriticConfig
from navjax.agents.policy import NetworkSpec, PolicyBundle
from navjax.agents.replay import Transition


@dataclasses.dataclass(frozen=True)
class TD3Config(ActorCriticConfig):
    """TD3 with defaults tuned for the main job (`python train/td3.py --num-envs 512`): 8 000
    iterations of (step 512 worlds, one update at batch 256), a small actor and a wider critic,
    normalised observations, 5-step returns, learning rate 1e-3 and Gaussian exploration 0.2."""

    num_envs: int = 512
    total_steps: int = 512 * 8_000
    """4.1 M env steps: the main job's validation success is above 97 % from 2 M on; 8.19 M (the
    default until 2026-12-24, which the paper rows in `results/` ran with) added no held-out success."""
    warmup_steps: int = 10_240
    chunk_iterations: int = 1000
    actor_hidden: tuple[int, ...] = (128, 128)
    critic_hidden: tuple[int, ...] = (256, 256)
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    normalize_obs: bool = True
    n_step: int = 5
    """5-step returns: chosen on the main job, where they reached 95 % validation success sooner
    than 1-, 3- or 8-step returns (docs/results.md, "Against Stable-Baselines3")."""

    policy_delay: int = 2
    """Critic updates per actor and target update."""
    target_noise: float = 0.2
    """Std of the smoothing noise added to the target action."""
    target_noise_clip: float = 0.5
    exploration: str = "gaussian"
    """`gaussian` or `ou` (Ornstein-Uhlenbeck)."""
    exploration_noise: float = 0.2
    """Gaussian std (action units); for `ou`, see ou_theta / ou_sigma."""
    exploration_final: float = 1.0
    """Noise scale reached, linearly, after `exploration_decay_updates` updates (1.0: constant noise)."""
    exploration_decay_updates: int = 1
    """Gradient updates over which the noise scale falls from 1 to `exploration_final`."""
    ou_theta: float = 0.15
    ou_sigma: float = 0.2
    num_critics: int = 2


@struct.dataclass
class TD3State:
    actor: Any
    critic: Any
    target_actor: Any
    target_critic: Any
    actor_opt: Any = optimiser_field()
    critic_opt: Any = optimiser_field()
    updates: jax.Array = optimiser_field()
    config: TD3Config = static_field()
    network: NetworkSpec = static_field()
    """The actor's spec (a registered kind, `navjax.agents.policy`); its options carry the encoder,
    which the critics share."""


# ------------------------------------------------------------------------------------------ networks


def actor_spec(config: TD3Config, obs_size: int, action_size: int, observation=None) -> NetworkSpec:
    return offpolicy.actor_spec("deterministic_tanh_mlp", config, obs_size, action_size, observation)


networks = offpolicy.actor_and_critics
"""(actor, critics) of a config and its actor spec."""


def optimizers(config: TD3Config) -> tuple[optax.GradientTransformation, optax.GradientTransformation]:
    """(actor, critic) optimisers: the actor steps once per `policy_delay` critic steps."""
    updates = config.total_updates
    return (config.make_optimizer(config.actor_lr, updates // config.policy_delay),
            config.make_optimizer(config.critic_lr, updates))


def init(key: jax.Array, config: TD3Config, obs_size: int, action_size: int, observation=None) -> TD3State:
    """Fresh networks (targets equal to them), optimiser states and update count."""
    network = actor_spec(config, obs_size, action_size, observation)
    actor, critic = networks(config, network)
    actor_tx, critic_tx = optimizers(config)
    actor_key, critic_key = jax.random.split(key)
    obs, act = jnp.zeros((1, obs_size)), jnp.zeros((1, action_size))
    actor_params = actor.init(actor_key, obs)
    critic_params = critic.init(critic_key, obs, act)
    return TD3State(actor=actor_params, critic=critic_params, target_actor=actor_params,
                    target_critic=critic_params, actor_opt=actor_tx.init(actor_params),
                    critic_opt=critic_tx.init(critic_params), updates=jnp.zeros((), jnp.int32), config=config,
                    network=network)


# ------------------------------------------------------------------------------------------- acting


def act(state: TD3State, obs: jax.Array, key: jax.Array, noise_state: jax.Array) -> tuple[jax.Array, jax.Array]:
    """pi(obs) plus exploration noise, its scale annealed over `exploration_decay_updates` updates."""
    config = state.config
    actor, _ = networks(state.config, state.network)
    progress = jnp.minimum(state.updates / config.exploration_decay_updates, 1.0)
    scale = 1.0 + (config.exploration_final - 1.0) * progress
    return exploration.perturb(config.exploration, actor.apply(state.actor, obs), key, noise_state,
                               config.exploration_noise, config.ou_theta, config.ou_sigma, scale)


# ------------------------------------------------------------------------------------------- losses


def smoothed_target_action(target_action: jax.Array, key: jax.Array, config: TD3Config) -> jax.Array:
    """clip(pi'(s') + clip(eps, -c, c), -1, 1), eps ~ N(0, target_noise^2): target-policy smoothing."""
    noise_sample = config.target_noise * jax.random.normal(key, target_action.shape)
    smoothing = jnp.clip(noise_sample, -config.target_noise_clip, config.target_noise_clip)
    return jnp.clip(target_action + smoothing, -1.0, 1.0)


def critic_target(state: TD3State, batch: Transition, key: jax.Array) -> jax.Array:
    """r + gamma * discount * min_i Q'_i(s', smoothed pi'(s')) (no gradient flows through it)."""
    actor, critic = networks(state.config, state.network)
    next_action = smoothed_target_action(actor.apply(state.target_actor, batch.next_obs), key, state.config)
    next_q = jnp.min(critic.apply(state.target_critic, batch.next_obs, next_action), axis=0)
    return batch.reward + state.config.gamma * batch.discount * next_q


def critic_loss(critic_params: Any, state: TD3State, batch: Transition, key: jax.Array,
                weights: jax.Array | None = None) -> tuple[jax.Array, tuple[jax.Array, jax.Array]]:
    """(sum_i L(Q_i(s, a), target), (mean Q_1, TD errors of Q_1))."""
    config = state.config
    _, critic = networks(state.config, state.network)
    target = jax.lax.stop_gradient(critic_target(state, batch, key))
    q = critic.apply(critic_params, batch.obs, batch.action)
    loss = sum(regression(q[i], target, config.critic_loss, weights) for i in range(config.num_critics))
    return loss, (jnp.mean(q[0]), target - q[0])


def actor_loss(actor_params: Any, critic_params: Any, state: TD3State, obs: jax.Array) -> jax.Array:
    """-mean Q_1(s, pi(s))."""
    actor, critic = networks(state.config, state.network)
    return -jnp.mean(critic.apply(critic_params, obs, actor.apply(actor_params, obs))[0])


def critic_gradient(state: TD3State, batch: Transition, key: jax.Array, weights: jax.Array | None = None):
    """((critic loss, (mean Q_1, TD errors)), its gradient in the critics' params): what `update` steps on."""
    return jax.value_and_grad(critic_loss, has_aux=True)(state.critic, state, batch, key, weights)


def actor_gradient(state: TD3State, obs: jax.Array) -> tuple[jax.Array, Any]:
    """(actor loss, its gradient in the actor's params) against the state's critics."""
    return jax.value_and_grad(actor_loss)(state.actor, state.critic, state, obs)


# ------------------------------------------------------------------------------------------- update


def update(state: TD3State, batch: Transition, key: jax.Array, weights: jax.Array | None = None
           ) -> tuple[TD3State, dict, jax.Array]:
    """One critic step; every `policy_delay`-th also an actor step and both targets' Polyak step.
    -> (state, {critic_loss, actor_loss (NaN without an actor step), q}, TD errors for prioritized replay)."""
    config = state.config
    actor_tx, critic_tx = optimizers(config)
    (c_loss, (q_mean, td_error)), grads = critic_gradient(state, batch, key, weights)
    updates, critic_opt = critic_tx.update(grads, state.critic_opt, state.critic)
    state = state.replace(critic=optax.apply_updates(state.critic, updates), critic_opt=critic_opt)

    def actor_and_targets(s):
        a_loss, grads = actor_gradient(s, batch.obs)
        updates, actor_opt = actor_tx.update(grads, s.actor_opt, s.actor)
        new_actor = optax.apply_updates(s.actor, updates)
        s = s.replace(actor=new_actor, actor_opt=actor_opt,
                      target_actor=polyak(s.target_actor, new_actor, config.tau),
                      target_critic=polyak(s.target_critic, s.critic, config.tau))
        return s, a_loss

    # Steps without an actor update log no actor loss (NaN), so the logged mean is not diluted.
    state, a_loss = jax.lax.cond(state.updates % config.policy_delay == 0, actor_and_targets,
                                 lambda s: (s, jnp.full((), jnp.nan)), state)
    state = state.replace(updates=state.updates + 1)
    return state, {"critic_loss": c_loss, "actor_loss": a_loss, "q": q_mean}, td_error


# ----------------------------------------------------------------------------------- training state


def start(env, config: TD3Config, key: jax.Array) -> offpolicy.TrainState:
    """The training state on the batched `env`: fresh worlds, an empty replay, fresh networks."""
    return offpolicy.init(key, env, config, init, noise=config.exploration)


def train_chunk(state: offpolicy.TrainState) -> tuple[offpolicy.TrainState, dict]:
    """`chunk_iterations` iterations of the off-policy loop with TD3's `act` and `update`."""
    return offpolicy.train_chunk(state, act, update)


def policy(state: offpolicy.TrainState) -> PolicyBundle:
    """The deterministic policy pi(obs)."""
    return offpolicy.bundle(state, state.learner.actor)


def with_policy(state: offpolicy.TrainState, bundle: PolicyBundle) -> offpolicy.TrainState:
    """The bundle's actor as the actor and its target, and its normaliser."""
    learner = state.learner.replace(actor=bundle.params, target_actor=bundle.params)
    return state.replace(learner=learner, normalizer=bundle.normalizer)


def make_agent(env, config: TD3Config = TD3Config(), name: str = "td3") -> Agent:
    """TD3 on any brax-API env, as an `Agent` for `navjax.training.train`."""
    exploration.check(config.exploration)
    optimizers(config)  # an unknown optimizer fails here, in one line, not inside the first trace
    return offpolicy.make_agent(name, env, config, start, train_chunk, policy, with_policy)
