"""Test settings: XLA's CPU backend without LLVM optimizations and without its fusion emitters (each
roughly halves compile time; the tests' programs are compiled far more than they are run), JAX's
persistent compilation cache (every program, however small: the test processes share them) makes
repeated test runs fast; two CPU devices."""

import os
from pathlib import Path

# Before JAX creates its backend; subprocesses the tests start inherit it. A test whose program runs
# long compiles it optimized: jax.jit(..., compiler_options={"xla_backend_optimization_level": 2}).
# The command line keeps XLA's defaults: with full optimization, fusion emitters off run slower.
for flag in ("--xla_backend_optimization_level=0", "--xla_cpu_use_fusion_emitters=false"):
    if flag.split("=")[0] not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + flag).strip()

import jax  # noqa: E402
import pytest  # noqa: E402

CACHE = os.environ.get("DRONERACING_JAX_CACHE", str(Path(__file__).resolve().parent.parent / ".jax_cache"))
jax.config.update("jax_compilation_cache_dir", CACHE)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
# Subprocesses the tests start (the CLI, the examples) share the cache through the environment.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", CACHE)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
# Two CPU devices on any machine, so that the data-parallel trainer is tested everywhere.
jax.config.update("jax_num_cpu_devices", 2)


@pytest.fixture
def five_gates():
    """A small closed track of five gates (about 34 m a lap) for the planner tests."""
    from droneracing.core.track import make_track
    return make_track([[0.0, 0, 2], [6, 2, 3], [8, 9, 2], [1, 10, 4], [-4, 5, 2.5]],
                      yaw=[0.3, 1.2, 2.5, -2.6, -1.2], size=1.6, start_pos=[-3.0, -2.0, 2.0], start_yaw=0.3)


@pytest.fixture
def climb_course():
    """Two gates stacked above the start, facing up: full thrust flies straight through both."""
    import numpy as np

    from droneracing.core.track import make_track
    up = np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]])  # gate x axis (traversal) = world z
    return make_track([[0, 0, 4.0], [0, 0, 9.0]], rot=np.stack([up, up]), start_pos=[0, 0, 1.0], start_yaw=0.0,
                      closed=False)


def pytest_collection_modifyitems(config, items):
    """The slow tests first and split between the two halves of the list (pytest-xdist's worksteal gives
    each worker one contiguous half to start with, and steals from the ends): each worker starts on half
    of the long tests, and the short ones fill in at the end, so that no worker is left with a long test
    while the other idles. The order is the same on every worker (the collection is)."""
    slow = [i for i in items if i.get_closest_marker("slow")]
    rest = [i for i in items if not i.get_closest_marker("slow")]
    first, second = slow[0::2], slow[1::2]
    half = len(items) // 2
    items[:] = first + rest[:half - len(first)] + second + rest[half - len(first):]


# DRONERACING_SPENT=PREFIX: each test process writes PREFIX.<pid>.json, the seconds JAX spent tracing,
# lowering and compiling (in all and per compiled function) and the compiles per function, to find
# where the suite's time goes.
_SPENT: dict = {}


def _spent(event: str, seconds: float, fun_name: str = "", **_) -> None:
    _SPENT[event] = _SPENT.get(event, 0.0) + seconds
    if event.endswith("backend_compile_duration"):
        key = "compile " + fun_name
        _SPENT[key] = _SPENT.get(key, 0.0) + seconds
        _SPENT["count " + fun_name] = _SPENT.get("count " + fun_name, 0) + 1


jax.monitoring.register_event_duration_secs_listener(_spent)


def pytest_sessionfinish(session):
    import json
    out = os.environ.get("DRONERACING_SPENT")
    if out:
        with open(f"{out}.{os.getpid()}.json", "w") as f:
            json.dump(_SPENT, f, indent=1)
