"""PPO (Schulman et al., 2017), pure JAX: the rollout, GAE and every minibatch epoch of a whole chunk
of PPO iterations run in one `jax.jit`.

One iteration:
1. rollout: all `num_envs` worlds step `unroll_length` times with the stochastic policy
   (tanh-squashed Gaussian, `networks.TanhGaussianActor`), a `lax.scan` over env steps;
2. values: V of every observation and of every true next observation (`info['last_obs']`,
   the real final observation where an episode ended);
3. GAE (`gae`): time-outs bootstrap from V(last_obs) and cut the trace; terminations do not
   bootstrap;
4. `update_epochs` passes over the rollout in `num_minibatches` shuffled minibatches: clipped
   surrogate, value loss, entropy bonus, global-norm gradient clipping, Adam;
5. the observation normaliser merges the rollout's observations (after the update, so the
   behaviour log-probabilities stay exact for the epochs).

The policy ratio is taken on the pre-squash sample u: the tanh Jacobian is the same under the old
and the new policy and cancels. The entropy bonus is the pre-squash Gaussian's entropy.

`make_agent` returns an `Agent` (`navjax.agents.base`, no replay buffer), so run directories,
`metrics.csv`, TensorBoard, orbax checkpoints, `--resume`, `--seeds` and the final held-out
`eval.json` are the same code as TD3's. Any brax-API env works (`navjax.wrappers.as_vec_env`).
The file reads: config, GAE, networks, rollout, loss, update, agent.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import optax
from brax.envs.base import Env
from flax import struct

from navjax.agents import distributions as dist
from navjax.agents import normalizer as norm_lib
from navjax.agents.base import (Agent, check_divisible, check_positive, episode_metrics, leading_axis_is_worlds,
                                reduce_chunk, replicated, reuse_agents)
from navjax.agents.networks import ValueMLP
from navjax.agents.policy import EncoderConfig, NetworkSpec, PolicyBundle, build_module, encoder_of, encoder_options, layouts_of


@dataclasses.dataclass(frozen=True)
class PPOConfig(EncoderConfig):
    """PPO with the defaults that reach the README's held-out success on `arena`
    (`python train/ppo.py`)."""

    num_envs: int = 512
    """Parallel worlds stepped together."""
    total_steps: int = 5_000_000
    """Environment steps (summed over worlds) to train for."""
    unroll_length: int = 32
    """Steps per world in one rollout; an iteration collects num_envs * unroll_length transitions."""
    num_minibatches: int = 8
    """Minibatches the rollout is cut into, per epoch."""
    update_epochs: int = 4
    """Passes over each rollout."""
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_epsilon: float = 0.2
    """Clip range of the probability ratio."""
    value_coef: float = 0.5
    """Weight of the value loss 0.5 (V - R)^2."""
    entropy_coef: float = 1e-3
    """Weight of the entropy bonus."""
    max_grad_norm: float = 0.5
    """Clip gradients to this global norm; 0 disables clipping."""
    normalize_obs: bool = True
    """Standardise observations with running statistics."""
    normalize_advantage: bool = True
    """Standardise advantages within each minibatch."""
    reward_scale: float = 1.0
    """Rewards are multiplied by this before GAE."""
    policy_hidden: tuple[int, ...] = (64, 64)
    value_hidden: tuple[int, ...] = (128, 128)
    """Hidden layers (ReLU) of the policy and the value MLPs; the minibatch epochs dominate an
    iteration's cost on the CPU, so these are kept small."""
    log_std_min: float = -3.0
    log_std_max: float = 2.0
    """Bounds of the policy's log-std; it starts at their midpoint (-0.5: std 0.61 before the tanh)."""
    policy_init_scale: float = 0.01
    """Scale of the policy's initial output-layer weights."""
    chunk_iterations: int = 10
    """PPO iterations per compiled chunk, between host-side logging and checkpoints."""

    @property
    def steps_per_iteration(self) -> int:
        return self.num_envs * self.unroll_length

    @property
    def iterations(self) -> int:
        return max(1, self.total_steps // self.steps_per_iteration)


# ----------------------------------------------------------------------------------------------- GAE


def gae(rewards: jax.Array, values: jax.Array, next_values: jax.Array, terminations: jax.Array,
        truncations: jax.Array, gamma: float, lam: float, valid: jax.Array | None = None
        ) -> tuple[jax.Array, jax.Array]:
    """Generalised advantage estimates and value targets over a rollout, arrays (T, ...) in time order.

    `values[t]` = V(obs_t); `next_values[t]` = V of the true observation after step t (the last
    observation of the episode where step t ended one). `terminations[t]` = 1 where step t ended
    the episode for real, `truncations[t]` = 1 where it ended by a time-out.

        delta_t = r_t + gamma (1 - term_t) next_values_t - values_t
        A_t     = delta_t + gamma lam (1 - term_t) (1 - trunc_t) A_{t+1},   A_T = 0

    so a time-out bootstraps from V(last_obs) and the trace stops there (step t+1 belongs to a new
    episode), and a termination neither bootstraps nor continues. Returns (advantages, returns),
    returns = advantages + values.

    A step that is not `valid` (its world went non-finite) is no step: A_t = 0, so the step before
    it bootstraps from V(obs_t) and stops there, as at a time-out.
    """
    not_term = 1.0 - terminations
    deltas = rewards + gamma * not_term * next_values - values
    if valid is not None:
        deltas = jnp.where(valid > 0, deltas, 0.0)
    carry_on = gamma * lam * not_term * (1.0 - truncations)

    def back(acc, x):
        delta, c = x
        acc = delta + c * acc
        return acc, acc

    _, advantages = jax.lax.scan(back, jnp.zeros_like(values[0]), (deltas, carry_on), reverse=True)
    return advantages, advantages + values


# ------------------------------------------------------------------------------------------ networks


def policy_network(config: PPOConfig, obs_size: int, action_size: int, observation=None) -> NetworkSpec:
    """`observation`: the env's `ObservationLayout`, where `encoder="cnn"` finds its image."""
    encoder = encoder_options(config.encoder, observation, config.encoder_channels, config.encoder_features)
    return NetworkSpec(kind="tanh_gaussian_mlp", hidden=tuple(config.policy_hidden), observation_size=obs_size,
                       action_size=action_size, normalize_obs=config.normalize_obs,
                       options=tuple(sorted((("log_std_max", config.log_std_max), ("log_std_min", config.log_std_min))
                                            + encoder)))


def scale_last_layer(params, scale: float):
    """Multiply the kernel of the MLP's output layer by `scale` (a small value starts the policy near
    mean 0 and the mid log-std for every observation, as in the usual PPO initialisation)."""
    mlp = params["params"]["MLP_0"]
    last = max(mlp, key=lambda name: int(name.split("_")[-1]))
    layer = {**mlp[last], "kernel": mlp[last]["kernel"] * scale}
    return {**params, "params": {**params["params"], "MLP_0": {**mlp, last: layer}}}


@struct.dataclass
class PPOState:
    params: Any  # {'policy': actor params, 'value': critic params}
    opt_state: Any
    env_state: Any
    normalizer: norm_lib.Normalizer
    key: jax.Array
    iteration: jax.Array


# ------------------------------------------------------------------------------------------- rollout


@struct.dataclass
class Rollout:
    obs: jax.Array
    raw_action: jax.Array  # pre-squash sample u
    log_prob: jax.Array  # log N(u; mean, std) under the behaviour policy
    reward: jax.Array
    termination: jax.Array
    truncation: jax.Array
    next_obs: jax.Array  # info['last_obs']
    valid: jax.Array  # 0 where the world went non-finite in this step (info['nan_reset']): out of the loss


def rollout(env: Env, actor, config: PPOConfig, params, norm, env_state, key):
    """`unroll_length` steps of every world with the stochastic policy -> (env state, Rollout (T, N, ...),
    summed episode metrics)."""

    def step(env_state, k):
        obs = env_state.obs
        mean, log_std = actor.apply(params["policy"], normalize(config, norm, obs))
        u = mean + jnp.exp(log_std) * jax.random.normal(k, mean.shape)
        env_state = env.step(env_state, jnp.tanh(u))
        done = env_state.done
        truncation = env_state.info.get("truncation", jnp.zeros_like(done)) * done
        data = Rollout(obs=obs, raw_action=u, log_prob=dist.gaussian_log_prob(u, mean, log_std),
                       reward=env_state.reward, termination=done * (1.0 - truncation), truncation=truncation,
                       next_obs=env_state.info.get("last_obs", env_state.obs),
                       valid=1.0 - env_state.info.get("nan_reset", jnp.zeros_like(done)))
        return env_state, (data, episode_metrics(env_state.info))

    env_state, (data, episodes) = jax.lax.scan(step, env_state, jax.random.split(key, config.unroll_length))
    return env_state, data, jax.tree.map(jnp.sum, episodes)


def normalize(config: PPOConfig, norm: norm_lib.Normalizer, obs: jax.Array) -> jax.Array:
    return norm_lib.apply(norm if config.normalize_obs else None, obs)


# ---------------------------------------------------------------------------------------------- loss


def loss(actor, critic, config: PPOConfig, params, norm, batch: Rollout, advantages, returns):
    """Clipped surrogate + value loss - entropy bonus, and diagnostics, over the batch's valid samples."""
    cfg = config
    weight = batch.valid / jnp.maximum(jnp.sum(batch.valid), 1.0)
    mean_of = lambda x: jnp.sum(weight * x)  # noqa: E731  (the mean over valid samples)
    obs = normalize(cfg, norm, batch.obs)
    mean, log_std = actor.apply(params["policy"], obs)
    log_ratio = dist.gaussian_log_prob(batch.raw_action, mean, log_std) - batch.log_prob
    ratio = jnp.exp(log_ratio)
    if cfg.normalize_advantage:
        centred = advantages - mean_of(advantages)
        advantages = centred / (jnp.sqrt(mean_of(centred**2)) + 1e-8)
    surrogate = jnp.minimum(ratio * advantages,
                            jnp.clip(ratio, 1.0 - cfg.clip_epsilon, 1.0 + cfg.clip_epsilon) * advantages)
    policy_loss = -mean_of(surrogate)
    value_loss = 0.5 * mean_of((critic.apply(params["value"], obs) - returns) ** 2)
    entropy = mean_of(dist.gaussian_entropy(log_std))
    total = policy_loss + cfg.value_coef * value_loss - cfg.entropy_coef * entropy
    return total, {"policy_loss": policy_loss, "value_loss": value_loss, "entropy": entropy,
                   "approx_kl": mean_of((ratio - 1.0) - log_ratio),
                   "clip_fraction": mean_of(jnp.abs(ratio - 1.0) > cfg.clip_epsilon)}


# ------------------------------------------------------------------------------------------- the agent


@reuse_agents
def make_agent(env: Env, config: PPOConfig = PPOConfig(), name: str = "ppo") -> Agent:
    """PPO on `env` (a NavEnv, a batched env or any brax Env), as an `Agent`."""
    from navjax.wrappers import as_vec_env

    cfg = config
    check_positive(cfg, "num_envs", "unroll_length", "num_minibatches", "update_epochs", "chunk_iterations")
    check_divisible(cfg, jax.device_count(), "num_envs")
    if cfg.steps_per_iteration % cfg.num_minibatches:
        raise ValueError(f"num-envs * unroll-length = {cfg.steps_per_iteration} does not divide into "
                         f"num-minibatches={cfg.num_minibatches}")
    vec = as_vec_env(env, cfg.num_envs)
    observation_layout, action_layout = layouts_of(vec)
    network = policy_network(cfg, vec.observation_size, vec.action_size, observation_layout)
    actor, critic = build_module(network), ValueMLP(hidden=cfg.value_hidden, encoder=encoder_of(network))
    adam = optax.adam(cfg.learning_rate, eps=1e-5)
    tx = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), adam) if cfg.max_grad_norm > 0 else adam

    def init(key: jax.Array) -> PPOState:
        actor_key, critic_key, env_key, key = jax.random.split(key, 4)
        env_state = vec.reset(env_key)
        obs = jnp.zeros((1, env_state.obs.shape[-1]))
        params = {"policy": scale_last_layer(actor.init(actor_key, obs), cfg.policy_init_scale),
                  "value": critic.init(critic_key, obs)}
        return PPOState(params=params, opt_state=tx.init(params), env_state=env_state,
                        normalizer=norm_lib.init(obs.shape[-1]), key=key, iteration=jnp.zeros((), jnp.int32))

    def iteration(state: PPOState, _) -> tuple[PPOState, dict]:
        key, rollout_key, update_key = jax.random.split(state.key, 3)
        norm = state.normalizer
        env_state, data, episodes = rollout(vec, actor, cfg, state.params, norm, state.env_state, rollout_key)

        value = lambda obs: critic.apply(state.params["value"], normalize(cfg, norm, obs))  # noqa: E731
        advantages, returns = gae(data.reward * cfg.reward_scale, value(data.obs), value(data.next_obs),
                                  data.termination, data.truncation, cfg.gamma, cfg.gae_lambda, data.valid)
        flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), (data, advantages, returns))

        def minibatch(carry, batch):
            params, opt_state = carry
            grads, metrics = jax.grad(loss, argnums=3, has_aux=True)(actor, critic, cfg, params, norm, *batch)
            updates, opt_state = tx.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), metrics

        def epoch(carry, k):
            order = jax.random.permutation(k, cfg.steps_per_iteration)
            shuffled = jax.tree.map(lambda x: x[order].reshape((cfg.num_minibatches, -1) + x.shape[1:]), flat)
            return jax.lax.scan(minibatch, carry, shuffled)

        (params, opt_state), metrics = jax.lax.scan(
            epoch, (state.params, state.opt_state), jax.random.split(update_key, cfg.update_epochs))
        normalizer = norm_lib.update(norm, data.obs.reshape(-1, data.obs.shape[-1])) if cfg.normalize_obs else norm
        state = PPOState(params=params, opt_state=opt_state, env_state=env_state, normalizer=normalizer, key=key,
                         iteration=state.iteration + 1)
        return state, {**episodes, **jax.tree.map(jnp.mean, metrics), "value": jnp.mean(returns - advantages)}

    def train_chunk(state: PPOState) -> tuple[PPOState, dict]:
        state, metrics = jax.lax.scan(iteration, state, None, length=cfg.chunk_iterations)
        return state, reduce_chunk(metrics)

    def policy(state: PPOState) -> PolicyBundle:
        return PolicyBundle(params=state.params["policy"], normalizer=state.normalizer, network=network,
                            observation=observation_layout, action=action_layout)

    def world_axis(state: PPOState) -> PPOState:
        return PPOState(params=replicated(state.params), opt_state=replicated(state.opt_state),
                        env_state=leading_axis_is_worlds(state.env_state), normalizer=replicated(state.normalizer),
                        key=False, iteration=False)

    steps_per_chunk = cfg.chunk_iterations * cfg.steps_per_iteration
    return Agent(name=name, config=cfg, env=vec, init=init, train_chunk=train_chunk, policy=policy,
                 steps_per_chunk=steps_per_chunk, total_chunks=max(1, -(-cfg.total_steps // steps_per_chunk)),
                 world_axis=world_axis,
                 learned=lambda s: {"params": s.params, "opt_state": s.opt_state, "normalizer": s.normalizer},
                 with_learned=lambda s, learned: s.replace(**learned))


def train(env: Env, config: PPOConfig = PPOConfig(), **options) -> dict:
    """Train PPO on `env` and return the held-out evaluation; `options` are `navjax.training.train`'s
    (`save_buffer` has no effect: PPO keeps no replay)."""
    from navjax.training import train as run

    return run(make_agent(env, config), **options)
