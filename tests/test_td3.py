"""TD3 / DDPG: learning, determinism, checkpoint round trip, exact resume (DDPG's OU noise included), CLI errors."""

import dataclasses

import pytest
from learner_checks import (check_beats_random, check_checkpoint_round_trip, check_resume_is_exact,
                            check_trains_on_brax_env, error_lines, run_cli, trainer)

import navjax
from navjax.agents import ddpg, offpolicy, td3

# Compiled without most of XLA's optimisations (conftest), as in test_offpolicy.py and test_seeds.py, whose
# programs of SMALL these tests share; the learning test turns them back on (learner_checks).
pytestmark = pytest.mark.usefixtures("fast_compiles")

SMALL = td3.TD3Config(num_envs=32, total_steps=32 * 40 * 4, warmup_steps=640, chunk_iterations=40,
                      batch_size=64, buffer_capacity=8192, actor_hidden=(32, 32), critic_hidden=(32, 32))
# DDPG with SMALL's shared settings: the OU-noise resume and the other-algorithm refusal below train it, so
# one compiled DDPG program serves both.
SMALL_DDPG = dataclasses.replace(ddpg.DDPGConfig(), **{f.name: getattr(SMALL, f.name)
                                                        for f in dataclasses.fields(offpolicy.ActorCriticConfig)})


def test_resume_reproduces_uninterrupted_run_and_seed_is_deterministic(tmp_path):
    assert len(check_resume_is_exact(trainer(td3), SMALL, tmp_path)) == 4


def test_ornstein_uhlenbeck_noise_continues_through_a_resume(tmp_path):
    assert SMALL_DDPG.exploration == "ou"
    assert len(check_resume_is_exact(trainer(ddpg), SMALL_DDPG, tmp_path)) == 4


def test_checkpoint_round_trip_gives_identical_actions(tmp_path):
    agent = td3.make_agent(navjax.make_env("empty"), SMALL)
    check_checkpoint_round_trip(agent, tmp_path)


def test_short_training_beats_random_policy():
    # TD3's learning run is tests/test_finetune.py's parent (held-out 1.0, 0.965 and 0.99 for seeds
    # 0-2 after 400 iterations, checked there against random's 0.075); this is DDPG, slower to
    # learn with the same settings: 0.15, 0.385, 1.0 and 0.98 after 400, 800, 1,200 and 1,600
    # (1.0 again after 1,200 in a run of 1,200).
    config = dataclasses.replace(ddpg.DDPGConfig(), num_envs=64, total_steps=64 * 1200, warmup_steps=3200,
                                 chunk_iterations=400, updates_per_step=4, batch_size=128, buffer_capacity=65536,
                                 actor_hidden=(64, 64), critic_hidden=(128, 128), normalize_obs=True, actor_lr=1e-3,
                                 critic_lr=1e-3, exploration_noise=0.2)
    check_beats_random(trainer(ddpg), config, margin=0.3)


@pytest.mark.parametrize("args, needle", [
    (["--num-envs", "0"], "--num-envs=0"),
    (["--scenario", "moon"], "unknown scenario 'moon'"),
    (["--observation", "eyes"], "unknown observation preset 'eyes'"),
])
def test_bad_flags_fail_with_one_line(tmp_path, args, needle):
    result = run_cli("td3", *args, "--run-dir", str(tmp_path / "run"), "--total-steps", "1000")
    assert result.returncode == 2
    lines = error_lines(result.stderr)
    assert len(lines) == 1 and needle in lines[0], result.stderr
    assert not (tmp_path / "run" / "checkpoints").exists()


def test_run_dir_of_another_algorithm_is_refused(tmp_path):
    env = navjax.make_env("empty")
    run = tmp_path / "run"
    trainer(ddpg)(env, SMALL_DDPG, run_dir=run, eval_episodes=0, progress=False)  # the OU test's program
    before = sorted(p.name for p in (run / "checkpoints").iterdir())
    for extra in ([], ["--resume"]):
        # one in this process, the resume in a real interpreter
        result = run_cli("td3", "--run-dir", str(run), "--scenario", "empty", *extra, new_process=bool(extra))
        assert result.returncode == 2
        assert "holds a 'ddpg' run, not 'td3'" in result.stderr.strip().splitlines()[-1]
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == before


def test_trains_on_any_brax_env(tmp_path):
    check_trains_on_brax_env(trainer(td3), SMALL, tmp_path / "run", "td3", "critic_loss")


def test_a_run_dir_in_use_is_refused_until_its_process_dies(tmp_path):
    import signal
    import subprocess
    import sys

    from navjax.training.rundir import RunError, lock

    run = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time, pathlib\n"
                               "from navjax.training.rundir import lock\n"
                               f"held = lock(pathlib.Path({str(run)!r})); print('locked', flush=True); time.sleep(600)"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(RunError, match=f"in use by another training process \\(pid {holder.pid}"):
            trainer(td3)(navjax.make_env("empty"), SMALL, run_dir=run, eval_episodes=0, progress=False)
        assert not (run / "config.json").exists()  # refused before writing anything
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    lock(run).release()  # the kernel dropped the killed process's lock
