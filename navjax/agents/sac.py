"""SAC (Haarnoja et al., 2018; paper 003): twin critics, a tanh-squashed Gaussian policy and an
automatically tuned temperature, on the off-policy loop TD3 and DDPG use (`navjax.agents.offpolicy`).

    a' ~ pi(.|s'),  target = r + gamma * discount * (min_i Q'_i(s', a') - alpha * log pi(a'|s'))
    critic loss = sum_i L(Q_i(s, a), target)
    actor loss  = mean(alpha * log pi(a~|s) - min_i Q_i(s, a~)),  a~ ~ pi(.|s) reparameterised
    alpha loss  = -mean(log_alpha * (log pi(a~|s) + target_entropy)),  target_entropy = -|A|

`discount` is 0 only at a real termination, so time-outs bootstrap from the true last observation
(the loop stores `info['last_obs']`). The critic targets track the critics by Polyak averaging
(`tau`). The policy's log-std is bounded (`networks.TanhGaussianActor`) and the squashed
log-density uses the stable tanh Jacobian of `navjax.agents.distributions`. Inference runs the
deterministic action tanh(mean). The file reads: config, state, networks, acting, losses, update
and the training state (the off-policy loop, called with `act` and `update`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from navjax.agents import distributions as dist
from navjax.agents import offpolicy
from navjax.agents.base import Agent, optimiser_field, static_field
from navjax.agents.losses import polyak, regression
from navjax.agents.offpolicy import ActorCriticConfig
from navjax.agents.policy import NetworkSpec, PolicyBundle
from navjax.agents.replay import Transition


@dataclasses.dataclass(frozen=True)
class SACConfig(ActorCriticConfig):
    """SAC with the defaults that reach the README's held-out success on `arena`
    (`python train/sac.py`: about 5 minutes on a quiet 2-core CPU).

    Fewer worlds and larger batches than TD3's main job: with 512 worlds and batches of 256 each
    transition is replayed only ~0.5 times, and SAC's deterministic success on `arena` peaked near
    99 % and then drifted down to 88-93 % (corner cutting once collisions got rare in the data);
    256 worlds with batches of 512 (replay ratio 2) held 95-99.6 % from 2M steps on.
    """

    num_envs: int = 256
    total_steps: int = 256 * 24_000
    warmup_steps: int = 10_000
    batch_size: int = 512
    buffer_capacity: int = 1_048_576
    actor_hidden: tuple[int, ...] = (128, 128)
    critic_hidden: tuple[int, ...] = (256, 256)
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    lr_final_fraction: float = 0.1
    normalize_obs: bool = True
    chunk_iterations: int = 1000
    n_step: int = 5
    """5-step returns: 95 % validation success at 35 s instead of about 70 s, then 99.6-100 %."""
    alpha_lr: float = 1e-3
    """Learning rate of log(alpha)."""
    init_alpha: float = 0.1
    """Initial temperature."""
    autotune_alpha: bool = True
    """Tune alpha toward `target_entropy`; False keeps `init_alpha` fixed."""
    target_entropy: float | None = -4.0
    """Target entropy of the squashed policy (nats); None means the usual -|A| (-2 here). -4 keeps
    the policy a little sharper (and alpha smaller): chosen by tuning on `arena`."""
    num_critics: int = 2
    target_update_every: int = 1
    """Gradient steps between Polyak updates of the critic targets."""


@struct.dataclass
class SACState:
    actor: Any
    critic: Any
    target_critic: Any
    log_alpha: jax.Array
    actor_opt: Any = optimiser_field()
    critic_opt: Any = optimiser_field()
    alpha_opt: Any = optimiser_field()
    updates: jax.Array = optimiser_field()
    config: SACConfig = static_field()
    network: NetworkSpec = static_field()
    """The actor's spec; its options carry the encoder, which the critics share."""


# ------------------------------------------------------------------------------------------ networks


def actor_spec(config: SACConfig, obs_size: int, action_size: int, observation=None) -> NetworkSpec:
    return offpolicy.actor_spec("tanh_gaussian_mlp", config, obs_size, action_size, observation)


networks = offpolicy.actor_and_critics
"""(actor, critics) of a config and its actor spec."""


def optimizers(config: SACConfig) -> tuple[optax.GradientTransformation, ...]:
    """(actor, critic, temperature) optimisers."""
    updates = config.total_updates
    return (config.make_optimizer(config.actor_lr, updates), config.make_optimizer(config.critic_lr, updates),
            optax.adam(config.alpha_lr))


def target_entropy(state: SACState) -> float:
    config = state.config
    return -float(state.network.action_size) if config.target_entropy is None else float(config.target_entropy)


def init(key: jax.Array, config: SACConfig, obs_size: int, action_size: int, observation=None) -> SACState:
    """Fresh networks (critic targets equal to the critics), log(init_alpha), optimiser states."""
    network = actor_spec(config, obs_size, action_size, observation)
    actor, critic = networks(config, network)
    actor_tx, critic_tx, alpha_tx = optimizers(config)
    actor_key, critic_key = jax.random.split(key)
    obs, act = jnp.zeros((1, obs_size)), jnp.zeros((1, action_size))
    actor_params = actor.init(actor_key, obs)
    critic_params = critic.init(critic_key, obs, act)
    log_alpha = jnp.log(jnp.asarray(config.init_alpha, jnp.float32))
    return SACState(actor=actor_params, critic=critic_params, target_critic=critic_params, log_alpha=log_alpha,
                    actor_opt=actor_tx.init(actor_params), critic_opt=critic_tx.init(critic_params),
                    alpha_opt=alpha_tx.init(log_alpha), updates=jnp.zeros((), jnp.int32), config=config,
                    network=network)


# ------------------------------------------------------------------------------------------- acting


def sample(state: SACState, params: Any, obs: jax.Array, key: jax.Array) -> tuple[jax.Array, jax.Array]:
    """a ~ pi(.|obs) under actor `params`, and log pi(a|obs) (squashed, `navjax.agents.distributions`)."""
    actor, _ = networks(state.config, state.network)
    mean, log_std = actor.apply(params, obs)
    action, logp, _ = dist.sample(key, mean, log_std)
    return action, logp


def act(state: SACState, obs: jax.Array, key: jax.Array, noise_state: jax.Array) -> tuple[jax.Array, jax.Array]:
    """A sample of the stochastic policy (SAC keeps no exploration noise state)."""
    return sample(state, state.actor, obs, key)[0], noise_state


# ------------------------------------------------------------------------------------------- losses


def critic_target(state: SACState, batch: Transition, key: jax.Array) -> jax.Array:
    """r + gamma * discount * (min_i Q'_i(s', a') - alpha log pi(a'|s')), a' ~ pi(.|s')."""
    config = state.config
    _, critic = networks(config, state.network)
    alpha = jnp.exp(state.log_alpha)
    next_action, next_logp = sample(state, state.actor, batch.next_obs, key)
    next_q = jnp.min(critic.apply(state.target_critic, batch.next_obs, next_action), axis=0)
    return batch.reward + config.gamma * batch.discount * (next_q - alpha * next_logp)


def critic_loss(critic_params: Any, state: SACState, batch: Transition, key: jax.Array,
                weights: jax.Array | None = None) -> tuple[jax.Array, tuple[jax.Array, jax.Array]]:
    """(sum_i L(Q_i(s, a), target), (mean Q_1, TD errors of Q_1))."""
    config = state.config
    _, critic = networks(config, state.network)
    target = jax.lax.stop_gradient(critic_target(state, batch, key))
    q = critic.apply(critic_params, batch.obs, batch.action)
    loss = sum(regression(q[i], target, config.critic_loss, weights) for i in range(config.num_critics))
    return loss, (jnp.mean(q[0]), target - q[0])


def actor_loss(actor_params: Any, critic_params: Any, alpha: jax.Array, state: SACState, obs: jax.Array,
               key: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(mean(alpha log pi(a~|s) - min_i Q_i(s, a~)), log pi(a~|s)), a~ reparameterised."""
    _, critic = networks(state.config, state.network)
    action, logp = sample(state, actor_params, obs, key)
    q = jnp.min(critic.apply(critic_params, obs, action), axis=0)
    return jnp.mean(alpha * logp - q), logp


def critic_gradient(state: SACState, batch: Transition, key: jax.Array, weights: jax.Array | None = None):
    """((critic loss, (mean Q_1, TD errors)), its gradient in the critics' params): what `update` steps on."""
    return jax.value_and_grad(critic_loss, has_aux=True)(state.critic, state, batch, key, weights)


# ------------------------------------------------------------------------------------------- update


def update(state: SACState, batch: Transition, key: jax.Array, weights: jax.Array | None = None
           ) -> tuple[SACState, dict, jax.Array]:
    """One step of the critics, the actor (against the updated critics) and alpha, then the targets'
    Polyak step every `target_update_every` updates."""
    config = state.config
    actor_tx, critic_tx, alpha_tx = optimizers(config)
    critic_key, actor_key = jax.random.split(key)
    (c_loss, (q_mean, td_error)), grads = critic_gradient(state, batch, critic_key, weights)
    updates, critic_opt = critic_tx.update(grads, state.critic_opt, state.critic)
    critic_params = optax.apply_updates(state.critic, updates)

    alpha = jnp.exp(state.log_alpha)
    (a_loss, logp), grads = jax.value_and_grad(actor_loss, has_aux=True)(
        state.actor, critic_params, alpha, state, batch.obs, actor_key)
    updates, actor_opt = actor_tx.update(grads, state.actor_opt, state.actor)
    actor_params = optax.apply_updates(state.actor, updates)

    entropy = -jnp.mean(logp)
    if config.autotune_alpha:
        def alpha_loss(log_alpha):
            return log_alpha * jax.lax.stop_gradient(entropy - target_entropy(state))

        grad = jax.grad(alpha_loss)(state.log_alpha)
        updates, alpha_opt = alpha_tx.update(grad, state.alpha_opt, state.log_alpha)
        log_alpha = optax.apply_updates(state.log_alpha, updates)
    else:
        log_alpha, alpha_opt = state.log_alpha, state.alpha_opt

    do_target = state.updates % config.target_update_every == 0
    target_critic = jax.tree.map(lambda new, old: jnp.where(do_target, new, old),
                                 polyak(state.target_critic, critic_params, config.tau), state.target_critic)
    state = state.replace(actor=actor_params, critic=critic_params, target_critic=target_critic, log_alpha=log_alpha,
                          actor_opt=actor_opt, critic_opt=critic_opt, alpha_opt=alpha_opt, updates=state.updates + 1)
    return state, {"critic_loss": c_loss, "actor_loss": a_loss, "q": q_mean, "alpha": jnp.exp(log_alpha),
                   "entropy": entropy}, td_error


# ----------------------------------------------------------------------------------- training state


def start(env, config: SACConfig, key: jax.Array) -> offpolicy.TrainState:
    """The training state on the batched `env`: fresh worlds, an empty replay, fresh networks."""
    return offpolicy.init(key, env, config, init)


def train_chunk(state: offpolicy.TrainState) -> tuple[offpolicy.TrainState, dict]:
    """`chunk_iterations` iterations of the off-policy loop with SAC's `act` and `update`."""
    return offpolicy.train_chunk(state, act, update)


def policy(state: offpolicy.TrainState) -> PolicyBundle:
    """The deterministic policy tanh(mean(obs))."""
    return offpolicy.bundle(state, state.learner.actor)


def with_policy(state: offpolicy.TrainState, bundle: PolicyBundle) -> offpolicy.TrainState:
    """The bundle's actor and normaliser (SAC's actor has no target)."""
    return state.replace(learner=state.learner.replace(actor=bundle.params), normalizer=bundle.normalizer)


def make_agent(env, config: SACConfig = SACConfig()) -> Agent:
    """SAC on any brax-API env, as an `Agent` for `navjax.training.train`."""
    optimizers(config)  # an unknown optimizer fails here, in one line, not inside the first trace
    return offpolicy.make_agent("sac", env, config, start, train_chunk, policy, with_policy)
