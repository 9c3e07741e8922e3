"""Process set-up for the command line: float64, the compilation cache, quiet imports."""

import contextlib
import io
import os


def setup(x64: bool = True) -> None:
  """Switches on float64 and a persistent compilation cache, before any JAX work.

  The cache lives in $JAX_COMPILATION_CACHE_DIR, else ~/.cache/tendonsim/jax.
  """
  import jax
  jax.config.update("jax_enable_x64", x64)
  cache = os.environ.get("JAX_COMPILATION_CACHE_DIR") or os.path.join(
      os.path.expanduser("~"), ".cache", "tendonsim", "jax")
  try:
    os.makedirs(cache, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
  except OSError:
    pass  # an unwritable cache only costs compile time


@contextlib.contextmanager
def quiet_stdout():
  """MJX prints 'Failed to import warp' on stdout at import: keep it off machine-readable output."""
  buf = io.StringIO()
  with contextlib.redirect_stdout(buf):
    yield
