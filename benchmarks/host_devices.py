"""The environment of a child process that sees `n` CPU host devices (one per core for n = 2).

JAX fixes its device list when it starts, so a benchmark that compares device counts runs each
count in a child process under `XLA_FLAGS=--xla_force_host_platform_device_count=n`.
"""

from __future__ import annotations

import os


def child_env(devices: int, **extra: str) -> dict[str, str]:
    """This process's environment with XLA forced to `devices` host devices (other XLA flags kept)."""
    flags = [f for f in os.environ.get("XLA_FLAGS", "").split() if "force_host_platform_device_count" not in f]
    return {**os.environ, **extra,
            "XLA_FLAGS": " ".join(flags + [f"--xla_force_host_platform_device_count={devices}"])}
