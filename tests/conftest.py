"""Test set-up: float64 and a persistent compilation cache, switched on here and never at import."""

import os

import jax
import pytest

jax.config.update("jax_enable_x64", True)
_cache = os.environ.get("JAX_COMPILATION_CACHE_DIR") or os.path.join(
    os.path.expanduser("~"), ".cache", "tendonsim", "jax")
os.makedirs(_cache, exist_ok=True)
jax.config.update("jax_compilation_cache_dir", _cache)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


@pytest.fixture(scope="session")
def design():
  from jaxtensegrity import params
  return params.design()
