"""The command line shared by `train/*.py`: typed flags from dataclasses (tyro), one-line errors."""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from typing import Annotated, Any, Callable

import tyro

from navjax.scenarios import DEFAULT_SCENARIO


@dataclasses.dataclass
class RunArgs:
    """Where and on what to train."""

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
    env: tuple[str, ...] = ()
    """Any EnvConfig field as KEY=VALUE, by its name or dotted path, values as in YAML, e.g.
    --env time_limit=30 lidar.num_rays=24 world.start_goal_distance=[1.0,3.0] (navjax.configure)."""
    config: str = ""
    """JSON or YAML file of run settings, laid out as a run's config.json (whose file re-runs that
    run); flags given beside it win."""
    finetune_dynamics: str = ""
    """Second stage: after --total-steps, fine-tune the same learner (networks, optimisers, replay)
    on this dynamics (e.g. wheels) for --finetune-steps; empty: one stage."""
    finetune_steps: int = 0
    """Env steps of the second stage."""
    eval_dynamics: tuple[str, ...] = ("kinematic", "wheels")
    """Dynamics the kept policy is evaluated on at the end (eval.json's by_dynamics); the dynamics
    trained on last always is, and comes first."""
    init_from: str = ""
    """Run directory whose latest networks and normaliser this run starts from (same algorithm and
    network sizes), e.g. to fine-tune an env1 policy on env2 (paper 003)."""
    seed: int = 0
    seeds: int = 1
    """Independent seeds trained side by side in one program (seed values seed .. seed+seeds-1)."""
    run_dir: str = ""
    """Run directory; default runs/ALGO-SCENARIO-sSEED-TIME."""
    resume: bool = False
    """Continue the run in --run-dir from its latest checkpoint (its saved config wins)."""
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
    progress: bool = True
    """Show the progress bar."""
    coordinator: str = ""
    """HOST:PORT of process 0 for a multi-process run (`jax.distributed.initialize`); empty: one process."""
    num_processes: int = 1
    """Processes of a multi-process run (one per host, or per GPU)."""
    process_id: int = 0
    """This process's index in a multi-process run (0 .. num-processes - 1)."""


def fail(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(2)


def main(name: str, config_cls: type, make_agent: Callable[..., Any], argv: list[str] | None = None,
         run_defaults: dict | None = None) -> dict:
    """Parse flags into (RunArgs, config_cls), build the env and the agent (`make_agent(env, config)`)
    and train it with `navjax.training.train`; bad input exits with one line. `run_defaults`
    changes RunArgs' defaults for this algorithm's script."""
    import json

    from navjax.checkpoint import CheckpointError
    from navjax.env import make_env
    from navjax.training import train
    from navjax.training.driver import learned_from_run

    Args = dataclasses.make_dataclass("Args", [
        ("run", RunArgs, dataclasses.field(default_factory=lambda: RunArgs(**(run_defaults or {})))),
        ("agent", config_cls, dataclasses.field(default_factory=config_cls)),
    ])
    default = None
    config_file = _config_path(sys.argv[1:] if argv is None else list(argv))
    if config_file:
        try:
            default = Args(*_defaults_from_file(_read_config_file(config_file), name, config_cls, run_defaults))
        except (ValueError, TypeError) as error:
            fail(str(error).splitlines()[0])

    args = tyro.cli(Annotated[Args, tyro.conf.OmitArgPrefixes], args=argv, default=default,
                    description=f"Train {name.upper()} on a navjax scenario.")
    run, agent = args.run, args.agent
    if run.coordinator:
        start_distributed(run)
    run_dir = run.run_dir or os.path.join("runs", f"{name}-{run.scenario}-s{run.seed}-{time.strftime('%Y%m%d-%H%M%S')}")
    try:
        saved_env = None
        if run.resume:
            saved = _saved_config(run_dir, name)
            spec = dict(saved["env"])
            run = dataclasses.replace(run, **{k: v for k, v in spec.items() if hasattr(run, k) and k != "env"},
                                      env=tuple(f"{k}={json.dumps(v)}" for k, v in spec.get("overrides", {}).items()),
                                      seed=saved["seed"], seeds=saved.get("seeds", 1),
                                      finetune_dynamics=(saved.get("finetune") or {}).get("dynamics", ""),
                                      finetune_steps=(saved.get("finetune") or {}).get("env_steps", 0))
            run = dataclasses.replace(run, **{k: tuple(v) if isinstance(v, list) else v
                                              for k, v in (saved.get("run") or {}).items() if k in _RUN_KEYS})
            agent = _from_json(config_cls, saved["learner"])
            saved_env = _saved_env(saved)  # the full env the run trained on, whatever the scenario says now
        if agent.num_envs < 1:
            fail(f"--num-envs={agent.num_envs}; must be >= 1")
        if run.seeds < 1:
            fail(f"--seeds={run.seeds}; must be >= 1")
        for dynamics in run.eval_dynamics:
            if dynamics not in ("kinematic", "wheels"):
                fail(f"--eval-dynamics {dynamics!r}; allowed: kinematic, wheels")
        if run.finetune_dynamics and run.finetune_steps < 1:
            fail(f"--finetune-steps={run.finetune_steps}; a --finetune-dynamics stage needs >= 1")
        env_spec = {"scenario": run.scenario, "dynamics": run.dynamics, "observation": run.observation,
                    "robot": run.robot, "randomize": run.randomize, "overrides": env_options(run.env)}
        env = saved_env or make_env(run.scenario, **_env_overrides(run))
        finetune = None
        if run.finetune_dynamics:
            from navjax.env import NavEnv

            finetune_env = NavEnv(dataclasses.replace(env.config, dynamics=run.finetune_dynamics))
            finetune = make_agent(finetune_env, dataclasses.replace(agent, total_steps=run.finetune_steps))
        init_from = None
        if run.init_from and not run.resume:
            parent = _saved_config(run.init_from, name, flag="--init-from")
            parent_env = _saved_env(parent)
            init_from = learned_from_run(make_agent(parent_env, _from_json(config_cls, parent["learner"])), run.init_from)
        return train(make_agent(env, agent), seed=run.seed, seeds=run.seeds, run_dir=run_dir, resume=run.resume,
                     eval_episodes=run.eval_episodes, checkpoint_every=run.checkpoint_every,
                     validation_episodes=run.validation_episodes, validate_every=run.validate_every,
                     save_buffer=run.save_buffer, progress=run.progress, env_spec=env_spec,
                     run_options={k: getattr(run, k) for k in _RUN_KEYS},
                     finetune=finetune, init_from=init_from, eval_dynamics=tuple(run.eval_dynamics))
    except (ValueError, CheckpointError, json.JSONDecodeError) as error:
        if os.environ.get("NAVJAX_DEBUG"):
            raise
        fail(str(error).splitlines()[0])


def start_distributed(run: RunArgs) -> None:
    """Join a multi-process run: must come before any other JAX computation in the process."""
    import jax

    if not 0 <= run.process_id < run.num_processes:
        fail(f"--process-id={run.process_id}; must be in 0..{run.num_processes - 1}")
    if not run.run_dir:
        fail("a multi-process run needs --run-dir (a directory every process can reach)")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=run.coordinator, num_processes=run.num_processes,
                               process_id=run.process_id)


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


def _env_overrides(run: RunArgs) -> dict:
    overrides = {"dynamics": run.dynamics, "observation": run.observation}
    if run.randomize:
        overrides["randomization"] = run.randomize
    if run.robot:
        overrides["robot"] = run.robot
    return {**overrides, **env_options(run.env)}


def _read_config_file(path: str) -> dict:
    """A --config file (JSON, or YAML by its suffix) as a dict."""
    import json
    from pathlib import Path

    file = Path(path)
    if not file.is_file():
        raise ValueError(f"--config {path}: no such file")
    text = file.read_text()
    try:
        if file.suffix.lower() in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except Exception as error:  # yaml.YAMLError / json.JSONDecodeError: one line either way
        raise ValueError(f"--config {path}: not valid {file.suffix.lstrip('.').upper() or 'JSON'} "
                         f"({str(error).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise ValueError(f"--config {path}: expected a mapping at the top level")
    return data


_RUN_KEYS = ("eval_episodes", "validation_episodes", "validate_every", "checkpoint_every", "save_buffer",
             "eval_dynamics")
"""RunArgs a run's config.json records under "run" (beside seed, seeds, env and finetune)."""


def _defaults_from_file(data: dict, name: str, config_cls: type, run_defaults: dict | None):
    """(RunArgs, learner config) a --config file sets; a run's config.json gives that run's."""
    if data.get("algorithm", name) != name:
        raise ValueError(f"--config holds a {data['algorithm']!r} run; this script trains {name!r}")
    allowed = {"algorithm", "seed", "seeds", "env", "env_config", "finetune", "learner", "run"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ValueError(f"--config: unknown section {unknown[0]!r}; allowed: {', '.join(sorted(allowed))}")
    spec = dict(data.get("env") or {})
    overrides = spec.pop("overrides", {}) or {}
    run_fields = {f.name for f in dataclasses.fields(RunArgs)}
    values = {**(run_defaults or {}), **{k: v for k, v in spec.items() if k in run_fields}}
    for key in ("seed", "seeds"):
        if key in data:
            values[key] = data[key]
    for key, value in (data.get("run") or {}).items():
        if key not in _RUN_KEYS:
            raise ValueError(f"--config: unknown run option {key!r}; allowed: {', '.join(_RUN_KEYS)}")
        values[key] = tuple(value) if isinstance(value, list) else value
    if "finetune" in data:  # a run's config.json always says; null there means one stage
        finetune = data["finetune"] or {}
        values.update(finetune_dynamics=finetune.get("dynamics", ""), finetune_steps=finetune.get("env_steps", 0))
    import json

    values["env"] = tuple(f"{k}={json.dumps(v)}" for k, v in overrides.items())
    from navjax.config import config_from_json

    return RunArgs(**values), config_from_json(config_cls, data.get("learner") or {}, "learner")


def _config_path(argv: list[str]) -> str:
    """The value of --config in argv (read before the other flags, whose defaults it sets)."""
    for i, arg in enumerate(argv):
        if arg == "--config" and i + 1 < len(argv):
            return argv[i + 1]
        if arg.startswith("--config="):
            return arg.split("=", 1)[1]
    return ""


def _saved_env(saved: dict):
    """The env a run's config.json describes: its full env config (older runs: scenario and flags)."""
    from navjax.config import EnvConfig, config_from_json
    from navjax.env import NavEnv, make_env

    if saved.get("env_config"):
        return NavEnv(config_from_json(EnvConfig, saved["env_config"], "env_config"))
    spec = saved["env"]
    return make_env(spec["scenario"], **_env_overrides(RunArgs(**{k: v for k, v in spec.items() if hasattr(RunArgs, k)})))


def _saved_config(run_dir: str, name: str, flag: str = "--resume") -> dict:
    import json
    from pathlib import Path

    from navjax.training import RunError

    path = Path(run_dir) / "config.json"
    if not path.exists():
        raise RunError(f"{flag}: no run in {run_dir} (config.json missing)")
    saved = json.loads(path.read_text())
    if saved.get("algorithm") != name:
        other = "--run-dir" if flag == "--resume" else f"{flag} directory"
        raise RunError(f"run dir {run_dir} holds a {saved.get('algorithm')!r} run, not {name!r}; choose another {other}")
    return saved


def _from_json(cls: type, values: dict) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items() if k in fields}
    return cls(**kwargs)
