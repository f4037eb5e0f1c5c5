"""The command line shared by `train/*.py`: the flags are a `RunSpec`'s fields (tyro) plus how this
process runs it (`ProcessArgs`); bad input exits with one line."""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from typing import Annotated

import tyro

from navjax import compile_cache, presets
from navjax.training.rundir import RunError
from navjax.spec import EnvSpec, RunOptions, RunSpec, learner_class


@dataclasses.dataclass
class ProcessArgs:
    """How this process runs a spec: where, whether it resumes, and with which peers."""

    config: str = ""
    """JSON or YAML file of run settings, laid out as a run's config.json (whose file re-runs that
    run); flags given beside it win."""
    preset: str = ""
    """A paper's own setting (navjax.presets.PRESETS, e.g. paper003-sac-r1-env1): its state, reward,
    world, limits and hyperparameters; flags given beside it win."""
    run_dir: str = ""
    """Run directory; default runs/ALGO-SCENARIO-sSEED-TIME."""
    resume: bool = False
    """Continue the run in --run-dir from its latest checkpoint (its saved config wins)."""
    progress: bool = True
    """Show the progress bar."""
    compile_cache: str | None = None
    """Directory of the persistent XLA compilation cache, so that a second run loads its programs
    in seconds instead of compiling them (default: $JAX_COMPILATION_CACHE_DIR, else
    ~/.cache/navjax/xla; '' turns it off)."""
    coordinator: str = ""
    """HOST:PORT of process 0 for a multi-process run (`jax.distributed.initialize`); empty: one process."""
    num_processes: int = 1
    """Processes of a multi-process run (one per host, or per GPU)."""
    process_id: int = 0
    """This process's index in a multi-process run (0 .. num-processes - 1)."""


def fail(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(2)


def main(name: str, argv: list[str] | None = None, run_defaults: dict | None = None) -> dict:
    """Parse flags into a `RunSpec` of algorithm `name` and train it (`navjax.training.train_spec`);
    bad input exits with one line before anything is written. `run_defaults` changes RunOptions'
    defaults for this algorithm's script."""
    from navjax.checkpoint import CheckpointError
    from navjax.training import train_spec

    args = parse(name, argv, run_defaults)
    process = args.process
    if process.coordinator:
        start_distributed(process)
    try:
        compile_cache.use(process.compile_cache)
    except ValueError as error:
        fail(str(error))
    run_dir = process.run_dir or os.path.join(
        "runs", f"{name}-{args.env.scenario}-s{args.run.seed}-{time.strftime('%Y%m%d-%H%M%S')}")
    try:
        if process.resume:
            spec = RunSpec.load(run_dir)
            if spec.algorithm != name:
                raise RunError(f"run dir {run_dir} holds a {spec.algorithm!r} run, not {name!r}; choose another --run-dir")
        else:
            spec = args.spec(name)
        return train_spec(spec, run_dir, resume=process.resume, progress=process.progress)
    except (ValueError, CheckpointError, json.JSONDecodeError) as error:
        if os.environ.get("NAVJAX_DEBUG"):
            raise
        fail(str(error).splitlines()[0])


def parse(name: str, argv: list[str] | None = None, run_defaults: dict | None = None):
    """The flags of algorithm `name`'s script (argv; default sys.argv) as parsed arguments: `env`,
    `run`, `agent`, `process` and `spec(name)`, the `RunSpec` they give. A --config file or a
    --preset sets the defaults the other flags change."""
    config_cls = learner_class(name)
    Args = dataclasses.make_dataclass("Args", [
        ("env", EnvSpec, dataclasses.field(default_factory=EnvSpec)),
        ("run", RunOptions, dataclasses.field(default_factory=lambda: RunOptions(**(run_defaults or {})))),
        ("agent", config_cls, dataclasses.field(default_factory=config_cls)),
        ("process", ProcessArgs, dataclasses.field(default_factory=ProcessArgs)),
    ], namespace={"spec": lambda self, algorithm: RunSpec(algorithm=algorithm, env=self.env, run=self.run,
                                                            learner=self.agent)})
    default = None
    given = sys.argv[1:] if argv is None else list(argv)
    config_file, preset_name = _flag_value(given, "--config"), _flag_value(given, "--preset")
    if config_file and preset_name:
        fail("--config and --preset both set the run's defaults; give one of them")
    if config_file or preset_name:
        try:
            data = _read_config_file(config_file) if config_file else presets.get(preset_name, name).settings
        except ValueError as error:
            fail(str(error))
        if data.get("algorithm", name) != name:
            fail(f"--config holds a {data['algorithm']!r} run; this script trains {name!r}")
        source = f"--config {config_file}" if config_file else f"--preset {preset_name}"
        try:
            saved = RunSpec.from_json({"algorithm": name, **data}, keep_env_config=False, run_defaults=run_defaults)
        except (ValueError, TypeError) as error:
            fail(f"{source}: {str(error).splitlines()[0]}")
        default = Args(env=saved.env, run=saved.run, agent=saved.learner,
                       process=ProcessArgs(config=config_file, preset=preset_name))

    return tyro.cli(Annotated[Args, tyro.conf.OmitArgPrefixes], args=argv, default=default,
                    description=f"Train {name.upper()} on a navjax scenario.")


def start_distributed(run: ProcessArgs) -> None:
    """Join a multi-process run: must come before any other JAX computation in the process."""
    import jax

    if not 0 <= run.process_id < run.num_processes:
        fail(f"--process-id={run.process_id}; must be in 0..{run.num_processes - 1}")
    if not run.run_dir:
        fail("a multi-process run needs --run-dir (a directory every process can reach)")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=run.coordinator, num_processes=run.num_processes,
                               process_id=run.process_id)


def _read_config_file(path: str) -> dict:
    """A --config file (JSON, or YAML by its suffix) as a dict."""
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


def _flag_value(argv: list[str], flag: str) -> str:
    """The value of `flag` (--config, --preset) in argv, read before the other flags, whose
    defaults it sets."""
    for i, arg in enumerate(argv):
        if arg == flag and i + 1 < len(argv):
            return argv[i + 1]
        if arg.startswith(f"{flag}="):
            return arg.split("=", 1)[1]
    return ""


