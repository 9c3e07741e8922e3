"""A lean physics step for MJX models without constraint rows: mjx.step's stages, less those that do nothing.

Both mechanisms put every contact, limit, friction and tendon force in
custom smooth force laws (`qfrc_applied`, `xfrc_applied`) and keep MuJoCo's
constraint solver out of the step: their models have no constraint rows
(nefc = 0), spatial tendons only for display, actuators only for their
activation dynamics (zero gains), and no damping. For such a model
`mjx.step` still computes the tendons' lengths, Jacobians and their time
derivative, the passive forces (all zero), the actuators' forces (zero) and,
for the Euler integrator's implicit damping, a second factorisation of M
with zero damping added. `step` runs, in mjx.step's order and with MJX's own
stage functions: kinematics, com_pos, crb, factor_m, com_vel, rne, the
activation derivatives, the applied forces, solve_m and the Euler update,
and adds each other stage only where the model has nonzero coefficients for
it (or where a coefficient is traced, so that its value is not known when
the step is built). The state it returns (qpos, qvel, act, qacc, time)
equals mjx.step's; fields of skipped stages (ten_length, ten_J,
actuator_length, cam_xpos, ...) keep the values they came in with.

Limits: Euler integrator only; a model with constraint rows or contacts is
refused (use mjx.step); muscle and user activation dynamics and
multi-dimensional activations run MJX's whole actuation stage.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx
from mujoco.mjx._src import forward as mjx_forward
from mujoco.mjx._src import passive as mjx_passive
from mujoco.mjx._src import sensor as mjx_sensor
from mujoco.mjx._src import smooth as mjx_smooth
from mujoco.mjx._src import support as mjx_support
from mujoco.mjx._src.types import DisableBit, DynType, IntegratorType

_SIMPLE_DYN = (DynType.INTEGRATOR, DynType.FILTER, DynType.FILTEREXACT)


def _zero(*xs) -> bool:
  """True where every x is a concrete array of zeros; a traced array may hold anything."""
  for x in xs:
    if isinstance(x, jax.core.Tracer) or np.any(np.asarray(x) != 0):
      return False
  return True


def check(m: mjx.Model, d: mjx.Data) -> None:
  """Raises ValueError where the lean step does not apply: constraint rows, contacts, another integrator."""
  nefc, ncon = d._impl.efc_J.shape[0], d._impl.contact.dist.shape[0]
  if nefc or ncon:
    raise ValueError(f"lean step: the model has {nefc} constraint rows and {ncon} contacts; it applies only to models "
                     "without them (use mjx.step)")
  if m.opt.integrator != IntegratorType.EULER:
    raise ValueError(f"lean step: integrator {IntegratorType(m.opt.integrator).name}; it implements Euler only")


def stages(m: mjx.Model) -> dict:
  """Which optional stages `step` runs for m (True: run), from m's coefficients."""
  passive_off = m.opt.disableflags & (DisableBit.SPRING | DisableBit.DAMPER)
  passive = not passive_off and not (
      _zero(m.dof_damping, m.jnt_stiffness, m.tendon_stiffness, m.tendon_damping, m.opt.density, m.opt.viscosity)
      and not m.flg_gravcomp)
  actuator_force = bool(m.nu) and not (_zero(m.actuator_gainprm, m.actuator_biasprm) and not m.flg_gravcomp)
  tendon = bool(m.ntendon) and (passive or actuator_force or not _zero(m.tendon_armature))
  eulerdamp = not (m.opt.disableflags & DisableBit.EULERDAMP) and not _zero(m.dof_damping)
  simple_act = bool(m.na) and np.all(np.isin(np.asarray(m.actuator_dyntype), _SIMPLE_DYN)) and np.all(
      np.asarray(m.actuator_actnum) == 1)
  return {"tendon": tendon, "passive": passive, "actuator_force": actuator_force or (bool(m.na) and not simple_act),
          "eulerdamp": eulerdamp, "sensors": bool(m.nsensor)}


def _act_dot(m: mjx.Model, d: mjx.Data) -> jax.Array:
  """Activation derivatives (na,) of integrator and filter actuators with one activation each (MuJoCo's
  mj_fwdActuation: u for an integrator, (u - act) / tau for a filter, u clamped to ctrlrange where limited)."""
  ctrl = d.ctrl
  if not m.opt.disableflags & DisableBit.CLAMPCTRL:
    lo = jnp.where(m.actuator_ctrllimited, m.actuator_ctrlrange[:, 0], -jnp.inf)
    hi = jnp.where(m.actuator_ctrllimited, m.actuator_ctrlrange[:, 1], jnp.inf)
    ctrl = jnp.clip(ctrl, lo, hi)
  adr = np.asarray(m.actuator_actadr)
  has = adr >= 0
  act = d.act[np.where(has, adr, 0)]
  dyn = np.asarray(m.actuator_dyntype)
  tau = jnp.clip(m.actuator_dynprm[:, 0], mujoco.mjMINVAL)
  rate = jnp.where(dyn == DynType.INTEGRATOR, ctrl, (ctrl - act) / tau)
  return jnp.zeros(m.na, d.act.dtype).at[adr[has]].set(rate[has].astype(d.act.dtype))


def _velocity_inputs(m: mjx.Model, run: dict):
  """fwd_velocity's first part: the actuators' and tendons' velocities, where their stages run."""
  def f(d):
    if run["actuator_force"]:
      d = d.tree_replace({"_impl.actuator_velocity": d._impl.actuator_moment @ d.qvel})
    if run["tendon"]:
      d = d.tree_replace({"_impl.ten_velocity": d._impl.ten_J @ d.qvel})
    return d
  return f


def _actuation(m: mjx.Model, run: dict):
  def f(d):
    if run["actuator_force"] or not m.na:
      return mjx_forward.fwd_actuation(m, d)
    if m.opt.disableflags & DisableBit.ACTUATION:
      return d.replace(act_dot=jnp.zeros(m.na, d.act.dtype))
    return d.replace(act_dot=_act_dot(m, d))
  return f


def _acceleration(m: mjx.Model, run: dict):
  """fwd_acceleration: the applied forces gathered and M solved; d.qacc set."""
  def f(d):
    qfrc_applied = d.qfrc_applied + mjx_support.xfrc_accumulate(m, d)
    qfrc_actuator = d.qfrc_actuator if run["actuator_force"] or not m.na else jnp.zeros_like(d.qfrc_applied)
    qfrc_passive = d.qfrc_passive if run["passive"] else jnp.zeros_like(d.qfrc_applied)
    qfrc_smooth = qfrc_passive - d.qfrc_bias + qfrc_actuator + qfrc_applied
    qacc = mjx_smooth.solve_m(m, d, qfrc_smooth)
    return d.replace(qfrc_smooth=qfrc_smooth, qacc_smooth=qacc, qacc=qacc)
  return f


def _integrate(m: mjx.Model, run: dict):
  def f(d):
    if run["eulerdamp"]:
      return mjx_forward.euler(m, d)  # implicit damping: M + h D factored and solved again
    return mjx_forward._advance(m, d, d.act_dot, d.qacc)
  return f


def pipeline(m: mjx.Model, run: dict) -> list:
  """[(stage name, d -> d)] in mjx.step's order, the optional stages only where run (`stages`) says so."""
  on = lambda name, fn: [(name, fn)] if run[name] else []
  stage = lambda fn: (lambda d: fn(m, d))
  return [("kinematics", stage(mjx_smooth.kinematics)), ("com_pos", stage(mjx_smooth.com_pos)),
          *on("tendon", stage(mjx_smooth.tendon)), ("crb", stage(mjx_smooth.crb)),
          *[("tendon_armature", stage(mjx_smooth.tendon_armature))][:run["tendon"]],
          ("factor_m", stage(mjx_smooth.factor_m)),
          *[("transmission", stage(mjx_smooth.transmission))][:run["actuator_force"]],
          *[("sensor_pos", stage(mjx_sensor.sensor_pos))][:run["sensors"]],
          ("velocity_inputs", _velocity_inputs(m, run)), ("com_vel", stage(mjx_smooth.com_vel)),
          *on("passive", stage(mjx_passive.passive)), ("rne", stage(mjx_smooth.rne)),
          *[("tendon_bias", stage(mjx_smooth.tendon_bias))][:run["tendon"]],
          *[("sensor_vel", stage(mjx_sensor.sensor_vel))][:run["sensors"]],
          ("actuation", _actuation(m, run)), ("acceleration", _acceleration(m, run)),
          ("integrate", _integrate(m, run))]


def step(m: mjx.Model, d: mjx.Data) -> mjx.Data:
  """One Euler step of a constraint-free model, equal to mjx.step(m, d) in the state (module docstring)."""
  check(m, d)
  for _, fn in pipeline(m, stages(m)):
    d = fn(d)
  return d
