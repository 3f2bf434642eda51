"""Test settings: JAX's persistent compilation cache makes repeated test runs fast."""

import os
from pathlib import Path

import jax

jax.config.update("jax_compilation_cache_dir", os.environ.get(
    "DRONERACING_JAX_CACHE", str(Path(__file__).resolve().parent.parent / ".jax_cache")))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
