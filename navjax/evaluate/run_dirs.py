"""Evaluation of a run directory's checkpoint (`python -m navjax.evaluate RUN_DIR`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

from navjax.env import NavEnv
from navjax.evaluate.held_out import Evaluation, evaluate


def env_for_run(meta: dict, scenario: str | None = None, dynamics: str | None = None) -> NavEnv:
    """The env a checkpoint's policy was trained on last: its run's spec (`RunSpec.from_meta`) on
    the dynamics of the checkpoint's `stage`, optionally on another scenario or dynamics."""
    import dataclasses

    from navjax.spec import RunSpec

    spec = RunSpec.from_meta(meta)
    dynamics = dynamics or meta.get("stage") or spec.env.dynamics
    if scenario is None:
        config, name = spec.env_config, spec.env.scenario
    else:
        config, name = dataclasses.replace(spec.env, scenario=scenario).config(), scenario
    env = NavEnv(dataclasses.replace(config, dynamics=dynamics))
    if env.observation_size != meta["observation_size"]:
        raise ValueError(f"scenario {name!r} gives {env.observation_size} observations; "
                         f"the policy takes {meta['observation_size']}")
    return env


def evaluate_run(run_dir: str | Path, scenario: str | None = None, episodes: int = 1000, seed: int = 0, *,
                 dynamics: str | None = None,
                 targets: Sequence | None = None, per_target: int = 25, json_path: str | Path | None = None,
                 plot_path: str | Path | None = None, plot_episodes: int = 6, spl: bool = True,
                 policy_seed: int = 0) -> Evaluation:
    """Evaluate a run directory's (or checkpoint folder's) latest policy (`policy_seed`: which of a
    `--seeds K` run's); optionally write the summary as JSON and a trajectory plot as PNG."""
    from navjax.inference import load_policy
    from navjax.spec import RunSpec

    policy = load_policy(run_dir, seed=policy_seed)
    env = env_for_run(policy.meta, scenario, dynamics)
    result = evaluate(env, policy.bundle, episodes, seed, targets=targets, per_target=per_target, spl=spl,
                      record=plot_path is not None, name=policy.algorithm)
    result.summary = {"run_dir": str(run_dir), "checkpoint_step": policy.step, "scenario": scenario or
                      RunSpec.from_meta(policy.meta).env.scenario, "dynamics": env.config.dynamics, "seed": seed,
                      **result.summary}
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(result.to_json(), indent=2))
    if plot_path:
        from navjax.evaluate.plots import plot_trajectories

        plot_trajectories({result.name: result.episodes}, env.config, plot_path, episodes=plot_episodes,
                          title=f"{result.name} on {result.summary['scenario']} (held-out worlds)")
    return result


def animate_run(run_dir: str | Path, path: str | Path, scenario: str | None = None, episodes: int = 3, seed: int = 0,
                *, dynamics: str | None = None, stride: int = 1) -> Path:
    """Animate a run's latest policy on the first `episodes` held-out worlds (see
    `navjax.evaluate.animate`): a GIF, or an MP4 where ffmpeg is installed."""
    from navjax.evaluate.animate import animate, check_path, record
    from navjax.inference import load_policy
    from navjax.world.layout import eval_keys

    check_path(path)  # before the rollout, not after it
    if not 1 <= episodes <= 8:
        raise ValueError(f"--animate-episodes={episodes}; allowed: 1 to 8")
    policy = load_policy(run_dir)
    env = env_for_run(policy.meta, scenario, dynamics)
    frames = record(env, policy.bundle, eval_keys(episodes, seed))
    return animate(frames, env.config, path, stride=stride)
