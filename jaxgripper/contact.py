"""Contact between the fingers and a soft round object (thesis §III-F, Eq. 16-19).

Each finger has three contact features on its inner surface: the proximal
phalanx, the middle phalanx and the distal quarter circle. On each, the point
nearest the object's centre is joined to the centre by a fictitious spring,
F = a d^2 + b d with squeeze d = R - |p - c| (thesis §6: stiffening with
squeeze), onset smoothed with `contact_width`. The force pushes the point away
from the centre. The middle face and the quarter circle are one smooth convex
surface (the arc starts tangent to the face), so the dynamics counts them as
one contact, the tip, at the nearer of their two points: counted apart, an
object at their junction would be pressed twice at one point.

Beyond the thesis's model, friction (`contact_mu`, zero reproduces the
thesis) acts along the surface through a bristle state per contact
(`friction.bristle`: holds up to mu N without creep, slides at mu N), with
tangential stiffness `contact_kt` and LuGre damping `contact_ct`. Joint
torques are moment arm times the perpendicular force component (Eq. 16-18),
summed per joint (Eq. 19); the object takes the opposite forces, at the
contact points: a free planar body, whose rotation about the plane normal
takes the moment of each contact force about its centre. The normal springs
point through the centre, so only friction turns the object, and the slip
speed the bristles see includes the object surface's speed from that
rotation.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxgripper import friction
from jaxgripper.params import GripperParams
from tendonsim import smooth

N_FEATURES = 3  # proximal, middle, distal
ON_JOINT2 = jnp.array([0.0, 1.0, 1.0])  # middle and distal contacts load joint 2 (and joint 1)
# The controller's C = 2 points (thesis Eq. 20 leaves them open): mid proximal, and the distal phalanx where its
# middle face meets the quarter circle, where a pinched ball touches (G4's, from the contact model: ~2 deg round
# the arc). The arc's 30 deg point, used before, put the moment arm 4 mm short: 8 % less normal force than asked,
# and Fig. 21's off-centre pinch rolled out once the lines relaxed by 3 %.
DOMINANT = ((0, 0.5), (2, 0.0))


def finger_frame(p: GripperParams, side: int):
  """Joint-1 position and the inward x-direction of a finger: side -1 is finger A (left), +1 finger B."""
  return jnp.stack([side * 0.5 * p.L0, 0.0 * p.L0]), -side


def _dirs(phi, inward):
  d = jnp.stack([inward * jnp.sin(phi), -jnp.cos(phi)])  # along the phalanx, fingers pointing down
  n = jnp.stack([inward * jnp.cos(phi), jnp.sin(phi)])  # inner-surface normal
  return d, n


def frames(p: GripperParams, q, side: int):
  """Joint positions (2, 2) and the phalanx directions and normals."""
  j1, inward = finger_frame(p, side)
  d1, n1 = _dirs(q[0], inward)
  j2 = j1 + p.L1 * d1
  d2, n2 = _dirs(q[0] + q[1], inward)
  return jnp.stack([j1, j2]), (d1, n1), (d2, n2)


def surface_point(p: GripperParams, q, side: int, feature: int, s):
  """Material point and outward normal of a feature at parameter s in [0, 1]."""
  joints, (d1, n1), (d2, n2) = frames(p, q, side)
  half = 0.5 * p.width
  if feature == 0:
    return joints[0] + s * p.L1 * d1 + half * n1, n1
  if feature == 1:
    return joints[1] + s * p.L2 * d2 + half * n2, n2
  beta = s * 0.5 * jnp.pi
  centre = joints[1] + p.L2 * d2 - half * n2  # O_circ of the distal quarter circle
  radial = jnp.cos(beta) * n2 + jnp.sin(beta) * d2
  return centre + p.width * radial, radial


def nearest_params(p: GripperParams, q, side: int, c):
  """Parameters s (3,) of the surface points nearest the object centre c on each feature."""
  joints, (d1, n1), (d2, n2) = frames(p, q, side)
  half = 0.5 * p.width
  s0 = jnp.clip(jnp.dot(c - joints[0] - half * n1, d1) / p.L1, 0.0, 1.0)
  s1 = jnp.clip(jnp.dot(c - joints[1] - half * n2, d2) / p.L2, 0.0, 1.0)
  o = joints[1] + p.L2 * d2 - half * n2
  rel = c - o
  s2 = jnp.clip(jnp.arctan2(jnp.dot(rel, d2), jnp.dot(rel, n2)) / (0.5 * jnp.pi), 0.0, 1.0)
  return jnp.stack([s0, s1, s2])


def contact_points(p: GripperParams, q, side: int, s):
  return jnp.stack([surface_point(p, q, side, i, s[i])[0] for i in range(N_FEATURES)])


def spring_forces(p: GripperParams, pts, centre):
  """Fictitious-spring force vectors on the finger points (n, 2) N, and squeezes (n,) m."""
  u, _, _, sq, mag = _geometry(p, pts, centre)
  return mag[:, None] * u, sq


def _geometry(p: GripperParams, pts, centre):
  rel = pts - centre
  dist = jnp.sqrt(jnp.sum(rel**2, axis=1) + 1e-18)
  u = rel / dist[:, None]
  sq = smooth.ramp(p.object_radius - dist, p.contact_width)
  mag = p.object_a * sq**2 + p.object_b * sq  # thesis §6: F = a (x - x0)^2 + b (x - x0)
  return u, jnp.stack([-u[:, 1], u[:, 0]], axis=1), dist, sq, mag


def contact_forces(p: GripperParams, pts, centre, rel_vel, z, dt):
  """Force vectors on the finger points (n, 2) N with damping and bristle friction; squeezes (n,) m.

  z: (n,) bristle deflections (m) along the tangent (u rotated +90 deg), from
  the last step; the friction force is -(kt z + ct dz/dt), capped at mu N.
  """
  u, tangent, dist, sq, mag = _geometry(p, pts, centre)
  closing = -jnp.sum(rel_vel * u, axis=1)
  normal = mag + p.object_damping * closing * smooth.gate(p.object_radius - dist, p.contact_width)
  cap = p.contact_mu * mag
  z = friction.bristle(z, 0.0, cap, p.contact_kt, p.stick_width)  # a normal force that dropped lowers the cap at once
  slip = jnp.sum(rel_vel * tangent, axis=1)
  rate = friction.bristle_rate(z, slip, cap, p.contact_kt, p.stick_width, dt)
  ft = -(p.contact_kt * z + p.contact_ct * rate)
  return normal[:, None] * u + ft[:, None] * tangent, sq


def bristles_next(p: GripperParams, pts, centre, rel_vel, z, dt):
  """Bristle deflections (n,) after one step at the relative velocities of its end (semi-implicit, as MuJoCo's Euler)."""
  u, tangent, _, _, mag = _geometry(p, pts, centre)
  cap = p.contact_mu * mag
  z = friction.bristle(z, 0.0, cap, p.contact_kt, p.stick_width)
  return friction.bristle(z, dt * jnp.sum(rel_vel * tangent, axis=1), cap, p.contact_kt, p.stick_width)


def _cross(a, b):
  return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def joint_torques(p: GripperParams, q, side: int, pts, forces):
  """Thesis Eq. (16)-(19): net contact torque (2,) on joints 1, 2 of a finger, closing positive.

  The planar moment (r x f) is the moment arm times the perpendicular force
  component; a closing rotation of finger A is counter-clockwise, of B clockwise.
  """
  joints, _, _ = frames(p, q, side)
  _, inward = finger_frame(p, side)
  t1 = jnp.sum(_cross(pts - joints[0], forces))  # every contact loads joint 1 (Eq. 16, 18)
  t2 = jnp.sum(ON_JOINT2 * _cross(pts - joints[1], forces))  # middle and distal contacts load joint 2 (Eq. 17)
  return inward * jnp.stack([t1, t2])  # Eq. (19)


ON_JOINT2_MERGED = jnp.array([0.0, 1.0])  # the proximal contact loads joint 1 only, the tip both


def finger_points(p: GripperParams, q, side: int, centre):
  """The two contacts of a finger: a function q -> points (2, 2) (proximal, tip) at this q's nearest points.

  The tip is the nearer of the middle-face and quarter-circle points; the
  material points are frozen at this q, so the function's derivative in q
  is their velocity.
  """
  s = nearest_params(p, q, side, centre)
  pts = contact_points(p, q, side, s)
  d2 = jnp.sum((pts - centre) ** 2, axis=1)
  middle = d2[1] <= d2[2]

  def points(qq):
    pp = contact_points(p, qq, side, s)
    return jnp.stack([pp[0], jnp.where(middle, pp[1], pp[2])])
  return points


def relative_velocity(p: GripperParams, q, side: int, centre, qdot, centre_vel, omega=0.0):
  """Contact points (2, 2) of a finger and their velocities (2, 2) relative to the object's material at them.

  The object moves at centre_vel and turns at omega (rad/s, counter-clockwise
  about the plane normal): its material at a point r from the centre moves
  at centre_vel + omega (-r_y, r_x).
  """
  pts, vel = jax.jvp(finger_points(p, q, side, centre), (q,), (qdot,))
  r = pts - centre
  return pts, vel - centre_vel - omega * jnp.stack([-r[:, 1], r[:, 0]], axis=1)


class ObjectMotion(NamedTuple):
  """Where the object is and how it moves: centre (2,) m, centre velocity (2,) m/s, angular speed rad/s
  (counter-clockwise)."""

  centre: jax.Array
  velocity: jax.Array
  omega: jax.Array | float = 0.0


def finger_object(p: GripperParams, q, side: int, qdot, z, obj: ObjectMotion, dt):
  """Contact of one finger: (joint torques (2,), force (2,) and moment about its centre () on the object,
  squeezes (2,)).

  z: (2,) bristle deflections of its proximal and tip contacts; obj: the object's motion.
  """
  centre = obj.centre
  pts, rel_vel = relative_velocity(p, q, side, centre, qdot, obj.velocity, obj.omega)
  f, sq = contact_forces(p, pts, centre, rel_vel, z, dt)
  joints, _, _ = frames(p, q, side)
  _, inward = finger_frame(p, side)
  t1 = jnp.sum(_cross(pts - joints[0], f))  # Eq. (16), (18)
  t2 = jnp.sum(ON_JOINT2_MERGED * _cross(pts - joints[1], f))  # Eq. (17)
  moment = -jnp.sum(_cross(pts - centre, f))  # the opposite forces, at the contact points
  return inward * jnp.stack([t1, t2]), -jnp.sum(f, axis=0), moment, sq  # Eq. (19)


def contact_jacobian(p: GripperParams, q, side: int, centre=None):
  """J_c (2, 2): inward normal speed of the two dominant points per joint speed (thesis Eq. 20).

  centre: (2,) the object's centre where it is known (a fixtured object, Exp. 4): the rows are then taken at
  the points of the proximal phalanx and of the tip (`finger_points`) nearest it, along the normal through it,
  where its contact springs act (Eq. 16-19), instead of at the fixed dominant points (`DOMINANT`).
  """
  if centre is not None:
    pts_of = finger_points(p, q, side, centre)
    J = jax.jacfwd(pts_of)(q)  # (2 points, 2 coords, 2 joints)
    rel = centre - pts_of(q)
    n = rel / jnp.sqrt(jnp.sum(rel**2, axis=1, keepdims=True) + 1e-18)  # the finger's outward normal there
    return jnp.einsum("pc,pcj->pj", n, J)
  rows = []
  for feature, s in DOMINANT:
    J = jax.jacfwd(lambda qq: surface_point(p, qq, side, feature, s)[0])(q)  # (2 coords, 2 joints)
    n = surface_point(p, q, side, feature, s)[1]
    rows.append(n @ J)
  return jnp.stack(rows)


def palm_force(p: GripperParams, centre):
  """Contact of the object with the palm, the plane y = 0 between the joints 1: force on the object (2,)."""
  sq = smooth.ramp(centre[1] + p.object_radius, p.contact_width)
  return jnp.stack([0.0 * sq, -(p.object_a * sq**2 + p.object_b * sq)])
