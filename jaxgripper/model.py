"""The gripper as an MJX model: MJCF built from the parameters, and a step.

Two fingers of two hinges each (q > 0 closes) and an object free in the
vertical plane (two slides and a hinge about the plane normal), a solid
cylinder of the object's radius and mass. The three tendons are fixed tendons of the MJCF, per finger
and, through the differential, per carrier (the mean of the two fingers'
branches); the motors are integrator actuators on the carriers with zero gain,
so their activation is the motor angle theta and their control the velocity
setpoint. All forces (springs, routing friction, joint stops, contact) are
smooth custom laws applied as `qfrc_applied` from the state of the same step;
there are no MuJoCo contacts, limits or equality constraints (nefc == 0).

The stick-slip frictions (contacts, routing, bushings) carry bristle states
(`friction.bristle`). They ride in `act` after the three motor angles, on
integrator actuators of zero gain and zero control, and `step` writes their
update after MuJoCo's step, from the new velocities (semi-implicit, like
MuJoCo's Euler): so the state stays one mjx.Data and every friction is a
position-like (stiffness) force, not a steep velocity function integrated
explicitly. The lines' viscoelastic relaxation (thesis Exp. 2, Fig. 17: the
tension at the joint falls while the motors pause with the springs at their
setpoint) rides there too: a loss per line that lags relax_fraction times
the spring force by relax_time (`friction.relax`), subtracted from the
tension that reaches the fingers. The encoders, and so the controller, see
the spring's deflection, not this loss.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from jaxgripper import contact, friction, kinematics, springs
from jaxgripper.params import GripperParams
from tendonsim import lean, smooth
from tendonsim.mjx_data import match_step_dtypes

QA, QB, QOBJ = slice(0, 2), slice(2, 4), slice(4, 6)
QROT = 6  # the object's rotation (rad, counter-clockwise about the plane normal)
NQ = 7
OBJECT_BODY = 5
N_MOTORS = 3
Z_CONTACT = slice(3, 7)  # contact bristles (m): A proximal, A tip, B proximal, B tip
Z_LINE = slice(7, 10)  # routing bristles of lines 1-3 (m): +route_slip hauling in, -route_slip paying out
Z_JOINT = slice(10, 14)  # bushing bristles (rad): A q1, A q2, B q1, B q2
Z_RELAX = slice(14, 17)  # relaxed tension of lines 1-3 (N): the viscoelastic loss between spring and joint (Exp. 2)
N_ACT = 17


def _v(x):
  return " ".join(f"{float(t):.12g}" for t in np.ravel(np.asarray(x, dtype=np.float64)))


def mjcf(p: GripperParams, object_y: float | None = None) -> str:
  L0, L1, L2, W = (float(t) for t in (p.L0, p.L1, p.L2, p.width))
  m1, m2 = (float(t) for t in np.asarray(p.phalanx_mass))
  R = float(p.object_radius)
  oy = -(L1 + 0.5 * L2) if object_y is None else object_y
  J = np.asarray(kinematics.tendon_jacobian(p))

  def finger(name, x, axis):
    return f"""    <body name="{name}_proximal" pos="{x:.12g} 0 0">
      <joint name="{name}_q1" type="hinge" axis="0 0 {axis}"/>
      <inertial pos="0 {-L1 / 2:.12g} 0" mass="{m1:.12g}" diaginertia="{_v([m1 * L1**2 / 12, m1 * W**2 / 6, m1 * L1**2 / 12])}"/>
      <geom type="box" pos="0 {-L1 / 2:.12g} 0" size="{W / 2:.12g} {L1 / 2:.12g} {W / 2:.12g}" rgba="0.3 0.5 0.9 1"/>
      <body name="{name}_distal" pos="0 {-L1:.12g} 0">
        <joint name="{name}_q2" type="hinge" axis="0 0 {axis}"/>
        <inertial pos="0 {-L2 / 2:.12g} 0" mass="{m2:.12g}" diaginertia="{_v([m2 * L2**2 / 12, m2 * W**2 / 6, m2 * L2**2 / 12])}"/>
        <geom type="box" pos="0 {-L2 / 2:.12g} 0" size="{W / 2:.12g} {L2 / 2:.12g} {W / 2:.12g}" rgba="0.3 0.7 0.9 1"/>
        <geom type="cylinder" pos="0 {-L2:.12g} 0" size="{W / 2:.12g} {W / 2:.12g}" rgba="0.3 0.7 0.9 1"/>
      </body>
    </body>"""

  tendons = []
  for f in ("A", "B"):
    for i in range(3):
      c1, c2 = J[i]
      terms = f'<joint joint="{f}_q1" coef="{c1:.12g}"/>' + (f'<joint joint="{f}_q2" coef="{c2:.12g}"/>' if c2 else "")
      tendons.append(f'    <fixed name="t{i + 1}{f}">{terms}</fixed>')
  for i in range(3):
    c1, c2 = J[i] / 2
    terms = "".join(f'<joint joint="{f}_q1" coef="{c1:.12g}"/>' + (f'<joint joint="{f}_q2" coef="{c2:.12g}"/>' if c2 else "")
                    for f in ("A", "B"))
    tendons.append(f'    <fixed name="carrier{i + 1}">{terms}</fixed>')
  vmax = float(p.motor_speed_max)
  motors = "\n".join(f'    <general name="motor{i + 1}" tendon="carrier{i + 1}" dyntype="integrator" gainprm="0" '
                     f'biasprm="0 0 0" ctrlrange="{-vmax:.12g} {vmax:.12g}"/>' for i in range(3))
  motors += "".join(f'\n    <general name="bristle{i}" joint="object_x" dyntype="integrator" gainprm="0" biasprm="0 0 0"/>'
                    for i in range(N_ACT - N_MOTORS))
  return f"""<mujoco model="tendon_gripper">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{p.timestep:.12g}" gravity="{_v(np.append(np.asarray(p.gravity), 0.0))}" integrator="Euler">
    <flag contact="disable"/>
  </option>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <light pos="0 0.2 0.5" dir="0 0 -1"/>
    <geom name="palm" type="box" pos="0 0.01 0" size="{L0 / 2 + W:.12g} 0.01 {W / 2:.12g}" rgba="0.5 0.5 0.5 1"/>
{finger("A", -L0 / 2, 1)}
{finger("B", L0 / 2, -1)}
    <body name="object" pos="0 {oy:.12g} 0">
      <joint name="object_x" type="slide" axis="1 0 0"/>
      <joint name="object_y" type="slide" axis="0 1 0"/>
      <joint name="object_r" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{float(p.object_mass):.12g}" diaginertia="{_v(object_inertia(p))}"/>
      <geom type="cylinder" size="{R:.12g} {W:.12g}" rgba="0.9 0.6 0.2 0.6"/>
    </body>
  </worldbody>
  <tendon>
{chr(10).join(tendons)}
  </tendon>
  <actuator>
{motors}
  </actuator>
</mujoco>
"""


def object_inertia(p: GripperParams):
  """Principal moments (3,) kg m^2 of the object, a solid cylinder of radius R and length 2 W (the phalanx width
  each side of the plane): m (3 R^2 + h^2) / 12 across, m R^2 / 2 about its axis, the plane normal."""
  m, R, h = p.object_mass, p.object_radius, 2.0 * p.width
  across = m * (3 * R**2 + h**2) / 12
  return jnp.stack([across, across, 0.5 * m * R**2])


def mj_model(p: GripperParams, object_y=None) -> mujoco.MjModel:
  return mujoco.MjModel.from_xml_string(mjcf(p, object_y))


def put_model(p: GripperParams, object_y=None) -> mjx.Model:
  return mjx.put_model(mj_model(p, object_y))


def apply_params(m: mjx.Model, p: GripperParams) -> mjx.Model:
  """Writes masses, the object's inertia and gravity of p into the traced model fields (gradients reach them)."""
  mass = m.body_mass.at[jnp.array([1, 2, 3, 4])].set(jnp.tile(jnp.asarray(p.phalanx_mass), 2))
  mass = mass.at[OBJECT_BODY].set(p.object_mass)
  inertia = m.body_inertia.at[OBJECT_BODY].set(object_inertia(p).astype(m.body_inertia.dtype))
  g = jnp.concatenate([jnp.asarray(p.gravity), jnp.zeros(1)]).astype(m.opt.gravity.dtype)
  return m.replace(body_mass=mass, body_inertia=inertia, opt=m.opt.replace(gravity=g))


def spring_state(p: GripperParams, theta, qA, qB, qdA, qdB):
  """Spring deflections (3,) through the differential (mean of both branches) and the line speeds (3,)."""
  J = kinematics.tendon_jacobian(p)
  x = theta * p.r_a + J @ (0.5 * (qA + qB))
  return x, J @ (0.5 * (qdA + qdB))


def line_direction(p: GripperParams, z_line):
  """Routing-friction direction of each line (3,) in [-1, 1] from its bristle: +1 hauling in, -1 paying out."""
  return z_line / p.route_slip


def bushing_capacity(p: GripperParams, F):
  """Stick torque (2,) N m of the bushings of joints 1, 2: a load-free part plus mu r_j times the
  tensions wrapping the joint's pulley (all three lines at joint 1, lines 1-2 at joint 2; §VIII-B)."""
  load = jnp.stack([F[0] + F[1] + F[2], F[0] + F[1]])
  return p.joint_friction + p.joint_mu * p.bushing_rj * load


def _line_bristle(p, z, dx):
  return friction.bristle(z, dx, 1.0, 1.0 / p.route_slip, p.stick_width)


def finger_torques(p: GripperParams, F, q, qd, direction, z_joint, dt):
  """Actuation (Eq. 6 with the routing efficiencies), joint stops, bushing drag and friction, for one finger."""
  e1 = friction.joint2_efficiency(p, q[0], direction[0])  # hauling in (line moving to the spring) loses tension
  e2 = friction.joint2_efficiency(p, q[0], direction[1])
  tau = kinematics.torques(p, F, (e1, e2))
  stop = p.limit_k * (smooth.ramp(p.q_min - q, p.limit_width) - smooth.ramp(q - p.q_max, p.limit_width))
  cap = bushing_capacity(p, F)
  z = friction.bristle(z_joint, 0.0, cap, p.joint_stick_k, p.stick_width)
  rate = friction.bristle_rate(z, qd, cap, p.joint_stick_k, p.stick_width, dt)
  stick = -p.joint_stick_k * z - p.joint_damping * rate  # bushing friction; the drag acts only while it sticks
  return tau + stop + stick


SIDES = jnp.array([-1.0, 1.0])  # finger A (left), finger B: `contact.finger_frame`'s side
ANCHOR_K, ANCHOR_C = 1e4, 20.0  # N/m, N s/m: the fixture that holds a supported object (Exp. 4)


def object_load(f_object, dtype):
  """An external load on the object as (3,): force (2,) at its centre, or force and moment (3,) N, N m."""
  f = jnp.asarray(f_object, dtype)
  return f if f.shape[-1] == 3 else jnp.concatenate([f, jnp.zeros(1, dtype)])


def generalized_forces(p: GripperParams, d: mjx.Data, anchor=None, f_object=None):
  """qfrc_applied (NQ,) from the current state, and a dict of what the protocols read. Both fingers' actuation,
  bushing and contact forces in one batched op each (`jax.vmap` over the fingers).

  anchor: (2,) position at which a fixture holds the object (Exp. 4's object
  rests in the set-up), at rotation 0 (the fixture grips it at its rim: the
  same stiffness there); None leaves the object free under gravity.
  f_object: an external load, (2,) force at the centre or (3,) with a moment.
  """
  qA, qB, c, rot = d.qpos[QA], d.qpos[QB], d.qpos[QOBJ], d.qpos[QROT]
  vA, vB, vc, omega = d.qvel[QA], d.qvel[QB], d.qvel[QOBJ], d.qvel[QROT]
  dt = p.timestep
  x, _ = spring_state(p, d.act[:N_MOTORS], qA, qB, vA, vB)
  F_spring = springs.force(p, x)
  F = F_spring - d.act[Z_RELAX]  # line tension at the fingers: the spring's less the relaxed part (Exp. 2)
  direction = line_direction(p, d.act[Z_LINE])
  q, v = jnp.stack([qA, qB]), jnp.stack([vA, vB])  # both fingers at once: one batched op where there were two
  t = jax.vmap(lambda qi, vi, zi: finger_torques(p, F, qi, vi, direction, zi, dt))(q, v, d.act[Z_JOINT].reshape(2, 2))
  obj = contact.ObjectMotion(c, vc, omega)
  cf, f, mo, sq = jax.vmap(lambda qi, side, vi, zi: contact.finger_object(p, qi, side, vi, zi, obj, dt))(
      q, SIDES.astype(q.dtype), v, d.act[Z_CONTACT].reshape(2, 2))
  (tA, tB), (cA, cB), (fA, fB), (mA, mB), (sqA, sqB) = t, cf, f, mo, sq
  f_obj = fA + fB + contact.palm_force(p, c)  # the palm is frictionless: its force points through the centre
  moment = mA + mB
  if anchor is not None:  # a stiff fixture carries the object's weight and holds it in place
    f_obj = f_obj - p.object_mass * jnp.asarray(p.gravity) - ANCHOR_K * (c - anchor) - ANCHOR_C * vc
    moment = moment - p.object_radius**2 * (ANCHOR_K * rot + ANCHOR_C * omega)
  load = jnp.concatenate([f_obj, moment[None]])
  if f_object is not None:
    load = load + object_load(f_object, load.dtype)
  qfrc = jnp.concatenate([tA + cA, tB + cB, load])
  info = {"x": x, "F": F, "F_spring": F_spring, "contact_A": jnp.linalg.norm(fA), "contact_B": jnp.linalg.norm(fB),
          "squeeze": jnp.concatenate([sqA, sqB]), "moment": moment}
  return qfrc, info


def bristles_next(p: GripperParams, d: mjx.Data, qvel_new):
  """Bristle and relaxation states (N_ACT - N_MOTORS,) after a step: positions and capacities of its start,
  velocities of its end. Both fingers in one batched op (`jax.vmap` over the fingers)."""
  dt = p.timestep
  qA, qB, c = d.qpos[QA], d.qpos[QB], d.qpos[QOBJ]
  vA, vB, vc, omega = qvel_new[QA], qvel_new[QB], qvel_new[QOBJ], qvel_new[QROT]
  x, xdot = spring_state(p, d.act[:N_MOTORS], qA, qB, vA, vB)
  F_spring = springs.force(p, x)
  F = F_spring - d.act[Z_RELAX]
  q, v = jnp.stack([qA, qB]), jnp.stack([vA, vB])

  def finger(qi, side, vi, zi):  # contact bristles of one finger
    pts, rel = contact.relative_velocity(p, qi, side, c, vi, vc, omega)
    return contact.bristles_next(p, pts, c, rel, zi, dt)
  z_contact = jax.vmap(finger)(q, SIDES.astype(q.dtype), v, d.act[Z_CONTACT].reshape(2, 2)).reshape(-1)
  z_line = _line_bristle(p, d.act[Z_LINE], -dt * xdot)  # hauling in: the line moves towards its spring
  cap = bushing_capacity(p, F)
  joint = lambda zi, vi: friction.bristle(friction.bristle(zi, 0.0, cap, p.joint_stick_k, p.stick_width), dt * vi,
                                          cap, p.joint_stick_k, p.stick_width)
  z_joint = jax.vmap(joint)(d.act[Z_JOINT].reshape(2, 2), v).reshape(-1)
  z_relax, _ = friction.relax(d.act[Z_RELAX], F_spring, p, dt)
  return jnp.concatenate([z_contact, z_line, z_joint, z_relax])


def step(p: GripperParams, m: mjx.Model, d: mjx.Data, ctrl, anchor=None, f_object=None, qfrc_extra=None,
         physics=lean.step):
  """One physics step: forces from the state, MuJoCo's Euler step, then the bristle update. ctrl: (3,) motor speeds;
  qfrc_extra: optional (NQ,) generalized force added (a test rig's torques); physics: the rigid-body step,
  `tendonsim.lean.step` (mjx.step less the stages this model does not use) or mjx.step."""
  qfrc, info = generalized_forces(p, d, anchor, f_object)
  if qfrc_extra is not None:
    qfrc = qfrc + qfrc_extra
  ctrl = jnp.concatenate([jnp.asarray(ctrl, d.ctrl.dtype), jnp.zeros(N_ACT - N_MOTORS, d.ctrl.dtype)])
  d1 = physics(m, d.replace(ctrl=ctrl, qfrc_applied=qfrc.astype(d.qpos.dtype)))
  z = bristles_next(p, d, d1.qvel).astype(d1.act.dtype)
  return d1.replace(act=d1.act.at[N_MOTORS:].set(z)), info


def make_data(p: GripperParams, m: mjx.Model, qA=None, qB=None, obj=None, theta=None) -> mjx.Data:
  """Data at rest: finger joints qA, qB (2,), the object at obj ((2,) centre at rotation 0, or (3,) with its
  rotation), motor angles theta (3,); the bristles relaxed, the lines not yet (no tension lost)."""
  d = mjx.make_data(m)
  dt = d.qpos.dtype
  qA = jnp.zeros(2) if qA is None else qA
  qB = qA if qB is None else qB
  obj = jnp.zeros(3) if obj is None else jnp.asarray(obj)
  obj = obj if obj.shape[-1] == 3 else jnp.concatenate([obj, jnp.zeros(1, obj.dtype)])
  theta = jnp.zeros(3) if theta is None else theta
  act = jnp.concatenate([jnp.asarray(theta, dt), jnp.zeros(N_ACT - N_MOTORS, dt)])  # bristles start relaxed
  d = d.replace(qpos=jnp.concatenate([qA, qB, obj]).astype(dt), act=act)
  return match_step_dtypes(m, d)
