"""The persistent XLA compilation cache the command lines turn on by default.

A navjax run compiles a handful of large programs (the training chunk, the validation and
evaluation rollouts); on a 2-core CPU an MJX `wheels` chunk takes minutes to compile. XLA can
store each compiled program on disk, keyed by the program, its compiler flags and the jax
version, and load it in seconds the next time the same program is built, in any process. The
train scripts and `python -m navjax.evaluate` keep that cache in `DEFAULT` (`--compile-cache DIR`
elsewhere, `--compile-cache ''` off). A `JAX_COMPILATION_CACHE_DIR` in the environment wins over
the default, so a caller (the test suite) can point every process at one cache of its own.
"""

from __future__ import annotations

import os
from pathlib import Path

DEFAULT = "~/.cache/navjax/xla"
"""Where the command lines keep compiled programs unless told otherwise."""
ENVIRONMENT = "JAX_COMPILATION_CACHE_DIR"


def use(directory: str | None) -> Path | None:
    """Keep compiled programs in `directory` (None: the environment's `JAX_COMPILATION_CACHE_DIR`,
    else `DEFAULT`; empty: no persistent cache); return the directory used. Call it before the
    first compilation."""
    import jax

    if directory == "":
        jax.config.update("jax_enable_compilation_cache", False)
        return None
    if directory is None:
        directory = os.environ.get(ENVIRONMENT) or DEFAULT
    path = Path(directory).expanduser()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ValueError(f"--compile-cache {directory}: cannot create it ({error.strerror}); "
                         f"give a writable directory, or '' for no cache") from None
    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    return path
