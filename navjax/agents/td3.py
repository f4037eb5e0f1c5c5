"""TD3 (Fujimoto et al., 2018): twin critics, clipped double-Q targets, target-policy smoothing,
delayed actor and target updates. DDPG (`navjax.agents.ddpg`) is the same update with one critic,
no smoothing and no delay, which is why both live on `make_learner` here.

    target = r + gamma * discount * min_i Q'_i(s', clip(pi'(s') + clip(eps, -c, c), -1, 1))
    critic loss = sum_i L(Q_i(s, a), target);  actor loss = -mean Q_1(s, pi(s))

Every `policy_delay`-th critic update also updates the actor and then moves both targets toward
the networks just updated: pi' <- (1 - tau) pi' + tau pi_new, Q' <- (1 - tau) Q' + tau Q_new
(Fujimoto et al.'s order). The file reads: config, networks, losses, update, agent.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from navjax.agents import exploration as noise
from navjax.agents import offpolicy
from navjax.agents.base import Agent
from navjax.agents.losses import polyak, regression
from navjax.agents.networks import QEnsemble
from navjax.agents.offpolicy import ActorCriticConfig, Learner
from navjax.agents.policy import NetworkSpec, build_module, encoder_of
from navjax.agents.replay import Transition


@dataclasses.dataclass(frozen=True)
class TD3Config(ActorCriticConfig):
    """TD3 with defaults tuned for the main job (`python train/td3.py --num-envs 512`): 16 000
    iterations of (step 512 worlds, one update at batch 256), a small actor and a wider critic,
    normalised observations, 5-step returns, learning rate 1e-3 and Gaussian exploration 0.2."""

    num_envs: int = 512
    total_steps: int = 512 * 16_000
    warmup_steps: int = 10_240
    chunk_iterations: int = 1000
    actor_hidden: tuple[int, ...] = (128, 128)
    critic_hidden: tuple[int, ...] = (256, 256)
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    normalize_obs: bool = True
    n_step: int = 5
    """5-step returns: on the main job 95 % validation success came 2x sooner than with 1-step
    returns (20.5 and 23.7 s against 47-51 s, two seeds each) and stayed higher (0.99 against 0.95)."""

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
class ActorCriticState:
    actor: Any
    critic: Any
    target_actor: Any
    target_critic: Any
    actor_opt: Any
    critic_opt: Any
    updates: jax.Array


def smoothed_target_action(target_action: jax.Array, key: jax.Array, config: TD3Config) -> jax.Array:
    """clip(pi'(s') + clip(eps, -c, c), -1, 1), eps ~ N(0, target_noise^2): target-policy smoothing."""
    noise_sample = config.target_noise * jax.random.normal(key, target_action.shape)
    smoothing = jnp.clip(noise_sample, -config.target_noise_clip, config.target_noise_clip)
    return jnp.clip(target_action + smoothing, -1.0, 1.0)


def make_learner(config: TD3Config, obs_size: int, action_size: int, observation=None) -> Learner:
    """`observation`: the env's `ObservationLayout`, where `encoder="cnn"` finds its image."""
    network = NetworkSpec(kind="deterministic_tanh_mlp", hidden=tuple(config.actor_hidden),
                          observation_size=obs_size, action_size=action_size, normalize_obs=config.normalize_obs,
                          options=offpolicy.network_options(config, observation))
    actor = build_module(network)
    critic = QEnsemble(hidden=config.critic_hidden, num_critics=config.num_critics,
                       layer_norm=config.critic_layer_norm, encoder=encoder_of(network))
    updates = config.total_updates
    actor_tx = config.make_optimizer(config.actor_lr, updates // config.policy_delay)
    critic_tx = config.make_optimizer(config.critic_lr, updates)
    explore = noise.make(config.exploration, action_size, config.exploration_noise, config.ou_theta,
                         config.ou_sigma)

    def init(key):
        actor_key, critic_key = jax.random.split(key)
        obs, act = jnp.zeros((1, obs_size)), jnp.zeros((1, action_size))
        actor_params = actor.init(actor_key, obs)
        critic_params = critic.init(critic_key, obs, act)
        return ActorCriticState(actor=actor_params, critic=critic_params, target_actor=actor_params,
                                target_critic=critic_params, actor_opt=actor_tx.init(actor_params),
                                critic_opt=critic_tx.init(critic_params), updates=jnp.zeros((), jnp.int32))

    def act(state, obs, key, exploration_state):
        progress = jnp.minimum(state.updates / config.exploration_decay_updates, 1.0)
        scale = 1.0 + (config.exploration_final - 1.0) * progress
        return explore.perturb(actor.apply(state.actor, obs), key, exploration_state, scale)

    def critic_loss(critic_params, state, batch: Transition, key, weights):
        next_action = smoothed_target_action(actor.apply(state.target_actor, batch.next_obs), key, config)
        next_q = jnp.min(critic.apply(state.target_critic, batch.next_obs, next_action), axis=0)
        target = jax.lax.stop_gradient(batch.reward + config.gamma * batch.discount * next_q)
        q = critic.apply(critic_params, batch.obs, batch.action)
        loss = sum(regression(q[i], target, config.critic_loss, weights) for i in range(config.num_critics))
        return loss, (jnp.mean(q[0]), target - q[0])

    def actor_loss(actor_params, critic_params, obs):
        return -jnp.mean(critic.apply(critic_params, obs, actor.apply(actor_params, obs))[0])

    def update(state: ActorCriticState, batch: Transition, key, weights=None):
        (c_loss, (q_mean, td_error)), grads = jax.value_and_grad(critic_loss, has_aux=True)(
            state.critic, state, batch, key, weights)
        updates, critic_opt = critic_tx.update(grads, state.critic_opt, state.critic)
        state = state.replace(critic=optax.apply_updates(state.critic, updates), critic_opt=critic_opt)

        def actor_and_targets(s):
            a_loss, grads = jax.value_and_grad(actor_loss)(s.actor, s.critic, batch.obs)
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

    return Learner(init=init, act=act, update=update, init_exploration=explore.init,
                   reset_exploration=explore.reset, network=network, policy_params=lambda s: s.actor)


def make_agent(env, config: TD3Config = TD3Config(), name: str = "td3") -> Agent:
    """TD3 on any brax-API env, as an `Agent` for `navjax.training.train`."""
    return offpolicy.make_agent(name, env, config, make_learner)


def train(env, config: TD3Config = TD3Config(), **options) -> dict:
    """Train TD3 on `env` and return the held-out evaluation; `options` are `navjax.training.train`'s."""
    from navjax.training import train as run

    return run(make_agent(env, config), **options)
