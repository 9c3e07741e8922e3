"""The gripper thesis's experiments, computed the way the thesis computes them.

G1 (§VI, Fig. 13): torque-deflection under co-contraction forces 10-110 N in
steps of 25 N, joint friction ignored -> stiffness ranges and ratio.
G3 (Exp. 2, Fig. 17): tension efficiency at positions 2, 3, 4 at 20 and 90 N.
G4 (Exp. 4, Fig. 19): pinch a deformable object at 10 N, settle, ramp the
co-contraction from t = 15 s to 25 s.
G5 (Exp. 5, Fig. 20): envelope grasp of the 50 mm, 120 N/m cylinder; heaviest
object held.
G6 (Exp. 1, Fig. 14-15): remote-sensing error of q2 in slow and fast motion.
"""

import jax
import jax.numpy as jnp
from flax import struct

from jaxgripper import control, friction, kinematics, model, springs
from jaxgripper.params import GripperParams

G1_FORCES = (10.0, 35.0, 60.0, 85.0, 110.0)  # N
G1_SPAN = 0.2  # rad, deflection either side of the equilibrium


def g1(p: GripperParams, forces=G1_FORCES, n: int = 21):
  """Torque-deflection of joints 1 and 2 with the actuators held (symmetric fingers, no joint friction).

  Stiffness = least-squares slope of -tau over deflection; also the Eq. (11)
  value and the autodiff stiffness at the equilibrium.
  """
  dq = jnp.linspace(-G1_SPAN, G1_SPAN, n)

  def one(force):
    theta = kinematics.theta_for_cocontraction(p, force)
    e1 = friction.joint2_efficiency(p, 0.0)
    tau1 = jax.vmap(lambda d: kinematics.actuation_torque(p, theta, jnp.stack([d, 0.0]), (e1, e1))[0])(dq)
    tau2 = jax.vmap(lambda d: kinematics.actuation_torque(p, theta, jnp.stack([0.0, d]), (e1, e1))[1])(dq)
    A = jnp.stack([dq, jnp.ones_like(dq)], axis=1)
    k1 = -jnp.linalg.lstsq(A, tau1)[0][0]
    k2 = -jnp.linalg.lstsq(A, tau2)[0][0]
    closed = kinematics.stiffness_closed_form(p, theta, jnp.zeros(2))
    auto = kinematics.stiffness_autodiff(p, theta, jnp.zeros(2))
    return {"k1": k1, "k2": k2, "eq11": closed, "autodiff": auto, "tau1": tau1, "tau2": tau2, "theta": theta}

  out = jax.lax.map(one, jnp.asarray(forces))
  out["dq"] = dq
  return out


def g3(p: GripperParams, tensions=(20.0, 90.0)):
  """Efficiency T(position)/T(spring) at positions 2, 3, 4 (thesis Exp. 2), hauling in, q1 = 0."""
  idx = jnp.array([friction.ROUTE_POSITIONS[k] - 1 for k in (2, 3, 4)])
  return jnp.stack([friction.along_route(p, t, 0.0)[idx] / t for t in tensions])


@struct.dataclass
class Trace:
  t: jax.Array
  qA: jax.Array
  qB: jax.Array
  obj: jax.Array
  F: jax.Array
  contact: jax.Array
  k: jax.Array  # (n, 2) Eq. (11) stiffness at the measured state


def closed_loop(p: GripperParams, m, d0, setpoints, anchor=None, f_object=None):
  """Runs the controller (period control_period, one-cycle sensing delay) for len(setpoints) cycles.

  setpoints: a Setpoint pytree with a leading axis (one per cycle). anchor:
  see `model.generalized_forces`. f_object:
  optional (cycles, 2) external force on the object. Returns (final data, Trace per cycle).
  """
  m = model.apply_params(m, p)
  sub = int(round(p.control_period / p.timestep))
  n = setpoints.f_st.shape[0]
  f_object = jnp.zeros((n, 2), d0.qpos.dtype) if f_object is None else f_object

  def measure(d):
    qA, qB = d.qpos[model.QA], d.qpos[model.QB]
    x, _ = model.spring_state(p, d.act, qA, qB, jnp.zeros(2), jnp.zeros(2))
    return x, 0.5 * (qA + qB)

  def cycle(carry, inp):
    d, meas = carry
    sp, fo = inp
    ctrl = control.velocity_command(p, meas[0], meas[1], sp)  # uses last cycle's measurement
    new_meas = measure(d)

    def phys(d, _):
      d, info = model.step(p, m, d, ctrl, anchor, fo)
      return d, info
    d, info = jax.lax.scan(phys, d, None, length=sub)
    theta = d.act
    k = kinematics.stiffness_closed_form(p, theta, 0.5 * (d.qpos[model.QA] + d.qpos[model.QB]))
    rec = (d.qpos[model.QA], d.qpos[model.QB], d.qpos[model.QOBJ], info["F"][-1],
           jnp.stack([info["contact_A"][-1], info["contact_B"][-1]]), k)
    return (d, new_meas), rec

  (dN, _), (qA, qB, obj, F, con, k) = jax.lax.scan(cycle, (d0, measure(d0)), (setpoints, f_object))
  t = p.control_period * jnp.arange(1, n + 1)
  return dN, Trace(t=t, qA=qA, qB=qB, obj=obj, F=F, contact=con, k=k)
