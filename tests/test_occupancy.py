"""The `grid40` observation (paper 000's egocentric occupancy grid from accumulated lidar returns)
and the CNN encoder every learner can put in front of its networks: which cells a wall lights up,
what the accumulation keeps and forgets, how the grid follows the robot, the networks' shapes, a
checkpoint / inference / export round trip, and one-line errors."""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import navjax
from navjax import checkpoint as ckpt
from navjax.agents import dqn, normalizer as norm_lib, policy as policy_lib, ppo, sac, td3
from navjax.agents.networks import QEnsemble, ValueMLP
from navjax.agents.policy import encoder_of, layouts_of
from navjax.config import EnvConfig, OccupancyConfig
from navjax.inference import export, load_exported, load_policy
from navjax.scenarios import configure
from navjax.sensors import occupancy

pytestmark = pytest.mark.usefixtures("fast_compiles")

SCANS = 4
# `empty` (walls at +-2 m, nothing else) seen by 8 beams over the 60 degrees ahead, 4 scans kept:
# few hit points, so the expected cells are easy to list.
GRID = dict(observation_kind="grid40", num_rays=8, fov=math.pi / 3, scans=SCANS)
IDLE = jnp.array([-1.0, 0.0])  # v = v_min = 0, no turn
TINY_CNN = dict(encoder="cnn", encoder_channels=(4, 8), encoder_features=16)


@functools.lru_cache(maxsize=None)
def env_and_step(**overrides):
    env = navjax.NavEnv(configure("empty", **overrides))
    return env, jax.jit(env.step), jax.jit(env.reset)


def placed(env, state, xy, yaw, clear=True):
    """`state` with the lidar at `xy` facing `yaw`, the goal out of the way and, with `clear`, no
    remembered scans."""
    nav = state.pipeline_state
    origin, _ = env.dynamics.lidar_frame(env.dynamics.init(jnp.zeros(3)))
    c, s = math.cos(yaw), math.sin(yaw)
    ox, oy = float(origin[0]), float(origin[1])
    axle = jnp.array([xy[0] - (c * ox - s * oy), xy[1] - (s * ox + c * oy), yaw], jnp.float32)
    nav = nav.replace(robot=env.dynamics.init(axle), goal=jnp.array([-1.7, 1.7]), waypoint=jnp.array([-1.7, 1.7]))
    if clear:
        nav = nav.replace(scan_points=jnp.zeros_like(nav.scan_points))
    return state.replace(pipeline_state=nav)


def grid_of(state, cells: int = 40) -> np.ndarray:
    return np.asarray(state.obs[: 3 * cells * cells]).reshape(cells, cells, 3)


def occupied(grid: np.ndarray) -> set[tuple[int, int]]:
    return {(int(i), int(j)) for i, j in zip(*np.nonzero(grid[..., 0]))}


def expected_cells(env, distance: float) -> set[tuple[int, int]]:
    """Cells of the beams' returns from a wall `distance` m straight ahead, computed by hand."""
    cfg = env.config.occupancy
    cells = set()
    for a in env.config.lidar.angles():
        x, y = distance, distance * math.tan(a)
        cells.add((math.floor((x + cfg.extent / 2) / cfg.resolution), math.floor((y + cfg.extent / 2) / cfg.resolution)))
    return cells


def lidar_x(env, state) -> float:
    return float(env.dynamics.lidar_frame(state.pipeline_state.robot)[0][0])


def test_layout_sizes_and_fixed_channels():
    env, _, reset = env_and_step(**GRID)
    assert env.observation_size == 40 * 40 * 3 + 4 == env.config.observation_size
    state = reset(jax.random.PRNGKey(0))
    assert state.obs.shape == (4804,) and state.pipeline_state.scan_points.shape == (SCANS, 8, 3)
    observation, _ = layouts_of(env)
    assert observation.grid == (0, 40, 40, 3) and observation.fixed_channels == (1, 2)
    assert dict((n, (a, b)) for n, a, b in observation.slices)["occupancy_grid"] == (0, 4800)
    assert observation.to_json()["goal_distance"] == 4800 and observation.to_json()["previous_omega"] == 4803
    grid = grid_of(state)
    # Fixed polar channels: distance / half diagonal, angle / pi of each cell centre (x ahead, y left).
    np.testing.assert_allclose(grid[39, 20, 1:], [math.hypot(2.4375, 0.0625) / (2.5 * math.sqrt(2)),
                                                  math.atan2(0.0625, 2.4375) / math.pi], atol=1e-6)
    np.testing.assert_allclose(grid[20, 39, 2], math.atan2(2.4375, 0.0625) / math.pi, atol=1e-6)  # left: ~+0.5
    np.testing.assert_allclose(grid[0, 0, 1:], [math.hypot(2.4375, 2.4375) / (2.5 * math.sqrt(2)), -0.75], atol=1e-6)
    assert grid[..., 1].min() > 0 and grid[..., 1].max() < 1 and np.abs(grid[..., 2]).max() < 1
    # The lidar observation is unchanged and keeps no points.
    lidar_env, _, lidar_reset = env_and_step()
    lidar_state = lidar_reset(jax.random.PRNGKey(0))
    assert lidar_env.observation_size == 44 and lidar_state.pipeline_state.scan_points.shape == (0, 40, 3)
    assert layouts_of(lidar_env)[0].grid is None


def test_wall_ahead_lights_the_expected_cells_and_none_behind_it():
    env, step, reset = env_and_step(**GRID)
    # The lidar 1.0625 m from the east wall (x = 2), facing it: every return lands in row 28
    # (x in [1.0, 1.125)), in the columns of y = 1.0625 tan(beam angle).
    state = step(placed(env, reset(jax.random.PRNGKey(1)), (0.9375, 0.0625), 0.0), IDLE)
    grid = grid_of(state)
    want = expected_cells(env, 1.0625)
    assert {i for i, _ in want} == {28} and len(want) == 8
    assert occupied(grid) == want
    np.testing.assert_allclose(grid[..., 0][grid[..., 0] > 0], 0.5)  # one return: hit_probability
    assert not grid[29:, :, 0].any()  # nothing beyond the wall
    # A second scan from the same place: two returns per cell, 1 - 0.5^2.
    again = grid_of(step(state, IDLE))
    assert occupied(again) == want
    np.testing.assert_allclose(again[..., 0][again[..., 0] > 0], 0.75)


def test_scans_are_remembered_after_turning_away_and_forgotten_after_scans_steps():
    env, step, reset = env_and_step(**GRID)
    # Facing the east wall 1.9375 m away: row 35. Then turned to face west, where the east wall's
    # returns lie 1.9375 m behind (row 4), out of the 60-degree lidar's view.
    state = step(placed(env, reset(jax.random.PRNGKey(2)), (0.0625, 0.0625), 0.0), IDLE)
    seen = occupied(grid_of(state))
    assert seen == expected_cells(env, 1.9375) and {i for i, _ in seen} == {35}
    state = placed(env, state, (0.0625, 0.0625), math.pi, clear=False)
    behind = {(39 - i, 39 - j) for i, j in seen}  # the same points, the frame turned by pi
    ahead = expected_cells(env, 2.0625)  # the west wall, 2.0625 m ahead now (row 36)
    for k in range(1, SCANS + 1):
        state = step(state, IDLE)
        cells = occupied(grid_of(state))
        if k < SCANS:  # the east wall's scan is still one of the last SCANS
            assert cells == behind | ahead, k
        else:
            assert cells == ahead, k


def test_grid_follows_the_robot_driving_half_a_metre():
    env, step, reset = env_and_step(**GRID)
    state = step(placed(env, reset(jax.random.PRNGKey(3)), (0.0625, 0.0625), 0.0), IDLE)
    before = occupied(grid_of(state))
    assert {i for i, _ in before} == {35}
    # 12 steps at v = 0.5 / (12 * 0.2) m/s straight ahead: 0.5 m, 4 cells of 0.125 m.
    r = env.config.robot
    v = 0.5 / (12 * env.config.control_dt)
    drive = jnp.array([2 * (v - r.v_min) / (r.v_max - r.v_min) - 1, 0.0])
    x0 = lidar_x(env, state)
    for _ in range(12):
        state = step(state, drive)
    assert abs(lidar_x(env, state) - x0 - 0.5) < 1e-4
    after = grid_of(state)
    # Every kept return of the static wall (4 scans, taken up to 0.125 m back) now lies in row 31,
    # 4 cells closer; the newest scan's cells are the hand-computed ones.
    assert {i for i, _ in occupied(after)} == {31}
    assert expected_cells(env, 1.4375) <= occupied(after)
    # The module on its own: the same points seen from 0.5 m further ahead shift by exactly 4 rows.
    points = state.pipeline_state.scan_points
    origin = jnp.array([x0, 0.0625])
    base = occupied(np.asarray(occupancy.grid(points, origin, jnp.zeros(()), env.config.occupancy)))
    shifted = occupancy.grid(points, origin + jnp.array([0.5, 0.0]), jnp.zeros(()), env.config.occupancy)
    assert base and {i for i, _ in base} == {35}
    assert occupied(np.asarray(shifted)) == {(i - 4, j) for i, j in base}


def test_masked_polar_channels_and_misses():
    cfg = OccupancyConfig(cells=8, resolution=0.5, scans=2, hit_probability=0.4, polar_channels="masked")
    # Two beams: one return 1.25 m ahead, one miss (reads range_max) straight left.
    beams = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], np.float32)
    points = occupancy.empty_points(cfg, 2)
    points, grid = occupancy.observe(points, jnp.zeros(3), jnp.eye(3), beams, jnp.array([1.25, 3.5]), 3.5, cfg)
    grid = np.asarray(grid)
    assert occupied(grid) == {(6, 4)}  # x = 1.25 in [1.0, 1.5), y = 0 in [0, 0.5)
    np.testing.assert_allclose(grid[6, 4, 0], 0.4)
    np.testing.assert_allclose(grid[6, 4, 1:], 0.4 * occupancy.polar(cfg)[6, 4], rtol=1e-6)
    assert np.count_nonzero(grid[..., 1:]) == 2  # masked: zero wherever nothing was seen
    np.testing.assert_array_equal(np.asarray(points[0, :, 2]), [1.0, 0.0])


# ------------------------------------------------------------------ the CNN encoder


def _layout():
    return layouts_of(env_and_step(**GRID)[0])[0]


def test_cnn_networks_of_every_learner_run_on_the_flat_observation():
    observation = _layout()
    obs = jax.random.uniform(jax.random.PRNGKey(0), (5, 4804))
    action = jnp.zeros((5, 2))
    # TD3 / DDPG: the actor and both critics read the grid through their own CNN.
    config = td3.TD3Config(actor_hidden=(16,), critic_hidden=(16,), **TINY_CNN)
    # jitted: one compile, not one per operation
    state = jax.jit(lambda key: td3.init(key, config, 4804, 2, observation=observation))(jax.random.PRNGKey(1))
    assert "GridEncoder_0" in state.actor["params"]
    kernel = state.actor["params"]["GridEncoder_0"]["Conv_0"]["kernel"]
    assert kernel.shape == (3, 3, 3, 4)
    assert state.critic["params"]["VmapEncodedQ_0"]["GridEncoder_0"]["Conv_1"]["kernel"].shape == (2, 3, 3, 4, 8)
    assert state.network.option("grid") == (0, 40, 40, 3)
    assert jax.jit(policy_lib.build_module(state.network).apply)(state.actor, obs).shape == (5, 2)
    critic = QEnsemble(hidden=(16,), encoder=encoder_of(state.network))
    assert jax.jit(critic.apply)(state.critic, obs, action).shape == (2, 5)
    # SAC, DQN, PPO.
    sac_config = sac.SACConfig(actor_hidden=(16,), critic_hidden=(16,), **TINY_CNN)
    sac_state = jax.jit(lambda key: sac.init(key, sac_config, 4804, 2, observation=observation))(jax.random.PRNGKey(2))
    mean, log_std = jax.jit(policy_lib.build_module(sac_state.network).apply)(sac_state.actor, obs)
    assert mean.shape == log_std.shape == (5, 2)
    table = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, -1.0]], np.float32)
    dqn_config = dqn.DQNConfig(critic_hidden=(16,), **TINY_CNN)
    dqn_state = jax.jit(lambda key: dqn.init(key, dqn_config, 4804, 2, table, observation=observation))(
        jax.random.PRNGKey(3))
    q = jax.jit(policy_lib.build_module(dqn_state.network).apply)(dqn_state.q, obs)
    assert q.shape == (5, 3)
    network = ppo.policy_network(ppo.PPOConfig(policy_hidden=(16,), **TINY_CNN), 4804, 2, observation)
    assert network.option("log_std_min") == -3.0 and encoder_of(network).channels == (4, 8)
    value = ValueMLP(hidden=(16,), encoder=encoder_of(network))
    assert jax.jit(value.apply)(jax.jit(value.init)(jax.random.PRNGKey(4), obs), obs).shape == (5,)
    # One unbatched observation works too.
    assert policy_lib.build_module(state.network).apply(state.actor, obs[0]).shape == (2,)


def test_cnn_policy_survives_checkpoint_inference_and_export(tmp_path):
    observation = _layout()
    env = env_and_step(**GRID)[0]
    state = td3.init(jax.random.PRNGKey(5), td3.TD3Config(actor_hidden=(16,), critic_hidden=(16,), normalize_obs=True,
                                                          **TINY_CNN), 4804, 2, observation=observation)
    params = state.actor
    rng = np.random.default_rng(6)
    norm = norm_lib.Normalizer(mean=jnp.asarray(rng.uniform(0, 0.5, 4804), jnp.float32),
                               var=jnp.asarray(rng.uniform(0.5, 2.0, 4804), jnp.float32), count=jnp.array(100.0))
    bundle = policy_lib.PolicyBundle(params=params, normalizer=norm, network=state.network, observation=observation,
                                     action=layouts_of(env)[1])
    meta = {"algorithm": "td3", **bundle.meta(), "seeds": 1}
    ckpt.save(ckpt.manager(tmp_path / "run"), 3, {"x": jnp.zeros(2)}, bundle, meta)
    policy = load_policy(tmp_path / "run")
    assert policy.network == state.network  # options (grid, channels) round-trip exactly
    assert policy.bundle.observation.grid == (0, 40, 40, 3) and "cnn encoder" in repr(policy)
    obs = rng.uniform(0, 1, (7, 4804)).astype(np.float32)
    actions = np.asarray(bundle.act(jnp.asarray(obs)))
    assert actions.shape == (7, 2) and np.abs(actions).max() > 1e-3
    np.testing.assert_array_equal(np.asarray(policy(obs)), np.asarray(policy(obs)))
    np.testing.assert_allclose(np.asarray(policy(obs)), actions, atol=1e-6)
    exported = load_exported(export(policy, tmp_path / "cnn.jaxexport"))
    assert exported.observation_size == 4804
    np.testing.assert_array_equal(np.asarray(exported(obs)), np.asarray(policy(obs)))


# ------------------------------------------------------------------ errors


@pytest.mark.parametrize("overrides,match", [
    (dict(observation_kind="grid41"), "observation_kind='grid41'; allowed: 'lidar', 'grid40'"),
    (dict(scans=0), r"occupancy.scans=0; must be >= 1"),
    (dict(cells=0), r"occupancy.cells=0; must be >= 1"),
    (dict(resolution=-0.1), r"occupancy.resolution=-0.1; must be > 0"),
    (dict(hit_probability=1.5), r"occupancy.hit_probability=1.5; must be in \(0, 1\]"),
    (dict(polar_channels="polar"), "polar_channels='polar'; allowed: 'fixed', 'masked', 'implicit'"),
])
def test_bad_occupancy_config_is_one_line(overrides, match):
    with pytest.raises(ValueError, match=match) as error:
        configure("empty", **overrides)
    assert "\n" not in str(error.value)


def test_bad_encoder_settings_are_one_line():
    errors = []
    with pytest.raises(ValueError) as error:
        EnvConfig(observation_kind="grid").validate()
    errors.append(str(error.value))
    lidar_env = env_and_step()[0]
    for config, env in [(td3.TD3Config(num_envs=4, encoder="rnn"), lidar_env),
                        (td3.TD3Config(num_envs=4, encoder="cnn"), lidar_env),
                        (td3.TD3Config(num_envs=4, **dict(TINY_CNN, encoder_channels=())), env_and_step(**GRID)[0])]:
        with pytest.raises(ValueError) as error:
            td3.make_agent(env, dataclasses.replace(config, buffer_capacity=64, warmup_steps=0))
        errors.append(str(error.value))
    with pytest.raises(ValueError) as error:
        ppo.make_agent(lidar_env, ppo.PPOConfig(num_envs=4, unroll_length=2, num_minibatches=1, encoder="cnn"))
    errors.append(str(error.value))
    assert errors[0] == "observation_kind='grid'; allowed: 'lidar', 'grid40'"
    assert errors[1] == "encoder='rnn'; allowed: 'mlp', 'cnn'"
    assert errors[2].startswith("encoder='cnn' needs an observation with an occupancy grid") and errors[4] == errors[2]
    assert errors[3].startswith("encoder-channels=[]")
    assert all("\n" not in e for e in errors)
