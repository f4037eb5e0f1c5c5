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


def test_flags_beside_a_preset_win():
    spec = spec_of("sac", "--preset", "paper003-sac-r2-env1", "--batch-size", "64", "--seeds", "3")
    assert spec.learner.batch_size == 64 and spec.run.seeds == 3 and spec.learner.tau == 0.001


@pytest.mark.parametrize("argv, message", [
    (["--preset", "paper999"], "--preset 'paper999' is not a preset; allowed: paper001-td3"),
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
