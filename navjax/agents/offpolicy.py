"""The off-policy training loop shared by TD3, DDPG and SAC.

One iteration steps all `num_envs` worlds once, stores the transitions in the replay buffer and
runs `updates_per_step` gradient updates. `Trainer.run_chunk` runs `chunk_iterations` of them in
one `lax.scan` inside one `jax.jit`; the host only sees the state between chunks (for logging and
checkpoints), so the whole training loop is compiled once.

A learner plugs in through four pure functions (see `Learner`). Time-outs bootstrap: the stored
`next_obs` is the true last observation (`info['last_obs']`) and `discount` is 0 only at a real
termination (`done` and not `truncation`).

Data parallelism: worlds and replay shards are split across `jax.devices()` along their leading
axis; learner parameters are replicated. The loss is a mean over the global batch, so under
`jit` XLA inserts the all-reduce that averages the gradients. Nothing else changes with the
device count, which is why a multi-host mesh (after `jax.distributed.initialize()`) needs no
rewrite: the mesh spans `jax.devices()`, all processes' devices.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from brax.envs.base import Env
from flax import struct
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from navjax.agents import normalizer as norm_lib
from navjax.agents import replay
from navjax.agents.losses import make_optimizer
from navjax.agents.replay import Transition

if TYPE_CHECKING:  # the run driver imports the learners
    from navjax.runner import Algorithm


@dataclasses.dataclass(frozen=True)
class OffPolicyConfig:
    """Settings every off-policy learner shares. Learner configs subclass this."""

    num_envs: int = 512
    """Parallel worlds stepped together."""
    total_steps: int = 1_000_000
    """Environment steps (transitions, summed over worlds) to train for."""
    warmup_steps: int = 25_000
    """Steps of uniformly random actions before the policy acts."""
    updates_per_step: int = 1
    """Gradient updates per vectorised env step (update-to-data ratio = this * batch / num_envs)."""
    batch_size: int = 256
    buffer_capacity: int = 262_144
    """Replay capacity in transitions (fixed; older ones are overwritten)."""
    gamma: float = 0.99
    tau: float = 0.005
    """Polyak rate of the target networks."""
    actor_hidden: tuple[int, ...] = (256, 256)
    critic_hidden: tuple[int, ...] = (256, 256)
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    lr_final_fraction: float = 1.0
    """Learning rates fall linearly to this fraction of their start over the run (1.0: constant)."""
    optimizer: str = "adam"
    """`adam` or `adamw` (paper 001 used AdamW)."""
    weight_decay: float = 0.0
    """AdamW weight decay."""
    critic_loss: str = "mse"
    """`mse` or `huber` (smooth-L1, as in paper 001)."""
    max_grad_norm: float = 0.0
    """Clip gradients to this global norm; 0 disables clipping."""
    normalize_obs: bool = False
    """Standardise observations with running statistics."""
    chunk_iterations: int = 100
    """Iterations per compiled chunk, between host-side logging and checkpoints."""

    @property
    def iterations(self) -> int:
        return max(1, self.total_steps // self.num_envs)

    @property
    def total_updates(self) -> int:
        warm = -(-self.warmup_steps // self.num_envs)
        return max(1, (self.iterations - warm) * self.updates_per_step)

    def make_optimizer(self, learning_rate: float, decay_steps: int) -> optax.GradientTransformation:
        """This config's optimizer at `learning_rate`, decaying over `decay_steps` updates."""
        return make_optimizer(self.optimizer, learning_rate, self.weight_decay, self.max_grad_norm,
                              self.lr_final_fraction, decay_steps)


class Learner(NamedTuple):
    """The algorithm-specific part, as pure functions."""

    init: Callable[[jax.Array], Any]
    """key -> learner state (params, targets, optimiser states, counters)."""
    act: Callable[[Any, jax.Array, jax.Array, Any], tuple[jax.Array, Any]]
    """(learner state, normalised obs (N, O), key, exploration state) -> (actions (N, A), exploration state)."""
    update: Callable[[Any, Transition, jax.Array], tuple[Any, dict]]
    """(learner state, normalised batch, key) -> (learner state, scalar metrics)."""
    init_exploration: Callable[[int], Any]
    """num_envs -> exploration state (e.g. Ornstein-Uhlenbeck noise), reset per episode."""
    reset_exploration: Callable[[Any, jax.Array], Any]
    """(exploration state, done mask (N,)) -> exploration state."""
    policy: Callable[[Any, jax.Array], jax.Array]
    """(policy params, normalised obs) -> deterministic action; what inference exports."""
    policy_params: Callable[[Any], Any]
    """learner state -> the params `policy` needs."""
    network: dict | None = None
    """JSON description of the policy network for inference; None means TD3/DDPG's
    `{'kind': 'deterministic_tanh_mlp', 'hidden': actor_hidden, 'normalize_obs': ...}`."""


@struct.dataclass
class TrainState:
    learner: Any
    buffer: replay.ReplayBuffer
    env_state: Any
    normalizer: norm_lib.Normalizer
    exploration: Any
    key: jax.Array
    iteration: jax.Array


def check_divisible(config: OffPolicyConfig, devices: int) -> None:
    for name in ("num_envs", "batch_size", "buffer_capacity"):
        value = getattr(config, name)
        if value % devices:
            raise ValueError(f"{name.replace('_', '-')}={value} does not divide by the {devices} devices")


def episode_metrics(info: dict, reward: jax.Array) -> dict[str, jax.Array]:
    """Sums over worlds of the episodes that ended this step (divided by `episodes` later)."""
    if "episode" in info:
        ep = info["episode"]
        done = ep["done"]
        return {"episodes": jnp.sum(done), "success": jnp.sum(done * ep["success"]),
                "return": jnp.sum(done * ep["return"]), "length": jnp.sum(done * ep["length"])}
    zero = jnp.zeros(())
    return {"episodes": zero, "success": zero, "return": zero, "length": zero}


class Trainer:
    """Compiled pieces of the off-policy loop for one env, config and learner."""

    def __init__(self, env: Env, config: OffPolicyConfig, learner: Learner, num_envs: int):
        self.env, self.config, self.learner = env, config, learner
        self.num_envs = num_envs
        devices = jax.devices()
        check_divisible(config, len(devices))
        self.mesh = Mesh(np.asarray(devices), ("data",))
        self.shards = len(devices)
        self.run_chunk = jax.jit(self._chunk, donate_argnums=0)

    # -- sharding -------------------------------------------------------------------------------
    def shardings(self, state: TrainState) -> TrainState:
        """Worlds and replay shards split over devices on their leading axis; the rest replicated."""
        split = NamedSharding(self.mesh, PartitionSpec("data"))
        replicated = NamedSharding(self.mesh, PartitionSpec())
        # Zero-size leaves (e.g. an empty scenario's (N, 0, 2) obstacles) stay replicated: jit returns
        # them replicated whatever they came in as, and a changed input sharding recompiles run_chunk.
        batched = lambda tree: jax.tree.map(lambda x: split if jnp.ndim(x) and jnp.size(x) else replicated, tree)
        return TrainState(
            learner=jax.tree.map(lambda _: replicated, state.learner),
            buffer=replay.ReplayBuffer(data=batched(state.buffer.data), position=replicated, size=replicated),
            env_state=batched(state.env_state),
            normalizer=jax.tree.map(lambda _: replicated, state.normalizer),
            exploration=batched(state.exploration),
            key=replicated,
            iteration=replicated,
        )

    def init(self, key: jax.Array) -> TrainState:
        learner_key, env_key, key = jax.random.split(key, 3)
        env_state = jax.jit(self.env.reset)(env_key)
        obs_size = env_state.obs.shape[-1]
        action_size = self.env.action_size
        example = Transition(obs=jnp.zeros(obs_size), action=jnp.zeros(action_size), reward=jnp.zeros(()),
                             discount=jnp.zeros(()), next_obs=jnp.zeros(obs_size))
        state = TrainState(
            learner=jax.jit(self.learner.init)(learner_key),
            buffer=replay.init(example, self.config.buffer_capacity, self.shards),
            env_state=env_state,
            normalizer=norm_lib.init(obs_size),
            exploration=self.learner.init_exploration(self.num_envs),
            key=key,
            iteration=jnp.zeros((), jnp.int32),
        )
        return jax.device_put(state, self.shardings(state))

    def normalizer_or_none(self, state: TrainState):
        return state.normalizer if self.config.normalize_obs else None

    # -- the loop -------------------------------------------------------------------------------
    def _iteration(self, state: TrainState, _) -> tuple[TrainState, dict]:
        cfg = self.config
        key, act_key, random_key, update_key = jax.random.split(state.key, 4)
        norm = self.normalizer_or_none(state)
        obs = state.env_state.obs
        policy_action, exploration = self.learner.act(state.learner, norm_lib.apply(norm, obs), act_key,
                                                      state.exploration)
        random_action = jax.random.uniform(random_key, policy_action.shape, minval=-1.0, maxval=1.0)
        warm = state.iteration * self.num_envs < cfg.warmup_steps
        action = jnp.where(warm, random_action, policy_action)

        env_state = self.env.step(state.env_state, action)
        done = env_state.done
        truncated = env_state.info.get("truncation", jnp.zeros_like(done))
        next_obs = env_state.info.get("last_obs", env_state.obs)
        batch = Transition(obs=obs, action=action, reward=env_state.reward,
                           discount=1.0 - done * (1.0 - truncated), next_obs=next_obs)
        buffer = replay.add(state.buffer, batch)
        normalizer = norm_lib.update(state.normalizer, obs) if cfg.normalize_obs else state.normalizer
        exploration = self.learner.reset_exploration(exploration, done)

        def gradient_step(learner, k):
            sample_key, step_key = jax.random.split(k)
            sample = replay.sample(buffer, sample_key, cfg.batch_size)
            sample = sample.replace(obs=norm_lib.apply(norm, sample.obs), next_obs=norm_lib.apply(norm, sample.next_obs))
            return self.learner.update(learner, sample, step_key)

        def train(learner):
            return jax.lax.scan(gradient_step, learner, jax.random.split(update_key, cfg.updates_per_step))

        learner, losses = jax.lax.cond(
            warm, lambda l: (l, jax.tree.map(jnp.zeros_like, jax.eval_shape(train, l)[1])), train, state.learner)
        metrics = {**episode_metrics(env_state.info, env_state.reward),
                   **jax.tree.map(jnp.mean, losses), "warm": warm.astype(jnp.float32)}
        state = TrainState(learner=learner, buffer=buffer, env_state=env_state, normalizer=normalizer,
                           exploration=exploration, key=key, iteration=state.iteration + 1)
        return state, metrics

    def _chunk(self, state: TrainState) -> tuple[TrainState, dict]:
        state, metrics = jax.lax.scan(self._iteration, state, None, length=self.config.chunk_iterations)
        summed = {k: jnp.sum(v) for k, v in metrics.items() if k in ("episodes", "success", "return", "length")}
        trained = jnp.maximum(jnp.sum(1.0 - metrics["warm"]), 1.0)
        means = {k: jnp.sum(v * (1.0 - metrics["warm"])) / trained for k, v in metrics.items()
                 if k not in summed and k != "warm"}
        return state, {**summed, **means}


def make_algorithm(name: str, env: Env, config: OffPolicyConfig, make_learner) -> tuple["Algorithm", Env]:
    """Wire an off-policy learner into the run driver (`navjax.runner`)."""
    from navjax.runner import Algorithm, RunError
    from navjax.wrappers import as_vec_env

    if config.num_envs < 1:
        raise RunError(f"num-envs={config.num_envs}; must be >= 1")
    if config.chunk_iterations < 1 or config.updates_per_step < 1 or config.batch_size < 1:
        raise RunError("chunk-iterations, updates-per-step and batch-size must be >= 1")
    vec = as_vec_env(env, config.num_envs)
    learner = make_learner(config, vec.observation_size, vec.action_size)
    trainer = Trainer(vec, config, learner, config.num_envs)
    steps_per_chunk = config.chunk_iterations * config.num_envs
    use_norm = config.normalize_obs

    def policy(state: TrainState):
        return {"params": learner.policy_params(state.learner), "normalizer": state.normalizer}

    def act(item, obs):
        return learner.policy(item["params"], norm_lib.apply(item["normalizer"] if use_norm else None, obs))

    algorithm = Algorithm(
        name=name, init=trainer.init, run_chunk=trainer.run_chunk, steps_per_chunk=steps_per_chunk,
        total_chunks=max(1, -(-config.total_steps // steps_per_chunk)), policy=policy, act=act,
        buffer=lambda s: s.buffer, with_buffer=lambda s, b: s.replace(buffer=b),
        network=learner.network or {"kind": "deterministic_tanh_mlp", "hidden": list(config.actor_hidden),
                                    "normalize_obs": use_norm},
    )
    return algorithm, vec


def train(name: str, make_learner, env: Env, config: OffPolicyConfig, **options) -> dict:
    """Train `make_learner`'s algorithm on `env` (any brax-API env) and return the held-out
    evaluation; `options` are `navjax.runner.train`'s (seed, run_dir, resume, eval_episodes,
    checkpoint_every, save_buffer, progress, env_spec, validation_episodes, validate_every)."""
    from navjax import runner

    algorithm, vec = make_algorithm(name, env, config, make_learner)
    return runner.train_on(algorithm, vec, config, **options)
