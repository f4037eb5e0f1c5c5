"""Orbax checkpoints of a training run, in `RUN_DIR/checkpoints/`.

Each checkpoint step holds three items:
- `state`: the full training state (networks, targets, optimiser states, normaliser, env state,
  exploration noise, PRNG key, iteration counter), enough to continue bit-for-bit;
- `buffer`: the replay buffer, when the run keeps it (`save_buffer`), needed for exact resume;
- `policy`: just what inference needs (policy params and normaliser), plus `meta` (JSON): the
  algorithm, network config and observation layout.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
from pathlib import Path
from typing import Any

import jax
import orbax.checkpoint as ocp

META_FILE = "policy_meta.json"

KILL_DURING_SAVE = "NAVJAX_KILL_DURING_SAVE"
"""Fault injection for the crash tests (tests/test_crash.py): with this variable set to N, the
process SIGKILLs itself while its N-th checkpoint is being written."""

_saves_started = 0


class CheckpointError(ValueError):
    """A missing, foreign or unreadable checkpoint (one-line message)."""


TRASH = "_deleted"
"""Sub-folder of `checkpoints/` that old steps are renamed into before they are removed."""


def manager(run_dir: Path, max_to_keep: int = 2) -> ocp.CheckpointManager:
    # Orbax retires a step past max_to_keep by deleting its folder in place; a process killed
    # during that deletion would leave a half-deleted step folder that looks like a checkpoint.
    # Renaming it into TRASH first is atomic, so every step folder is complete or absent.
    options = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True, todelete_subdir=TRASH)
    return ocp.CheckpointManager(Path(run_dir).resolve() / "checkpoints", options=options)


def _empty_trash(mngr: ocp.CheckpointManager) -> None:
    shutil.rmtree(Path(mngr.directory) / TRASH, ignore_errors=True)


def _flat(tree: Any) -> dict[str, Any]:
    """Leaves by position, without the zero-size ones (orbax cannot store those; e.g. no obstacles)."""
    return {f"leaf_{i:05d}": leaf for i, leaf in enumerate(jax.tree.leaves(tree)) if leaf.size}


def _unflat(template: Any, stored: dict[str, Any]) -> Any:
    leaves, treedef = jax.tree.flatten(template)
    return jax.tree.unflatten(treedef, [stored.get(f"leaf_{i:05d}", leaf) for i, leaf in enumerate(leaves)])


def _abstract(tree: Any) -> dict[str, Any]:
    return jax.tree.map(ocp.utils.to_shape_dtype_struct, _flat(tree))


def save(mngr: ocp.CheckpointManager, step: int, state: Any, policy: Any, meta: dict,
         buffer: Any | None = None) -> None:
    items = {"state": ocp.args.StandardSave(_flat(state)), "policy": ocp.args.StandardSave(_flat(policy)),
             "meta": ocp.args.JsonSave(meta)}
    if buffer is not None:
        items["buffer"] = ocp.args.StandardSave(_flat(buffer))
    global _saves_started
    mngr.save(step, args=ocp.args.Composite(**items))  # orbax writes into a temporary folder ...
    _saves_started += 1
    if os.environ.get(KILL_DURING_SAVE) == str(_saves_started):
        os.kill(os.getpid(), signal.SIGKILL)
    mngr.wait_until_finished()  # ... and renames it to the step's folder once every item is written
    _empty_trash(mngr)


def restore_training(mngr: ocp.CheckpointManager, state_like: Any, buffer_like: Any | None) -> tuple[int, Any, Any]:
    """(step, state, buffer or None) of the latest checkpoint, shaped and sharded like the templates."""
    step = mngr.latest_step()
    if step is None:
        raise CheckpointError(f"no checkpoint to resume in {mngr.directory}")
    items = {"state": ocp.args.StandardRestore(_abstract(state_like))}
    has_buffer = buffer_like is not None and (Path(mngr.directory) / str(step) / "buffer").exists()
    if has_buffer:
        items["buffer"] = ocp.args.StandardRestore(_abstract(buffer_like))
    restored = mngr.restore(step, args=ocp.args.Composite(**items))
    state = _unflat(state_like, restored["state"])
    return step, state, _unflat(buffer_like, restored["buffer"]) if has_buffer else None


def checkpoint_dir(path: str | Path) -> Path:
    """The checkpoints folder of a run dir, or `path` itself when it already is one."""
    path = Path(path)
    if (path / "checkpoints").is_dir():
        return path / "checkpoints"
    if path.is_dir() and any(p.name.isdigit() for p in path.iterdir()):
        return path
    raise CheckpointError(f"no checkpoints found at {path} (expected RUN_DIR or RUN_DIR/checkpoints)")


def read_meta(path: str | Path, step: int | None = None) -> tuple[int, dict]:
    """(step, meta) of a checkpoint, the latest one by default."""
    folder = checkpoint_dir(path)
    steps = sorted(int(p.name) for p in folder.iterdir() if p.name.isdigit())
    if not steps:
        raise CheckpointError(f"no checkpoints found in {folder}")
    step = steps[-1] if step is None else step
    meta_path = folder / str(step) / "meta" / "metadata"
    try:
        return step, json.loads(meta_path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise CheckpointError(f"checkpoint {folder / str(step)} is corrupt or incomplete ({error.__class__.__name__})") from None


def restore_policy(path: str | Path, policy_like: Any, step: int | None = None) -> Any:
    """Policy params (+ normaliser) of a checkpoint, for inference."""
    folder = checkpoint_dir(path)
    step, _ = read_meta(folder, step)
    with ocp.CheckpointManager(folder.resolve()) as mngr:
        try:
            restored = mngr.restore(step, args=ocp.args.Composite(policy=ocp.args.StandardRestore(_abstract(policy_like))))
        except Exception as error:  # orbax raises several types for damaged files
            raise CheckpointError(f"checkpoint {folder / str(step)} could not be read: {str(error).splitlines()[0][:200]}") from None
    return _unflat(policy_like, restored["policy"])
