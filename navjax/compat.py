"""Compatibility shims between the pinned releases.

brax 0.14.2's trainers call `jax.device_put_replicated`, which jax 0.10 no longer exports (the
implementation is still in `jax._src.api`). Importing navjax puts it back, so that
`brax.training.agents.ppo.train` runs unmodified on navjax envs.
"""

import jax

if not hasattr(jax, "device_put_replicated"):
    from jax._src.api import device_put_replicated

    jax.device_put_replicated = device_put_replicated
