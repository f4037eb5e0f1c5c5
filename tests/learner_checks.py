"""Checks every learner's tests share: run-dir metrics, exact resume, checkpoint round trip,
beating a random policy, training on a non-navjax brax env, and the CLI."""

import contextlib
import csv
import dataclasses
import io
import os
import runpy
import subprocess
import sys
import traceback
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import navjax
from navjax import checkpoint as ckpt
from navjax.controllers import run_episodes
from navjax.inference import load_policy
from navjax.training.program import Program
from navjax.world.layout import eval_keys

ROOT = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def most_optimizations_disabled(disabled: bool = True):
    """XLA without most of its optimisations (`disabled=False`: with all of them) for what compiles
    inside, in this process and in the subprocesses started inside (through the environment's
    JAX_DISABLE_MOST_OPTIMIZATIONS), so that both compile the same programs and share the persistent
    cache. The setting is part of that cache's key."""
    previous, variable = jax.config.read("jax_disable_most_optimizations"), os.environ.get(_NO_OPT)
    jax.config.update("jax_disable_most_optimizations", disabled)
    os.environ[_NO_OPT] = "1" if disabled else "0"
    try:
        yield
    finally:
        jax.config.update("jax_disable_most_optimizations", previous)
        if variable is None:
            os.environ.pop(_NO_OPT, None)
        else:
            os.environ[_NO_OPT] = variable


_NO_OPT = "JAX_DISABLE_MOST_OPTIMIZATIONS"


def trainer(learner):
    """`train(env, config, **options)` for a learner module: `navjax.training.train` of its `make_agent(env, config)`."""
    from navjax.training import train

    def run(env, config, **options) -> dict:
        return train(learner.make_agent(env, config), **options)

    return run


def metrics_rows(run_dir: Path) -> list[dict]:
    with (run_dir / "metrics.csv").open() as f:
        return list(csv.DictReader(f))


def assert_same_rows(a: list[dict], b: list[dict]) -> None:
    """Two metrics.csv logs agree on every number except the timing columns."""
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        for key in ra:
            if key not in ("wall_time", "steps_per_second"):
                assert ra[key] == rb[key], (key, ra[key], rb[key])


def check_resume_is_exact(train, config, directory: Path) -> list[dict]:
    """A run of half the steps equals the first half of a full run (same seed, same numbers), and
    resuming it to full length reproduces the full run's metrics exactly. Returns the rows."""
    env = navjax.make_env("empty")
    full, part = directory / "full", directory / "part"
    train(env, config, seed=3, run_dir=full, eval_episodes=0, progress=False)
    half = dataclasses.replace(config, total_steps=config.total_steps // 2)
    train(env, half, seed=3, run_dir=part, eval_episodes=0, progress=False)
    assert_same_rows(metrics_rows(full)[:2], metrics_rows(part))
    train(env, config, seed=3, run_dir=part, resume=True, eval_episodes=0, progress=False)
    assert_same_rows(metrics_rows(full), metrics_rows(part))
    return metrics_rows(part)


def random_actions(obs: jax.Array) -> jax.Array:
    """Uniform random actions in [-1, 1]^2, each drawn with a key hashed from its observation: a
    plain `obs -> action` policy, and a fresh draw every step (no two steps see the same obs)."""
    seeds = jax.lax.bitcast_convert_type(obs, jnp.uint32).sum(axis=-1, dtype=jnp.uint32)
    return jax.vmap(lambda s: jax.random.uniform(jax.random.PRNGKey(s), (2,), minval=-1, maxval=1))(seeds)


def random_success(env, episodes: int = 200) -> float:
    """Held-out success rate of uniform random actions."""
    final = run_episodes(env, random_actions, eval_keys(episodes, 0))
    return float(jnp.mean(final.info["outcome"] == navjax.Outcome.SUCCESS))


def learned_and_random_success(train, config, run_dir: Path | None = None) -> tuple[float, float]:
    """(held-out success of a short run on `empty`, held-out success of random actions). With
    `run_dir` the run is written there (checkpoints, metrics), for other checks to read the trained
    run instead of training one of their own.

    Compiled with XLA's optimisations whatever the module's setting: the run is long enough for
    them to pay."""
    env = navjax.make_env("empty")
    with most_optimizations_disabled(False):
        summary = train(env, config, seed=0, run_dir=run_dir, eval_episodes=200, progress=False)
        random = random_success(env)
    return summary["success_rate"], random


def check_beats_random(train, config, margin: float) -> None:
    """A short run on `empty` succeeds in at least `margin` more held-out episodes than random actions."""
    learned, random = learned_and_random_success(train, config)
    assert learned >= random + margin, (learned, random)


def check_checkpoint_round_trip(agent, directory: Path) -> None:
    """A checkpoint restores the full training state bit for bit, and the policy bundle saved beside
    it (and the inference library's loader) gives the same actions."""
    program = Program(agent)
    state, _ = program.train_chunk(program.init(0))
    bundle = program.policies(state)[0]
    mngr = ckpt.manager(directory)
    ckpt.save(mngr, 1, state, bundle, {"algorithm": agent.name, **bundle.meta(), "seeds": 1})
    step, restored, _ = ckpt.restore_training(mngr, program.init(1), None)
    assert step == 1
    for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(restored)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    obs = state.env_state.obs
    actions = bundle.act(obs)
    np.testing.assert_array_equal(actions, program.policies(program.place(restored))[0].act(obs))
    np.testing.assert_array_equal(actions, ckpt.restore_policy(directory, bundle).act(obs))
    np.testing.assert_allclose(load_policy(directory)(obs), actions, atol=1e-6)


def check_trains_on_brax_env(train, config, run_dir: Path, name: str, loss: str) -> None:
    """A brax env that is not navjax's: batched by BraxVecEnv, logged and checkpointed the same way."""
    from brax import envs as brax_envs

    from navjax.wrappers import BraxVecEnv

    env = BraxVecEnv(brax_envs.get_environment("fast"), config.num_envs, episode_length=50)
    summary = train(env, config, seed=0, run_dir=run_dir, eval_episodes=10, progress=False)
    assert summary == {}  # no held-out worlds outside navjax
    rows = metrics_rows(run_dir)
    assert len(rows) == 4 and all(np.isfinite(float(r[loss])) for r in rows[1:])
    assert any(float(r["episodes"]) > 0 for r in rows)  # episodes ended and were reset
    _, meta = ckpt.read_meta(run_dir)
    assert meta["algorithm"] == name and meta["observation_size"] == env.observation_size


def run_cli(script: str, *args: str, timeout: int = 600, new_process: bool = False) -> subprocess.CompletedProcess:
    """Run `train/SCRIPT.py ARGS` as `python` would (`__main__`, argv, exit status, stdout and stderr).

    In this process by default: the script is what a new interpreter would execute, without the
    interpreter start and imports (and with this session's compiled programs); `new_process`
    starts a real one."""
    path = ROOT / "train" / f"{script}.py"
    if new_process:
        return subprocess.run([sys.executable, str(path), *args], cwd=ROOT, capture_output=True, text=True,
                              timeout=timeout)
    out, err, code = io.StringIO(), io.StringIO(), 0
    argv, cwd = sys.argv, os.getcwd()
    try:
        sys.argv = [str(path), *args]
        os.chdir(ROOT)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                runpy.run_path(str(path), run_name="__main__")
            except SystemExit as exit_:
                code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
            except Exception:  # what the interpreter would print before exiting with 1
                traceback.print_exc()
                code = 1
    finally:
        sys.argv = argv
        os.chdir(cwd)
    return subprocess.CompletedProcess(sys.argv[:1] + list(args), code, out.getvalue(), err.getvalue())


def error_lines(stderr: str) -> list[str]:
    """stderr without the import notices some optional backends print on start-up."""
    return [line for line in stderr.strip().splitlines() if not line.startswith("Failed to import")]
