"""Fixtures shared by several test modules, and the session's XLA compilation cache."""

import os
import tempfile

# XLA's CPU compiler with one code-generation thread and LLVM at -O1: the suite is mostly XLA
# compiling small programs, two pytest workers at once on two cores, and these cut its compile
# time by about a quarter with no slower runs (measured on the TD3 training tests). Set before jax
# starts its backend; subprocesses the tests start inherit it.
_FAST_COMPILE = ("--xla_cpu_parallel_codegen_split_count=1", "--xla_backend_optimization_level=1")
os.environ["XLA_FLAGS"] = " ".join([os.environ.get("XLA_FLAGS", ""), *_FAST_COMPILE]).strip()

import jax  # noqa: E402
import pytest  # noqa: E402


def pytest_configure(config):
    """One persistent XLA compilation cache for the session, shared by in-process tests, the CLI
    and multi-process subprocesses they start (through the environment) and pytest-xdist workers:
    many tests build the same training program from fresh closures, which jit's in-memory cache
    cannot reuse but the persistent cache, keyed by the compiled program, can. It starts empty in
    every session, so no result depends on an earlier run."""
    cache = os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="navjax-xla-cache-"))
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))


@pytest.fixture(scope="module")
def fast_compiles():
    """XLA without most optimisations: for modules that compile many small programs and run
    each briefly, where compile time dominates (about a third less compile time, measured on TD3
    and MJX training chunks). A test that runs long (learning) turns them back on with
    `most_optimizations_disabled(False)`."""
    from learner_checks import most_optimizations_disabled

    with most_optimizations_disabled():
        yield


FIRST = ("test_reproduce.py",)
"""Modules that run for minutes: collected first, so that pytest-xdist starts them on one worker
while the other works through the rest (last, one worker finished early and waited)."""


def pytest_collection_modifyitems(session, config, items):
    items.sort(key=lambda item: item.fspath.basename not in FIRST)  # stable: the rest keep their order
