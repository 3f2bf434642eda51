"""Test settings: JAX's persistent compilation cache makes repeated test runs fast; two CPU devices."""

import os
from pathlib import Path

import jax
import pytest

CACHE = os.environ.get("DRONERACING_JAX_CACHE", str(Path(__file__).resolve().parent.parent / ".jax_cache"))
jax.config.update("jax_compilation_cache_dir", CACHE)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
# Subprocesses the tests start (the CLI, the examples) share the cache through the environment.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", CACHE)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
# Two CPU devices on any machine, so that the data-parallel trainer is tested everywhere.
jax.config.update("jax_num_cpu_devices", 2)


@pytest.fixture
def five_gates():
    """A small closed track of five gates (about 34 m a lap) for the planner tests."""
    from droneracing.track import make_track
    return make_track([[0.0, 0, 2], [6, 2, 3], [8, 9, 2], [1, 10, 4], [-4, 5, 2.5]],
                      yaw=[0.3, 1.2, 2.5, -2.6, -1.2], size=1.6, start_pos=[-3.0, -2.0, 2.0], start_yaw=0.3)
