"""Contact-force and co-contraction stiffness control (thesis §IV, Fig. 7, Eq. 20).

Desired contact forces on the two dominant points of a finger map to actuator
force setpoints F_a* = (J^T)^+ J_c^T F_c* + F_st n (Eq. 20). The thesis
writes J_t^+ = (J_t^T J_t)^-1 J_t^T, which maps forces to torques; the map
needed is the minimum-norm solution of J^T F_a = tau, i.e. pinv(J^T). The
co-contraction direction n = (1, 1, 2) is the null space of J^T: it raises
all spring *deflections* equally (spring 3 is twice as stiff), so it stiffens
without moving; the smallest such lift that makes every tension positive is
added first, since the minimum-norm solution asks some tendons to push. An inner P loop on the spring deflections (K1) and an outer P
loop on q2 (K2 = diag(Kp2, -Kp2, 0) on e2 = q2 - q2*) give motor velocity
setpoints. Zero desired force on the proximal point gives a pinch grasp, non-zero
forces on both an envelope grasp.
"""

import jax
import jax.numpy as jnp
from flax import struct

from jaxgripper import contact, kinematics, springs
from jaxgripper.params import GripperParams

COCONTRACTION = jnp.array([1.0, 1.0, 2.0])
GRASP_SAFETY = 1.5  # operator's margin on the friction needed to carry the object's weight


def pinch_force(p: GripperParams, mass, safety: float = GRASP_SAFETY):
  """Distal contact-force setpoint (N) for a two-finger pinch of `mass`: safety x m g / (2 mu).

  Two contacts each give mu N of friction against the weight m g; the thesis
  leaves the setpoint to the operator, who must set at least m g / (2 mu).
  """
  g = jnp.linalg.norm(jnp.asarray(p.gravity))
  return safety * mass * g / (2.0 * p.contact_mu)


@struct.dataclass
class Setpoint:
  contact_force: jax.Array  # (2,) N on the mid-proximal and distal-tip points; proximal 0 -> pinch
  f_st: jax.Array  # () N, co-contraction force (on springs 1, 2; spring 3 gets twice)
  q2: jax.Array  # () rad, desired joint-2 angle, or nan for a parallel pinch (q2 = -q1)
  object_centre: jax.Array | None = None  # (2,) m, a known (fixtured) object's centre: J_c at its contacts; None:
  # the fixed dominant points (`contact.DOMINANT`, C = 2)


def actuator_setpoint(p: GripperParams, q, sp: Setpoint):
  """Thesis Eq. (20): spring force setpoints F_a* (3,) for finger pose q (both fingers alike)."""
  Jc = contact.contact_jacobian(p, q, -1, sp.object_centre)
  tau = Jc.T @ sp.contact_force  # closing torque that balances the desired contact forces
  J = kinematics.tendon_jacobian(p)
  f = -jnp.linalg.pinv(J.T) @ tau  # tau_a = -J^T F_a, Eq. (6)
  # tendons only pull: the least co-contraction that lifts every spring to its offset force c
  floor = springs.SPRING_SCALE * p.spring_c
  lift = jnp.maximum(jnp.max((floor - f) / COCONTRACTION), 0.0)
  return f + (lift + sp.f_st) * COCONTRACTION


def velocity_command(p: GripperParams, x_meas, q_meas, sp: Setpoint):
  """Motor velocity setpoints (3,) rad/s from the (delayed) measurements, saturated at the motor speed."""
  f_star = actuator_setpoint(p, q_meas, sp)
  x_star = springs.deflection_for(p, f_star)  # f_star >= c by the lift in actuator_setpoint
  e1 = x_star - x_meas
  q2_star = jnp.where(jnp.isnan(sp.q2), -q_meas[0], sp.q2)
  e2 = q_meas[1] - q2_star
  v = p.kp1 * e1 + p.kp2 * e2 * jnp.array([1.0, -1.0, 0.0])  # K1 e1 + K2 e2
  return jnp.clip(v, -p.motor_speed_max, p.motor_speed_max)
