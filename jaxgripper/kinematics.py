"""Tendon kinematics and statics of one finger, and remote sensing of q2 (thesis §III-B to III-D).

Signs: q > 0 closes a joint. Spring deflections follow Eq. (8); the actuation
torque is minus the gradient of the spring energy, tau = -J^T diag(eta) F,
which is Eq. (6) (Eq. 5 prints J_t^T with the opposite sign of Eq. 8's J).
"""

import jax
import jax.numpy as jnp

from jaxgripper import springs
from jaxgripper.params import GripperParams


def tendon_jacobian(p: GripperParams) -> jax.Array:
  """J = dx/dq (3, 2) of Eq. (8): tendons 1, 2 cross both joints, tendon 3 joint 1 only."""
  return jnp.array([[p.r1, p.r2], [p.r1, -p.r2], [-p.r1, 0.0 * p.r1]])


def deflections(p: GripperParams, theta, q):
  """Thesis Eq. (8): x = theta r_a + J q, (3,) m, for one finger (or the fingers' mean through the differential)."""
  return theta * p.r_a + tendon_jacobian(p) @ q


def torques(p: GripperParams, F, eta=(1.0, 1.0)):
  """Thesis Eq. (6): tau_a (2,) N m from spring forces F (3,) and routing efficiencies eta_1, eta_2 to joint 2."""
  e1, e2 = eta
  return -jnp.stack([p.r1 * (F[0] + F[1] - F[2]), p.r2 * (e1 * F[0] - e2 * F[1])])


def actuation_torque(p: GripperParams, theta, q, eta=(1.0, 1.0)):
  """tau_a(q) of one finger with the actuators held at theta (both fingers moving alike)."""
  return torques(p, springs.force(p, deflections(p, theta, q)), eta)


def stiffness_autodiff(p: GripperParams, theta, q, eta=(1.0, 1.0)):
  """Joint stiffnesses k_i = -d tau_i / d q_i (thesis Eq. 10) by autodiff, (2,) N m/rad."""
  K = -jax.jacfwd(lambda qq: actuation_torque(p, theta, qq, eta))(q)
  return jnp.diagonal(K)


def stiffness_closed_form(p: GripperParams, theta, q):
  """Thesis Eq. (11) (eta = 1), generalised to the offset x0 (Eq. 11 is for x0 = 0)."""
  a, b, ra, r1, r2 = p.spring_a, p.spring_b, p.r_a, p.r1, p.r2
  off = p.spring_x0
  k1 = 2 * a * ra * r1**2 * (theta[0] + theta[1] + 2 * theta[2]) + 4 * b * r1**2 - 8 * a * r1**2 * off
  k2 = (2 * a * ra * r2**2 * (theta[0] + theta[1]) + 4 * a * q[0] * r1 * r2**2 + 2 * b * r2**2
        - 4 * a * r2**2 * off)
  return jnp.stack([k1, k2])


def theta_for_cocontraction(p: GripperParams, force, q=jnp.zeros(2)):
  """Actuator angles (3,) rad giving spring forces (F, F, 2F) at pose q: torque-free co-contraction."""
  f = jnp.stack([force, force, 2.0 * force])
  x = springs.deflection_for(p, f)
  return (x - tendon_jacobian(p) @ q) / p.r_a


def differential(p: GripperParams, qA, qB):
  """Carrier displacement l1 and pulley angle q4 of tendon 1's double-pulley differential (Eq. 12).

  Finger branches change length by r1 q1 + r2 q2; the carrier moves by their
  mean and the pulley turns by half their difference, so finger A obeys
  r1 q1 + r2 q2 = l1 - r4 q4 (thesis Eq. 12).
  """
  dA = p.r1 * qA[0] + p.r2 * qA[1]
  dB = p.r1 * qB[0] + p.r2 * qB[1]
  return 0.5 * (dA + dB), 0.5 * (dB - dA) / p.r4


def remote_q2(p: GripperParams, q1, l1, q4):
  """Thesis Eq. (13), general radii: q2 = (l1 - r4 q4 - r1 q1) / r2."""
  return (l1 - p.r4 * q4 - p.r1 * q1) / p.r2
