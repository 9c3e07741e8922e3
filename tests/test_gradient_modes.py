"""The tuner's gradient modes (`jaxtensegrity.tune.value_and_grad`): forward and reverse mode give the same loss,
auxiliary output and gradient; an unknown mode is refused."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest


def test_forward_and_reverse_mode_agree():
  """A scan with a checkpointed body, a flag as aux, vmapped over scenarios as the tuner does: both modes agree
  to 1e-12 (relative), the aux passes through."""
  from jaxtensegrity import tune

  def f(z, s):
    body = jax.checkpoint(lambda x, _: (jnp.tanh(z[0] * x + z[1] * s) + z[2] * x ** 2, None))
    x, _ = jax.lax.scan(body, s, None, length=50)
    return x ** 2, x > 0
  z = jnp.array([0.7, -0.3, 0.05])
  s = jnp.array([0.1, 0.5, -0.4])
  (lf, af), gf = jax.jit(jax.vmap(tune.value_and_grad(f, "forward"), in_axes=(None, 0)))(z, s)
  (lr, ar), gr = jax.jit(jax.vmap(tune.value_and_grad(f, "reverse"), in_axes=(None, 0)))(z, s)
  np.testing.assert_allclose(lf, lr, rtol=1e-12, err_msg="loss: forward vs reverse mode")
  np.testing.assert_array_equal(af, ar)
  np.testing.assert_allclose(gf, gr, rtol=1e-12, atol=1e-15, err_msg="d loss / dz: forward vs reverse mode")
  assert np.max(np.abs(gf)) > 1e-3, "the test function must depend on z"
  with pytest.raises(ValueError, match="gradient mode"):
    tune.value_and_grad(f, "sideways")
