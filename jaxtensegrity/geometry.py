"""Frame geometry: sites, poses and tendon vectors of the tensegrity joint.

Names carry their frame: `B_` points are in the base frame, `D_` points in the
distal frame. A distal pose is (B_o, B_R_D): the distal origin in the base
frame and the rotation taking distal coordinates to base coordinates.
"""

import jax
import jax.numpy as jnp

from jaxtensegrity.params import JointParams


def rotvec_to_matrix(r: jax.Array) -> jax.Array:
  """Rodrigues' formula, smooth (Taylor-expanded) at r = 0."""
  th2 = jnp.dot(r, r)
  small = th2 < 1e-8
  th2s = jnp.where(small, 1.0, th2)
  th = jnp.sqrt(th2s)
  a = jnp.where(small, 1.0 - th2 / 6.0, jnp.sin(th) / th)
  b = jnp.where(small, 0.5 - th2 / 24.0, (1.0 - jnp.cos(th)) / th2s)
  k = skew(r)
  return jnp.eye(3, dtype=r.dtype) + a * k + b * (k @ k)


def quat_to_matrix(q: jax.Array) -> jax.Array:
  """Unit quaternion (w, x, y, z), MuJoCo's order, to a rotation matrix."""
  q = q / jnp.linalg.norm(q)
  w, x, y, z = q
  return jnp.array([
      [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
  ])


def matrix_to_euler_zyx(R: jax.Array) -> jax.Array:
  """Euler angles (roll about x, pitch about y, yaw about z), R = Rz Ry Rx: the IMU's convention."""
  roll = jnp.arctan2(R[2, 1], R[2, 2])
  pitch = jnp.arcsin(jnp.clip(-R[2, 0], -1.0, 1.0))
  yaw = jnp.arctan2(R[1, 0], R[0, 0])
  return jnp.stack([roll, pitch, yaw])


def euler_zyx_to_matrix(e: jax.Array) -> jax.Array:
  cr, sr = jnp.cos(e[0]), jnp.sin(e[0])
  cp, sp = jnp.cos(e[1]), jnp.sin(e[1])
  cy, sy = jnp.cos(e[2]), jnp.sin(e[2])
  rx = jnp.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
  ry = jnp.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
  rz = jnp.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
  return rz @ ry @ rx


def skew(v: jax.Array) -> jax.Array:
  return jnp.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]], dtype=v.dtype)


def B_proximal_holes(p: JointParams) -> jax.Array:
  """Pathway holes Ap, Bp, Cp in the base frame, (3, 3)."""
  a = jnp.asarray(p.tendon_angles)
  return jnp.stack([p.r_proximal * jnp.cos(a), p.r_proximal * jnp.sin(a),
                    jnp.broadcast_to(p.z_holes, a.shape)], axis=-1)


def B_apex(p: JointParams) -> jax.Array:
  """Apex P of the proximal column, (3,)."""
  return jnp.stack([0.0 * p.z_apex, 0.0 * p.z_apex, p.z_apex])


def D_fixations(p: JointParams) -> jax.Array:
  """Tendon fixations Ad, Bd, Cd (the pressure hinges) in the distal frame, (3, 3)."""
  a = jnp.asarray(p.tendon_angles)
  return jnp.stack([p.r_distal * jnp.cos(a), p.r_distal * jnp.sin(a),
                    jnp.broadcast_to(-p.d_fix, a.shape)], axis=-1)


def D_q(p: JointParams) -> jax.Array:
  """Central-tendon fixation Q in the distal frame, (3,)."""
  return jnp.stack([0.0 * p.d_q, 0.0 * p.d_q, -p.d_q])


def D_holder(p: JointParams, extension=0.0) -> jax.Array:
  """The probe-holder point (EM-tracked end effector), optionally extended along the axis."""
  return jnp.stack([0.0 * p.d_q, 0.0 * p.d_q, p.holder_offset + extension])


def mass_properties(p: JointParams):
  """Total distal mass (kg), COM in D (3,), and inertia about the COM in D (3, 3).

  The distal frame is a disk of the outer diameter whose COM sits a third of
  the leg depth below the plate (plate plus three legs); the probe is a rod of
  `probe_length` along the axis with its COM at `probe_com`.
  """
  m1, m2 = p.distal_mass, p.probe_mass
  c1 = jnp.stack([0.0, 0.0, -p.d_fix / 3.0])
  c2 = jnp.stack([0.0, 0.0, p.probe_com])
  m = m1 + m2
  c = (m1 * c1 + m2 * c2) / m
  rad = 0.5 * p.outer_diameter
  i1 = m1 * jnp.stack([rad**2 / 4 + p.d_fix**2 / 12, rad**2 / 4 + p.d_fix**2 / 12, rad**2 / 2])
  prad = 0.02  # probe half-width, m (Torso-One is ~40 mm across)
  i2 = m2 * jnp.stack([p.probe_length**2 / 12 + prad**2 / 4, p.probe_length**2 / 12 + prad**2 / 4, prad**2 / 2])
  def shift(mass, ci):
    d = ci - c
    return mass * (jnp.dot(d, d) * jnp.eye(3) - jnp.outer(d, d))
  inertia = jnp.diag(i1) + jnp.diag(i2) + shift(m1, c1) + shift(m2, c2)
  return m, c, inertia


def reference_origin(p: JointParams) -> jax.Array:
  """Distal origin at the reference pose: straight, central tendon at rest length."""
  return jnp.stack([0.0 * p.z_apex, 0.0 * p.z_apex, p.outer_length])


def tendon_vectors(p: JointParams, B_o: jax.Array, B_R_D: jax.Array) -> jax.Array:
  """L = [L1, L2, L3, L4] (3, 4): distal end -> proximal end, actuation then central.

  With the distal pose known, both ends of every tendon are known (paper §2.2).
  """
  ad = B_o + D_fixations(p) @ B_R_D.T
  q = B_o + B_R_D @ D_q(p)
  act = B_proximal_holes(p) - ad
  cen = B_apex(p) - q
  return jnp.concatenate([act.T, cen[:, None]], axis=1)
