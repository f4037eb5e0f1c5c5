"""A run as one typed value: `RunSpec` is what `config.json` holds and what the CLI parses.

    spec = RunSpec.load("runs/td3-arena-...")      # any run directory, old formats migrated
    built = build(spec)                            # its env, agent and second-stage agent

A spec has four parts: the algorithm's name, how the env was asked for (`EnvSpec`: scenario and
flags) together with the full `EnvConfig` that resolves to, the learner's config, and the run's
options (`RunOptions`: seeds, evaluation, validation, checkpoints, a second stage, a parent run).
Every field is checked when the spec is built (`RunSpec.__post_init__`), so a bad value gets one
line naming it and what is allowed before anything is written. Options that only say how this
process runs (where, resume, progress bar, multi-process) are the CLI's, not the spec's.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
from pathlib import Path
from typing import Annotated, Any, Callable

import tyro

from navjax.config import DYNAMICS, EnvConfig, config_from_json
from navjax.scenarios import DEFAULT_SCENARIO

VERSION = 2
"""config.json's format. 1 (no "version" key): seed, seeds and finetune at the top level."""

LEARNERS = {"td3": "TD3Config", "ddpg": "DDPGConfig", "sac": "SACConfig", "ppo": "PPOConfig", "dqn": "DQNConfig"}
"""Algorithm name -> its config class in `navjax.agents.<name>`."""


@dataclasses.dataclass(frozen=True)
class EnvSpec:
    """How the env was asked for: a scenario and the flags that change it."""

    scenario: str = DEFAULT_SCENARIO
    """Scenario name (navjax.scenarios.SCENARIOS): empty, cylinders, arena, dynamic, maze, maze_dynamic, crowd."""
    dynamics: str = "kinematic"
    """Robot dynamics: kinematic (fast) or wheels (MJX contact physics)."""
    observation: str = "drlnav44"
    """Observation preset: drlnav44 (40 rays over 360 deg + 4) or front14 (10 rays over 180 deg + 4)."""
    randomize: str = ""
    """Domain randomization preset (navjax.randomization.PRESETS: robust); empty: none."""
    robot: str = ""
    """Robot MJCF (a differential drive with the parts navjax.robot.model lists); empty: the packaged
    TurtleBot3 Burger."""
    overrides: Annotated[tuple[str, ...], tyro.conf.arg(name="env")] = ()
    """Any EnvConfig field as KEY=VALUE, by its name or dotted path, values as in YAML, e.g.
    --env time_limit=30 lidar.num_rays=24 world.start_goal_distance=[1.0,3.0] (navjax.configure)."""

    def options(self) -> dict:
        """The overrides as a dict, each value read as YAML (numbers, true/false, [lists])."""
        return env_options(self.overrides)

    def config(self) -> EnvConfig:
        """The full, validated env config this spec names."""
        from navjax.scenarios import configure

        flags = {"dynamics": self.dynamics, "observation": self.observation}
        if self.randomize:
            flags["randomization"] = self.randomize
        if self.robot:
            flags["robot"] = self.robot
        return configure(self.scenario, **{**flags, **self.options()})

    def to_json(self) -> dict:
        return {"scenario": self.scenario, "dynamics": self.dynamics, "observation": self.observation,
                "robot": self.robot, "randomize": self.randomize, "overrides": self.options()}

    @classmethod
    def from_json(cls, data: dict) -> "EnvSpec":
        data = dict(data)
        overrides = data.pop("overrides", None) or {}
        known = {f.name for f in dataclasses.fields(cls)} - {"overrides"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"env: unknown field {unknown[0]!r}; allowed: {', '.join(sorted(known | {'overrides'}))}")
        return cls(**data, overrides=tuple(f"{k}={json.dumps(v)}" for k, v in overrides.items()))


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """What a run does besides its env and learner: seeds, a second stage, evaluation, checkpoints."""

    seed: int = 0
    seeds: int = 1
    """Independent seeds trained side by side in one program (seed values seed .. seed+seeds-1)."""
    finetune_dynamics: str = ""
    """Second stage: after --total-steps, fine-tune the same learner (networks, optimisers, replay)
    on this dynamics (e.g. wheels) for --finetune-steps; empty: one stage."""
    finetune_steps: int = 0
    """Env steps of the second stage."""
    eval_dynamics: tuple[str, ...] = ("kinematic", "wheels")
    """Dynamics the kept policy is evaluated on at the end (eval.json's by_dynamics); the dynamics
    trained on last always is, and comes first. `contact` (walls and obstacles in MJX) is left out
    by default: it adds about half a minute to the main job; `--eval-dynamics kinematic wheels
    contact` adds it."""
    init_from: str = ""
    """Run directory this run starts from (same algorithm and network sizes), e.g. to fine-tune an
    env1 policy on env2 (paper 003): seed k takes parent seed k's kept (validated) policy and
    normaliser, and its latest critics; optimisers and schedules start fresh."""
    keep_optimiser: bool = False
    """With --init-from: keep the parent's optimiser states and update counters too, so its
    learning-rate, exploration and delay schedules go on where the parent left them."""
    eval_episodes: int = 1000
    """Held-out episodes evaluated at the end (0 skips evaluation)."""
    validation_episodes: int = 500
    """Validation worlds (disjoint from training and held-out ones) scored every --validate-every
    steps; the best-scoring policy is kept, checkpointed and evaluated (0: keep the last policy)."""
    validate_every: int = 0
    """Env steps between validations (0: after every chunk of --chunk-iterations)."""
    checkpoint_every: int = 0
    """Env steps between checkpoints (0: only at the end or on Ctrl-C)."""
    save_buffer: bool = True
    """Keep the replay buffer in checkpoints (needed for an exact --resume)."""


# -- bounds: every numeric field of a spec, by name --------------------------------------------------

Bound = tuple[Callable[[Any], bool], str]
AT_LEAST_1: Bound = (lambda v: v >= 1, ">= 1")
NON_NEGATIVE: Bound = (lambda v: v >= 0, ">= 0")
POSITIVE: Bound = (lambda v: v > 0, "> 0")
UNIT: Bound = (lambda v: 0 <= v <= 1, "in [0, 1]")
UNIT_OPEN_LOW: Bound = (lambda v: 0 < v <= 1, "in (0, 1]")
ANY_FINITE: Bound = (lambda v: True, "a finite number")

BOUNDS: dict[str, Bound] = {
    # run options
    "seed": NON_NEGATIVE, "seeds": AT_LEAST_1, "finetune_steps": NON_NEGATIVE, "eval_episodes": NON_NEGATIVE,
    "validation_episodes": NON_NEGATIVE, "validate_every": NON_NEGATIVE, "checkpoint_every": NON_NEGATIVE,
    # every learner
    "num_envs": AT_LEAST_1, "total_steps": AT_LEAST_1, "chunk_iterations": AT_LEAST_1, "gamma": UNIT,
    "max_grad_norm": NON_NEGATIVE, "encoder_features": AT_LEAST_1, "encoder_channels": AT_LEAST_1,
    # off-policy learners
    "warmup_steps": NON_NEGATIVE, "updates_per_step": AT_LEAST_1, "batch_size": AT_LEAST_1,
    "buffer_capacity": AT_LEAST_1, "tau": UNIT_OPEN_LOW, "n_step": AT_LEAST_1, "critic_lr": POSITIVE,
    "actor_lr": POSITIVE, "lr_final_fraction": UNIT, "weight_decay": NON_NEGATIVE, "priority_alpha": UNIT,
    "priority_beta": UNIT, "critic_hidden": AT_LEAST_1, "actor_hidden": AT_LEAST_1,
    # TD3 / DDPG
    "policy_delay": AT_LEAST_1, "target_noise": NON_NEGATIVE, "target_noise_clip": NON_NEGATIVE,
    "exploration_noise": NON_NEGATIVE, "exploration_final": NON_NEGATIVE, "exploration_decay_updates": AT_LEAST_1,
    "ou_theta": NON_NEGATIVE, "ou_sigma": NON_NEGATIVE, "num_critics": AT_LEAST_1,
    # SAC
    "alpha_lr": POSITIVE, "init_alpha": POSITIVE, "target_entropy": ANY_FINITE, "target_update_every": AT_LEAST_1,
    # DQN
    "epsilon_start": UNIT, "epsilon_final": UNIT, "exploration_fraction": UNIT, "initial_q": ANY_FINITE,
    "cells": NON_NEGATIVE,
    # PPO
    "learning_rate": POSITIVE, "clip_epsilon": POSITIVE, "entropy_coef": NON_NEGATIVE, "gae_lambda": UNIT,
    "log_std_min": ANY_FINITE, "log_std_max": ANY_FINITE, "num_minibatches": AT_LEAST_1,
    "policy_init_scale": POSITIVE, "reward_scale": POSITIVE, "unroll_length": AT_LEAST_1,
    "update_epochs": AT_LEAST_1, "value_coef": NON_NEGATIVE, "policy_hidden": AT_LEAST_1,
    "value_hidden": AT_LEAST_1,
}
"""What each numeric field allows (a tuple field: each of its entries). Floats must also be finite."""

CHOICES: dict[str, tuple[str, ...]] = {
    "optimizer": ("adam", "adamw"), "critic_loss": ("mse", "huber"), "exploration": ("gaussian", "ou"),
    "encoder": ("mlp", "cnn"), "critic_encoder": ("separate", "shared"),
}


def flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def check_fields(config: Any) -> None:
    """One-line ValueError for the first field of `config` (a learner config or `RunOptions`) that
    is out of bounds; a numeric field with no entry in `BOUNDS` is a programming error."""
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if field.name in CHOICES and value not in CHOICES[field.name]:
            raise ValueError(f"{flag(field.name)}={value!r}; allowed: {', '.join(CHOICES[field.name])}")
        entries = value if isinstance(value, tuple) else (value,)
        numbers = [v for v in entries if isinstance(v, (int, float)) and not isinstance(v, bool)]
        if not numbers:
            continue
        if field.name not in BOUNDS:
            raise TypeError(f"{type(config).__name__}.{field.name} has no bound in navjax.spec.BOUNDS")
        check, allowed = BOUNDS[field.name]
        for v in numbers:
            if not math.isfinite(v) or not check(v):
                shown = list(value) if isinstance(value, tuple) else value
                each = "each entry " if isinstance(value, tuple) else ""
                raise ValueError(f"{flag(field.name)}={shown}; {each}must be {allowed}")


def learner_class(algorithm: str) -> type:
    if algorithm not in LEARNERS:
        raise ValueError(f"algorithm={algorithm!r}; allowed: {', '.join(LEARNERS)}")
    return getattr(importlib.import_module(f"navjax.agents.{algorithm}"), LEARNERS[algorithm])


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One training run: algorithm, env, learner config and run options."""

    algorithm: str
    learner: Any
    """The algorithm's config (`navjax.agents.<algorithm>.<NAME>Config`)."""
    env: EnvSpec = EnvSpec()
    run: RunOptions = RunOptions()
    env_config: EnvConfig | None = None
    """The full env the run trains on first; None: resolved from `env` (a resumed run keeps the one
    its config.json holds, whatever the scenario registry says now)."""

    def __post_init__(self):
        if not isinstance(self.learner, learner_class(self.algorithm)):
            raise ValueError(f"learner: a {type(self.learner).__name__}; {self.algorithm} takes "
                             f"{LEARNERS[self.algorithm]}")
        check_fields(self.learner)
        check_fields(self.run)
        for dynamics in (self.env.dynamics, *self.run.eval_dynamics):
            if dynamics not in DYNAMICS:
                raise ValueError(f"dynamics {dynamics!r}; allowed: {', '.join(DYNAMICS)}")
        if self.run.finetune_dynamics:
            if self.run.finetune_dynamics not in DYNAMICS:
                raise ValueError(f"--finetune-dynamics={self.run.finetune_dynamics!r}; allowed: "
                                 f"{', '.join(DYNAMICS)} or '' (one stage)")
            if self.run.finetune_steps < 1:
                raise ValueError(f"--finetune-steps={self.run.finetune_steps}; a --finetune-dynamics stage needs >= 1")
        object.__setattr__(self, "env_config", (self.env_config or self.env.config()).validate())

    @property
    def finetune(self) -> dict | None:
        run = self.run
        return {"dynamics": run.finetune_dynamics, "env_steps": run.finetune_steps} if run.finetune_dynamics else None

    def to_json(self) -> dict:
        """config.json's content."""
        from navjax.training.rundir import to_json

        return {"version": VERSION, "algorithm": self.algorithm, "env": self.env.to_json(),
                "env_config": to_json(self.env_config), "learner": to_json(self.learner), "run": to_json(self.run)}

    @classmethod
    def from_json(cls, data: dict, keep_env_config: bool = True, run_defaults: dict | None = None) -> "RunSpec":
        """The spec of a config.json (any version); `keep_env_config=False` resolves the env again
        from the env spec (a --config file whose flags may change it); `run_defaults` are the run
        options a file leaves out (a train script's own defaults)."""
        data = migrate(data)
        unknown = sorted(set(data) - {"version", "algorithm", "env", "env_config", "learner", "run"})
        if unknown:
            raise ValueError(f"unknown section {unknown[0]!r}; allowed: algorithm, env, env_config, learner, run, version")
        algorithm = data.get("algorithm", "")
        learner = config_from_json(learner_class(algorithm), data.get("learner") or {}, "learner")
        env_config = data.get("env_config") if keep_env_config else None
        return cls(algorithm=algorithm, learner=learner, env=EnvSpec.from_json(data.get("env") or {}),
                   run=config_from_json(RunOptions, {**(run_defaults or {}), **(data.get("run") or {})}, "run"),
                   env_config=config_from_json(EnvConfig, env_config, "env_config") if env_config else None)

    @classmethod
    def load(cls, run_dir: str | Path) -> "RunSpec":
        """The spec in `run_dir`/config.json (a `checkpoints/` folder's run directory too)."""
        from navjax.training.rundir import RunError

        path = Path(run_dir)
        if path.name == "checkpoints" and not (path / "config.json").exists():
            path = path.parent
        file = path / "config.json"
        if not file.exists():
            raise RunError(f"no run in {run_dir} (config.json missing)")
        return cls.from_json(json.loads(file.read_text()))

    @classmethod
    def from_meta(cls, meta: dict) -> "RunSpec":
        """The spec a checkpoint's meta carries: its run's, with the learner's defaults (a policy's
        meta holds its network, not the learner config)."""
        keys = ("version", "algorithm", "env", "env_config", "run") if "version" in meta else V1_KEYS
        return cls.from_json({k: meta[k] for k in keys if k in meta})

    def save(self, run_dir: str | Path) -> None:
        run_dir = Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "config.json").write_text(json.dumps(self.to_json(), indent=2))


V1_KEYS = ("algorithm", "seed", "seeds", "env", "env_config", "finetune", "learner", "run")
"""config.json's sections in version 1."""


def migrate(data: dict) -> dict:
    """A config.json of any version in the current layout. Version 1 kept seed, seeds and the
    second stage ("finetune": {dynamics, env_steps} or null) at the top level and only some run
    options under "run"; runs older still had no "env_config" (it is then resolved from "env")."""
    if not isinstance(data, dict):
        raise ValueError(f"config: expected a mapping, got {type(data).__name__}")
    version = data.get("version", 1)
    if version == VERSION:
        return data
    if version != 1:
        raise ValueError(f"config version {version!r}; this navjax reads versions 1 to {VERSION}")
    data = dict(data)
    run = dict(data.pop("run", None) or {})
    for key in ("seed", "seeds"):
        if key in data:
            run[key] = data.pop(key)
    if "finetune" in data:  # null: one stage
        finetune = data.pop("finetune") or {}
        run.update(finetune_dynamics=finetune.get("dynamics", ""), finetune_steps=finetune.get("env_steps", 0))
    return {**data, "version": VERSION, "run": run}


def env_options(items: tuple[str, ...] | list[str]) -> dict:
    """--env KEY=VALUE items as a dict, each value read as YAML (numbers, true/false, [lists])."""
    import yaml

    options = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--env {item!r}; expected KEY=VALUE, e.g. time_limit=30")
        try:
            options[key] = yaml.safe_load(text) if text else ""
        except yaml.YAMLError:
            raise ValueError(f"--env {item!r}: {text!r} is not a value") from None
    return options


# -- from a spec to what trains ---------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Built:
    """What a spec trains: the env of its first stage, the agent on it and, with a second stage,
    the same learner on the second stage's dynamics."""

    env: Any
    agent: Any
    finetune: Any = None


def make_agent(algorithm: str, env: Any, learner: Any) -> Any:
    """The `Agent` of `algorithm` with config `learner` on `env`."""
    learner_class(algorithm)
    return importlib.import_module(f"navjax.agents.{algorithm}").make_agent(env, learner)


def build(spec: RunSpec, env_config: EnvConfig | None = None) -> Built:
    """The env and agents of `spec` (on `env_config` instead of the spec's own, where given)."""
    from navjax.env import NavEnv

    config = env_config or spec.env_config
    env = NavEnv(config)
    finetune = None
    if spec.run.finetune_dynamics:
        stage2 = NavEnv(dataclasses.replace(config, dynamics=spec.run.finetune_dynamics))
        finetune = make_agent(spec.algorithm, stage2, dataclasses.replace(spec.learner, total_steps=spec.run.finetune_steps))
    return Built(env=env, agent=make_agent(spec.algorithm, env, spec.learner), finetune=finetune)


def env_of_stage(spec: RunSpec, stage: str | None = None) -> Any:
    """The NavEnv a run trained on in `stage` (a dynamics name; None: its first stage)."""
    from navjax.env import NavEnv

    config = spec.env_config
    return NavEnv(dataclasses.replace(config, dynamics=stage) if stage else config)
