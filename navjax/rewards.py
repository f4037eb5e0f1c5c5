"""Per-step navigation rewards from the source papers, plus navjax's own shaped reward.

Every reward is a pure function ``fn(inp: RewardInput, params) -> float32 scalar`` that
jits and vmaps (batch a ``RewardInput`` along axis 0 and ``jax.vmap(fn, in_axes=(0, None))``).
Constants live in a frozen params dataclass per reward; each field says where it comes from.
Paper ids refer to the files in ``shared/seeds/`` (000_, 001_, 003_, 004_).

Terminal steps: papers that write the reward as a *sum* of terms (000, 001, navjax) add the
terminal value to that step's shaping; papers that write it as a *case split* (003, 004) give
only the terminal value. If ``reached`` and ``collided`` are both set, ``reached`` wins: every
paper lists arrival first, and the code behind 001 checks success before collision.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class RewardInput:
    goal_dist: jax.Array          # distance robot->goal after the step (m)
    prev_goal_dist: jax.Array     # distance before the step (m)
    initial_goal_dist: jax.Array  # distance at episode start (m)
    heading_error: jax.Array      # angle from robot heading to goal direction, rad in [-pi, pi]
    v: jax.Array                  # linear velocity command applied this step (m/s)
    omega: jax.Array              # angular velocity command applied this step (rad/s)
    min_scan: jax.Array           # minimum lidar range this step (m, unnormalised)
    min_obstacle_dist: jax.Array  # clearance from robot footprint to nearest obstacle or wall (m), >=0
    reached: jax.Array            # bool, goal reached this step
    collided: jax.Array           # bool, collision this step
    v_max: jax.Array              # max linear speed (m/s)
    dt: jax.Array                 # control period (s)
    prev_omega: jax.Array         # angular velocity command of the step before (rad/s; 0 at an episode's start)
    omega_max: jax.Array          # max angular speed (rad/s)


def _f32(x) -> jax.Array:
    return jnp.asarray(x, jnp.float32)


def _flags(inp: RewardInput) -> tuple[jax.Array, jax.Array]:
    return jnp.asarray(inp.reached, bool), jnp.asarray(inp.collided, bool)


def _terminal(inp: RewardInput, goal: float, collision: float) -> jax.Array:
    reached, collided = _flags(inp)
    return jnp.where(reached, _f32(goal), jnp.where(collided, _f32(collision), _f32(0.0)))


def _is_terminal(inp: RewardInput) -> jax.Array:
    reached, collided = _flags(inp)
    return reached | collided


def _progress(inp: RewardInput) -> jax.Array:
    return _f32(inp.prev_goal_dist) - _f32(inp.goal_dist)


# --------------------------------------------------------------------------- paper 000


@dataclasses.dataclass(frozen=True)
class Ddpg000Params:
    """Paper 000, section 4.3 (composite reward table); all values are given there."""

    goal_reward: float = 1000.0       # R_succ
    collision_reward: float = -500.0  # R_coll
    step_reward: float = -0.1         # c_time ("e.g., -0.1")
    progress_weight: float = 2.0      # alpha
    safety_weight: float = 10.0       # beta
    safety_decay: float = 2.0         # lambda (1/m)
    safety_threshold: float = 0.5     # D_thresh (m)


def ddpg_000(inp: RewardInput, params: Ddpg000Params = Ddpg000Params()) -> jax.Array:
    """Paper 000 eq. r_t = r_goal + r_collision + r_step + r_progress + r_safety.

    r_progress = alpha * (d_{t-1} - d_t); r_safety = -beta * exp(-lambda * d_obs) when
    d_obs < D_thresh, with d_obs taken as ``min_obstacle_dist`` (the paper's "distance to the
    nearest obstacle"). The paper sums all terms, so terminal steps keep the shaping.
    """
    d_obs = _f32(inp.min_obstacle_dist)
    safety = jnp.where(
        d_obs < params.safety_threshold,
        -params.safety_weight * jnp.exp(-params.safety_decay * d_obs),
        0.0,
    )
    shaping = params.step_reward + params.progress_weight * _progress(inp) + safety
    return _f32(shaping + _terminal(inp, params.goal_reward, params.collision_reward))


# --------------------------------------------------------------------------- paper 001


@dataclasses.dataclass(frozen=True)
class DrlnavA001Params:
    """Paper 001, eq. (10) and Algorithm 1 (reward "A" of turtlebot3_drlnav).

    ``linear_scale`` is the k of r_vlinear; the paper leaves it unspecified, and 10 is the
    value in the public turtlebot3_drlnav code the paper runs. Everything else is in the paper.
    """

    goal_reward: float = 2500.0       # r_terminal on success
    collision_reward: float = -2000.0 # r_terminal on collision
    obstacle_penalty: float = -20.0   # r_obstacle
    obstacle_threshold: float = 0.22  # m, on min(L) (lidar scan)
    linear_scale: float = 10.0        # k (not in the paper, see above)
    offset: float = 1.0               # r_offset, subtracted every step


def drlnav_a_001(inp: RewardInput, params: DrlnavA001Params = DrlnavA001Params()) -> jax.Array:
    """Paper 001 eq. (10):
    r = -|theta_goal| + (2 d0 / (d0 + d) - 1) + r_obstacle - ((v_max - v) k)^2 - omega^2
        - r_offset + r_terminal.

    r_obstacle fires on the minimum lidar range (``min_scan``) as in Algorithm 1 line 6.
    The terminal value is added to the shaping (Algorithm 1 line 20).
    """
    d0, d = _f32(inp.initial_goal_dist), _f32(inp.goal_dist)
    r_yaw = -jnp.abs(_f32(inp.heading_error))
    r_distance = 2.0 * d0 / jnp.maximum(d0 + d, 1e-6) - 1.0
    r_obstacle = jnp.where(_f32(inp.min_scan) < params.obstacle_threshold, params.obstacle_penalty, 0.0)
    r_vlinear = -(((_f32(inp.v_max) - _f32(inp.v)) * params.linear_scale) ** 2)
    r_vangular = -(_f32(inp.omega) ** 2)
    shaping = r_yaw + r_distance + r_obstacle + r_vlinear + r_vangular - params.offset
    return _f32(shaping + _terminal(inp, params.goal_reward, params.collision_reward))


# --------------------------------------------------------------------------- paper 003


@dataclasses.dataclass(frozen=True)
class SacR1003Params:
    """Paper 003, Table I (reward function 1)."""

    goal_reward: float = 100.0      # r_arrive
    collision_reward: float = -10.0 # r_collide


def sac_r1_003(inp: RewardInput, params: SacR1003Params = SacR1003Params()) -> jax.Array:
    """Paper 003 reward function 1: sparse, +r_arrive / r_collide on terminal steps, 0 otherwise."""
    return _f32(_terminal(inp, params.goal_reward, params.collision_reward))


@dataclasses.dataclass(frozen=True)
class SacR2003Params:
    """Paper 003, Table II and eqs. (5)-(7) (reward function 2).

    ``angle_full_scale`` is the 180 of "Angle reward = 180 - Heading" (degrees); set it to pi
    to work in radians instead. Note that with the paper's numbers the angle term alone can
    reach 3 * 180 = 540 per step, far above r_arrive; kept as written for reproduction.
    """

    goal_reward: float = 100.0       # r_arrive
    collision_reward: float = -500.0 # r_collide
    distance_weight: float = 100.0   # "100 * distance", eq. (5)
    angle_weight: float = 3.0        # "3 * angle", eq. (5)
    angle_full_scale: float = 180.0  # eq. (7), degrees


def sac_r2_003(inp: RewardInput, params: SacR2003Params = SacR2003Params()) -> jax.Array:
    """Paper 003 eq. (5): r_arrive | r_collide on terminal steps, else
    100 * (d_{t-1} - d_t) + 3 * (180 - |heading|), heading in degrees.

    "Heading" is read as the absolute heading error to the goal (the sign-free reading under
    which 180 - heading is largest when facing the goal). Case split: terminal steps get only
    the terminal value.
    """
    heading = jnp.abs(_f32(inp.heading_error)) * (params.angle_full_scale / math.pi)
    shaping = (params.distance_weight * _progress(inp)
               + params.angle_weight * (params.angle_full_scale - heading))
    terminal = _terminal(inp, params.goal_reward, params.collision_reward)
    return _f32(jnp.where(_is_terminal(inp), terminal, shaping))


# --------------------------------------------------------------------------- paper 004


@dataclasses.dataclass(frozen=True)
class Progress004Params:
    """Paper 004, section IV reward r(s_t, a_t).

    The paper gives the form but none of the values. Chosen here: r_arrive = +100,
    r_collision = -100, c_r = 10 /m (a 5 m approach then totals ~50, half the arrival bonus).
    """

    goal_reward: float = 100.0       # r_arrive (chosen)
    collision_reward: float = -100.0 # r_collision (chosen)
    progress_weight: float = 10.0    # c_r (chosen)


def progress_004(inp: RewardInput, params: Progress004Params = Progress004Params()) -> jax.Array:
    """Paper 004: r_arrive if arrived, r_collision if collided, else c_r (d_{t-1} - d_t).

    Case split: terminal steps get only the terminal value.
    """
    terminal = _terminal(inp, params.goal_reward, params.collision_reward)
    return _f32(jnp.where(_is_terminal(inp), terminal, params.progress_weight * _progress(inp)))


# --------------------------------------------------------------------------- navjax


@dataclasses.dataclass(frozen=True)
class NavjaxParams:
    """navjax's shaped reward; no paper, every value chosen here.

    ``progress_weight`` is c: a full-speed step straight at the goal earns about c. At 0.2 a
    typical 3 m approach at TurtleBot3 speed (0.22 m/s, 5 Hz) earns ~14, comparable to the
    terminal +10; with 0.05 TD3 learned to stand still in `arena` (the collision penalty
    dominated). The step penalty (-0.01) makes idling cost. The proximity penalty ramps
    linearly from 0 at ``proximity_threshold`` (0.25 m) clearance to ``-proximity_weight``
    (0.2) at contact, as large as the best progress per step, so grazing obstacles never pays.
    ``turn_change_weight`` (off by default) charges a change of the turn command:
    -w |omega_t - omega_{t-1}| / (2 omega_max), w for a full swing from one turn limit to the
    other, so turning left and right on alternate steps (standing where the two look alike) costs.
    """

    goal_reward: float = 10.0
    collision_reward: float = -10.0
    progress_weight: float = 0.2      # c
    step_reward: float = -0.01
    proximity_weight: float = 0.2
    proximity_threshold: float = 0.25  # m, on min_obstacle_dist
    turn_change_weight: float = 0.0


def navjax(inp: RewardInput, params: NavjaxParams = NavjaxParams()) -> jax.Array:
    """r = c (d_{t-1} - d_t) / (v_max dt) + r_step - w max(0, 1 - clearance / D)
    - w_turn |omega_t - omega_{t-1}| / (2 omega_max) + r_terminal.

    Progress is normalised by the farthest the robot can move in one step, so c does not
    depend on the robot's speed or control rate. The terminal value is added to the shaping.
    """
    max_step = jnp.maximum(_f32(inp.v_max) * _f32(inp.dt), 1e-6)
    progress = params.progress_weight * _progress(inp) / max_step
    closeness = jnp.clip(1.0 - _f32(inp.min_obstacle_dist) / params.proximity_threshold, 0.0, 1.0)
    swing = jnp.abs(_f32(inp.omega) - _f32(inp.prev_omega)) / (2.0 * jnp.maximum(_f32(inp.omega_max), 1e-6))
    shaping = progress + params.step_reward - params.proximity_weight * closeness - params.turn_change_weight * swing
    return _f32(shaping + _terminal(inp, params.goal_reward, params.collision_reward))


# --------------------------------------------------------------------------- registry


@dataclasses.dataclass(frozen=True)
class RewardSpec:
    name: str
    paper: str  # seed file id, e.g. "001"; "" for navjax's own
    fn: Callable[[RewardInput, Any], jax.Array]
    params_cls: type
    description: str


REWARDS: dict[str, RewardSpec] = {
    spec.name: spec
    for spec in (
        RewardSpec("ddpg_000", "000", ddpg_000, Ddpg000Params,
                   "+1000 goal, -500 collision, -0.1/step, 2*progress, -10exp(-2d) within 0.5 m"),
        RewardSpec("drlnav_a_001", "001", drlnav_a_001, DrlnavA001Params,
                   "TurtleBot3 drlnav reward A: yaw, distance, obstacle, velocity terms; +2500/-2000"),
        RewardSpec("sac_r1_003", "003", sac_r1_003, SacR1003Params,
                   "sparse: +100 arrive / -10 collide, 0 otherwise"),
        RewardSpec("sac_r2_003", "003", sac_r2_003, SacR2003Params,
                   "+100 arrive / -500 collide, else 100*progress + 3*(180 - |heading deg|)"),
        RewardSpec("progress_004", "004", progress_004, Progress004Params,
                   "r_arrive / r_collision, else c_r*(d_{t-1} - d_t)"),
        RewardSpec("navjax", "", navjax, NavjaxParams,
                   "+10/-10 terminal, speed-normalised progress, -0.01/step, near-wall penalty"),
    )
}


def make_reward(name: str, **overrides: float) -> Callable[[RewardInput], jax.Array]:
    """The reward ``name`` with its default params, updated by ``overrides``, bound in."""
    if name not in REWARDS:
        raise ValueError(f"unknown reward {name!r}; allowed: {', '.join(sorted(REWARDS))}")
    spec = REWARDS[name]
    allowed = [f.name for f in dataclasses.fields(spec.params_cls)]
    for key in overrides:
        if key not in allowed:
            raise ValueError(f"unknown parameter {key!r} for reward {name!r}; allowed: {', '.join(allowed)}")
    params = spec.params_cls(**overrides)
    fn = spec.fn

    def reward(inp: RewardInput) -> jax.Array:
        return fn(inp, params)

    return reward
