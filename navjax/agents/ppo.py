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

`make_algorithm` returns a `navjax.runner.Algorithm` (no replay buffer), so run directories,
`metrics.csv`, TensorBoard, orbax checkpoints, `--resume` and the final held-out `eval.json`
are the same code as TD3's. Any brax-API env works (`navjax.wrappers.as_vec_env`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from brax.envs.base import Env
from flax import struct
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from navjax.agents import distributions as dist
from navjax.agents import normalizer as norm_lib
from navjax.agents.networks import TanhGaussianActor, ValueMLP
from navjax.agents.offpolicy import episode_metrics


@dataclasses.dataclass(frozen=True)
class PPOConfig:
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
        truncations: jax.Array, gamma: float, lam: float) -> tuple[jax.Array, jax.Array]:
    """Generalised advantage estimates and value targets over a rollout, arrays (T, ...) in time order.

    `values[t]` = V(obs_t); `next_values[t]` = V of the true observation after step t (the last
    observation of the episode where step t ended one). `terminations[t]` = 1 where step t ended
    the episode for real, `truncations[t]` = 1 where it ended by a time-out.

        delta_t = r_t + gamma (1 - term_t) next_values_t - values_t
        A_t     = delta_t + gamma lam (1 - term_t) (1 - trunc_t) A_{t+1},   A_T = 0

    so a time-out bootstraps from V(last_obs) and the trace stops there (step t+1 belongs to a new
    episode), and a termination neither bootstraps nor continues. Returns (advantages, returns),
    returns = advantages + values.
    """
    not_term = 1.0 - terminations
    deltas = rewards + gamma * not_term * next_values - values
    carry_on = gamma * lam * not_term * (1.0 - truncations)

    def back(acc, x):
        delta, c = x
        acc = delta + c * acc
        return acc, acc

    _, advantages = jax.lax.scan(back, jnp.zeros_like(values[0]), (deltas, carry_on), reverse=True)
    return advantages, advantages + values


# --------------------------------------------------------------------------------------- the trainer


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


@struct.dataclass
class Rollout:
    obs: jax.Array
    raw_action: jax.Array  # pre-squash sample u
    log_prob: jax.Array  # log N(u; mean, std) under the behaviour policy
    reward: jax.Array
    termination: jax.Array
    truncation: jax.Array
    next_obs: jax.Array  # info['last_obs']


class PPOTrainer:
    """Compiled PPO iterations for one batched env and config."""

    def __init__(self, env: Env, config: PPOConfig):
        cfg = self.config = config
        self.env = env
        self.actor = TanhGaussianActor(hidden=cfg.policy_hidden, action_size=env.action_size,
                                       log_std_min=cfg.log_std_min, log_std_max=cfg.log_std_max)
        self.critic = ValueMLP(hidden=cfg.value_hidden)
        adam = optax.adam(cfg.learning_rate, eps=1e-5)
        self.tx = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), adam) if cfg.max_grad_norm > 0 else adam
        devices = jax.devices()
        if cfg.num_envs % len(devices):
            raise ValueError(f"num-envs={cfg.num_envs} does not divide by the {len(devices)} devices")
        if cfg.steps_per_iteration % cfg.num_minibatches:
            raise ValueError(f"num-envs * unroll-length = {cfg.steps_per_iteration} does not divide into "
                             f"num-minibatches={cfg.num_minibatches}")
        self.mesh = Mesh(np.asarray(devices), ("data",))
        self.run_chunk = jax.jit(self._chunk, donate_argnums=0)

    # -- state ----------------------------------------------------------------------------------
    def shardings(self, state: PPOState) -> PPOState:
        """Worlds split over devices on their leading axis; everything else replicated (zero-size
        leaves too, e.g. `empty`'s (N, 0, 2) obstacles: jit returns those replicated anyway)."""
        split = NamedSharding(self.mesh, PartitionSpec("data"))
        replicated = NamedSharding(self.mesh, PartitionSpec())
        everywhere = lambda tree: jax.tree.map(lambda _: replicated, tree)  # noqa: E731
        worlds = lambda x: split if jnp.ndim(x) and jnp.size(x) else replicated  # noqa: E731
        return PPOState(params=everywhere(state.params), opt_state=everywhere(state.opt_state),
                        env_state=jax.tree.map(worlds, state.env_state),
                        normalizer=everywhere(state.normalizer), key=replicated, iteration=replicated)

    def init(self, key: jax.Array) -> PPOState:
        actor_key, critic_key, env_key, key = jax.random.split(key, 4)
        env_state = jax.jit(self.env.reset)(env_key)
        obs = jnp.zeros((1, env_state.obs.shape[-1]))
        params = {"policy": scale_last_layer(self.actor.init(actor_key, obs), self.config.policy_init_scale),
                  "value": self.critic.init(critic_key, obs)}
        state = PPOState(params=params, opt_state=jax.jit(self.tx.init)(params), env_state=env_state,
                         normalizer=norm_lib.init(obs.shape[-1]), key=key, iteration=jnp.zeros((), jnp.int32))
        return jax.device_put(state, self.shardings(state))

    def normalize(self, norm: norm_lib.Normalizer, obs: jax.Array) -> jax.Array:
        return norm_lib.apply(norm if self.config.normalize_obs else None, obs)

    # -- one iteration --------------------------------------------------------------------------
    def _rollout(self, params, norm, env_state, key):
        def step(env_state, k):
            obs = env_state.obs
            mean, log_std = self.actor.apply(params["policy"], self.normalize(norm, obs))
            u = mean + jnp.exp(log_std) * jax.random.normal(k, mean.shape)
            log_prob = dist.gaussian_log_prob(u, mean, log_std)
            env_state = self.env.step(env_state, jnp.tanh(u))
            done = env_state.done
            truncation = env_state.info.get("truncation", jnp.zeros_like(done)) * done
            data = Rollout(obs=obs, raw_action=u, log_prob=log_prob, reward=env_state.reward,
                           termination=done * (1.0 - truncation), truncation=truncation,
                           next_obs=env_state.info.get("last_obs", env_state.obs))
            return env_state, (data, episode_metrics(env_state.info, env_state.reward))

        env_state, (data, episodes) = jax.lax.scan(step, env_state, jax.random.split(key, self.config.unroll_length))
        return env_state, data, jax.tree.map(jnp.sum, episodes)

    def _loss(self, params, norm, batch: Rollout, advantages, returns):
        cfg = self.config
        obs = self.normalize(norm, batch.obs)
        mean, log_std = self.actor.apply(params["policy"], obs)
        log_prob = dist.gaussian_log_prob(batch.raw_action, mean, log_std)
        log_ratio = log_prob - batch.log_prob
        ratio = jnp.exp(log_ratio)
        if cfg.normalize_advantage:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        surrogate = jnp.minimum(ratio * advantages,
                                jnp.clip(ratio, 1.0 - cfg.clip_epsilon, 1.0 + cfg.clip_epsilon) * advantages)
        policy_loss = -jnp.mean(surrogate)
        value = self.critic.apply(params["value"], obs)
        value_loss = 0.5 * jnp.mean((value - returns) ** 2)
        entropy = jnp.mean(dist.gaussian_entropy(log_std))
        loss = policy_loss + cfg.value_coef * value_loss - cfg.entropy_coef * entropy
        metrics = {"policy_loss": policy_loss, "value_loss": value_loss, "entropy": entropy,
                   "approx_kl": jnp.mean((ratio - 1.0) - log_ratio),
                   "clip_fraction": jnp.mean(jnp.abs(ratio - 1.0) > cfg.clip_epsilon)}
        return loss, metrics

    def _iteration(self, state: PPOState, _) -> tuple[PPOState, dict]:
        cfg = self.config
        key, rollout_key, update_key = jax.random.split(state.key, 3)
        norm = state.normalizer
        env_state, data, episodes = self._rollout(state.params, norm, state.env_state, rollout_key)

        value = lambda obs: self.critic.apply(state.params["value"], self.normalize(norm, obs))  # noqa: E731
        advantages, returns = gae(data.reward * cfg.reward_scale, value(data.obs), value(data.next_obs),
                                  data.termination, data.truncation, cfg.gamma, cfg.gae_lambda)

        flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), (data, advantages, returns))
        size = cfg.steps_per_iteration

        def minibatch(carry, batch):
            params, opt_state = carry
            grads, metrics = jax.grad(self._loss, has_aux=True)(params, norm, *batch)
            updates, opt_state = self.tx.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), metrics

        def epoch(carry, k):
            order = jax.random.permutation(k, size)
            shuffled = jax.tree.map(lambda x: x[order].reshape((cfg.num_minibatches, -1) + x.shape[1:]), flat)
            return jax.lax.scan(minibatch, carry, shuffled)

        (params, opt_state), metrics = jax.lax.scan(
            epoch, (state.params, state.opt_state), jax.random.split(update_key, cfg.update_epochs))
        normalizer = norm_lib.update(norm, data.obs.reshape(-1, data.obs.shape[-1])) if cfg.normalize_obs else norm
        state = PPOState(params=params, opt_state=opt_state, env_state=env_state, normalizer=normalizer, key=key,
                         iteration=state.iteration + 1)
        metrics = {**episodes, **jax.tree.map(jnp.mean, metrics), "value": jnp.mean(returns - advantages)}
        # Pin the carry to the layout `init` placed it in (else XLA may choose another and recompile).
        return jax.lax.with_sharding_constraint(state, self.shardings(state)), metrics

    def _chunk(self, state: PPOState) -> tuple[PPOState, dict]:
        state, metrics = jax.lax.scan(self._iteration, state, None, length=self.config.chunk_iterations)
        summed = ("episodes", "success", "return", "length")
        return state, {k: jnp.sum(v) if k in summed else jnp.mean(v) for k, v in metrics.items()}

    # -- inference --------------------------------------------------------------------------------
    def policy(self, state: PPOState) -> dict:
        return {"params": state.params["policy"], "normalizer": state.normalizer}

    def act(self, item: dict, obs: jax.Array) -> jax.Array:
        """Deterministic action tanh(mean) for raw observations."""
        return jnp.tanh(self.actor.apply(item["params"], self.normalize(item["normalizer"], obs))[0])


def make_algorithm(env: Env, config: PPOConfig, name: str = "ppo"):
    """(runner.Algorithm, batched env) for PPO on `env` (a NavEnv, a VecEnv or any brax Env)."""
    from navjax.runner import Algorithm, RunError
    from navjax.wrappers import as_vec_env

    if config.num_envs < 1:
        raise RunError(f"num-envs={config.num_envs}; must be >= 1")
    for flag in ("unroll_length", "num_minibatches", "update_epochs", "chunk_iterations"):
        if getattr(config, flag) < 1:
            raise RunError(f"{flag.replace('_', '-')}={getattr(config, flag)}; must be >= 1")
    vec = as_vec_env(env, config.num_envs)
    trainer = PPOTrainer(vec, config)
    steps_per_chunk = config.chunk_iterations * config.steps_per_iteration
    algorithm = Algorithm(
        name=name, init=trainer.init, run_chunk=trainer.run_chunk, steps_per_chunk=steps_per_chunk,
        total_chunks=max(1, -(-config.total_steps // steps_per_chunk)), policy=trainer.policy, act=trainer.act,
        buffer=None, with_buffer=None,
        network={"kind": "tanh_gaussian_mlp", "hidden": list(config.policy_hidden),
                 "normalize_obs": bool(config.normalize_obs)},
    )
    return algorithm, vec


def train(env: Env, config: PPOConfig = PPOConfig(), **options) -> dict:
    """Train PPO on any brax-API env and return the held-out evaluation; same options, run
    directory, logging and checkpoints as TD3 (`save_buffer` is ignored: PPO keeps no replay)."""
    from navjax import runner

    algorithm, vec = make_algorithm(env, config)
    return runner.train_on(algorithm, vec, config, **{**options, "save_buffer": False})
