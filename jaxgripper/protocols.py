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

from jaxgripper import contact, control, friction, kinematics, model, springs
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
    theta = kinematics.theta_for_cocontraction(p, force)  # routing and joint friction ignored (eta = 1), as in the thesis
    tau1 = jax.vmap(lambda d: kinematics.actuation_torque(p, theta, jnp.stack([d, 0.0]))[0])(dq)
    tau2 = jax.vmap(lambda d: kinematics.actuation_torque(p, theta, jnp.stack([0.0, d]))[1])(dq)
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


def g3_pause(p: GripperParams, m, tension: float = 90.0, ramp: float = 2.0, pause: float = 3.0, line: int = 0):
  """Exp. 2's pause (Fig. 17): the fingers clamped at q = 0 (the rig's force sensor holds the tendon), one motor
  drives its spring from rest to `tension` N over `ramp` s and then stops for `pause` s, through `model.step`.
  Returns (t (n,), spring force (n,), line tension at the joint (n,)) of that line, one sample per control period:
  the encoders read the first, the sensor the second, which relaxes while the motor is paused.
  m: `model.put_model(p)`."""
  m = model.apply_params(m, p)
  d0 = model.make_data(p, m)
  theta_end = springs.deflection_for(p, jnp.full(3, tension))[line] / p.r_a
  speed = jnp.zeros(3).at[line].set(theta_end / ramp)
  sub = int(round(p.control_period / p.timestep))
  n = int(round((ramp + pause) / p.control_period))
  clamp = lambda d: d.replace(qpos=d0.qpos, qvel=d0.qvel)

  def cycle(d, k):
    ctrl = jnp.where(k * p.control_period < ramp, speed, 0.0)

    def phys(d, _):
      d, info = model.step(p, m, clamp(d), ctrl)
      return d, (info["F_spring"][line], info["F"][line])
    d, (fs, fl) = jax.lax.scan(phys, d, None, length=sub)
    return d, (fs[-1], fl[-1])
  _, (f_spring, f_line) = jax.lax.scan(cycle, d0, jnp.arange(n))
  return p.control_period * jnp.arange(1, n + 1), f_spring, f_line


@struct.dataclass
class Trace:
  t: jax.Array
  qA: jax.Array
  qB: jax.Array
  obj: jax.Array
  rot: jax.Array  # (n,) rad, the object's rotation (counter-clockwise)
  F: jax.Array
  contact: jax.Array
  k: jax.Array  # (n, 2) Eq. (11) stiffness at the measured state


@struct.dataclass
class Sensing:
  """What the controller reads beyond the exact, one-cycle-old state: sensor bias and noise, a longer delay, and
  for a feed-forward controller the joint angles its model assumes in place of the encoders'.

  Readings r = (x1, x2, x3, q1, q2): the spring deflections (m; the motor encoders and the line's encoder
  pulley) and the joint angles (rad; the mean of the fingers: the differential's carrier and the remote q2 of
  Eq. 13). x is formed by the controller's model from theta and the joint angles used, then biased.
  """

  bias: jax.Array  # (5,) m, m, m, rad, rad: constant offset of each reading
  noise: jax.Array  # (cycles, 5) same units: each cycle's reading error on top of the bias
  delay: jax.Array  # () cycles in [0, 1] beyond the one-cycle delay: the reading used is (1 - delay) x last
  # cycle's + delay x the one before
  joints: jax.Array  # (cycles, 2) rad: the joint angles a feed-forward controller assumes at each cycle's reading
  feedforward: jax.Array  # () bool: the joint angles come from `joints` (its model), not from the encoders


def read(ctrl: GripperParams, sensing: Sensing, d, k):
  """The controller's reading (x (3,) m, q (2,) rad) of state d at cycle k under `sensing` (ctrl: its model)."""
  err = sensing.bias + sensing.noise[k]
  q = 0.5 * (d.qpos[model.QA] + d.qpos[model.QB]) + err[3:]
  q = jnp.where(sensing.feedforward, sensing.joints[k], q)
  x = ctrl.r_a * d.act[:model.N_MOTORS] + kinematics.tendon_jacobian(ctrl) @ q + err[:3]  # thesis Eq. (8)
  return x, q


def closed_loop(p: GripperParams, m, d0, setpoints, anchor=None, f_object=None, unroll: int = 1,
                ctrl: GripperParams | None = None, sensing: Sensing | None = None):
  """Runs the controller (period control_period, one-cycle sensing delay) for len(setpoints) cycles.

  setpoints: a Setpoint pytree with a leading axis (one per cycle). anchor:
  see `model.generalized_forces`. f_object:
  optional (cycles, 2) external force on the object's centre, or (cycles, 3) with a moment (N m). unroll: physics
  steps per iteration of the compiled loop within a cycle (`jax.lax.scan`'s unroll; the same arithmetic, fewer loop
  iterations). p is the plant; ctrl the controller's model (its setpoint map Eq. 20, the springs' inverse Eq. 7,
  its gains; None: p itself). sensing: the readings' errors and delay (`Sensing`; None: exact readings of the
  state one cycle old). Returns (final data, Trace per cycle).
  """
  m = model.apply_params(m, p)
  ctrl = p if ctrl is None else ctrl
  sub = int(round(p.control_period / p.timestep))
  n = setpoints.f_st.shape[0]
  f_object = jnp.zeros((n, 3), d0.qpos.dtype) if f_object is None else f_object

  def measure(d, k):
    if sensing is not None:
      return read(ctrl, sensing, d, k)
    qA, qB = d.qpos[model.QA], d.qpos[model.QB]
    x, _ = model.spring_state(ctrl, d.act[:model.N_MOTORS], qA, qB, jnp.zeros(2), jnp.zeros(2))
    return x, 0.5 * (qA + qB)

  def used(meas, older):
    if sensing is None:
      return meas
    return jax.tree_util.tree_map(lambda a, b: (1.0 - sensing.delay) * a + sensing.delay * b, meas, older)

  def cycle(carry, inp):
    d, meas, older = carry
    sp, fo, k = inp
    x, q = used(meas, older)
    ctrl_v = control.velocity_command(ctrl, x, q, sp)  # uses last cycle's measurement
    new_meas = measure(d, k)

    def phys(d, _):
      d, info = model.step(p, m, d, ctrl_v, anchor, fo)
      return d, info
    d, info = jax.lax.scan(phys, d, None, length=sub, unroll=unroll)
    theta = d.act[:model.N_MOTORS]
    k2 = kinematics.stiffness_closed_form(p, theta, 0.5 * (d.qpos[model.QA] + d.qpos[model.QB]))
    rec = (d.qpos[model.QA], d.qpos[model.QB], d.qpos[model.QOBJ], d.qpos[model.QROT], info["F"][-1],
           jnp.stack([info["contact_A"][-1], info["contact_B"][-1]]), k2)
    return (d, new_meas, meas), rec

  m0 = measure(d0, 0)
  (dN, _, _), (qA, qB, obj, rot, F, con, k) = jax.lax.scan(cycle, (d0, m0, m0), (setpoints, f_object, jnp.arange(n)))
  t = p.control_period * jnp.arange(1, n + 1)
  return dN, Trace(t=t, qA=qA, qB=qB, obj=obj, rot=rot, F=F, contact=con, k=k)


G4_OBJECT = {"object_radius": 0.025, "object_a": 2e5, "object_b": 1000.0}  # 50 mm foam ball, ~1 N/mm, stiffening
G4_START, G4_STOP, G4_END = 15.0, 25.0, 30.0  # s, thesis Exp. 4


def g4_params(p: GripperParams) -> GripperParams:
  """Exp. 4's object: the thesis names only 'a deformable object'; a 50 mm foam ball (~1 N/mm,
  stiffening) lets a 10 N pinch squeeze it by a few millimetres."""
  return p.replace(**{k: jnp.asarray(v) for k, v in G4_OBJECT.items()})


def g4_object_y(p: GripperParams) -> float:
  """Object centre height for a fingertip pinch: level with the quarter circle's 30 deg point of the straight
  fingers (the ball then touches near the face/arc junction once the fingers close on it)."""
  return -(p.L1 + p.L2) - 0.5 * p.width * (1 - jnp.cos(jnp.pi / 6))


def g4_setpoints(p: GripperParams, force: float = 10.0, f_st_end: float = 25.0, end: float = G4_END, centre=None):
  """Pinch at `force` on the distal point; co-contraction ramped 0 -> f_st_end over 15-25 s. centre: (2,) the
  fixtured object's centre, given to the controller (`control.Setpoint.object_centre`); None: dominant points."""
  n = int(round(end / p.control_period))
  t = p.control_period * jnp.arange(n)
  ramp = jnp.clip((t - G4_START) / (G4_STOP - G4_START), 0.0, 1.0) * f_st_end
  c = None if centre is None else jnp.tile(jnp.asarray(centre, t.dtype), (n, 1))
  return control.Setpoint(contact_force=jnp.tile(jnp.array([0.0, force]), (n, 1)), f_st=ramp,
                          q2=jnp.full(n, jnp.nan), object_centre=c)


def g4_start(p: GripperParams, m, object_y):
  d0 = model.make_data(p, m, jnp.array([-0.15, 0.0]), None, jnp.array([0.0, object_y]),
                       kinematics.theta_for_cocontraction(p, 2.0))
  return d0


G4_FACTOR = 3.0  # thesis Exp. 4: the prototype's joint-2 stiffness tripled


def spring_rate_at(p: GripperParams, F):
  """dF/dx (3,) N/m of Eq. (7) at forces F (3,): sqrt(b^2 + 4 a (F - c)) per spring (spring 3 with 2a, 2b, 2c)."""
  a, b, c = (springs.SPRING_SCALE * v for v in (p.spring_a, p.spring_b, p.spring_c))
  return jnp.sqrt(b**2 + 4 * a * jnp.maximum(F - c, 0.0))


def g4_cocontraction(p: GripperParams, F_start, factor: float = G4_FACTOR):
  """Co-contraction f_st (N) that multiplies Eq. (11)'s k2 = r2^2 (k_s1 + k_s2) by `factor`, from the spring forces
  F_start (3,) at the grasp equilibrium: the operator ramps Eq. (20)'s F_st to the stiffness wanted (the thesis
  watches Eq. 11 during Exp. 4). Bisection on the monotone k2(f_st).

  F_start should be the controller's setpoint F_a* (what it holds, and adds f_st (1, 1, 2) to), not the measured
  forces: those carry the q2 loop's offset (+-e on springs 1, 2, which cancels in Eq. 11's sum of deflections but
  not in the rates of forces) and a spring on its floor c sits in the smoothed slack onset (F < c), where
  sqrt(b^2 + 4 a (F - c)) is not Eq. (11)'s slope."""
  target = factor * jnp.sum(spring_rate_at(p, F_start)[:2])

  def body(_, lohi):
    lo, hi = lohi
    mid = 0.5 * (lo + hi)
    up = jnp.sum(spring_rate_at(p, F_start + mid * control.COCONTRACTION)[:2]) < target
    return jnp.where(up, mid, lo), jnp.where(up, hi, mid)
  lo, hi = jax.lax.fori_loop(0, 60, body, (jnp.zeros(()), jnp.asarray(1e3)))
  return 0.5 * (lo + hi)


def g4_run(p: GripperParams, m, d0, object_y, force: float = 10.0, factor: float = G4_FACTOR):
  """Exp. 4 in two parts: the pinch settles at `force` until G4_START (the controller told the fixture's centre,
  so Eq. 20's J_c is taken where the object touches); f_st is then set by `g4_cocontraction` from the
  controller's force setpoint reached and ramped 0 -> f_st over G4_START..G4_STOP. Returns (the Trace over
  0..G4_END, f_st)."""
  n1 = int(round(G4_START / p.control_period))
  anchor = jnp.array([0.0, object_y])
  sp = g4_setpoints(p, force, 0.0, centre=anchor)
  head = jax.tree_util.tree_map(lambda x: x[:n1], sp)
  d1, tr1 = closed_loop(p, m, d0, head, anchor=anchor)
  q_meas = 0.5 * (tr1.qA[-1] + tr1.qB[-1])
  F_set = control.actuator_setpoint(p, q_meas, jax.tree_util.tree_map(lambda x: x[-1], head))  # what it holds
  f_st = g4_cocontraction(p, F_set, factor)
  tail = g4_setpoints(p, force, f_st, centre=anchor)
  tail = jax.tree_util.tree_map(lambda x: x[n1:], tail)
  _, tr2 = closed_loop(p, m, d1, tail, anchor=anchor)
  tr2 = tr2.replace(t=tr2.t + p.control_period * n1)
  return jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), tr1, tr2), f_st


def g4_metrics(tr: Trace):
  """Contact force at t = 15 s, its largest change while stiffening, q2 deviation, stiffness factor."""
  i0 = jnp.argmin(jnp.abs(tr.t - G4_START))
  f = jnp.mean(tr.contact, axis=1)
  after = tr.t >= G4_START
  df = jnp.max(jnp.where(after, jnp.abs(f - f[i0]), 0.0))
  q2 = 0.5 * (tr.qA[:, 1] + tr.qB[:, 1])
  dq = jnp.max(jnp.where(after, jnp.abs(q2 - q2[i0]), 0.0))
  return {"force_at_15s": f[i0], "force_change": df, "force_change_rel": df / f[i0], "q2_deviation": dq,
          "k2_factor": tr.k[-1, 1] / tr.k[i0, 1], "k2_start": tr.k[i0, 1], "k2_end": tr.k[-1, 1],
          "force_final": f[-1]}


# Thesis Exp. 5: 50 mm ECOFLEX 20 cylinder of about 120 N/m. Squeezed between two fingers, its two contact
# springs act in series, so each is 2 x 120 = 240 N/m for the cylinder to give 120 N/m.
G5_OBJECT = {"object_radius": 0.025, "object_a": 0.0, "object_b": 240.0}
G5_MASSES = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8)  # kg
G5_HOLD_S = 5.0  # s held after release (the test: at least 5 s, under 10 mm)


def g5_setpoints(p: GripperParams, n: int, force: float = 2.0, q2: float = jnp.nan):
  """Fingertip pinch at `force` on the distal point (q2 nan: parallel distal phalanges)."""
  return control.Setpoint(contact_force=jnp.tile(jnp.array([0.0, force]), (n, 1)), f_st=jnp.zeros(n),
                          q2=jnp.full(n, q2))


@struct.dataclass
class GraspCase:
  """One grasp of thesis Fig. 21: the object, where the set-up places it, and the operator's setpoints."""

  diameter: jax.Array  # m
  mass: jax.Array  # kg
  object_a: jax.Array  # N/m^2, contact spring F = a d^2 + b d (thesis §6)
  object_b: jax.Array  # N/m
  offset: jax.Array  # m, centre's x from the centre line (+: towards finger B)
  height: jax.Array  # m, centre's y (the fingers point down: negative)
  proximal_force: jax.Array  # N, Eq. (20)'s desired force on the mid-proximal point (0: a pinch)
  distal_force: jax.Array  # N, on the distal point
  q2: jax.Array  # rad, joint-2 setpoint of the outer loop; nan: parallel distal phalanges (q2 = -q1)
  q1_start: jax.Array  # rad, both fingers' joint 1 at the start (q2 = 0)


FIG21_MASS = 0.2  # kg: the thesis's products weigh 100-200 g (§I)
CONTACT_ON = 0.05  # N: a finger carrying less has let go (the sweep's CONTACT_MIN)


def fig21_cases(p: GripperParams) -> dict:
  """The two grasps of Fig. 21 the model runs, 200 g each.

  off_centre: a 30 mm object of G5's ECOFLEX stiffness (240 N/m per contact) placed 10 mm towards finger B at
  the fingertip-pinch height, pinched (the sweep places objects at most 5 mm off): the differential's common
  mode must let finger B stop first and A close further. envelope: a larger, 55 mm object of Exp. 4's foam
  stiffness (Fig. 21's objects are mostly 3D-printed, firm) centred 1.1 L1 below the palm, just below joint 2;
  the operator asks for the pinch force on both phalanges and joint 2 closed inwards to 0.6 rad (thesis §IV:
  non-zero desired force on all phalanges gives an envelope grasp). The proximal phalanges rest splayed on
  their opening stops and the middle ones wrap below the centre. A smaller object lets the middle phalanges
  close past each other beneath it (`tip_gap` < 0): with a 40 mm base and 47.5 mm phalanges the fingertips meet
  at q1 + q2 ~ 0.5 rad, so only an object wider than the base is wrapped by both phalanges.
  """
  pinch = control.pinch_force(p, FIG21_MASS)
  f = lambda *v: GraspCase(*(jnp.asarray(x, jnp.result_type(float)) for x in v))
  soft, firm = (G5_OBJECT["object_a"], G5_OBJECT["object_b"]), (G4_OBJECT["object_a"], G4_OBJECT["object_b"])
  opened = jnp.asarray(p.q_min)[0]  # fully opened round the object
  return {"off_centre": f(0.03, FIG21_MASS, *soft, 0.01, g4_object_y(p), 0.0, pinch, jnp.nan, opened),
          "envelope": f(ENVELOPE_DIAMETER, FIG21_MASS, *firm, 0.0, -ENVELOPE_HEIGHT * p.L1, pinch, pinch, ENVELOPE_Q2,
                        opened)}


def fig21_envelope_first(p: GripperParams) -> GraspCase:
  """The envelope case as first set (before b567e14), which the case of `fig21_cases` replaced after it failed:
  G5's 50 mm ECOFLEX cylinder (thesis Exp. 5's object) centred 0.8 L1 below the palm, between the proximal
  phalanges, the pinch force asked on both phalanges, joint 2 closed to 1 rad, the fingers from their opening stop.
  The hold-out run of that choice (`sysid.crossval`)."""
  pinch = control.pinch_force(p, FIG21_MASS)
  f = lambda *v: GraspCase(*(jnp.asarray(x, jnp.result_type(float)) for x in v))
  return f(0.05, FIG21_MASS, G5_OBJECT["object_a"], G5_OBJECT["object_b"], 0.0, -0.8 * p.L1, pinch, pinch, 1.0,
           jnp.asarray(p.q_min)[0])


ENVELOPE_DIAMETER = 0.055  # m
ENVELOPE_HEIGHT = 1.1  # x L1: the envelope object's centre, just below joint 2
ENVELOPE_Q2 = 0.6  # rad, joint 2 closed round the object


def tip_gap(p: GripperParams, d):
  """Gap (m) across the centre line between the fingertips: finger B's innermost tip point less finger A's (each
  its distal quarter circle's centre -+ its radius W). Negative: the fingers have passed through each other, which
  the model does not stop (it has no finger-finger contact), so a grasp that needs it is not a grasp."""
  tips = []
  for q, side in ((d.qpos[model.QA], -1), (d.qpos[model.QB], 1)):
    joints, (_, _), (d2, n2) = contact.frames(p, q, side)
    tips.append(joints[1] + p.L2 * d2 - 0.5 * p.width * n2)
  return (tips[1][0] - p.width) - (tips[0][0] + p.width)


def grasp_release(p: GripperParams, m, case: GraspCase, grasp_time: float = 3.0, hold_time: float = G5_HOLD_S):
  """A grasp and its release (G5, Fig. 21): the fingers start opened (q1 = case.q1_start) round the object, which
  the set-up holds at its place for grasp_time while the controller closes; then the set-up lets go for
  hold_time.

  Returns a dict: joint angles (2,) of both fingers at release and at the end, the object's rotation and
  displacement from its place at release, its drop, the normal forces (4,) (A proximal, A tip, B proximal,
  B tip) at release and at the end, the `tip_gap` (2,) at both, `held` (dropped under 10 mm, both fingers in
  contact, the fingertips clear of each other, finite), and the traces of both phases.
  """
  p = p.replace(object_mass=case.mass, object_radius=0.5 * case.diameter, object_a=case.object_a,
                object_b=case.object_b)
  c0 = jnp.stack([case.offset, case.height])
  q0 = jnp.stack([case.q1_start, 0.0 * case.q1_start])
  d0 = model.make_data(p, m, q0, None, c0, kinematics.theta_for_cocontraction(p, 2.0))
  n1 = int(round(grasp_time / p.control_period))
  n2 = int(round(hold_time / p.control_period))
  sp = lambda n: control.Setpoint(contact_force=jnp.tile(jnp.stack([case.proximal_force, case.distal_force]), (n, 1)),
                                  f_st=jnp.zeros(n), q2=jnp.full(n, case.q2))
  d1, tr1 = closed_loop(p, m, d0, sp(n1), anchor=c0)
  d2, tr2 = closed_loop(p, m, d1, sp(n2))
  nrm = lambda d: normals(p, model.generalized_forces(p, d)[1]["squeeze"])
  drop = tr1.obj[-1, 1] - tr2.obj[-1, 1]
  contact_f = jnp.min(tr2.contact[-1])
  gap = jnp.stack([tip_gap(p, d1), tip_gap(p, d2)])
  held = (drop < 0.01) & (contact_f > CONTACT_ON) & jnp.all(jnp.isfinite(tr2.obj)) & (gap[1] > 0)
  return {"tip_gap": gap, "qA_grasp": d1.qpos[model.QA], "qB_grasp": d1.qpos[model.QB], "qA_end": d2.qpos[model.QA],
          "qB_end": d2.qpos[model.QB], "rotation": d2.qpos[model.QROT] - d1.qpos[model.QROT],
          "displacement": d2.qpos[model.QOBJ] - d1.qpos[model.QOBJ], "drop": drop,
          "normals_grasp": nrm(d1), "normals_end": nrm(d2), "held": held, "traces": (tr1, tr2)}


G5_Q1_START = -0.15  # rad: G5's fingers start opened 0.15 rad round the object


def g5_case(p: GripperParams, mass, force=None, object_y=None, q2=jnp.nan, safety: float = control.GRASP_SAFETY,
            diameter=None) -> "GraspCase":
  """G5's fingertip pinch of the ECOFLEX cylinder as a `GraspCase`: centred at the fingertip-pinch height
  (`g4_object_y`) unless object_y, 50 mm unless diameter, the distal setpoint `control.pinch_force` for the mass
  unless force, q2 nan (parallel distal phalanges)."""
  dtype = jnp.result_type(float)
  diameter = 2 * G5_OBJECT["object_radius"] if diameter is None else diameter
  force = control.pinch_force(p, mass, safety) if force is None else force
  y0 = g4_object_y(p) if object_y is None else object_y
  f = lambda x: jnp.asarray(x, dtype)
  return GraspCase(diameter=f(diameter), mass=f(mass), object_a=f(G5_OBJECT["object_a"]),
                   object_b=f(G5_OBJECT["object_b"]), offset=f(0.0), height=f(y0), proximal_force=f(0.0),
                   distal_force=f(force), q2=f(q2), q1_start=f(G5_Q1_START))


def g5_verdict(out: dict):
  """G5's reading of a `grasp_release` result: (held, drop in m, final mean contact force in N, time to loss in s
  after release (inf if kept)). Held: it drops less than 10 mm in the hold and stays in contact."""
  tr1, tr2 = out["traces"]
  sag = out["drop"]
  contact_f = jnp.mean(tr2.contact[-1])
  held = (sag < 0.01) & (contact_f > CONTACT_ON) & jnp.all(jnp.isfinite(tr2.obj))
  lost = (tr1.obj[-1, 1] - tr2.obj[:, 1] > 0.01) | (jnp.mean(tr2.contact, axis=1) < CONTACT_ON)
  lost_after = jnp.where(jnp.any(lost), tr2.t[jnp.argmax(lost)], jnp.inf)
  return held, sag, contact_f, lost_after


def g5_hold(p: GripperParams, m, case, grasp_time: float = 3.0, hold_time: float = G5_HOLD_S):
  """Fingertip grasp of the object of `case` (`g5_case`: its mass, the operator's force setpoint, placement and
  size), held by the set-up for grasp_time, then let go: does it stay?

  Contact friction (`contact_mu`) carries the weight; with the thesis's
  frictionless model only geometry could. Held: it drops less than 10 mm in hold_time and
  stays in contact.
  Returns (held, drop in m, final contact force in N, time to loss in s (inf if kept), traces).
  """
  out = grasp_release(p, m, case, grasp_time, hold_time)
  return (*g5_verdict(out), out["traces"])


def normals(p: GripperParams, squeeze):
  """Elastic normal forces (..., 4) N of the contacts from their squeezes (thesis §6)."""
  return p.object_a * squeeze**2 + p.object_b * squeeze


def hold_phase(p: GripperParams, m, d0, f_object, steps: int):
  """Physics steps with the motors stopped and an external load f_object(t) ((2,) force at the centre or (3,)
  with a moment) on the free object.

  Returns the object's trace (steps, 3): centre and rotation, and the contacts' normal forces (steps, 4)."""
  m = model.apply_params(m, p)

  def body(d, i):
    d, info = model.step(p, m, d, jnp.zeros(3), None, f_object(i * p.timestep))
    return d, (d.qpos[model.QOBJ.start:model.QROT + 1], normals(p, info["squeeze"]))
  _, (obj, nrm) = jax.lax.scan(body, d0, jnp.arange(steps))
  return obj, nrm


STATIC_RAMP_S = 0.2  # s over which the static-hold load is applied
TWIST_START, TWIST_S = 0.5, 0.02  # s after the ramp, s: the static hold's moment pulse


def friction_moment(p: GripperParams, d):
  """The largest friction moment (N m) the contacts can put on the object about its centre: mu N |r| summed."""
  c = d.qpos[model.QOBJ]
  nrm = normals(p, model.generalized_forces(p, d)[1]["squeeze"])
  arms = []
  for q, side in ((d.qpos[model.QA], -1), (d.qpos[model.QB], 1)):
    pts = contact.finger_points(p, q, side, c)(q)
    arms.append(jnp.linalg.norm(pts - c, axis=1))
  return p.contact_mu * jnp.sum(nrm * jnp.concatenate(arms))


def static_hold(p: GripperParams, m, load_factor, grasp_force: float = 2.0, hold_time: float = 5.0,
                grasp_time: float = 1.5, twist=0.0):
  """Both sides of the friction law on a free object (no fixture).

  The fingers pinch the object on their straight middle faces (parallel, so
  the normals are horizontal and only friction carries vertical load), the
  set-up lets go and the motors stop. A vertical load (weight plus an external
  force) ramped to load_factor x the slip load mu (sum of normal forces at
  release) over STATIC_RAMP_S is then held for hold_time. twist: an
  off-centre push's moment about the centre, as a factor on `friction_moment`
  at release (counter-clockwise positive), for TWIST_S from TWIST_START after
  the ramp (the push's force itself is left out).
  Returns (drift of the object after the ramp (m), its largest displacement (m), slip load (N), trace: the
  object's centre and rotation (steps, 3) and the normal forces).
  """
  y0 = -(p.L1 + 0.5 * p.L2)
  d0 = model.make_data(p, m, jnp.array([-0.15, 0.0]), None, jnp.array([0.0, y0]),
                       kinematics.theta_for_cocontraction(p, 2.0))
  n1 = int(round(grasp_time / p.control_period))
  d1, tr = closed_loop(p, m, d0, g5_setpoints(p, n1, grasp_force), anchor=jnp.array([0.0, y0]))
  _, info = model.generalized_forces(p, d1)
  slip_load = p.contact_mu * jnp.sum(normals(p, info["squeeze"]))
  weight = -p.object_mass * p.gravity[1]
  extra = load_factor * slip_load - weight  # downward external force on top of the weight
  moment = twist * friction_moment(p, d1)

  def f_object(t):
    on = (t >= STATIC_RAMP_S + TWIST_START) & (t < STATIC_RAMP_S + TWIST_START + TWIST_S)
    return jnp.stack([0.0 * t, -jnp.clip(t / STATIC_RAMP_S, 0.0, 1.0) * extra, jnp.where(on, moment, 0.0)])
  steps = int(round((STATIC_RAMP_S + hold_time) / p.timestep))
  obj, nrm = hold_phase(p, m, d1, f_object, steps)
  i0 = int(round(STATIC_RAMP_S / p.timestep))
  disp = jnp.linalg.norm(obj[:, :2] - d1.qpos[model.QOBJ], axis=1)
  drift = jnp.linalg.norm(obj[-1, :2] - obj[i0, :2])
  return drift, jnp.max(disp), slip_load, (obj, nrm)


G2_FORCES = (10.0, 35.0, 60.0, 85.0, 110.0)  # N, thesis Exp. 3: F_st from 10 to 110 N in steps of 25 N
G2_SPAN = 0.1  # rad, joint-2 deflection amplitude of the elastic part
G2_PERIOD = 4.0  # s, one slow torque cycle (quasi-static: the phalanges' dynamics are ~100x faster)
G2_Q2 = 0.5  # rad, the loop's centre: mid-range of joint 2, clear of its stops
RIG_K, RIG_C = 20.0, 0.01  # N m/rad, N m s/rad: the bracket that fixes joint 1 (Exp. 3, Fig. 16d)


def g2_loop(p: GripperParams, m, force, cycles: float = 1.25):
  """Thesis Exp. 3: joint 1 fixed, the actuators holding a co-contraction `force`, a slow sinusoidal torque on
  joint 2 of both fingers; the torque-deflection loop of joint 2 with bushing and routing friction.

  The actuators are set for the co-contraction at q2 = G2_Q2; the torque amplitude is Eq. (11)'s k2 x G2_SPAN
  plus the bushing's stick torque. The object is held far from the fingers. Returns (t, q2 of finger A, applied torque), sampled every controller period.
  """
  q0 = jnp.stack([0.0 * force, G2_Q2 + 0.0 * force])
  theta = kinematics.theta_for_cocontraction(p, force, q0)
  F = jnp.stack([force, force, 2.0 * force])
  k2 = p.r2**2 * jnp.sum(spring_rate_at(p, F)[:2])
  amp = k2 * G2_SPAN + model.bushing_capacity(p, F)[1]
  far = jnp.array([1.0, -(p.L1 + p.L2)])
  m = model.apply_params(m, p)
  d0 = model.make_data(p, m, q0, None, far, theta)
  sub = int(round(p.control_period / p.timestep))
  n = int(round(cycles * G2_PERIOD / p.control_period))

  def phys(d, t):
    tau = amp * jnp.sin(2 * jnp.pi * t / G2_PERIOD)
    q1, v1 = d.qpos[jnp.array([0, 2])], d.qvel[jnp.array([0, 2])]
    rig = -RIG_K * q1 - RIG_C * v1
    extra = jnp.stack([rig[0], tau, rig[1], tau, 0.0 * tau, 0.0 * tau, 0.0 * tau])
    d, _ = model.step(p, m, d, jnp.zeros(3), far, None, extra)
    return d, None

  def cycle(d, i):
    t0 = i * p.control_period
    d, _ = jax.lax.scan(phys, d, t0 + p.timestep * jnp.arange(sub))
    return d, (d.qpos[1], amp * jnp.sin(2 * jnp.pi * (t0 + p.control_period) / G2_PERIOD))
  _, (q2, tau) = jax.lax.scan(cycle, d0, jnp.arange(n))
  return p.control_period * jnp.arange(1, n + 1), q2, tau


def g2_metrics(t, q2, tau):
  """Least-squares slope of the applied torque over q2 in the last full cycle (the joint-2 stiffness, N m/rad), and
  the loop's hysteresis as an equivalent Coulomb torque: loop area / (2 x its q2 span) (N m)."""
  last = t > t[-1] - G2_PERIOD
  w = last.astype(t.dtype)
  qm, tm = jnp.sum(w * q2) / jnp.sum(w), jnp.sum(w * tau) / jnp.sum(w)
  k = jnp.sum(w * (q2 - qm) * (tau - tm)) / jnp.sum(w * (q2 - qm) ** 2)
  area = jnp.abs(jnp.sum(w[1:] * 0.5 * (tau[1:] + tau[:-1]) * jnp.diff(q2)))
  span = jnp.max(jnp.where(last, q2, -jnp.inf)) - jnp.min(jnp.where(last, q2, jnp.inf))
  return {"k2": k, "hysteresis_torque": area / (2 * span), "area": area}


def g6(p: GripperParams, period: float, tension: float = 40.0, duration: float = 10.0):
  """Remote sensing of q2 (thesis Eq. 13, Exp. 1): finger A moves joint 2 over its range, B is still.

  The estimator uses the carrier displacement l1 one controller cycle old
  (the thesis's one-cycle encoder delay), the encoders' quantisation, and the
  parallel-outlet assumption of Eq. (12), while the true carrier moves by the
  branches' mean over cos(outlet_angle). The thesis's other sources (§VIII-A,
  C), each a parameter:
  - line stretch and plate bending: the line's tension at the differential
    changes with the direction the line runs through the wrist's routing
    (`friction.along_route` hauling or paying out, switched by the line's
    bristle over `route_slip`); the change stretches the line (`tendon_k`) and
    bends the plates (`plate_k`); the static part is calibrated out at rest;
  - differential friction: the floating pulley's bushing (`diff_mu`, journal
    `bushing_rj`, pulley `r4`) makes its two branches' tensions differ by
    2 T mu r_j / r4 while it turns, stretching them unequally;
  - knot slip: the clinch knot tightens by `knot_slip` after the calibration.
  Returns the error trace (rad).
  """
  dt = p.control_period
  t = dt * jnp.arange(int(round(duration / dt)))
  q2 = 0.75 + 0.7 * jnp.sin(2 * jnp.pi * t / period)  # full range of joint 2
  q1 = jnp.full_like(t, 0.2)
  qA = jnp.stack([q1, q2], axis=1)
  qB = jnp.tile(jnp.array([0.2, 0.75]), (t.shape[0], 1))
  l1_par, q4 = jax.vmap(lambda a, b: kinematics.differential(p, a, b))(qA, qB)
  branch = p.r1 * qA[:, 0] + p.r2 * qA[:, 1]  # finger A's branch: closing draws line away from the spring

  def run(z, d):
    z = friction.bristle(z, d, 1.0, 1.0 / p.route_slip, p.stick_width)
    return z, z / p.route_slip
  _, paying = jax.lax.scan(run, jnp.zeros(()), jnp.diff(branch, prepend=branch[:1]))  # +1: paying out
  at_diff = len(p.wrist_wrap)  # the wrist pulleys, then the differential's carrier pulley
  t_haul = friction.along_route(p, tension, 0.2, 1.0)[at_diff]
  t_pay = friction.along_route(p, tension, 0.2, -1.0)[at_diff]
  t_line = 0.5 * (t_haul + t_pay) + 0.5 * paying * (t_pay - t_haul)
  compliance = 1.0 / p.tendon_k + 1.0 / p.plate_k
  stretch = (t_line - 0.5 * (t_haul + t_pay)) * compliance  # the part at rest is calibrated out
  dq4 = jnp.diff(q4, prepend=q4[:1])
  turning = jnp.tanh(dq4 / (p.route_slip / p.r4))
  diff_split = 2.0 * t_line * p.diff_mu * p.bushing_rj / p.r4 * turning  # N, branch tension difference
  branch_err = 0.5 * diff_split * 2.0 / p.tendon_k  # each branch is half the line: twice as stiff; half the split each
  l1 = l1_par / jnp.cos(p.outlet_angle) + stretch + branch_err + p.knot_slip  # true carrier
  quant = lambda v, s: jnp.round(v / s) * s
  res = p.encoder_resolution
  l1_meas = jnp.concatenate([l1[:1], l1[:-1]])  # one cycle old
  l1_meas = quant(l1_meas / p.r_a, res) * p.r_a
  est = kinematics.remote_q2(p, quant(q1, res), l1_meas - (l1_par[0] / jnp.cos(p.outlet_angle) - l1_par[0]), quant(q4, res))
  return t, est - q2
