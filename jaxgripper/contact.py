"""Contact between the fingers and a soft round object (thesis §III-F, Eq. 16-19).

A few contact points sit on each phalanx's inner surface; each is joined to
the object's centre by a fictitious spring, F = a d^2 + b d with squeeze
d = R - |p - c| (thesis §6: stiffening with squeeze), onset smoothed with
`contact_width`. The force pushes the point away from the centre. Joint torques
are moment arm times the perpendicular force component (Eq. 16-18), summed
per joint (Eq. 19); the object takes the opposite forces.
"""

import jax
import jax.numpy as jnp

from jaxgripper.params import GripperParams
from tendonsim import smooth

PROXIMAL_S = (0.25, 0.5, 0.75)  # fractions of L1
MIDDLE_S = (1.0 / 3.0, 2.0 / 3.0)  # fractions of L2
DISTAL_BETA = (jnp.pi / 6, jnp.pi / 3)  # positions on the distal quarter circle
N_POINTS = len(PROXIMAL_S) + len(MIDDLE_S) + len(DISTAL_BETA)
DOMINANT = (1, len(PROXIMAL_S) + len(MIDDLE_S))  # the controller's C = 2 points: mid proximal, first distal (thesis §IV)


def finger_frame(p: GripperParams, side: int):
  """Joint-1 position and the x-mirror of a finger: side -1 is finger A (left), +1 finger B."""
  return jnp.stack([side * 0.5 * p.L0, 0.0 * p.L0]), -side


def _dirs(phi, inward):
  d = jnp.stack([inward * jnp.sin(phi), -jnp.cos(phi)])  # along the phalanx, fingers pointing down
  n = jnp.stack([inward * jnp.cos(phi), jnp.sin(phi)])  # inner-surface normal
  return d, n


def points(p: GripperParams, q, side: int):
  """Contact points (N_POINTS, 2) in the plane, their outward normals, and per point which joints they load.

  Also returns the joint positions (2, 2) for the moment arms.
  """
  j1, inward = finger_frame(p, side)
  d1, n1 = _dirs(q[0], inward)
  j2 = j1 + p.L1 * d1
  d2, n2 = _dirs(q[0] + q[1], inward)
  half = 0.5 * p.width
  prox = [j1 + s * p.L1 * d1 + half * n1 for s in PROXIMAL_S]
  mid = [j2 + s * p.L2 * d2 + half * n2 for s in MIDDLE_S]
  centre = j2 + p.L2 * d2 - half * n2  # O_circ of the distal quarter circle
  dist = [centre + p.width * (jnp.cos(b) * n2 + jnp.sin(b) * d2) for b in DISTAL_BETA]
  normals = [n1] * len(PROXIMAL_S) + [n2] * len(MIDDLE_S) + [jnp.cos(b) * n2 + jnp.sin(b) * d2 for b in DISTAL_BETA]
  on_j2 = jnp.array([0.0] * len(PROXIMAL_S) + [1.0] * (len(MIDDLE_S) + len(DISTAL_BETA)))
  return jnp.stack(prox + mid + dist), jnp.stack(normals), on_j2, jnp.stack([j1, j2])


def spring_forces(p: GripperParams, pts, centre, centre_vel=None, pts_vel=None):
  """Fictitious-spring force vectors on the finger points (n, 2) N, and squeezes (n,) m."""
  rel = pts - centre
  dist = jnp.sqrt(jnp.sum(rel**2, axis=1) + 1e-18)
  u = rel / dist[:, None]
  sq = smooth.ramp(p.object_radius - dist, p.contact_width)
  mag = p.object_a * sq**2 + p.object_b * sq  # thesis §6: F = a (x - x0)^2 + b (x - x0)
  if centre_vel is not None:
    closing = -jnp.sum((pts_vel - centre_vel) * u, axis=1)
    mag = mag + p.object_damping * closing * smooth.gate(p.object_radius - dist, p.contact_width)
  return mag[:, None] * u, sq


def _cross(a, b):
  return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def joint_torques(p: GripperParams, q, side: int, forces):
  """Thesis Eq. (16)-(19): net contact torque (2,) on joints 1, 2 of a finger, closing positive.

  The planar moment (r x f) is the moment arm times the perpendicular force
  component; a closing rotation of finger A is counter-clockwise, of B clockwise.
  """
  pts, _, on_j2, joints = points(p, q, side)
  _, inward = finger_frame(p, side)
  t1 = jnp.sum(_cross(pts - joints[0], forces))  # every point loads joint 1 (Eq. 16, 18)
  t2 = jnp.sum(on_j2 * _cross(pts - joints[1], forces))  # middle and distal points load joint 2 (Eq. 17)
  return inward * jnp.stack([t1, t2])  # Eq. (19)


def finger_object(p: GripperParams, q, side: int, centre, qdot=None, centre_vel=None):
  """Contact of one finger: (joint torques (2,), force on the object (2,), squeezes (n,))."""
  pts, _, _, _ = points(p, q, side)
  pts_vel = None
  if qdot is not None:
    pts_vel = jax.jvp(lambda qq: points(p, qq, side)[0], (q,), (qdot,))[1]
  f, sq = spring_forces(p, pts, centre, centre_vel, pts_vel)
  return joint_torques(p, q, side, f), -jnp.sum(f, axis=0), sq


def contact_jacobian(p: GripperParams, q, side: int):
  """J_c (2, 2): inward normal speed of the two dominant points (mid proximal, first distal) per joint speed."""
  def normal_speed(qq):
    pts, normals, _, _ = points(p, qq, side)
    return pts[jnp.array(DOMINANT)]
  J = jax.jacfwd(normal_speed)(q)  # (2 points, 2 coords, 2 joints)
  _, normals, _, _ = points(p, q, side)
  n = normals[jnp.array(DOMINANT)]
  return jnp.einsum("pc,pcj->pj", n, J)
