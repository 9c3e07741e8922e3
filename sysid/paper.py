"""Fits to the documents' reported figures (`tendonsim sysid --target paper`).

Tensegrity: T1, the stiffness 0.2873 -> 0.3554 N/mm over 3 -> 12 N; the paper
regresses stiffness on tension linearly, so its line gives the targets at 6 and
9 N. Gripper: G1's stiffness ranges (joints 1 and 2 at 10 and 110 N) and G3's
efficiencies (positions 2-4 at 20 and 90 N). Residuals are divided by a
tolerance that plays the role of the measurement noise.
"""

import jax
import jax.numpy as jnp

from jaxgripper import protocols as gprot
from jaxtensegrity import protocols as tprot
from sysid import fit

T1_PAPER = (0.2873, 0.3554)  # N/mm at 3 and 12 N
T1_SIGMA = 0.002  # N/mm: the last digit the paper reports, with margin
G1_PAPER = {"k1": (0.46, 1.39), "k2": (0.25, 0.72)}  # N m/rad at 10 and 110 N
G1_SIGMA = 0.02  # relative
G3_PAPER = ((0.72, 0.61, 0.54), (0.95, 0.92, 0.90))  # at 20 and 90 N
G3_SIGMA = 0.01  # absolute efficiency

TENSEGRITY_FIT = ("spring_k", "d_fix", "mu_sheath")
TENSEGRITY_BOUNDS = {"spring_k": (100.0, 5000.0), "d_fix": (0.020, 0.045), "mu_sheath": (0.0, 0.3)}
GRIPPER_FIT = ("spring_a", "spring_b", "constant_loss[0:2]", "constant_loss[2:4]", "constant_loss[4:8]", "bushing_mu", "pin_mu")
GRIPPER_BOUNDS = {"spring_a": (1e3, 2e5), "spring_b": (0.0, 5e3), "constant_loss[0:2]": (0.0, 10.0),
                  "constant_loss[2:4]": (0.0, 10.0), "constant_loss[4:8]": (0.0, 10.0), "bushing_mu": (1e-4, 0.5),
                  "pin_mu": (0.0, 0.5)}


def t1_targets():
  lo, hi = T1_PAPER
  return jnp.array([lo + (t - 3.0) * (hi - lo) / 9.0 for t in tprot.T1_TENSIONS])


def tensegrity_residual(p, items):
  """theta -> T1 residuals (4,), in units of T1_SIGMA."""
  deflections = jnp.linspace(0.0, tprot.T1_DEFLECTION, 21)
  target = t1_targets()
  d = jnp.array([1.0, 0.0, 0.0])

  def res(theta):
    q = fit.apply(p, items, theta)
    k = jax.vmap(lambda t: tprot.t1_push(q, t, d, deflections)[1])(jnp.asarray(tprot.T1_TENSIONS))
    return (k / 1e3 - target) / T1_SIGMA
  return res


def gripper_residual(p, items):
  """theta -> G1 (4) and G3 (6) residuals."""
  forces = (10.0, 110.0)

  def res(theta):
    q = fit.apply(p, items, theta)
    g1 = gprot.g1(q, forces=forces)
    r1 = jnp.concatenate([(g1["k1"] - jnp.array(G1_PAPER["k1"])) / jnp.array(G1_PAPER["k1"]),
                          (g1["k2"] - jnp.array(G1_PAPER["k2"])) / jnp.array(G1_PAPER["k2"])]) / G1_SIGMA
    r3 = (gprot.g3(q) - jnp.array(G3_PAPER)).ravel() / G3_SIGMA
    return jnp.concatenate([r1, r3])
  return res
