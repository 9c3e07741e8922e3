"""A helper both mechanisms' MJX models need."""

import jax
from mujoco import mjx


def match_step_dtypes(m: mjx.Model, d: mjx.Data) -> mjx.Data:
  """Casts d's leaves to the dtypes mjx.step returns (under x64 some integer fields widen),
  so that d can be the carry of a jax.lax.scan over steps."""
  shapes = jax.eval_shape(lambda d: mjx.step(m, d), d)
  return jax.tree_util.tree_map(lambda x, s: x.astype(s.dtype) if hasattr(x, "astype") else x, d, shapes)
