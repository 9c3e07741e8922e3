"""Training data for the pose map and the compensator, gathered as in the joint paper (§2.2-2.3).

Pose map (z = g(R)): the modulators are locked (paper Fig. 2c) and the joint is
driven over its workspace by the paper's two-step sampling: a geometric guess
of the slider positions for a target bend (rigid swing about P), then the
equilibrium the joint actually settles to under those sliders (the paper's
"corrected in a torque-control manner"). The IMU reads R, the EM tracker z.

Compensator (F_tilde = h(L, F_t, F_hat)): static loads of 0.5-5 N in 8
directions in the plane parallel to the frame, at T1's four pretensions; the
estimator records F_hat from the sensor readings and the trained pose map,
and the target is what Eq. (4) must add: F_tilde = F_e - F_hat.

Loaded pose map (z = g(R, F_t), an extension): the paper's map sees only the
orientation, but under a load at the holder the distal frame also translates
as the central rope swings about P, which R does not show (0.4-0.9 mm in the
closed loop). `loaded_pose_samples` adds the static-load equilibria, with their
tension readings, to the locked-modulator samples, so that a map given the
tensions as well can tell the load's translation apart.

Every sample is one equilibrium solve, batched with vmap.
"""

import jax
import jax.numpy as jnp
from flax import struct

from jaxtensegrity import estimator, forces, geometry, sensors, statics
from jaxtensegrity.params import JointParams

POSE_SAMPLES = 1953  # paper §2.2
LOAD_MAGNITUDES = tuple(0.5 * (i + 1) for i in range(10))  # N, 0.5-5 N (paper §2.3)
LOAD_DIRECTIONS = 8  # evenly spread in the plane parallel to the frame (paper §2.3)
# N: the tension settings of the paper's stiffness tests (§3.1), the only ones the documents name; §3.2 gives the
# compensator's loads and directions but no tension. T3's 0.28 N/mm target (~2 N) lies below them, where the paper
# finds the compensator's improvement marginal
LOAD_TENSIONS = (3.0, 6.0, 9.0, 12.0)


@struct.dataclass
class PoseData:
  euler: jax.Array  # (n, 3) rad, IMU readings
  z: jax.Array  # (n, 3) m, EM readings of the holder
  euler_true: jax.Array  # (n, 3)
  z_true: jax.Array  # (n, 3)
  ok: jax.Array  # (n,) bool, equilibrium found (not collapsed)
  tension: jax.Array  # (n, 4) N, tension readings (inputs of the loaded pose map only)


def pose_samples(p: JointParams, key, n: int = POSE_SAMPLES, tension: float = 4.0, reach: float = 0.9):
  """Two-step sampling of (R, z) pairs with the modulators locked at `tension` N.

  Bends are drawn uniformly over the disk of radius reach * max_bend.
  """
  eq0 = statics.pretension(p, tension)
  pl = statics.lock_at(p, eq0)
  kb, kp, kn1, kn2 = jax.random.split(key, 4)
  bend = reach * p.max_bend * jnp.sqrt(jax.random.uniform(kb, (n,)))
  az = 2.0 * jnp.pi * jax.random.uniform(kp, (n,))
  P = geometry.B_apex(pl)
  o_ref = geometry.reference_origin(pl)
  ref = forces.reference_lengths(pl)

  def one(b, a, k1, k2):
    rv = b * jnp.stack([jnp.cos(a), jnp.sin(a), jnp.zeros_like(a)])
    R = geometry.rotvec_to_matrix(rv)
    B_o = P + R @ (o_ref - P)  # step 1: rigid swing about P
    guess = jnp.linalg.norm(geometry.tendon_vectors(pl, B_o, R), axis=0)
    sliders = eq0.motor_pos - (guess[:3] - ref[:3])  # keep each take-up: shorten what must shorten
    eq = statics.equilibrium(pl, sliders, x0=jnp.concatenate([B_o, rv]))  # step 2: where it settles
    z = statics.holder_position(pl, eq)
    e = geometry.matrix_to_euler_zyx(eq.B_R_D)
    F_t = sensors.tensions(pl, eq.tension, jnp.zeros(4), jax.random.fold_in(k1, 3))
    return sensors.imu(pl, eq.B_R_D, k1), sensors.em_tracker(pl, z, k2), e, z, ~eq.collapsed, F_t

  keys1, keys2 = jax.random.split(kn1, n), jax.random.split(kn2, n)
  e_m, z_m, e, z, ok, F_t = jax.vmap(one)(bend, az, keys1, keys2)
  return PoseData(euler=e_m, z=z_m, euler_true=e, z_true=z, ok=ok, tension=F_t)


@struct.dataclass
class LoadData:
  features: jax.Array  # (n, 19) compensator input (L, F_t, F_hat) from the estimator
  target: jax.Array  # (n, 3) N, F_e - F_hat
  F_e: jax.Array  # (n, 3) N, applied load
  F_hat: jax.Array  # (n, 3) N, Eq. (3) estimate
  tension: jax.Array  # (n,) N, pretension of the sample
  ok: jax.Array  # (n,) bool


def load_grid(tensions=LOAD_TENSIONS, magnitudes=LOAD_MAGNITUDES, directions: int = LOAD_DIRECTIONS,
              repeats: int = 1):
  """(tension, load vector) pairs: each tension unloaded, then every magnitude in every direction."""
  ang = 2.0 * jnp.pi * jnp.arange(directions) / directions
  dirs = jnp.stack([jnp.cos(ang), jnp.sin(ang), jnp.zeros_like(ang)], axis=1)
  loads = jnp.concatenate([jnp.zeros((1, 3)), (jnp.asarray(magnitudes)[:, None, None] * dirs[None]).reshape(-1, 3)])
  T = jnp.repeat(jnp.asarray(tensions), loads.shape[0])
  F = jnp.tile(loads, (len(tensions), 1))
  return jnp.tile(T, repeats), jnp.tile(F, (repeats, 1))


def loaded_equilibrium(p: JointParams, tension, F):
  """The joint pretensioned unloaded at `tension` N, then the load F (3,) N applied at the holder at fixed
  sliders, with friction mobilised by the sliding it causes (as in T1): the equilibrium."""
  D_h = geometry.D_holder(p)
  eq0 = statics.pretension(p, tension)
  x0 = jnp.concatenate([eq0.B_o, eq0.rotvec])
  free = statics.equilibrium(p, eq0.motor_pos, f_ext=F, D_point=D_h, x0=x0)
  slide = statics.presliding(p, eq0, jnp.linalg.norm(free.L, axis=0) - jnp.linalg.norm(eq0.L, axis=0))
  return statics.equilibrium(p, eq0.motor_pos, f_ext=F, D_point=D_h, slide=jnp.concatenate([slide, jnp.zeros(1)]),
                             x0=jnp.concatenate([free.B_o, free.rotvec]))


def loaded_pose_samples(p: JointParams, key, tensions, loads) -> PoseData:
  """(IMU, tension readings, EM) triples of the static-load equilibria (`loaded_equilibrium`)."""

  def one(T, F, k):
    k1, k2, k3 = jax.random.split(k, 3)
    eq = loaded_equilibrium(p, T, F)
    z = statics.holder_position(p, eq)
    F_t = sensors.tensions(p, eq.tension, jnp.zeros(4), k3)
    return (sensors.imu(p, eq.B_R_D, k1), sensors.em_tracker(p, z, k2), geometry.matrix_to_euler_zyx(eq.B_R_D), z,
            ~eq.collapsed, F_t)

  e_m, z_m, e, z, ok, F_t = jax.vmap(one)(tensions, loads, jax.random.split(key, tensions.shape[0]))
  return PoseData(euler=e_m, z=z_m, euler_true=e, z_true=z, ok=ok, tension=F_t)


def load_samples(p: JointParams, p_ctrl: JointParams, key, pose_map, tensions, loads):
  """Static loads at the holder (`loaded_equilibrium`), the sensors read, the estimator run.

  pose_map(euler, F_t) -> z is the trained network; p_ctrl the estimator's geometry.
  """

  def one(T, F, k):
    k1, k2 = jax.random.split(k)
    eq = loaded_equilibrium(p, T, F)
    F_t = sensors.tensions(p, eq.tension, jnp.zeros(4), k1)
    euler = sensors.imu(p, eq.B_R_D, k2)
    est = estimator.estimate(p_ctrl, euler, F_t, pose_map)
    return (estimator.compensator_features(est.L, F_t, est.F_hat), F - est.F_hat, est.F_hat, ~eq.collapsed)

  keys = jax.random.split(key, tensions.shape[0])
  feats, target, F_hat, ok = jax.vmap(one)(tensions, loads, keys)
  return LoadData(features=feats, target=target, F_e=loads, F_hat=F_hat, tension=tensions, ok=ok)
