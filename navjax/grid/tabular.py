"""Tabular Q-learning and SARSA on `navjax.grid` worlds (paper 002, Algorithm 1 and Eq. 3).

    Q-learning: Q(s, a) <- Q(s, a) + beta [r + gamma max_a' Q(s', a') - Q(s, a)]
    SARSA:      Q(s, a) <- Q(s, a) + beta [r + gamma Q(s', a') - Q(s, a)],  a' ~ eps-greedy(Q(s', .))

The state is the robot's cell. Each step costs -1; a move into an obstacle or off the grid
leaves the robot in place (and costs its -1); reaching the goal ends the episode (the goal's
values stay 0). An episode also ends after `max_episode_steps` moves, which bootstraps as any
other step. Epsilon falls linearly from `epsilon_start` to `epsilon_final` over the first
`explore_fraction` of the steps (ties between equal Q-values broken at random); by default it is
0 and exploration comes from the optimistic zero start values (see `TabularConfig.epsilon_start`);
`PAPER` is the epsilon-greedy setting of Table I's paper rows. `train` is one learner on one
instance; jit and vmap it over instances and seeds (`navjax.grid.learn`).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from navjax.grid.world import GridInstance, can_move, cell_index, moves

ALGORITHMS = ("q_learning", "sarsa")


@dataclasses.dataclass(frozen=True)
class TabularConfig:
    algorithm: str = "q_learning"
    """`q_learning` or `sarsa`."""
    beta: float = 1.0
    """Step size; 1 is exact in these deterministic worlds."""
    gamma: float = 0.99
    epsilon_start: float = 0.0
    """0: exploration comes from the zero start values alone, which are optimistic under -1 per
    step (each untried action looks best until tried). SARSA's a' is then the greedy action and its
    update equals Q-learning's; with epsilon > 0 SARSA learns the epsilon-greedy policy's values and
    its greedy path can be longer (on Table I's grids, 63 of 80 runs optimal at 0.01)."""
    epsilon_final: float = 0.0
    """Epsilon after the decay (a floor > 0 keeps exploring to the end)."""
    explore_fraction: float = 1.0
    """Fraction of `steps` over which epsilon falls to `epsilon_final`."""
    steps: int = 8_000
    """Steps of training (every walker moves once per step)."""
    walkers: int = 32
    """Walkers sharing the table, each in its own episode (1: the sequential textbook loop)."""
    exploring_starts: bool = False
    """Episodes start on a random free cell (exploring starts); False: always at the start (on
    Table I's 30 x 30 and 40 x 40 grids, starting at the start converged far sooner)."""
    max_episode_steps: int = 400
    """Moves before an episode restarts from the start; 0: 2 (height + width) of the instance."""
    connectivity: int = 4

    def validate(self) -> "TabularConfig":
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm={self.algorithm!r}; allowed: {', '.join(ALGORITHMS)}")
        if not 0.0 < self.beta <= 1.0:
            raise ValueError(f"beta={self.beta}; must be in (0, 1]")
        if not 0.0 <= self.epsilon_final <= self.epsilon_start <= 1.0:
            raise ValueError(f"epsilon_start={self.epsilon_start}, epsilon_final={self.epsilon_final}; "
                             f"need 0 <= final <= start <= 1")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma={self.gamma}; must be in [0, 1]")
        if min(self.steps, self.walkers) < 1 or self.max_episode_steps < 0:
            raise ValueError(f"steps={self.steps}, max_episode_steps={self.max_episode_steps}, "
                             f"walkers={self.walkers}; need steps, walkers >= 1 and max_episode_steps >= 0")
        moves(self.connectivity)
        return self


PAPER = TabularConfig(beta=0.5, gamma=0.99, epsilon_start=0.1, epsilon_final=0.1, steps=16_000)
"""Table I's paper setting, for Q-learning and SARSA alike (`algorithm` aside): epsilon-greedy
with a constant epsilon 0.1 and step size 0.5 (the paper's Algorithm 1 asks for epsilon > 0 and
beta in (0, 1] and gives neither; 0.1 and 0.5 are Sutton and Barto's grid-world examples'), gamma
0.99, zero start values, 32 walkers x 16 000 steps per run."""


def epsilon(config: TabularConfig, t: jax.Array, decay: int) -> jax.Array:
    """Epsilon at step `t`: linear from `epsilon_start` to `epsilon_final` over `decay` steps."""
    progress = jnp.minimum(t / decay, 1.0)
    return config.epsilon_start + (config.epsilon_final - config.epsilon_start) * progress


def successors(instance: GridInstance, connectivity: int = 4) -> jax.Array:
    """(cells, actions) int32: the cell index each move leads to on the static map (a blocked
    move stays put). Stepping is then one gather."""
    rows, cols = instance.free.shape
    cells = jnp.stack(jnp.meshgrid(jnp.arange(rows), jnp.arange(cols), indexing="ij"), axis=-1).reshape(-1, 1, 2)
    table = jnp.asarray(moves(connectivity))[None]
    target = jnp.where(can_move(instance.free, cells, table)[..., None], cells + table, cells)
    return cell_index(target, cols).astype(jnp.int32)


def td_update(q: jax.Array, state: jax.Array, action: jax.Array, reward: jax.Array, next_state: jax.Array,
              next_action: jax.Array, terminal: jax.Array, beta: float, gamma: float, sarsa: jax.Array | bool
              ) -> jax.Array:
    """Q-learning (`sarsa` False) or SARSA updates of the table `q` (S, A) for a batch of
    transitions (W,), all computed from `q` as given (where two share (s, a), one is written).
    `sarsa` may be traced, so one compiled program runs both algorithms side by side."""
    next_values = q[next_state]
    chosen = jnp.take_along_axis(next_values, next_action[..., None], axis=-1)[..., 0]
    bootstrap = jnp.where(sarsa, chosen, jnp.max(next_values, axis=-1))
    target = reward + gamma * jnp.where(terminal, 0.0, bootstrap)
    return q.at[state, action].set(q[state, action] + beta * (target - q[state, action]))


def epsilon_greedy(values: jax.Array, tie: jax.Array, explore: jax.Array, epsilon: jax.Array) -> jax.Array:
    """Per row of `values` (W, A): with probability epsilon a uniformly random action, else a
    greedy one, ties broken at random. `tie` and `explore` (W,) are uniform draws in [0, 1)."""
    num_actions = values.shape[-1]
    # Among the tied maxima take the first at or after a random offset (cyclically).
    offset = jnp.floor(tie * num_actions)[:, None]
    rank = jnp.mod(jnp.arange(num_actions)[None] - offset, num_actions)
    greedy = jnp.argmin(jnp.where(values == jnp.max(values, axis=-1, keepdims=True), rank, num_actions), axis=-1)
    random = jnp.minimum(jnp.floor(explore / jnp.maximum(epsilon, 1e-12) * num_actions), num_actions - 1)
    return jnp.where(explore < epsilon, random.astype(jnp.int32), greedy.astype(jnp.int32))


@struct.dataclass
class Walkers:
    q: jax.Array  # (cells, actions), shared by the walkers
    state: jax.Array  # (W,) cell index
    action: jax.Array  # (W,)
    steps: jax.Array  # (W,) moves in the current episode
    episodes: jax.Array  # () episodes that reached the goal
    rng: jax.Array  # (4,) uint32 state of XLA's Philox generator


def uniforms(rng: jax.Array, shape: tuple[int, ...]) -> tuple[jax.Array, jax.Array]:
    """(new state, uniform floats in [0, 1) of `shape`) from XLA's Philox bit generator: several
    times cheaper per number on CPU than threefry keys, which dominated a walker's step."""
    rng, bits = jax.lax.rng_bit_generator(rng, shape, dtype=jnp.uint32, algorithm=jax.lax.RandomAlgorithm.RNG_PHILOX)
    return rng, (bits >> 8).astype(jnp.float32) * (1.0 / (1 << 24))


def train(instance: GridInstance, key: jax.Array, config: TabularConfig, sarsa: jax.Array | bool | None = None
          ) -> tuple[jax.Array, jax.Array]:
    """(Q table (cells, actions), episodes that reached the goal) after `config.steps` steps.

    `config.walkers` walkers share the table, each running its own episodes from the start: per
    step each applies its update to the table as it was before the step, and where two update the
    same (s, a) one of them wins (with beta = 1 in these deterministic worlds Q-learning's two
    values are equal). One walker is the textbook sequential algorithm. `sarsa` (possibly
    traced) overrides `config.algorithm`."""
    config.validate()
    sarsa = config.algorithm == "sarsa" if sarsa is None else sarsa
    cols = instance.free.shape[1]
    succ = successors(instance, config.connectivity)
    num_actions, count = succ.shape[1], config.walkers
    goal, start = cell_index(instance.goal, cols), cell_index(instance.start, cols)
    decay = max(1, int(config.explore_fraction * config.steps))
    limit = config.max_episode_steps or 2 * jnp.sum(instance.size)
    free_cells = jnp.argsort(~instance.free.reshape(-1))  # free cell indices first
    free_count = jnp.sum(instance.free)

    def begin_at(u):
        if not config.exploring_starts:
            return jnp.full(u.shape, start, jnp.int32)
        return free_cells[jnp.minimum((u * free_count).astype(jnp.int32), free_count - 1)].astype(jnp.int32)

    q0 = jnp.zeros((succ.shape[0], num_actions), jnp.float32)
    rng, u = uniforms(jax.random.bits(key, (4,), jnp.uint32), (3, count))
    s0 = begin_at(u[2])
    init = Walkers(q=q0, state=s0, action=epsilon_greedy(q0[s0], u[0], u[1], config.epsilon_start),
                   steps=jnp.zeros(count, jnp.int32), episodes=jnp.zeros((), jnp.int32), rng=rng)

    def step(w: Walkers, t):
        eps = epsilon(config, t, decay)
        rng, u = uniforms(w.rng, (5, count))
        s_next = succ[w.state, w.action]
        at_goal = s_next == goal
        next_action = epsilon_greedy(w.q[s_next], u[0], u[1], eps)
        q = td_update(w.q, w.state, w.action, -1.0, s_next, next_action, at_goal, config.beta, config.gamma, sarsa)
        steps = w.steps + 1
        ended = at_goal | (steps >= limit)
        fresh = begin_at(u[4])
        restart = epsilon_greedy(q[fresh], u[2], u[3], eps)
        return Walkers(q=q, state=jnp.where(ended, fresh, s_next), action=jnp.where(ended, restart, next_action),
                       steps=jnp.where(ended, 0, steps), episodes=w.episodes + jnp.sum(at_goal), rng=rng), None

    walkers, _ = jax.lax.scan(step, init, jnp.arange(config.steps, dtype=jnp.float32))
    return walkers.q, walkers.episodes


def greedy_path(instance: GridInstance, q: jax.Array, connectivity: int = 4, limit: int | None = None
                ) -> tuple[jax.Array, jax.Array]:
    """(moves taken, reached goal) following argmax Q from the start, for at most `limit` moves
    (default: the number of cells, enough for any path without a loop)."""
    cols = instance.free.shape[1]
    succ = successors(instance, connectivity)
    goal = cell_index(instance.goal, cols)
    limit = limit or instance.free.size

    def step(carry, _):
        s, done, count = carry
        new = jnp.where(done, s, succ[s, jnp.argmax(q[s])])
        return (new, done | (new == goal), count + (~done).astype(jnp.int32)), None

    start = cell_index(instance.start, cols)
    (_, done, count), _ = jax.lax.scan(step, (start, start == goal, jnp.zeros((), jnp.int32)), None, length=limit)
    return count, done
