"""`--preset`: a paper's own setting for a train script (navjax.presets). The numbers below are
the papers' (../shared/seeds/003, 004; REFERENCE.md), typed here to check the presets against."""

import dataclasses

import pytest

from navjax import cli
from navjax.agents.offpolicy import ActorCriticConfig
from navjax.presets import PRESETS


def spec_of(algorithm, *argv):
    return cli.parse(algorithm, list(argv)).spec(algorithm)


@pytest.mark.parametrize("reward", ["r1", "r2"])
def test_paper003_gives_sac_and_ddpg_the_papers_equal_settings(reward):
    sac, ddpg = (spec_of(a, "--preset", f"paper003-{a}-{reward}-env1") for a in ("sac", "ddpg"))
    for spec in (sac, ddpg):
        learner = spec.learner
        assert (learner.batch_size, learner.actor_lr, learner.critic_lr, learner.gamma, learner.tau) == (256, 1e-3, 1e-3, 0.99, 0.001)
        assert learner.buffer_capacity == 200_000
        assert learner.actor_hidden == learner.critic_hidden == (512, 512, 512)
        assert learner.n_step == 1 and learner.lr_final_fraction == 1.0
        env = spec.env_config
        assert env.goal_radius == 0.1 and env.reward == f"sac_{reward}_003"
        assert env.lidar.num_rays == 10 and env.observation_size == 14
    assert sac.learner.alpha_lr == 1e-3
    # Every setting the two learners share is equal (DDPG's own: noise, delay; SAC's: temperature).
    shared = [f.name for f in dataclasses.fields(ActorCriticConfig)]
    assert {n: getattr(sac.learner, n) for n in shared} == {n: getattr(ddpg.learner, n) for n in shared}
    assert sac.env_config == ddpg.env_config


def test_paper003_env1_is_the_larger_empty_arena_and_env2_has_cylinders():
    env1 = spec_of("sac", "--preset", "paper003-sac-r1-env1").env_config.world
    env2 = spec_of("sac", "--preset", "paper003-sac-r1-env2").env_config.world
    assert env1.half_extent > env2.half_extent
    assert env1.num_obstacles == 0 and env2.num_obstacles == 4
    assert all(o.kind == "capsule" for o in env2.obstacles)
    transfer = spec_of("sac", "--preset", "paper003-sac-r1-env2", "--init-from", "runs/env1")
    assert transfer.run.init_from == "runs/env1" and transfer.learner.total_steps == 512_000


@pytest.mark.parametrize("world", ["static", "dynamic"])
def test_paper004_has_its_speed_limits_and_learning_rate(world):
    spec = spec_of("ddpg", "--preset", f"paper004-ddpg-{world}")
    robot = spec.env_config.robot
    assert (robot.v_max, robot.omega_max) == (0.7, 1.5)
    assert spec.learner.actor_lr == spec.learner.critic_lr == 1e-4
    assert spec.env_config.reward == "progress_004" and spec.env_config.observation_size == 14
    assert (spec.env_config.world.num_obstacles > 0) and any(o.speed > 0 for o in spec.env_config.world.obstacles) == (world == "dynamic")


@pytest.mark.parametrize("suffix", ["", "-dynamic"])
def test_paper000_holds_the_papers_ddpg_state_reward_and_budget(suffix):
    spec = spec_of("ddpg", "--preset", f"paper000-ddpg{suffix}")
    learner, env = spec.learner, spec.env_config
    assert learner.actor_hidden == learner.critic_hidden == (256, 128)
    assert (learner.batch_size, learner.buffer_capacity, learner.actor_lr, learner.critic_lr, learner.tau,
            learner.gamma) == (64, 100_000, 1e-4, 1e-3, 0.005, 0.99)
    assert (learner.exploration, learner.ou_theta, learner.ou_sigma) == ("ou", 0.15, 0.2)
    assert learner.total_steps == 500 * 1000  # 500 episodes of at most 1000 steps
    assert env.max_steps == 1000 and env.reward == "ddpg_000" and not env.waypoints
    assert env.observation_kind == "grid40" and env.observation_tail == "paper000"
    assert env.observation_size == 40 * 40 * 3 + 3 + 2 * 2  # grid, goal (d, sin, cos), two commands
    assert env.world.maze_door == 0.6 and env.world.layout_seed >= 0 and 2 * env.world.half_extent == 20.0
    assert any(o.speed > 0 for o in env.world.obstacles) == (suffix == "-dynamic")
    # the other learners get the same state, reward, world, networks, batch and budget
    td3 = spec_of("td3", "--preset", f"paper000-td3{suffix}")
    assert td3.env_config == env and td3.learner.actor_hidden == (256, 128) and td3.learner.batch_size == 64
    assert spec_of("ppo", "--preset", f"paper000-ppo{suffix}").learner.total_steps == 500_000


def test_flags_beside_a_preset_win():
    spec = spec_of("sac", "--preset", "paper003-sac-r2-env1", "--batch-size", "64", "--seeds", "3")
    assert spec.learner.batch_size == 64 and spec.run.seeds == 3 and spec.learner.tau == 0.001


@pytest.mark.parametrize("argv, message", [
    (["--preset", "paper999"], "--preset 'paper999' is not a preset; allowed: paper000-ddpg"),
    (["--preset", "paper004-ddpg-static"], "--preset paper004-ddpg-static is a ddpg setting; run it with train/ddpg.py"),
    (["--preset", "paper003-sac-r1-env1", "--config", "x.json"], "--config and --preset both"),
])
def test_bad_preset_is_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.parse("sac", argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_every_preset_says_what_navjax_chose():
    for name, preset in PRESETS.items():
        assert preset.chosen and name.startswith(f"paper{preset.paper}-{preset.algorithm}")
        spec_of(preset.algorithm, "--preset", name)  # and every one builds a valid spec
