"""Fixtures shared by several test modules."""

import jax
import pytest


@pytest.fixture(scope="module")
def fast_compiles():
    """XLA without most optimisations: for modules that compile many small programs and run
    each briefly, where compile time dominates."""
    previous = jax.config.read("jax_disable_most_optimizations")
    jax.config.update("jax_disable_most_optimizations", True)
    yield
    jax.config.update("jax_disable_most_optimizations", previous)
