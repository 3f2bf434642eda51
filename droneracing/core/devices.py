"""One JAX CPU device per core, so that data-parallel training (PPOConfig.num_devices) uses them all."""

from __future__ import annotations

import os

import jax


def cpu_cores() -> int:
    """Cores this process may run on (its affinity mask, e.g. under ``taskset``)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def split_cpu(count: int | None = None) -> bool:
    """Expose the CPU as ``count`` JAX devices (default: one per core).

    Works only before JAX's first operation (backends are created then); afterwards, or where
    XLA_FLAGS already fixes the host device count, it changes nothing. GPUs are not affected.
    Returns whether the setting was applied.
    """
    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return False
    try:
        jax.config.update("jax_num_cpu_devices", count or cpu_cores())
    except RuntimeError:  # a backend exists already
        return False
    return True
