"""Smooth replacements for kinks: one-sided ramps, gates and signs.

Every one-sided law in the simulators (slack tendons, spring travel stops,
contact onset) goes through these, so that forces stay differentiable. Each
takes its smoothing width as an argument; the width is a model parameter, never
a hidden constant.
"""

import jax
import jax.numpy as jnp


def ramp(x: jax.Array, width: jax.Array) -> jax.Array:
  """Smooth max(x, 0): width * softplus(x / width); error <= width * ln 2."""
  return width * jax.nn.softplus(x / width)


def gate(x: jax.Array, width: jax.Array) -> jax.Array:
  """Smooth step 1[x > 0]: the derivative of `ramp`, sigmoid(x / width)."""
  return jax.nn.sigmoid(x / width)


def sign(v: jax.Array, width: jax.Array) -> jax.Array:
  """Smooth sign(v): tanh(v / width)."""
  return jnp.tanh(v / width)


def safe_norm(x: jax.Array, axis: int = -1, eps: float = 1e-30) -> jax.Array:
  """Euclidean norm with a finite gradient at zero."""
  return jnp.sqrt(jnp.sum(x * x, axis=axis) + eps)
