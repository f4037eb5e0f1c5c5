"""Run configuration from the command line and from files: any EnvConfig field by `--env`,
`--config FILE` (JSON or YAML), a run's config.json re-running it exactly, `--resume`
restoring the full saved env config, and resuming after a SIGKILL."""

import json
import os
import subprocess
import sys
import time

import pytest
from learner_checks import ROOT, assert_same_rows, error_lines, metrics_rows, run_cli

import navjax
from navjax import checkpoint as ckpt
from navjax.config import EnvConfig, config_from_json
from navjax.inference import load_policy
from navjax.training.rundir import to_json

# Compiled without most of XLA's optimisations (conftest): compiling dominates these short runs.
pytestmark = pytest.mark.usefixtures("fast_compiles")

# TD3 small enough to train 2 chunks in seconds; 2 s (10-step) episodes
FLAGS = ["--scenario", "empty", "--num-envs", "16", "--total-steps", str(16 * 20 * 2), "--warmup-steps", "160",
         "--chunk-iterations", "20", "--batch-size", "32", "--buffer-capacity", "1024", "--actor-hidden", "16", "16",
         "--critic-hidden", "16", "16", "--eval-episodes", "0", "--validation-episodes", "0", "--finetune-dynamics", "",
         "--eval-dynamics", "kinematic", "--no-progress"]
ENV = ["--env", "time_limit=2", "world.start_goal_distance=[1.0, 2.5]", "goal_radius=0.25"]


def saved(run) -> dict:
    return json.loads((run / "config.json").read_text())


def test_env_flags_set_any_field_and_config_json_reruns_the_run_exactly(tmp_path):
    first = run_cli("td3", "--run-dir", str(tmp_path / "a"), *FLAGS, *ENV)
    assert first.returncode == 0, first.stderr[-2000:]
    config = config_from_json(EnvConfig, saved(tmp_path / "a")["env_config"])
    assert (config.time_limit, config.world.start_goal_distance, config.goal_radius) == (2.0, (1.0, 2.5), 0.25)
    assert config == navjax.configure("empty", time_limit=2, goal_radius=0.25, start_goal_distance=(1.0, 2.5))
    rows = metrics_rows(tmp_path / "a")
    assert all(float(r["episode_length"]) <= 10 for r in rows if float(r["episodes"]) > 0)
    again = run_cli("td3", "--config", str(tmp_path / "a" / "config.json"), "--run-dir", str(tmp_path / "b"),
                    "--no-progress")
    assert again.returncode == 0, again.stderr[-2000:]
    assert_same_rows(rows, metrics_rows(tmp_path / "b"))
    assert saved(tmp_path / "b")["env_config"] == saved(tmp_path / "a")["env_config"]
    assert saved(tmp_path / "b")["learner"] == saved(tmp_path / "a")["learner"]


def test_resume_restores_the_full_saved_env_config(tmp_path):
    import shutil

    run = tmp_path / "run"
    assert run_cli("td3", "--run-dir", str(run), *FLAGS, *ENV, "--checkpoint-every", str(16 * 20)).returncode == 0
    before = saved(run)["env_config"]
    shutil.rmtree(run / "checkpoints" / str(16 * 20 * 2))  # as if stopped after the first chunk
    # no --env flags on the resume: the saved ones come back (a 10-step time limit, not 50 s)
    resumed = run_cli("td3", "--run-dir", str(run), "--resume", "--no-progress")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert saved(run)["env_config"] == before
    rows = metrics_rows(run)
    assert len(rows) == 2 and float(rows[1]["episodes"]) > 0 and float(rows[1]["episode_length"]) <= 10


def test_yaml_config_file_with_flags_beside_it(tmp_path):
    """A hand-written file in config.json's first layout (seed and finetune at the top level) is
    read through the migration; the run writes the current one. (FLAGS' learner and env: the
    programs the tests above compiled serve this run too.)"""
    yaml_file = tmp_path / "run.yaml"
    yaml_file.write_text(
        "algorithm: td3\n"
        "seed: 4\n"
        "env:\n"
        "  scenario: empty\n"
        "  overrides: {time_limit: 2, goal_radius: 0.25, world.start_goal_distance: [1.0, 2.5]}\n"
        "run: {eval_episodes: 0, validation_episodes: 0}\n"
        "finetune: null\n"
        "learner: {num_envs: 16, total_steps: 640, warmup_steps: 160, chunk_iterations: 20, batch_size: 32,\n"
        "          buffer_capacity: 1024, actor_hidden: [16, 16], critic_hidden: [16, 16]}\n")
    result = run_cli("td3", "--config", str(yaml_file), "--run-dir", str(tmp_path / "run"), "--seed", "5",
                     "--no-progress")
    assert result.returncode == 0, result.stderr[-2000:]
    config = saved(tmp_path / "run")
    assert config["version"] == 2 and config["run"]["seed"] == 5  # the flag beside the file wins
    assert config["run"]["finetune_dynamics"] == ""  # the file's `finetune: null`, not td3's default stage
    assert config["learner"]["num_envs"] == 16 and config["learner"]["actor_hidden"] == [16, 16]
    assert config["env_config"]["time_limit"] == 2.0 and config["run"]["validation_episodes"] == 0
    assert config["env"]["overrides"]["goal_radius"] == 0.25


@pytest.mark.parametrize("args, needle", [
    (["--env", "num_rays=many"], "num_rays='many'; must be a whole number"),
    (["--env", "colour=red"], "unknown env option 'colour'"),
    (["--env", "time_limit"], "--env 'time_limit'; expected KEY=VALUE"),
    (["--config", "missing.yaml"], "--config missing.yaml: no such file"),
])
def test_bad_configuration_fails_with_one_line(tmp_path, args, needle):
    result = run_cli("td3", "--run-dir", str(tmp_path / "run"), *args)
    lines = error_lines(result.stderr)
    assert result.returncode == 2 and len(lines) == 1 and needle in lines[0], result.stderr
    assert not (tmp_path / "run").exists()


def test_config_file_of_another_algorithm_or_with_a_mistyped_field_is_refused(tmp_path):
    other = tmp_path / "ppo.json"
    other.write_text(json.dumps({"algorithm": "ppo"}))
    typo = tmp_path / "typo.json"
    typo.write_text(json.dumps({"learner": {"num_envz": 3}}))
    for path, needle in ((other, "holds a 'ppo' run; this script trains 'td3'"),
                         (typo, "learner: unknown field 'num_envz'")):
        result = run_cli("td3", "--config", str(path), "--run-dir", str(tmp_path / "run"))
        lines = error_lines(result.stderr)
        assert result.returncode == 2 and len(lines) == 1 and needle in lines[0], result.stderr


def test_env_config_round_trips_through_json():
    config = navjax.configure("dynamic", randomization="robust", num_rays=24, dynamics="wheels")
    assert config_from_json(EnvConfig, json.loads(json.dumps(to_json(config)))) == config


# -- crash safety ----------------------------------------------------------------------------------
# A training process killed with SIGKILL, once while it writes a checkpoint and once between
# writes, resumes to exactly the metrics of a run that was never interrupted; no checkpoint left
# behind is corrupt and metrics.csv always restarts from the restored step. (The same learner and
# env as above, so the compiled chunk is shared; 5 chunks, a checkpoint after each.)

CHUNK = 16 * 20
CRASH_FLAGS = [f if f != str(16 * 20 * 2) else str(CHUNK * 5) for f in FLAGS] + ENV + [
    "--eval-episodes", "20", "--checkpoint-every", str(CHUNK)]


def committed(run) -> list[int]:
    folder = run / "checkpoints"
    return sorted(int(p.name) for p in folder.iterdir() if p.name.isdigit()) if folder.is_dir() else []


def check_intact(run) -> None:
    """Every committed checkpoint's meta reads back, and so does the latest policy (each resume
    below restores the latest full training state)."""
    for step in committed(run):
        _, meta = ckpt.read_meta(run, step)
        assert meta["algorithm"] == "td3"
    assert load_policy(run).step == committed(run)[-1]


def start(run, *extra, **env) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(ROOT / "train" / "td3.py"), "--run-dir", str(run), *CRASH_FLAGS,
                             *extra],
                            cwd=ROOT, env={**os.environ, **env}, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def test_sigkill_during_and_between_checkpoint_writes_then_resume_exactly(tmp_path):
    reference = tmp_path / "reference"
    assert run_cli("td3", "--run-dir", str(reference), *CRASH_FLAGS).returncode == 0
    run = tmp_path / "run"

    # 1. killed by SIGKILL while its second checkpoint is being written
    proc = start(run, **{ckpt.KILL_DURING_SAVE: "2"})
    out, _ = proc.communicate(timeout=600)
    assert proc.returncode == -9, out[-3000:]
    assert committed(run) == [CHUNK]  # the half-written one never became a checkpoint
    check_intact(run)

    # 2. resumed, then killed by SIGKILL between writes: once a new checkpoint is complete
    proc = start(run, "--resume")
    deadline = time.time() + 600
    while committed(run)[-1] < 3 * CHUNK and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    proc.kill()
    proc.communicate()
    assert proc.returncode == -9 and committed(run)[-1] >= 3 * CHUNK
    check_intact(run)

    # 3. resumed to the end: the same numbers as the run that never crashed
    final = run_cli("td3", "--run-dir", str(run), "--resume")
    assert final.returncode == 0, final.stderr[-3000:]
    assert_same_rows(metrics_rows(reference), metrics_rows(run))
    check_intact(run)

    def untimed(path):
        return {k: v for k, v in json.loads((path / "eval.json").read_text()).items()
                if not k.endswith(("_seconds", "_ms")) and k not in ("run_dir", "by_dynamics")}

    assert untimed(run) == untimed(reference)
