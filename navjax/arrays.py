"""Functions written once for NumPy and JAX arrays pick their array module with `array_namespace`."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def array_namespace(*arrays):
    """`jax.numpy` if any of `arrays` is a JAX array (a tracer included), else `numpy`."""
    return jnp if any(isinstance(a, jax.Array) for a in arrays) else np
