"""The persistent XLA compilation cache the command lines use (`navjax.compile_cache`): a program
compiled in one process is stored, and another process building it loads it instead of compiling."""

import os
import subprocess
import sys

import pytest

from navjax import compile_cache

PROGRAM = """
import time, jax, jax.numpy as jnp
from navjax import compile_cache
used = compile_cache.use({directory!r})
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
f = jax.jit(lambda x: jnp.sin(x) @ jnp.cos(x).T + {salt})
start = time.perf_counter(); f(jnp.ones((64, 64))).block_until_ready()
print(used, jax.config.jax_enable_compilation_cache)
"""


def run(directory, home, salt=1.0):
    env = {k: v for k, v in os.environ.items() if k != compile_cache.ENVIRONMENT}
    env["HOME"] = str(home)
    out = subprocess.run([sys.executable, "-c", PROGRAM.format(directory=directory, salt=salt)], env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.split()


def entries(folder):
    return sorted(p.name for p in folder.iterdir()) if folder.is_dir() else []


def test_default_cache_is_written_once_and_reused(tmp_path):
    default = tmp_path / ".cache" / "navjax" / "xla"
    used, enabled = run(None, tmp_path)
    assert used == str(default) and enabled == "True"
    first = entries(default)
    assert any(name.startswith("jit_") for name in first), first  # the program is stored
    run(None, tmp_path)  # the same program again: read from the cache, nothing new stored
    assert entries(default) == first
    run(None, tmp_path, salt=2.0)  # another program: one more entry
    assert len(entries(default)) > len(first)


def test_empty_directory_turns_the_cache_off(tmp_path):
    used, enabled = run("", tmp_path)
    assert used == "None" and enabled == "False"
    assert not (tmp_path / ".cache").exists()


def test_unwritable_directory_is_one_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ValueError, match=r"--compile-cache .*file/xla: cannot create it") as error:
        compile_cache.use(str(blocker / "xla"))
    assert "\n" not in str(error.value)
