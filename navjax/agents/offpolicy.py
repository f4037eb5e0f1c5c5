"""The off-policy loop TD3, DDPG, SAC and DQN share: collection, replay and n-step returns.

One iteration steps all `num_envs` worlds once, stores the transitions in the replay buffer and
runs `updates_per_step` gradient updates; `train_chunk` is `chunk_iterations` of them in one
`lax.scan`. Until the buffer holds `warmup_steps` transitions the worlds act uniformly at random
and nothing is updated (so a resume without a saved buffer warms up again).

Time-outs bootstrap: the stored `next_obs` is the true last observation (`info['last_obs']`) and
`discount` is 0 only at a real termination (`done` and not `truncation`).

A learner's module calls it with its own module-level functions: `init` builds the `TrainState`
around the learner's state, `train_chunk(state, act, update)` runs the loop with the learner's
exploring action and gradient update. A discrete learner (DQN) also gives its table of env
actions: it acts, and the replay stores, action indices into that table.

With `prioritized=True` the batches come from prioritized replay (`navjax.agents.replay`):
each update gets the importance weights and returns the TD errors that become the new
priorities; beta rises linearly from `priority_beta` to 1 over the run.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from brax.envs.base import Env
from flax import struct

from navjax.agents import exploration
from navjax.agents import normalizer as norm_lib
from navjax.agents import replay
from navjax.agents.base import (Agent, arrays_of, check_divisible, check_positive, episode_metrics, reduce_chunk,
                                static_field, world_field)
from navjax.agents.losses import make_optimizer
from navjax.agents.networks import QEnsemble
from navjax.agents.policy import (EncoderConfig, NetworkSpec, ObservationLayout, PolicyBundle, build_module,
                                  encoder_of, encoder_options, layouts_of)
from navjax.agents.replay import Transition
from navjax.sensors import occupancy


@dataclasses.dataclass(frozen=True)
class OffPolicyConfig(EncoderConfig):
    """Settings every off-policy learner shares. Learner configs subclass this."""

    num_envs: int = 512
    """Parallel worlds stepped together."""
    total_steps: int = 1_000_000
    """Environment steps (transitions, summed over worlds) to train for."""
    warmup_steps: int = 25_000
    """Transitions of uniformly random actions collected before the first update."""
    updates_per_step: int = 1
    """Gradient updates per vectorised env step (update-to-data ratio = this * batch / num_envs)."""
    batch_size: int = 256
    buffer_capacity: int = 262_144
    """Replay capacity in transitions (fixed; older ones are overwritten)."""
    gamma: float = 0.99
    reward_scale: float = 1.0
    """Rewards enter the replay (so the critics' targets) multiplied by this; logged returns and
    evaluation keep the env's own scale. For rewards in the thousands (paper 001's reward A)."""
    tau: float = 0.005
    """Polyak rate of the target networks."""
    critic_hidden: tuple[int, ...] = (256, 256)
    """Critic (Q-network) hidden layers."""
    critic_layer_norm: bool = False
    """LayerNorm before each hidden ReLU of the critics."""
    n_step: int = 1
    """Transitions store n-step returns: sum_k gamma^k r_{t+k} over up to n steps (cut at an episode's
    end) and bootstrap from the observation after the last of them with gamma^m (0 at a termination)."""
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
    prioritized: bool = False
    """Prioritized replay (proportional, sum-tree); off: uniform sampling."""
    priority_alpha: float = 0.6
    """Priority exponent: p = (|td| + 1e-6)^alpha (0: uniform)."""
    priority_beta: float = 0.4
    """Importance-weight exponent at the start; it rises linearly to 1 over the run."""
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


def network_options(config: OffPolicyConfig, observation: ObservationLayout | None) -> tuple[tuple[str, Any], ...]:
    """NetworkSpec options of the config's encoder for an env with this observation layout."""
    return encoder_options(config.encoder, observation, config.encoder_channels, config.encoder_features)


@dataclasses.dataclass(frozen=True)
class ActorCriticConfig(OffPolicyConfig):
    """An off-policy learner with an actor beside its critics (TD3, DDPG, SAC)."""

    actor_hidden: tuple[int, ...] = (256, 256)
    actor_lr: float = 3e-4
    critic_encoder: str = "separate"
    """With `encoder=cnn`: `separate` gives each critic its own CNN; `shared` gives the critics one
    CNN, trained by their summed loss, with a head each (as DrQ-v2 does): a TD3 or SAC update then
    runs two encoders fewer, at the price of critics whose features are no longer independent."""


def actor_spec(kind: str, config: ActorCriticConfig, obs_size: int, action_size: int,
               observation: ObservationLayout | None = None) -> NetworkSpec:
    """The actor of network kind `kind` (`navjax.agents.policy`); `observation`: the env's
    `ObservationLayout`, where `encoder="cnn"` finds its image."""
    return NetworkSpec(kind=kind, hidden=tuple(config.actor_hidden), observation_size=obs_size,
                       action_size=action_size, normalize_obs=config.normalize_obs,
                       options=network_options(config, observation))


def actor_and_critics(config: ActorCriticConfig, network: NetworkSpec) -> tuple[nn.Module, QEnsemble]:
    """(actor, critics) of a config and its actor spec; the critics read the observation as the actor does."""
    return build_module(network), QEnsemble(hidden=config.critic_hidden, num_critics=config.num_critics,
                                            layer_norm=config.critic_layer_norm, encoder=encoder_of(network),
                                            shared_encoder=config.critic_encoder == "shared")


@struct.dataclass
class TrainState:
    learner: Any
    """The algorithm's own state (`td3.TD3State`, `sac.SACState`, `dqn.DQNState`)."""
    buffer: replay.ReplayBuffer
    env_state: Any = world_field()
    normalizer: norm_lib.Normalizer
    exploration: Any = world_field()
    """Exploration noise state (`navjax.agents.exploration`), reset per episode."""
    key: jax.Array
    iteration: jax.Array
    env: Any = static_field()
    """The batched env the worlds live in."""
    config: OffPolicyConfig = static_field()
    noise: str = static_field()
    """The exploration kind, which says how `exploration` is reset (`none`: no noise state)."""
    actions: tuple | None = static_field()
    """(K, A) env actions of a discrete learner (DQN): it acts, and the replay stores, indices into
    them; None: continuous actions in [-1, 1]^A."""
    window: Any = world_field(default=None)
    """With n-step returns: the last n steps of every world (`Step`, leaves (N, n, ...), oldest first)."""


@struct.dataclass
class Step:
    """One env step of every world, as the n-step window keeps it."""

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    terminated: jax.Array  # 1 where the step ended its episode for real
    ended: jax.Array  # 1 where the step ended its episode (termination or time-out)
    next_obs: jax.Array  # the true next observation (info['last_obs'])
    dropped: jax.Array  # 1 where the world went non-finite in this step (info['nan_reset'])


def nstep_transition(window: Step, gamma: float) -> tuple[Transition, jax.Array]:
    """The n-step transition that starts at the oldest step of `window` (leaves (N, n, ...)), and
    whether it is valid (N,).

    With m the index of the first step in the window that ends its episode (n - 1 if none does):
    reward = sum_{k <= m} gamma^k r_k, next_obs = next_obs_m, and discount = gamma^m (0 if step m
    terminated), so the learners' target r + gamma * discount * Q(next_obs) bootstraps with
    gamma^(m + 1). n = 1 gives the one-step transition.

    A step where the world went non-finite (`dropped`; `navjax.wrappers` reports it as a time-out
    with reward 0 and its own start as next_obs) is not a step: the transition stops before it,
    bootstrapping from that observation with gamma^m, and is invalid when it is the oldest step."""
    n = window.reward.shape[1]
    ended = window.ended > 0
    alive_before = jnp.cumprod(jnp.concatenate([jnp.ones_like(window.ended[:, :1]), 1.0 - window.ended[:, :-1]],
                                               axis=1), axis=1)
    powers = gamma ** jnp.arange(n, dtype=jnp.float32)
    reward = jnp.sum(powers * window.reward * alive_before, axis=1)
    last = jnp.where(jnp.any(ended, axis=1), jnp.argmax(ended, axis=1), n - 1)
    pick = lambda x: jnp.take_along_axis(x, last.reshape((-1, 1) + (1,) * (x.ndim - 2)), axis=1)[:, 0]  # noqa: E731
    dropped = pick(window.dropped) > 0
    discount = jnp.where(dropped, powers[jnp.maximum(last - 1, 0)], powers[last] * (1.0 - pick(window.terminated)))
    transition = Transition(obs=window.obs[:, 0], action=window.action[:, 0], reward=reward, discount=discount,
                            next_obs=pick(window.next_obs))
    return transition, ~(dropped & (last == 0))


def check(config: OffPolicyConfig) -> None:
    """One-line ValueErrors for settings the loop cannot run with on this many devices."""
    check_positive(config, "num_envs", "chunk_iterations", "updates_per_step", "batch_size", "n_step")
    if not 0.0 <= config.priority_alpha <= 1.0 or not 0.0 <= config.priority_beta <= 1.0:
        raise ValueError(f"priority-alpha={config.priority_alpha}, priority-beta={config.priority_beta}; "
                         f"both must be in [0, 1]")
    check_divisible(config, jax.device_count(), "num_envs", "batch_size", "buffer_capacity")
    if config.buffer_capacity < config.num_envs:
        raise ValueError(f"buffer-capacity={config.buffer_capacity} is smaller than one step of "
                         f"num-envs={config.num_envs} worlds")
    if config.warmup_steps > config.buffer_capacity:
        raise ValueError(f"warmup-steps={config.warmup_steps} exceeds buffer-capacity={config.buffer_capacity}: "
                         f"warm-up would never end")


def env_action(state: TrainState, action: jax.Array) -> jax.Array:
    return action if state.actions is None else jnp.asarray(state.actions)[action]


def random_action(state: TrainState, key: jax.Array) -> jax.Array:
    if state.actions is None:
        return jax.random.uniform(key, (state.config.num_envs, state.env.action_size), minval=-1.0, maxval=1.0)
    return jax.random.randint(key, (state.config.num_envs,), 0, len(state.actions))


def init(key: jax.Array, env: Env, config: OffPolicyConfig, init_learner: Callable[..., Any], noise: str = "none",
         actions: tuple | None = None) -> TrainState:
    """Fresh worlds of the batched `env`, an empty replay and `init_learner(key, config, obs_size,
    action_size, observation=layout)`'s networks."""
    learner_key, env_key, key = jax.random.split(key, 3)
    env_state = env.reset(env_key)
    obs_size = env_state.obs.shape[-1]
    stored = jnp.zeros(env.action_size) if actions is None else jnp.zeros((), jnp.int32)
    example = Transition(obs=jnp.zeros(obs_size), action=stored, reward=jnp.zeros(()),
                         discount=jnp.zeros(()), next_obs=jnp.zeros(obs_size))
    window = None
    if config.n_step > 1:
        zeros = lambda *shape: jnp.zeros((config.num_envs, config.n_step, *shape))  # noqa: E731
        window = Step(obs=zeros(obs_size), reward=zeros(), terminated=zeros(), ended=zeros(), next_obs=zeros(obs_size),
                      action=jnp.zeros((config.num_envs, config.n_step, *stored.shape), stored.dtype), dropped=zeros())
    buffer = replay.init(example, config.buffer_capacity, jax.device_count(), prioritized=config.prioritized,
                         codec=occupancy.replay_codec(env))  # None but for grid observations
    learner = init_learner(learner_key, config, env.observation_size, env.action_size, observation=layouts_of(env)[0])
    return TrainState(learner=learner, buffer=buffer, env_state=env_state, normalizer=norm_lib.init(obs_size),
                      exploration=exploration.init(noise, config.num_envs, env.action_size), key=key,
                      iteration=jnp.zeros((), jnp.int32), window=window, env=env, config=config, noise=noise,
                      actions=actions)


def collect(state: TrainState, action: jax.Array) -> tuple[TrainState, Any]:
    """Step every world with `action` and store its transitions (n-step ones with `n_step` > 1) ->
    (state with the new env, buffer, window and normaliser, the new env state)."""
    cfg = state.config
    obs = state.env_state.obs
    env_state = state.env.step(state.env_state, env_action(state, action))
    done = env_state.done
    truncated = env_state.info.get("truncation", jnp.zeros_like(done))
    next_obs = env_state.info.get("last_obs", env_state.obs)
    dropped = env_state.info.get("nan_reset", jnp.zeros_like(done))
    window = state.window
    reward = env_state.reward * cfg.reward_scale
    if cfg.n_step == 1:
        buffer = replay.add(state.buffer, Transition(obs=obs, action=action, reward=reward,
                                                     discount=1.0 - done * (1.0 - truncated), next_obs=next_obs),
                            valid=dropped == 0)
    else:  # the window's oldest step gets its n-step transition once the window is full
        step = Step(obs=obs, action=action, reward=reward, terminated=done * (1.0 - truncated),
                    ended=done, next_obs=next_obs, dropped=dropped)
        window = jax.tree.map(lambda w, x: jnp.concatenate([w[:, 1:], x[:, None]], axis=1), window, step)
        batch, valid = nstep_transition(window, cfg.gamma)
        # until the window first fills nothing enters (a mask, not a cond over the buffer; see replay.add)
        buffer = replay.add(state.buffer, batch, valid & (state.iteration + 1 >= cfg.n_step))
    normalizer = norm_lib.update(state.normalizer, obs) if cfg.normalize_obs else state.normalizer
    return state.replace(env_state=env_state, buffer=buffer, window=window, normalizer=normalizer), env_state


def normalizer(state: TrainState) -> norm_lib.Normalizer | None:
    """The normaliser the networks see (None: raw observations)."""
    return state.normalizer if state.config.normalize_obs else None


def iteration(state: TrainState, act: Callable, update: Callable) -> tuple[TrainState, dict]:
    """Step every world once (random actions during warm-up, `act`'s after), store the transitions
    and run `updates_per_step` `update`s on batches from the replay (none during warm-up).

    `act(learner, normalised obs (N, O), key, exploration) -> (actions, exploration)`;
    `update(learner, normalised batch, key, importance weights (B,)) -> (learner, scalar metrics,
    TD errors (B,))`."""
    cfg = state.config
    key, act_key, random_key, update_key = jax.random.split(state.key, 4)
    norm = normalizer(state)
    policy_action, noise_state = act(state.learner, norm_lib.apply(norm, state.env_state.obs), act_key,
                                     state.exploration)
    random = random_action(state, random_key)
    warm = state.buffer.size * jax.device_count() < cfg.warmup_steps
    action = jnp.where(warm, random, policy_action)
    collected, env_state = collect(state, action)
    buffer = collected.buffer
    noise_state = exploration.reset(state.noise, noise_state, env_state.done)

    # The scan carries only what an update changes: the learner and, with prioritized replay, the
    # sum-trees; the transitions are read-only here.
    def gradient_step(carry, k):
        learner_state, trees = carry
        sample_key, step_key = jax.random.split(k)
        if cfg.prioritized:
            view = buffer.replace(priorities=trees[0], max_priority=trees[1])
            progress = jnp.minimum(state.iteration / cfg.iterations, 1.0)
            beta = cfg.priority_beta + (1.0 - cfg.priority_beta) * progress
            sample, index, weights = replay.sample_prioritized(view, sample_key, cfg.batch_size, beta)
        else:
            sample, weights = replay.sample(buffer, sample_key, cfg.batch_size), jnp.ones(cfg.batch_size)
        sample = sample.replace(obs=norm_lib.apply(norm, sample.obs), next_obs=norm_lib.apply(norm, sample.next_obs))
        learner_state, metrics, td_error = update(learner_state, sample, step_key, weights)
        if cfg.prioritized:
            view = replay.set_priorities(view, index, td_error, cfg.priority_alpha)
            trees = (view.priorities, view.max_priority)
        return (learner_state, trees), metrics

    def train(carry):
        return jax.lax.scan(gradient_step, carry, jax.random.split(update_key, cfg.updates_per_step))

    def skip(carry):  # warm-up: nothing trained, every loss NaN
        losses = jax.eval_shape(train, carry)[1]
        return carry, jax.tree.map(lambda s: jnp.full(s.shape, jnp.nan, s.dtype), losses)

    trees = (buffer.priorities, buffer.max_priority) if cfg.prioritized else None
    (learner_state, trees), losses = jax.lax.cond(warm, skip, train, (state.learner, trees))
    if cfg.prioritized:
        buffer = buffer.replace(priorities=trees[0], max_priority=trees[1])
    state = collected.replace(learner=learner_state, buffer=buffer, exploration=noise_state, key=key,
                              iteration=state.iteration + 1)
    return state, {**episode_metrics(env_state.info), **losses}


def train_chunk(state: TrainState, act: Callable, update: Callable) -> tuple[TrainState, dict]:
    """`chunk_iterations` `iteration`s in one `lax.scan`, their metrics reduced to one scalar each."""
    state, metrics = jax.lax.scan(lambda s, _: iteration(s, act, update), state, None,
                                  length=state.config.chunk_iterations)
    return state, reduce_chunk(metrics)


def bundle(state: TrainState, params: Any) -> PolicyBundle:
    """The deterministic policy of the learner's policy network (`state.learner.network`) with `params`."""
    observation, action = layouts_of(state.env)
    return PolicyBundle(params=params, normalizer=state.normalizer, network=state.learner.network,
                        observation=observation, action=action)


def learned(state: TrainState) -> dict:
    return {"learner": arrays_of(state.learner), "normalizer": state.normalizer}


def with_learned(state: TrainState, learned: dict) -> TrainState:
    return state.replace(learner=state.learner.replace(**learned["learner"]), normalizer=learned["normalizer"])


def buffer_of(state: TrainState) -> replay.ReplayBuffer:
    return state.buffer


def with_buffer(state: TrainState, buffer: replay.ReplayBuffer) -> TrainState:
    return state.replace(buffer=buffer)


def make_agent(name: str, env: Env, config: OffPolicyConfig, start: Callable, train_chunk: Callable,
               policy: Callable, with_policy: Callable) -> Agent:
    """An off-policy `Agent` on `env` (a NavEnv, a batched env or any brax Env) running a learner's
    module-level `start(env, config, key)`, `train_chunk(state)`, `policy(state)` and
    `with_policy(state, bundle)`."""
    from navjax.wrappers import as_vec_env

    check(config)
    vec = as_vec_env(env, config.num_envs)
    network_options(config, layouts_of(vec)[0])  # an encoder the env cannot feed fails here, in one line
    steps_per_chunk = config.chunk_iterations * config.num_envs
    return Agent(name=name, config=config, env=vec, start=start, train_chunk=train_chunk,
                 policy=policy, steps_per_chunk=steps_per_chunk,
                 total_chunks=max(1, -(-config.total_steps // steps_per_chunk)), learned=learned,
                 with_learned=with_learned, with_policy=with_policy, replay=buffer_of, with_replay=with_buffer)

