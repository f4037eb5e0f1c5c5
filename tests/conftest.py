"""Fixtures shared by several test modules, and the session's XLA compilation cache."""

import os
import tempfile

# XLA's CPU compiler with one code-generation thread, LLVM at -O1 and its older (non-MLIR) fusion
# emitters: the suite is mostly XLA compiling small programs, two pytest workers at once on two
# cores. The first two cut its compile time by about a quarter with no slower runs (measured on the
# TD3 training tests); the emitters cut another 15-35 % (a small TD3 chunk's first call 8-11 s ->
# 6-6.5 s, a `wheels` one 23-28 s -> 15-19 s; SAC's learning test 30 s -> 23 s). The library does
# not use the older emitters: they run the main job's `kinematic` chunk 30 % slower (7.4 s -> 9.7 s
# per 1000 iterations of 512 worlds) and compile its programs no faster. Set before jax starts its
# backend; subprocesses the tests start inherit it.
_FAST_COMPILE = ("--xla_cpu_parallel_codegen_split_count=1", "--xla_backend_optimization_level=1",
                 "--xla_cpu_use_fusion_emitters=false")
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


# Modules by their time in a CI run (`--durations=0`, summed per file, longest first; the rest take
# under 30 s each and follow in file order). pytest-xdist hands whole files to whichever worker is
# free in this order (`--no-loadscope-reorder`: by default it orders files by their number of tests,
# which put the few long ones last), so the run ends on short files and neither worker waits long.
SLOWEST_FIRST = ("test_reproduce.py", "test_ros2.py", "test_finetune.py", "test_offpolicy.py", "test_sac.py", "test_ppo.py",
                 "test_dqn.py", "test_td3.py", "test_grid.py", "test_multiprocess.py", "test_config.py",
                 "test_multidevice.py", "test_motion.py", "test_maze.py", "test_brax_compat.py", "test_env.py",
                 "test_randomization.py", "test_evaluate.py", "test_seeds.py", "test_nan_safety.py",
                 "test_crowd.py", "test_gym.py", "test_robot_model.py", "test_planners.py")


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.fspath.basename, len(rank)))  # stable: order within a file kept


def pytest_runtest_logfinish(nodeid, location):
    """With NAVJAX_TEST_TIMELINE=FILE, one line per test, `worker end-time nodeid`, appended to FILE:
    when each pytest-xdist worker finished what, to see how evenly the two workers share the run."""
    path = os.environ.get("NAVJAX_TEST_TIMELINE")
    if path:
        import time

        with open(path, "a") as f:
            f.write(f"{os.environ.get('PYTEST_XDIST_WORKER', 'main')} {time.time():.1f} {nodeid}\n")
