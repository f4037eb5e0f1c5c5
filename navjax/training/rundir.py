"""Run directories: what a fresh run writes first and what a resumed run checks.

Rules, so that bad input never corrupts a run:
- a fresh run refuses a directory that already holds checkpoints (pass `--resume` or another dir);
- `--resume` refuses a directory whose checkpoints belong to another algorithm or that has none;
- a resumed run takes its configuration from `config.json`;
- one training process at a time: the writer holds an exclusive lock on `RUN_DIR/.lock` (flock,
  so the kernel releases it when the process ends, even by SIGKILL) and a second one is refused.
"""

from __future__ import annotations

import dataclasses
import fcntl
import json
import os
from pathlib import Path
from typing import Any


class RunError(ValueError):
    """A bad run directory or flag: one line, raised before anything is written."""


def to_json(obj: Any) -> Any:
    """A config dataclass (nested) as JSON-ready values."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_json(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [to_json(x) for x in obj]
    return obj


def has_checkpoint(run_dir: Path) -> bool:
    folder = run_dir / "checkpoints"
    return folder.is_dir() and any(p.name.isdigit() for p in folder.iterdir())


def read_config(run_dir: Path) -> dict | None:
    path = run_dir / "config.json"
    return json.loads(path.read_text()) if path.exists() else None


def prepare(run_dir: Path, algorithm: str, resume: bool) -> dict | None:
    """Check the run dir against the request; return the saved config when resuming."""
    saved = read_config(run_dir)
    checkpointed = has_checkpoint(run_dir)
    if saved is not None and saved.get("algorithm") != algorithm and (checkpointed or resume):
        raise RunError(f"run dir {run_dir} holds a {saved.get('algorithm')!r} run, not {algorithm!r}; "
                       f"choose another --run-dir")
    if resume:
        if not checkpointed or saved is None:
            raise RunError(f"--resume: no checkpoint in {run_dir / 'checkpoints'}")
        return saved
    if checkpointed:
        raise RunError(f"run dir {run_dir} already holds checkpoints; pass --resume or choose another --run-dir")
    return None


def write_config(run_dir: Path, config: dict) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(config, indent=2))


class RunLock:
    """An exclusive lock on a run directory; `release()` (or the process's end) frees it."""

    def __init__(self, fd: int):
        self.fd = fd

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing the descriptor drops the flock
            self.fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def lock(run_dir: Path) -> RunLock:
    """Lock `run_dir` (created if missing) for this process; a one-line RunError if another holds it."""
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / ".lock"
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise RunError(f"run dir {run_dir} is in use by another training process (pid {holder}, {path}); "
                       f"wait for it to end or choose another --run-dir") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return RunLock(fd)
