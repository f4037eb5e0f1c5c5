"""navjax: massively parallel mobile-robot navigation on MuJoCo/MJX, with pure-JAX learners."""

import contextlib as _contextlib
import io as _io
import logging as _logging
import sys as _sys

# mujoco.mjx logs a warning and prints two "Failed to import warp" lines when its optional Warp
# (GPU) backend is missing; navjax never uses it. Anything else printed during the import passes.
_logging.getLogger("absl").setLevel(_logging.ERROR)
with _contextlib.redirect_stdout(_io.StringIO()) as _printed:
    import mujoco.mjx  # noqa: E402,F401
_sys.stdout.write("".join(line for line in _printed.getvalue().splitlines(keepends=True)
                          if not line.startswith(("Failed to import warp", "Failed to import mujoco_warp"))))

from navjax import compat  # noqa: E402,F401  (brax on jax 0.10)
from navjax.env import NavEnv, Outcome, make_env  # noqa: E402
from navjax.scenarios import DEFAULT_SCENARIO, SCENARIOS, configure  # noqa: E402
from navjax.wrappers import VecEnv, make_vec_env  # noqa: E402

__all__ = ["DEFAULT_SCENARIO", "NavEnv", "Outcome", "SCENARIOS", "VecEnv", "configure", "make_env", "make_vec_env"]
