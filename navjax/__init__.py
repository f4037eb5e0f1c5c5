"""navjax: massively parallel mobile-robot navigation on MuJoCo/MJX, with pure-JAX learners."""

import logging as _logging

# mujoco.mjx logs a warning when its optional Warp backend is missing; navjax never uses it.
_logging.getLogger("absl").setLevel(_logging.ERROR)

from navjax import compat  # noqa: E402,F401  (brax on jax 0.10)
from navjax.env import NavEnv, Outcome, make_env  # noqa: E402
from navjax.scenarios import DEFAULT_SCENARIO, SCENARIOS, configure  # noqa: E402
from navjax.wrappers import VecEnv, make_vec_env  # noqa: E402

__all__ = ["DEFAULT_SCENARIO", "NavEnv", "Outcome", "SCENARIOS", "VecEnv", "configure", "make_env", "make_vec_env"]
