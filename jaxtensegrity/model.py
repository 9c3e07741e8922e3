"""The joint as an MJX model: MJCF built from the parameters, and a step.

The MJCF carries the bodies, sites, the four spatial tendons and the three
motors. Motors are MuJoCo actuators with first-order (`filterexact`)
dynamics: their activation is the slider position, lagging the command with
the servo bandwidth, and their gain is zero, since the modulators' forces come
from `forces.distal_wrench`. Tendons have no stiffness, limits or friction in
MuJoCo and there are no contacts: the constraint solver is empty (nefc == 0).
Instead the custom wrench is applied as `xfrc_applied`, computed from the state
of the same step.
"""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from jaxtensegrity import forces, geometry
from jaxtensegrity.params import JointParams
from tendonsim import lean
from tendonsim.mjx_data import match_step_dtypes

DISTAL_BODY = 1  # body id of the distal frame


def _v(x) -> str:
  return " ".join(f"{float(t):.12g}" for t in np.ravel(np.asarray(x, dtype=np.float64)))


def mjcf(p: JointParams) -> str:
  """The MJCF text of the joint for parameters p (static part of the model)."""
  Ap = np.asarray(geometry.B_proximal_holes(p))
  Ad = np.asarray(geometry.D_fixations(p))
  Pp = np.asarray(geometry.B_apex(p))
  Qd = np.asarray(geometry.D_q(p))
  Hd = np.asarray(geometry.D_holder(p))
  m, c, inertia = (np.asarray(t) for t in geometry.mass_properties(p))
  o = np.asarray(geometry.reference_origin(p))
  rad = 0.5 * float(p.outer_diameter)
  tau = 1.0 / (2.0 * math.pi * float(p.motor_bandwidth))
  names = "ABC"
  sites_p = "\n".join(f'    <site name="{n}p" pos="{_v(Ap[i])}" size="0.002" rgba="0.2 0.4 1 1"/>'
                      for i, n in enumerate(names))
  sites_d = "\n".join(f'      <site name="{n}d" pos="{_v(Ad[i])}" size="0.002" rgba="1 0.4 0.2 1"/>'
                      for i, n in enumerate(names))
  legs = "\n".join(f'      <geom type="capsule" fromto="{_v([Ad[i, 0], Ad[i, 1], 0.0])} {_v(Ad[i])}" size="0.002" rgba="0.8 0.8 0.8 1"/>'
                   for i in range(3))
  tendons = "\n".join(
      f'    <spatial name="t{i + 1}" width="0.0006" rgba="0.1 0.1 0.1 1"><site site="{n}p"/><site site="{n}d"/></spatial>'
      for i, n in enumerate(names))
  motors = "\n".join(
      f'    <general name="m{i + 1}" tendon="t{i + 1}" dyntype="filterexact" dynprm="{tau:.12g}" gainprm="0" '
      f'biasprm="0 0 0" ctrlrange="{-float(p.motor_travel):.12g} {float(p.motor_travel):.12g}"/>'
      for i in range(3))
  return f"""<mujoco model="tensegrity_joint">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{p.timestep:.12g}" gravity="{_v(p.gravity)}" integrator="Euler">
    <flag contact="disable"/>
  </option>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <light pos="0 0 0.5" dir="0 0 -1"/>
    <geom name="proximal_plate" type="cylinder" pos="0 0 {float(p.z_holes) / 2:.12g}" size="{rad:.12g} {float(p.z_holes) / 2:.12g}" rgba="0.3 0.5 0.9 0.6"/>
    <geom name="proximal_column" type="cylinder" fromto="0 0 {float(p.z_holes):.12g} {_v(Pp)}" size="{float(p.column_radius):.12g}" rgba="0.3 0.5 0.9 0.6"/>
{sites_p}
    <site name="P" pos="{_v(Pp)}" size="0.002" rgba="0 0 0 1"/>
    <body name="distal" pos="{_v(o)}">
      <freejoint name="distal"/>
      <inertial pos="{_v(c)}" mass="{float(m):.12g}" diaginertia="{_v(np.diag(inertia))}"/>
      <geom name="distal_plate" type="cylinder" pos="0 0 {-float(p.plate_thickness) / 2:.12g}" size="{rad:.12g} {float(p.plate_thickness) / 2:.12g}" rgba="0.9 0.5 0.3 0.6"/>
      <geom name="distal_hook" type="capsule" fromto="0 0 {-float(p.plate_thickness):.12g} {_v(Qd)}" size="0.002" rgba="0.8 0.8 0.8 1"/>
      <geom name="probe" type="cylinder" pos="0 0 {float(p.probe_com):.12g}" size="0.02 {float(p.probe_length) / 2:.12g}" rgba="0.9 0.9 0.9 0.5"/>
{legs}
{sites_d}
      <site name="Q" pos="{_v(Qd)}" size="0.002" rgba="0 0 0 1"/>
      <site name="holder" pos="{_v(Hd)}" size="0.003" rgba="0 1 0 1"/>
    </body>
  </worldbody>
  <tendon>
{tendons}
    <spatial name="t4" width="0.0008" rgba="0.2 0.2 0.2 1"><site site="P"/><site site="Q"/></spatial>
  </tendon>
  <actuator>
{motors}
  </actuator>
</mujoco>
"""


def mj_model(p: JointParams) -> mujoco.MjModel:
  return mujoco.MjModel.from_xml_string(mjcf(p))


def put_model(p: JointParams) -> mjx.Model:
  """The MJX model; its parameter-dependent arrays are refreshed by `apply_params`."""
  return mjx.put_model(mj_model(p))


def apply_params(m: mjx.Model, p: JointParams) -> mjx.Model:
  """Writes the identifiable physics of p into the traced fields of an mjx.Model.

  Mass, COM, inertia (diagonal in the distal frame), gravity and the motor time
  constant enter here so that gradients reach them; geometry enters through the
  force laws, which read p directly.
  """
  mass, c, inertia = geometry.mass_properties(p)
  tau = 1.0 / (2.0 * jnp.pi * p.motor_bandwidth)
  return m.replace(
      body_mass=m.body_mass.at[DISTAL_BODY].set(mass),
      body_ipos=m.body_ipos.at[DISTAL_BODY].set(c),
      body_inertia=m.body_inertia.at[DISTAL_BODY].set(jnp.diag(inertia)),
      actuator_dynprm=m.actuator_dynprm.at[:, 0].set(tau),
      opt=m.opt.replace(gravity=jnp.asarray(p.gravity, dtype=m.opt.gravity.dtype)),
  )


@struct.dataclass
class Kinematics:
  """The distal pose and twist read from MJX data (base frame = world)."""

  B_o: jax.Array
  B_R_D: jax.Array
  B_v: jax.Array
  B_w: jax.Array


def kinematics(d: mjx.Data) -> Kinematics:
  R = geometry.quat_to_matrix(d.qpos[3:7])
  return Kinematics(B_o=d.qpos[:3], B_R_D=R, B_v=d.qvel[:3], B_w=R @ d.qvel[3:6])  # free-joint angular velocity is local


def applied_wrench(p: JointParams, d: mjx.Data, B_f_ext, D_ext_point):
  """Tendon + external wrench as MuJoCo's xfrc_applied row of the distal body (force, torque at the COM)."""
  k = kinematics(d)
  force, moment_o, ts = forces.distal_wrench(p, k.B_o, k.B_R_D, k.B_v, k.B_w, d.act, B_f_ext, D_ext_point)
  _, D_c, _ = geometry.mass_properties(p)
  moment_c = moment_o - jnp.cross(k.B_R_D @ D_c, force)
  return jnp.concatenate([force, moment_c]), ts


def step(p: JointParams, m: mjx.Model, d: mjx.Data, ctrl, B_f_ext=None, D_ext_point=None, physics=lean.step):
  """One MJX step under motor commands `ctrl` (3,) m and an external force; returns (data, tendon state).
  physics: the rigid-body step, `tendonsim.lean.step` (mjx.step less the stages this model does not use) or
  mjx.step."""
  B_f_ext = jnp.zeros(3, d.qpos.dtype) if B_f_ext is None else B_f_ext
  D_ext_point = geometry.D_holder(p) if D_ext_point is None else D_ext_point
  wrench, ts = applied_wrench(p, d, B_f_ext, D_ext_point)
  xfrc = jnp.zeros_like(d.xfrc_applied).at[DISTAL_BODY].set(wrench)
  d = d.replace(ctrl=ctrl, xfrc_applied=xfrc)
  return physics(m, d), ts


def make_data(p: JointParams, m: mjx.Model, B_o=None, rotvec=None, motor_pos=None) -> mjx.Data:
  """Data at a given pose (default: the reference pose), at rest, sliders at motor_pos."""
  d = mjx.make_data(m)
  B_o = geometry.reference_origin(p) if B_o is None else B_o
  rotvec = jnp.zeros(3) if rotvec is None else rotvec
  quat = rotvec_to_quat(rotvec)
  motor_pos = jnp.zeros(3) if motor_pos is None else motor_pos
  dt = d.qpos.dtype
  d = d.replace(qpos=jnp.concatenate([B_o, quat]).astype(dt), act=jnp.asarray(motor_pos, dt),
                ctrl=jnp.asarray(motor_pos, dt))
  return match_step_dtypes(m, d)


def rotvec_to_quat(r: jax.Array) -> jax.Array:
  th2 = jnp.dot(r, r)
  small = th2 < 1e-12
  th = jnp.sqrt(jnp.where(small, 1.0, th2))
  s = jnp.where(small, 0.5 - th2 / 48.0, jnp.sin(th / 2) / th)
  return jnp.concatenate([jnp.cos(jnp.sqrt(th2) / 2)[None], s * r])


def rollout(p: JointParams, m: mjx.Model, d0: mjx.Data, ctrls, B_f_ext=None, observe=None):
  """Scans `step` over ctrls (n, 3) and external forces (n, 3); returns (final data, observations).

  observe(p, d, ts) -> pytree picks what to keep per step (default: qpos and tensions).
  """
  n = ctrls.shape[0]
  B_f_ext = jnp.zeros((n, 3), d0.qpos.dtype) if B_f_ext is None else B_f_ext
  observe = observe or (lambda p, d, ts: {"qpos": d.qpos, "tension": ts.tension})

  def body(d, inp):
    c, f = inp
    d1, ts = step(p, m, d, c, f)
    return d1, observe(p, d1, ts)
  return jax.lax.scan(body, d0, (ctrls, B_f_ext))
