"""Tests for navjax.rewards: hand-computed values per paper, terminals, jit/vmap, errors."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from navjax import rewards as R
from navjax.rewards import RewardInput, make_reward

ALL_NAMES = ["ddpg_000", "drlnav_a_001", "sac_r1_003", "sac_r2_003", "progress_004", "navjax"]


def make_input(**kw) -> RewardInput:
    """A mid-episode step: 0.1 m of progress, far from obstacles, TurtleBot3 limits."""
    base = dict(
        goal_dist=2.0, prev_goal_dist=2.1, initial_goal_dist=3.0, heading_error=0.3,
        v=0.15, omega=0.5, min_scan=1.0, min_obstacle_dist=1.0,
        reached=False, collided=False, v_max=0.22, dt=0.1, prev_omega=0.5, omega_max=2.84,
    )
    base.update(kw)
    fields = {k: jnp.asarray(v, bool if k in ("reached", "collided") else jnp.float32)
              for k, v in base.items()}
    return RewardInput(**fields)


def value(name, **kw):
    overrides = kw.pop("overrides", {})
    return float(make_reward(name, **overrides)(make_input(**kw)))


def close(expected):
    return pytest.approx(expected, rel=1e-5, abs=1e-5)


# --------------------------------------------------------------------------- ddpg_000


def test_ddpg_000_free_space():
    expected = -0.1 + 2.0 * (2.1 - 2.0)
    assert value("ddpg_000") == close(expected)


def test_ddpg_000_moving_away():
    expected = -0.1 + 2.0 * (2.0 - 2.3)
    assert value("ddpg_000", prev_goal_dist=2.0, goal_dist=2.3) == close(expected)


def test_ddpg_000_safety_penalty_inside_threshold():
    expected = -0.1 + 2.0 * 0.1 - 10.0 * math.exp(-2.0 * 0.3)
    assert value("ddpg_000", min_obstacle_dist=0.3) == close(expected)


def test_ddpg_000_safety_uses_clearance_not_scan():
    # Threshold is strict: exactly 0.5 m clearance gets no penalty; min_scan plays no part.
    assert value("ddpg_000", min_obstacle_dist=0.5, min_scan=0.1) == close(-0.1 + 0.2)
    expected = -0.1 + 0.2 - 10.0 * math.exp(-2.0 * 0.49)
    assert value("ddpg_000", min_obstacle_dist=0.49) == close(expected)


def test_ddpg_000_terminals_add_to_shaping():
    assert value("ddpg_000", reached=True) == close(1000.0 - 0.1 + 0.2)
    expected = -500.0 - 0.1 + 0.2 - 10.0 * math.exp(0.0)
    assert value("ddpg_000", collided=True, min_obstacle_dist=0.0) == close(expected)


# --------------------------------------------------------------------------- drlnav_a_001


def test_drlnav_a_001_hand_computed():
    expected = (-abs(0.3) + (2 * 3.0 / (3.0 + 2.0) - 1)
                - ((0.22 - 0.15) * 10) ** 2 - 0.5 ** 2 - 1)
    assert expected == pytest.approx(-1.84)
    assert value("drlnav_a_001") == close(expected)


def test_drlnav_a_001_sign_symmetric_and_uses_scan():
    expected = -abs(-1.2) + (2 * 3.0 / (3.0 + 4.5) - 1) - 20 - ((0.22 - 0.0) * 10) ** 2 - (-1.5) ** 2 - 1
    got = value("drlnav_a_001", heading_error=-1.2, goal_dist=4.5, min_scan=0.2, v=0.0, omega=-1.5)
    assert got == close(expected)


def test_drlnav_a_001_obstacle_ignores_clearance():
    # Obstacle term reads min(L) (lidar), so a small footprint clearance alone does nothing.
    assert value("drlnav_a_001", min_obstacle_dist=0.05, min_scan=0.5) == close(-1.84)
    assert value("drlnav_a_001", min_scan=0.22) == close(-1.84)
    assert value("drlnav_a_001", min_scan=0.21) == close(-1.84 - 20)


def test_drlnav_a_001_full_speed_at_goal_direction():
    # v = v_max, no turn, facing the goal, at the goal: only the offset and the +1 distance term.
    expected = -0.0 + (2 * 3.0 / (3.0 + 0.0) - 1) - 0.0 - 0.0 - 1
    assert value("drlnav_a_001", heading_error=0.0, goal_dist=0.0, v=0.22, omega=0.0) == close(expected)


def test_drlnav_a_001_terminals_add_to_shaping():
    assert value("drlnav_a_001", reached=True) == close(2500 - 1.84)
    assert value("drlnav_a_001", collided=True, min_scan=0.1) == close(-2000 - 1.84 - 20)


# --------------------------------------------------------------------------- sac_r1_003


def test_sac_r1_003_sparse():
    assert value("sac_r1_003") == 0.0
    assert value("sac_r1_003", prev_goal_dist=5.0, goal_dist=0.5, min_obstacle_dist=0.0) == 0.0
    assert value("sac_r1_003", reached=True) == close(100.0)
    assert value("sac_r1_003", collided=True) == close(-10.0)
    assert value("sac_r1_003", reached=True, collided=True) == close(100.0)


# --------------------------------------------------------------------------- sac_r2_003


def test_sac_r2_003_degrees():
    expected = 100 * (2.1 - 2.0) + 3 * (180 - 0.3 * 180 / math.pi)
    assert value("sac_r2_003") == close(expected)


def test_sac_r2_003_heading_sign_and_backwards():
    expected = 100 * (2.0 - 2.2) + 3 * (180 - 90)
    got = value("sac_r2_003", prev_goal_dist=2.0, goal_dist=2.2, heading_error=-math.pi / 2)
    assert got == close(expected)
    assert value("sac_r2_003", heading_error=math.pi, goal_dist=2.1) == close(0.0)


def test_sac_r2_003_radians_override():
    expected = 100 * 0.1 + 3 * (math.pi - 0.3)
    assert value("sac_r2_003", overrides={"angle_full_scale": math.pi}) == close(expected)


def test_sac_r2_003_terminal_only():
    assert value("sac_r2_003", reached=True) == close(100.0)
    assert value("sac_r2_003", collided=True) == close(-500.0)


# --------------------------------------------------------------------------- progress_004


def test_progress_004_shaping():
    assert value("progress_004") == close(10 * (2.1 - 2.0))
    assert value("progress_004", prev_goal_dist=2.0, goal_dist=2.05) == close(10 * (2.0 - 2.05))
    assert value("progress_004", overrides={"progress_weight": 3.0}) == close(3 * 0.1)


def test_progress_004_terminal_only():
    assert value("progress_004", reached=True) == close(100.0)
    assert value("progress_004", collided=True) == close(-100.0)
    assert value("progress_004", collided=True, overrides={"collision_reward": -7.0}) == close(-7.0)


# --------------------------------------------------------------------------- navjax


def test_navjax_full_speed_step_gives_c():
    expected = 0.2 * (0.22 * 0.1) / (0.22 * 0.1) - 0.01
    assert value("navjax", prev_goal_dist=2.0, goal_dist=2.0 - 0.022) == close(expected)
    # Other robot / rate: still c per full-speed step.
    got = value("navjax", prev_goal_dist=2.0, goal_dist=2.0 - 0.7 * 0.05, v_max=0.7, dt=0.05)
    assert got == close(expected)


def test_navjax_partial_and_backwards():
    assert value("navjax", prev_goal_dist=2.0, goal_dist=2.0 - 0.011) == close(0.2 * 0.5 - 0.01)
    assert value("navjax", prev_goal_dist=2.0, goal_dist=2.022) == close(-0.2 - 0.01)


def test_navjax_proximity_penalty():
    base = 0.2 * 0.1 / 0.022 - 0.01
    assert value("navjax", min_obstacle_dist=0.25) == close(base)
    assert value("navjax", min_obstacle_dist=0.4) == close(base)
    assert value("navjax", min_obstacle_dist=0.05) == close(base - 0.2 * (1 - 0.05 / 0.25))
    assert value("navjax", min_obstacle_dist=0.0) == close(base - 0.2)


def test_navjax_proximity_is_monotone_and_bounded():
    clearances = jnp.linspace(0.0, 0.4, 41)
    fn = make_reward("navjax")
    vals = np.array([float(fn(make_input(min_obstacle_dist=c))) for c in clearances])
    assert np.all(np.diff(vals) >= -1e-7)
    base = 0.2 * 0.1 / 0.022 - 0.01
    assert vals.min() == close(base - 0.2)
    assert vals.max() == close(base)


def test_navjax_terminals_add_to_shaping():
    step = dict(prev_goal_dist=2.0, goal_dist=2.0 - 0.022)
    assert value("navjax", reached=True, **step) == close(10.0 + 0.2 - 0.01)
    assert value("navjax", collided=True, min_obstacle_dist=0.0, **step) == close(-10.0 + 0.2 - 0.01 - 0.2)
    got = value("navjax", reached=True, overrides={"goal_reward": 3.0}, **step)
    assert got == close(3.0 + 0.2 - 0.01)


def test_navjax_turn_change_penalty():
    base = value("navjax")
    assert value("navjax", omega=2.0, prev_omega=-2.0, omega_max=2.0) == close(base)  # off by default
    swing = dict(omega=2.0, prev_omega=-2.0, omega_max=2.0, overrides={"turn_change_weight": 0.1})
    assert value("navjax", **swing) == close(base - 0.1)  # a full swing costs the weight
    half = dict(omega=1.0, prev_omega=0.0, omega_max=2.0, overrides={"turn_change_weight": 0.1})
    assert value("navjax", **half) == close(base - 0.025)


def test_env_charges_the_turn_change_between_its_own_commands():
    """The env hands the reward the previous step's turn command: with the term on, a step that
    swings from a full left turn to a full right one earns w less than with it off."""
    from navjax import make_env

    rewards = []
    for weight in (0.0, 0.5):
        env = make_env("arena", reward_overrides=(("turn_change_weight", weight),))
        state = env.reset(jax.random.PRNGKey(3))
        step = jax.jit(env.step)
        left, right = jnp.array([0.0, 1.0]), jnp.array([0.0, -1.0])
        state = step(state, left)
        first = float(state.reward)
        state = step(state, right)
        rewards.append((first, float(state.reward)))
    (off_first, off_swing), (on_first, on_swing) = rewards
    assert on_first == pytest.approx(off_first - 0.5 * 0.5, abs=1e-5)  # from 0 to a full left turn: half a swing
    assert on_swing == pytest.approx(off_swing - 0.5, abs=1e-5)


# --------------------------------------------------------------------------- all rewards


def batch_inputs() -> tuple[RewardInput, list[RewardInput]]:
    rows = [
        make_input(),
        make_input(min_obstacle_dist=0.1, min_scan=0.15, heading_error=-2.0),
        make_input(reached=True, goal_dist=0.05),
        make_input(collided=True, min_obstacle_dist=0.0),
        make_input(prev_goal_dist=1.0, goal_dist=1.3, v=0.0, omega=-2.0),
        make_input(reached=True, collided=True, v_max=0.7, dt=0.05),
    ]
    return jax.tree.map(lambda *xs: jnp.stack(xs), *rows), rows


@pytest.mark.parametrize("name", ALL_NAMES)
def test_vmap_matches_per_element(name):
    batch, rows = batch_inputs()
    spec = R.REWARDS[name]
    params = spec.params_cls()
    batched = jax.vmap(spec.fn, in_axes=(0, None))(batch, params)
    assert batched.shape == (len(rows),)
    singles = np.array([float(spec.fn(row, params)) for row in rows])
    np.testing.assert_allclose(np.asarray(batched), singles, rtol=1e-6)
    # The bound closure vmaps too.
    np.testing.assert_allclose(np.asarray(jax.vmap(make_reward(name))(batch)), singles, rtol=1e-6)
    assert len(set(singles.tolist())) > 1  # the batch really exercises different branches


@pytest.mark.parametrize("name", ALL_NAMES)
def test_jit_scalar_float32(name):
    fn = make_reward(name)
    inp = make_input(min_obstacle_dist=0.1, min_scan=0.1)
    out = jax.jit(fn)(inp)
    assert out.shape == ()
    assert out.dtype == jnp.float32
    assert float(out) == close(float(fn(inp)))


def test_registry_contents():
    assert sorted(R.REWARDS) == sorted(ALL_NAMES)
    assert {n: s.paper for n, s in R.REWARDS.items()} == {
        "ddpg_000": "000", "drlnav_a_001": "001", "sac_r1_003": "003",
        "sac_r2_003": "003", "progress_004": "004", "navjax": "",
    }
    for name, spec in R.REWARDS.items():
        assert spec.name == name
        assert spec.description and "\n" not in spec.description
        assert dataclasses.is_dataclass(spec.params_cls)
        with pytest.raises(dataclasses.FrozenInstanceError):
            spec.params_cls().goal_reward = 0.0


def test_paper_constants():
    assert R.Ddpg000Params() == R.Ddpg000Params(1000.0, -500.0, -0.1, 2.0, 10.0, 2.0, 0.5)
    p = R.DrlnavA001Params()
    assert (p.goal_reward, p.collision_reward, p.obstacle_penalty, p.obstacle_threshold) == (2500, -2000, -20, 0.22)
    assert (R.SacR1003Params().goal_reward, R.SacR1003Params().collision_reward) == (100, -10)
    assert (R.SacR2003Params().goal_reward, R.SacR2003Params().collision_reward) == (100, -500)


def test_unknown_name():
    with pytest.raises(ValueError) as err:
        make_reward("ddpg")
    msg = str(err.value)
    assert "'ddpg'" in msg and "\n" not in msg
    assert all(n in msg for n in ALL_NAMES)


def test_unknown_override():
    with pytest.raises(ValueError) as err:
        make_reward("navjax", goal_bonus=5.0)
    msg = str(err.value)
    assert "'goal_bonus'" in msg and "\n" not in msg
    assert all(f.name in msg for f in dataclasses.fields(R.NavjaxParams))
    # A key valid for another reward is still rejected here.
    with pytest.raises(ValueError, match="safety_weight"):
        make_reward("sac_r1_003", safety_weight=1.0)
