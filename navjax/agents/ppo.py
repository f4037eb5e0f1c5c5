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

The functions are module-level over `PPOState`: `init`, `act`, `rollout`, `update` (GAE and the
epochs), `iteration`, `train_chunk` and `policy`. `make_agent` returns an `Agent` of them
(`navjax.agents.base`, no replay buffer), so run directories,
`metrics.csv`, TensorBoard, orbax checkpoints, `--resume`, `--seeds` and the final held-out
`eval.json` are the same code as TD3's. Any brax-API env works (`navjax.wrappers.as_vec_env`).
The file reads: config, GAE, networks and state, rollout, loss, update, training.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from brax.envs.base import Env
from flax import struct

from navjax.agents import distributions as dist
from navjax.agents import normalizer as norm_lib
from navjax.agents.base import (Agent, check_divisible, check_positive, episode_metrics, optimiser_field, reduce_chunk,
                                static_field, world_field)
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
    opt_state: Any = optimiser_field()
    env_state: Any = world_field()
    normalizer: norm_lib.Normalizer
    key: jax.Array
    iteration: jax.Array
    env: Any = static_field()
    """The batched env the worlds live in."""
    config: PPOConfig = static_field()
    network: NetworkSpec = static_field()
    """The policy's spec; its options carry the encoder, which the value network shares."""


def networks(config: PPOConfig, network: NetworkSpec) -> tuple[nn.Module, ValueMLP]:
    """(policy, value network) of a config and its policy spec."""
    return build_module(network), ValueMLP(hidden=config.value_hidden, encoder=encoder_of(network))


def optimizer(config: PPOConfig) -> optax.GradientTransformation:
    adam = optax.adam(config.learning_rate, eps=1e-5)
    return optax.chain(optax.clip_by_global_norm(config.max_grad_norm), adam) if config.max_grad_norm > 0 else adam


def init(env: Env, config: PPOConfig, key: jax.Array) -> PPOState:
    """The training state on the batched `env`: fresh worlds, networks, optimiser state and normaliser."""
    network = policy_network(config, env.observation_size, env.action_size, layouts_of(env)[0])
    actor, critic = networks(config, network)
    tx = optimizer(config)
    actor_key, critic_key, env_key, key = jax.random.split(key, 4)
    env_state = env.reset(env_key)
    obs = jnp.zeros((1, env_state.obs.shape[-1]))
    params = {"policy": scale_last_layer(actor.init(actor_key, obs), config.policy_init_scale),
              "value": critic.init(critic_key, obs)}
    return PPOState(params=params, opt_state=tx.init(params), env_state=env_state,
                    normalizer=norm_lib.init(obs.shape[-1]), key=key, iteration=jnp.zeros((), jnp.int32), env=env,
                    config=config, network=network)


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


def act(state: PPOState, obs: jax.Array, key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """A pre-squash sample u ~ N(mean, std) of the policy at `obs` (the env action is tanh(u)), and (mean, log_std)."""
    actor, _ = networks(state.config, state.network)
    mean, log_std = actor.apply(state.params["policy"], normalize(state.config, state.normalizer, obs))
    return mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape), mean, log_std


def rollout(state: PPOState, key: jax.Array) -> tuple[Any, Rollout, dict]:
    """`unroll_length` steps of every world with the stochastic policy -> (env state, Rollout (T, N, ...),
    summed episode metrics)."""

    def step(env_state, k):
        obs = env_state.obs
        u, mean, log_std = act(state, obs, k)
        env_state = state.env.step(env_state, jnp.tanh(u))
        done = env_state.done
        truncation = env_state.info.get("truncation", jnp.zeros_like(done)) * done
        data = Rollout(obs=obs, raw_action=u, log_prob=dist.gaussian_log_prob(u, mean, log_std),
                       reward=env_state.reward, termination=done * (1.0 - truncation), truncation=truncation,
                       next_obs=env_state.info.get("last_obs", env_state.obs),
                       valid=1.0 - env_state.info.get("nan_reset", jnp.zeros_like(done)))
        return env_state, (data, episode_metrics(env_state.info))

    env_state, (data, episodes) = jax.lax.scan(step, state.env_state,
                                               jax.random.split(key, state.config.unroll_length))
    return env_state, data, jax.tree.map(jnp.sum, episodes)


def normalize(config: PPOConfig, norm: norm_lib.Normalizer, obs: jax.Array) -> jax.Array:
    return norm_lib.apply(norm if config.normalize_obs else None, obs)


# ---------------------------------------------------------------------------------------------- loss


def loss(params: Any, state: PPOState, batch: Rollout, advantages: jax.Array, returns: jax.Array
         ) -> tuple[jax.Array, dict]:
    """Clipped surrogate + value loss - entropy bonus, and diagnostics, over the batch's valid samples
    (observations normalised by `state.normalizer`)."""
    cfg = state.config
    actor, critic = networks(cfg, state.network)
    weight = batch.valid / jnp.maximum(jnp.sum(batch.valid), 1.0)
    mean_of = lambda x: jnp.sum(weight * x)  # noqa: E731  (the mean over valid samples)
    obs = normalize(cfg, state.normalizer, batch.obs)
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


# -------------------------------------------------------------------------------------------- update


def update(state: PPOState, data: Rollout, key: jax.Array) -> tuple[PPOState, dict]:
    """GAE over a rollout (values from the state's networks), then `update_epochs` passes of
    `num_minibatches` shuffled minibatch steps -> (state with new params and optimiser state, metrics
    (T epochs, M minibatches) and the mean value)."""
    cfg = state.config
    _, critic = networks(cfg, state.network)
    tx = optimizer(cfg)
    value = lambda obs: critic.apply(state.params["value"], normalize(cfg, state.normalizer, obs))  # noqa: E731
    advantages, returns = gae(data.reward * cfg.reward_scale, value(data.obs), value(data.next_obs),
                              data.termination, data.truncation, cfg.gamma, cfg.gae_lambda, data.valid)
    flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), (data, advantages, returns))

    def minibatch(carry, batch):
        params, opt_state = carry
        grads, metrics = jax.grad(loss, has_aux=True)(params, state, *batch)
        updates, opt_state = tx.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), metrics

    def epoch(carry, k):
        order = jax.random.permutation(k, cfg.steps_per_iteration)
        shuffled = jax.tree.map(lambda x: x[order].reshape((cfg.num_minibatches, -1) + x.shape[1:]), flat)
        return jax.lax.scan(minibatch, carry, shuffled)

    (params, opt_state), metrics = jax.lax.scan(
        epoch, (state.params, state.opt_state), jax.random.split(key, cfg.update_epochs))
    return state.replace(params=params, opt_state=opt_state), {**metrics, "value": jnp.mean(returns - advantages)}


# ------------------------------------------------------------------------------------------ training


def iteration(state: PPOState, _=None) -> tuple[PPOState, dict]:
    """Roll out, update, then merge the rollout's observations into the normaliser."""
    cfg = state.config
    key, rollout_key, update_key = jax.random.split(state.key, 3)
    env_state, data, episodes = rollout(state, rollout_key)
    updated, metrics = update(state, data, update_key)
    value = metrics.pop("value")
    norm = state.normalizer
    normalizer = norm_lib.update(norm, data.obs.reshape(-1, data.obs.shape[-1])) if cfg.normalize_obs else norm
    state = updated.replace(env_state=env_state, normalizer=normalizer, key=key, iteration=state.iteration + 1)
    return state, {**episodes, **jax.tree.map(jnp.mean, metrics), "value": value}


def train_chunk(state: PPOState) -> tuple[PPOState, dict]:
    """`chunk_iterations` PPO iterations in one `lax.scan`, their metrics reduced to one scalar each."""
    state, metrics = jax.lax.scan(iteration, state, None, length=state.config.chunk_iterations)
    return state, reduce_chunk(metrics)


def policy(state: PPOState) -> PolicyBundle:
    """The deterministic policy tanh(mean(obs))."""
    observation, action = layouts_of(state.env)
    return PolicyBundle(params=state.params["policy"], normalizer=state.normalizer, network=state.network,
                        observation=observation, action=action)


def learned(state: PPOState) -> dict:
    return {"params": state.params, "opt_state": state.opt_state, "normalizer": state.normalizer}


def with_learned(state: PPOState, learned: dict) -> PPOState:
    return state.replace(**learned)


def with_policy(state: PPOState, bundle: PolicyBundle) -> PPOState:
    return state.replace(params={**state.params, "policy": bundle.params}, normalizer=bundle.normalizer)


def make_agent(env: Env, config: PPOConfig = PPOConfig(), name: str = "ppo") -> Agent:
    """PPO on `env` (a NavEnv, a batched env or any brax Env), as an `Agent`."""
    from navjax.wrappers import as_vec_env

    check_positive(config, "num_envs", "unroll_length", "num_minibatches", "update_epochs", "chunk_iterations")
    check_divisible(config, jax.device_count(), "num_envs")
    if config.steps_per_iteration % config.num_minibatches:
        raise ValueError(f"num-envs * unroll-length = {config.steps_per_iteration} does not divide into "
                         f"num-minibatches={config.num_minibatches}")
    vec = as_vec_env(env, config.num_envs)
    policy_network(config, vec.observation_size, vec.action_size, layouts_of(vec)[0])  # encoder errors, in one line
    steps_per_chunk = config.chunk_iterations * config.steps_per_iteration
    return Agent(name=name, config=config, env=vec, start=init, train_chunk=train_chunk,
                 policy=policy, steps_per_chunk=steps_per_chunk,
                 total_chunks=max(1, -(-config.total_steps // steps_per_chunk)), learned=learned,
                 with_learned=with_learned, with_policy=with_policy)
