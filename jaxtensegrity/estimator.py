"""The model-based stiffness estimator of the joint paper (§2.2, Fig. 4), from sensor readings only.

The IMU gives the orientation R; a pose map z = g(R) gives the holder position
(the paper trains a network for it; here `pose_map` is any function of the IMU
angles and the tension readings, the trained network in practice, which may
use the tensions as well: `learn.tensegrity`'s loaded pose map). The frames are rigid, so (R, z) fix every distal
site and with the fixed proximal sites the four tendon vectors L. Eq. (3) turns
L and the tension readings F_t into the applied-force estimate F_hat_e; the
optional compensator h adds F_tilde_e (Eq. 4). Stiffness, Eq. (1), is the
least-squares slope of force over position across a sliding window of samples.

`p` here is the controller's belief (its geometry model), which may differ from
the plant's parameters.
"""

import jax
import jax.numpy as jnp
from flax import struct

from jaxtensegrity import geometry, statics
from jaxtensegrity.params import JointParams


@struct.dataclass
class Estimate:
  """One sample of the estimator."""

  z: jax.Array  # (3,) m, holder position from the pose map
  L: jax.Array  # (3, 4) m, tendon vectors from (R, z)
  F_hat: jax.Array  # (3,) N, Eq. (3)
  F_e: jax.Array  # (3,) N, Eq. (4) when compensated, else F_hat


def tendon_vectors_from_pose(p: JointParams, B_R_D: jax.Array, z: jax.Array) -> jax.Array:
  """L from the orientation and the holder position (rigid frames, paper §2.2)."""
  B_o = z - B_R_D @ geometry.D_holder(p)
  return geometry.tendon_vectors(p, B_o, B_R_D)


def compensator_features(L: jax.Array, F_t: jax.Array, F_hat: jax.Array) -> jax.Array:
  """Input of h(L, F_t, F_hat_e): the 12 tendon-vector components, 4 tensions, 3 force components, (19,)."""
  return jnp.concatenate([L.T.reshape(-1), F_t, F_hat])


def estimate(p: JointParams, euler: jax.Array, F_t: jax.Array, pose_map, compensator=None,
             compensation=0.0) -> Estimate:
  """Estimator of paper Fig. 4 from IMU angles `euler` (3,) rad and tension readings F_t (4,) N.

  pose_map(euler, F_t) -> z (3,); compensator(features (19,)) -> F_tilde (3,).
  compensation: weight of F_tilde, 0 (feedback mode "model") or 1 ("compensated", `control.compensation`);
  a traced float, so both modes share one compiled loop.
  """
  R = geometry.euler_zyx_to_matrix(euler)
  z = pose_map(euler, F_t)
  L = tendon_vectors_from_pose(p, R, z)
  F_hat = statics.estimate_force(L, F_t)  # paper Eq. (3)
  if compensator is None:
    return Estimate(z=z, L=L, F_hat=F_hat, F_e=F_hat)
  F_tilde = compensator(compensator_features(L, F_t, F_hat))
  return Estimate(z=z, L=L, F_hat=F_hat, F_e=F_hat + compensation * F_tilde)  # paper Eq. (4)


def window_stiffness(F: jax.Array, z: jax.Array, eps: float = 1e-12):
  """Paper Eq. (1) over a window of samples F (n, 3) N, z (n, 3) m, as a least-squares slope.

  K_hat = sum(dF . dz) / sum(|dz|^2), deviations from the window means: the
  slope of |dF| over |dz| where force follows displacement, unbiased by noise
  on F. Returns (K_hat N/m, RMS displacement over the window m).
  """
  dF = F - jnp.mean(F, axis=0)
  dz = z - jnp.mean(z, axis=0)
  szz = jnp.sum(dz * dz)
  k = jnp.sum(dF * dz) / (szz + eps)
  return k, jnp.sqrt(szz / z.shape[0])


def geometric_pose(p: JointParams, euler: jax.Array) -> jax.Array:
  """The basic geometric model of the pose (the first step of the paper's two-step sampling):
  the distal frame swings rigidly about the apex P from the reference pose, z (3,) m."""
  R = geometry.euler_zyx_to_matrix(euler)
  P = geometry.B_apex(p)
  h_ref = geometry.reference_origin(p) + geometry.D_holder(p)
  return P + R @ (h_ref - P)
