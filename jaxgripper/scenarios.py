"""Robustness sweep of the closed-loop fingertip pinch: random scenarios and per-scenario metrics.

One scenario runs `protocols.closed_loop` in two phases. Grasp (the first
`grasp_time(horizon)` seconds, 1.5 s by default): the fingers start fully
opened (q1 at its opening stop) around the object, which the set-up holds
(`anchor`, as in Exp. 4-5) at the fingertip-pinch height of `g4_object_y`,
shifted across the palm by the scenario's offset; the controller closes to the
contact-force setpoint. Hold (the rest): the set-up lets go (G5's release test;
`release=False` keeps the fixture, Exp. 4), the co-contraction setpoint ramps
linearly from 0 at release to `f_st_end` at the end, and an external force
pulse acts on the object.

How each swept quantity reaches the simulation (the MJX model is built once,
from the base set, by `model.put_model(p_base)`):
  diameter, stiffness: `object_radius`, `object_a`, `object_b` are array
    leaves read by the contact force laws (`contact.spring_forces`,
    `palm_force`); `p.replace` with traced values. The MJCF's cylinder size
    also uses the radius, but MuJoCo contacts are off, so it enters nothing.
  mass: `body_mass`, and with the radius the object's inertia
    (`model.object_inertia` into `body_inertia`), through
    `model.apply_params` (`closed_loop` calls it), and the fixture's weight
    compensation.
  placement: the object's qpos only. The force laws take qpos[4:6] as the
    centre in the gripper plane; the MJCF body offset is read by no force
    (checked: bit-identical runs for two offsets), so no model is rebuilt.
  pulse: `closed_loop`'s f_object, one value per controller cycle; a cycle
    the pulse partly overlaps gets the overlapping fraction, so the impulse is
    exact and continuous in start and duration.
  setpoints: `control.Setpoint` arrays.
Static (pytree_node=False; they, and the horizon, fix the scan lengths and
must not be traced): `timestep`, `control_period`.

Float32 (x64 off) agrees with float64 on the flags and, before any event, on
the forces to about 1e-4 N; where a finger snaps off the object or the object
drops, what follows differs (docs/results.md has the comparison). Use float64
for numbers.
"""

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxgripper import contact, control, kinematics, model, params, protocols
from jaxgripper.params import GripperParams
from tendonsim.errors import InputError
from tendonsim.sweep import flag_bad

HORIZON_S = 3.5  # s, default run: 1.5 s grasp, 2 s hold with the ramp and the pulse
GRASP_S = 1.5  # s, the anchored grasp settles within ~1.2 s at 2-10 N
START_COCONTRACTION = 2.0  # N, the actuators' start as in g4_start
OFFSET_MAX = 0.005  # m, largest off-centre placement
CLEARANCE_MARGIN = 5e-4  # m, the object starts at least this far from either finger (where it fits at all)
CONTACT_MIN = 0.05  # N, below this a finger has let go of the object (as in g5_hold)
DISPLACEMENT_MAX = 0.01  # m, object slid this far down from its position at release: lost (as in g5_hold)
STATE_BOUND = 1e4  # rad, m, N: any |trace value| beyond it is a blown-up integration

CAUSES = {0: "held", 1: "slip", 2: "ejection", 3: "let go", 4: "divergence"}
"""`cause` column: why a grasp was lost, read at the first lost cycle. slip: the object slid more than
DISPLACEMENT_MAX down the fingers from its position at release (friction gave way); ejection: a finger's contact
fell below CONTACT_MIN with the object more than DISPLACEMENT_MAX away (pushed out); let go: a finger's contact
fell below CONTACT_MIN with the object still near; divergence: a non-finite or blown-up trace. A sideways or
upward sway with both fingers in contact is the differential's adaptation (thesis §VIII-D), not a loss; its
size is `max_displacement`."""

RANGES = {  # uniform draws (lo, hi); offset and pulse_start are drawn as fractions, see `scenarios`
    "diameter": (0.025, 0.065),  # m, thesis §III-F: 25-65 mm objects
    "stiffness": (0.5, 2.0),  # factor on the base set's object_a and object_b
    "mass": (0.1, 0.4),  # kg, thesis Exp. 5: 100-400 g
    "offset": (-1.0, 1.0),  # fraction of min(OFFSET_MAX, what fits between the opened fingers)
    "pulse_start": (0.0, 0.6),  # fraction of the hold phase, from release
    "pulse_duration": (0.02, 0.2),  # s
    "pulse_force": (0.0, 5.0),  # N, up to ~1.3x the weight of the heaviest object
    "pulse_angle": (-np.pi, np.pi),  # rad, 0: +x (towards finger B), pi/2: +y (towards the palm)
    "force": (2.0, 10.0),  # N, distal contact-force setpoint drawn; raised to the rule for the mass (`pinch_setpoint`)
    "f_st_end": (0.0, 25.0),  # N, co-contraction at the end of the ramp (G4 ramps to 25 N)
}
RANGE_UNITS = {"diameter": "m", "stiffness": "1 (factor on object_a, object_b)", "mass": "kg",
               "offset": "1 (fraction of the reachable offset)", "pulse_start": "1 (fraction of the hold phase)",
               "pulse_duration": "s", "pulse_force": "N", "pulse_angle": "rad", "force": "N", "f_st_end": "N"}
UNITS = {"diameter": "m", "stiffness": "1", "mass": "kg", "offset": "m", "pulse_start": "s", "pulse_duration": "s",
         "pulse_force": "N", "pulse_angle": "rad", "force": "N", "f_st_end": "N",
         "max_contact_force": "N", "grasp_force": "N", "final_force_error": "N", "grasp_lost": "1", "setpoint": "N",
         "time_to_loss": "s", "max_displacement": "m", "q2_deviation": "rad", "diverged": "1", "cause": "code"}


@struct.dataclass
class Scenario:
  """One grasp scenario (a batch: every field with a leading axis N)."""

  diameter: jax.Array  # m, object diameter
  stiffness: jax.Array  # 1, factor on the base object_a, object_b
  mass: jax.Array  # kg, object mass
  offset: jax.Array  # m, object centre's x at placement (+: towards finger B)
  pulse_start: jax.Array  # s, from the start of the run
  pulse_duration: jax.Array  # s
  pulse_force: jax.Array  # N, magnitude of the external force on the object
  pulse_angle: jax.Array  # rad, its direction in the gripper plane (0: +x, pi/2: +y)
  force: jax.Array  # N, contact-force setpoint on the distal point
  f_st_end: jax.Array  # N, co-contraction setpoint at the end of the ramp


IN_AXES = Scenario(**{k: 0 for k in RANGES})  # every field is batched


def base_params(p: GripperParams) -> GripperParams:
  """The sweep's base set: p with Exp. 4's foam ball (G4_OBJECT), whose a, b the stiffness factor scales."""
  return protocols.g4_params(p)


def grasp_time(horizon_s: float) -> float:
  return min(GRASP_S, 0.5 * horizon_s)


def cycles(p: GripperParams, horizon_s: float) -> tuple[int, int]:
  """(controller cycles in the run, cycles of the grasp phase); both static."""
  n = int(round(horizon_s / p.control_period))
  n1 = int(round(grasp_time(horizon_s) / p.control_period))
  if n1 < 1 or n - n1 < 1:
    raise InputError(f"sweep horizon: {horizon_s!r} s is too short for a grasp and a hold phase "
                     f"of at least one {1e3 * p.control_period:.1f} ms controller cycle each")
  return n, n1


def start_pose(p: GripperParams) -> jax.Array:
  """Finger joint angles at the start (both fingers alike): q1 at its opening stop, q2 = 0."""
  return jnp.stack([jnp.asarray(p.q_min)[0], 0.0 * jnp.asarray(p.q_min)[0]])


def centre_clearance(p: GripperParams) -> float:
  """Distance (m) from the centred object's centre to the nearest finger surface at the start pose,
  rounded down to 10 um (so that float32 and float64 give the same number).

  Distance to a set is 1-Lipschitz in the point, so an object of radius R
  shifted by |x| <= clearance - R stays clear of both (mirror-image) fingers.
  """
  c = jnp.stack([0.0, jnp.asarray(protocols.g4_object_y(p))])
  q = start_pose(p)
  pts = contact.contact_points(p, q, 1, contact.nearest_params(p, q, 1, c))
  return 1e-5 * np.floor(float(jnp.min(jnp.linalg.norm(pts - c, axis=1))) / 1e-5)


def scenarios(key: jax.Array, n: int, base: GripperParams, horizon_s: float = HORIZON_S) -> Scenario:
  """n scenarios drawn uniformly within RANGES; the same key gives the same numbers.

  offset: the drawn fraction of min(OFFSET_MAX, centre_clearance - margin -
  radius), so that every object starts clear of both fingers where it fits at
  all (with the design set the 65 mm objects have +-0.6 mm of room, the 25 mm
  ones the full +-5 mm). pulse_start: release + the drawn fraction of the hold phase,
  which is why the horizon is an argument.

  The draws are made in float32 and then cast to the default float type, so a
  float32 and a float64 run see the same scenario values.
  """
  params.validate(base)
  if RANGES["diameter"][1] >= params.max_opening(base):
    raise InputError(f"sweep: the {1e3 * RANGES['diameter'][1]:.0f} mm objects do not fit the "
                     f"{1e3 * params.max_opening(base):.0f} mm opening of this parameter set")
  u = np.asarray(jax.random.uniform(key, (len(RANGES), n), dtype=jnp.float32))
  f = np.float32
  v = {k: f(lo) + f(hi - lo) * u[i] for i, (k, (lo, hi)) in enumerate(RANGES.items())}
  room = np.clip(f(centre_clearance(base) - CLEARANCE_MARGIN) - f(0.5) * v["diameter"], f(0), f(OFFSET_MAX))
  v["offset"] = v["offset"] * room
  grasp = f(grasp_time(horizon_s))
  v["pulse_start"] = grasp + v["pulse_start"] * (f(horizon_s) - grasp)
  dtype = jnp.asarray(0.0).dtype
  return Scenario(**{k: jnp.asarray(x, dtype=dtype) for k, x in v.items()})


def scenario_params(p_base: GripperParams, s: Scenario) -> GripperParams:
  """The base set with one scenario's object (traced leaves only)."""
  return p_base.replace(object_radius=0.5 * s.diameter, object_mass=s.mass,
                        object_a=s.stiffness * p_base.object_a, object_b=s.stiffness * p_base.object_b)


def pinch_setpoint(p: GripperParams, s: Scenario):
  """The distal contact-force setpoint (N): the drawn s.force, raised to the operator's rule for the object's mass
  (`control.pinch_force`: 1.5 x the friction that carries the weight) where it lies below it."""
  return jnp.maximum(s.force, control.pinch_force(p, s.mass))


def setpoints(p: GripperParams, s: Scenario, horizon_s: float) -> control.Setpoint:
  """Fingertip pinch at `pinch_setpoint` (parallel distal phalanges); co-contraction 0 until release, then a ramp."""
  n, n1 = cycles(p, horizon_s)
  t = p.control_period * jnp.arange(n)  # start of each cycle
  t1 = p.control_period * n1
  ramp = jnp.clip((t - t1) / (p.control_period * n - t1), 0.0, 1.0) * s.f_st_end
  f = pinch_setpoint(p, s)
  force = jnp.stack([0.0 * f, f])
  return control.Setpoint(contact_force=jnp.tile(force, (n, 1)), f_st=ramp, q2=jnp.full(n, jnp.nan))


def pulse(p: GripperParams, s: Scenario, horizon_s: float) -> jax.Array:
  """External force on the object per controller cycle (n, 2) N: the pulse's overlap with each cycle."""
  n, _ = cycles(p, horizon_s)
  T = p.control_period
  t0 = T * jnp.arange(n)
  overlap = jnp.clip(jnp.minimum(t0 + T, s.pulse_start + s.pulse_duration) - jnp.maximum(t0, s.pulse_start), 0.0, T)
  direction = jnp.stack([jnp.cos(s.pulse_angle), jnp.sin(s.pulse_angle)])
  return (overlap / T * s.pulse_force)[:, None] * direction


def simulate(p_base: GripperParams, m, s: Scenario, horizon_s: float = HORIZON_S, release: bool = True,
             unroll: int = 1):
  """One scenario's closed loop: the Trace over both phases (t continuous) and the grasp-phase length n1.
  unroll: `protocols.closed_loop`'s."""
  p = scenario_params(p_base, s)
  _, n1 = cycles(p, horizon_s)
  c0 = jnp.stack([s.offset, jnp.asarray(protocols.g4_object_y(p), s.offset.dtype)])
  d0 = model.make_data(p, m, start_pose(p), None, c0, kinematics.theta_for_cocontraction(p, START_COCONTRACTION))
  sp, fo = setpoints(p, s, horizon_s), pulse(p, s, horizon_s)
  head = lambda x: x[:n1]
  tail = lambda x: x[n1:]
  d1, tr1 = protocols.closed_loop(p, m, d0, jax.tree_util.tree_map(head, sp), anchor=c0, f_object=fo[:n1],
                                  unroll=unroll)
  _, tr2 = protocols.closed_loop(p, m, d1, jax.tree_util.tree_map(tail, sp), anchor=None if release else c0,
                                 f_object=fo[n1:], unroll=unroll)
  tr2 = tr2.replace(t=tr2.t + p.control_period * n1)
  return jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), tr1, tr2), n1


def metrics(s: Scenario, tr: protocols.Trace, n1: int, setpoint=None) -> dict:
  """Scalar metrics of one run (n1: cycles of the grasp phase; 'at release' is the end of cycle n1).

  Contact force per finger is the norm of that finger's total force on the
  object (all three features, friction included), while the setpoint is on
  the distal point only: the error includes where the controller's model puts
  the force, not only how well it tracks it.
  """
  c = tr.contact  # (n, 2) N
  hold = jnp.arange(c.shape[0]) >= n1
  ref = tr.obj[n1 - 1]
  disp = jnp.linalg.norm(tr.obj - ref, axis=1)
  slipped = hold & (ref[1] - tr.obj[:, 1] > DISPLACEMENT_MAX)  # down the fingers, towards the tips
  dropped = hold & (jnp.min(c, axis=1) < CONTACT_MIN)
  lost = slipped | dropped
  first = jnp.argmax(lost)
  cause = jnp.where(jnp.any(lost), jnp.where(slipped[first], 1, jnp.where(disp[first] > DISPLACEMENT_MAX, 2, 3)), 0)
  q2 = jnp.stack([tr.qA[:, 1], tr.qB[:, 1]], axis=1)
  return {
      "max_contact_force": jnp.max(c),  # N, either finger, whole run
      "grasp_force": jnp.mean(c[n1 - 1]),  # N, mean of the fingers at release
      "setpoint": s.force if setpoint is None else setpoint,  # N, the distal setpoint used (`pinch_setpoint`)
      "final_force_error": jnp.mean(c[-1]) - (s.force if setpoint is None else setpoint),  # N, at the end vs it
      "grasp_lost": jnp.any(lost),  # after release, a finger below CONTACT_MIN or the object slid DISPLACEMENT_MAX down
      "time_to_loss": jnp.where(jnp.any(lost), tr.t[jnp.argmax(lost)] - tr.t[n1 - 1], jnp.inf),  # s after release
      "max_displacement": jnp.max(jnp.where(hold, disp, 0.0)),  # m from the position at release
      "q2_deviation": jnp.max(jnp.where(hold[:, None], jnp.abs(q2 - q2[n1 - 1]), 0.0)),  # rad, either finger
      "cause": cause,  # CAUSES
  }


def run_one(p_base: GripperParams, m, s: Scenario, horizon_s: float = HORIZON_S, release: bool = True,
            unroll: int = 1) -> dict:
  """One scenario: its parameters echoed, its metrics, and `diverged` (non-finite or blown-up trace).

  p_base: the base set (`base_params`); m: `model.put_model(p_base)`.
  """
  tr, n1 = simulate(p_base, m, s, horizon_s, release, unroll)
  out = {k: getattr(s, k) for k in RANGES}
  out.update(metrics(s, tr, n1, pinch_setpoint(scenario_params(p_base, s), s)))
  out = flag_bad(out, (tr.qA, tr.qB, tr.obj, tr.F, tr.contact), bound=STATE_BOUND)
  out["cause"] = jnp.where(out["diverged"], 4, out["cause"])
  return out


def worst_row(rows) -> int | None:
  """The healthy row that failed worst: the earliest grasp loss (ties: largest contact force); if none was lost,
  the largest final force error. None if every row diverged."""
  ok = ~np.asarray(rows["diverged"], bool)
  if not ok.any():
    return None
  idx = np.flatnonzero(ok)
  lost = np.asarray(rows["grasp_lost"], bool)[idx]
  if lost.any():
    idx = idx[lost]
    order = np.lexsort((-np.asarray(rows["max_contact_force"])[idx], np.asarray(rows["time_to_loss"])[idx]))
    return int(idx[order[0]])
  return int(idx[np.argmax(np.abs(np.asarray(rows["final_force_error"])[idx]))])


HISTOGRAMS = ("max_contact_force", "grasp_force", "final_force_error", "time_to_loss", "max_displacement",
              "q2_deviation")


def sweep_study(p: GripperParams, n: int, seed: int, horizon_s: float = HORIZON_S, release: bool = True):
  """The robustness sweep of n scenarios drawn from seed on the base set of p (`run_one`), as a
  `tendonsim.sweep.SweepStudy`. release: let the object go after the grasp (Exp. 5), else held (Exp. 4)."""
  from tendonsim import __version__, pytree_io
  from tendonsim import sweep
  base = base_params(p)
  cycles(base, horizon_s)  # a bad horizon is an error before any work
  scen = scenarios(jax.random.PRNGKey(seed), n, base, horizon_s)
  m = model.put_model(base)
  dtype = str(jnp.dtype(jnp.result_type(float)))
  config = {"mechanism": "gripper", "params": pytree_io.content_hash(p), "horizon_s": horizon_s, "seed": seed,
            "release": release, "dtype": dtype, "version": __version__}

  def trace(worst):
    s = jax.tree_util.tree_map(lambda x: x[worst], scen)
    tr, n1 = jax.jit(lambda s: simulate(base, m, s, horizon_s, release))(s)
    tr = {k: np.asarray(getattr(tr, k)) for k in ("t", "contact", "obj", "qA", "qB")}
    start, dur = float(s.pulse_start), float(s.pulse_duration)
    return "grasp", dict(tr=tr, t_release=tr["t"][n1 - 1], force=float(s.force), pulse=(start, start + dur),
                         title=f"worst case: scenario {worst} (d = {1e3 * float(s.diameter):.1f} mm, "
                               f"m = {1e3 * float(s.mass):.0f} g, x0 = {1e3 * float(s.offset):+.1f} mm, "
                               f"pulse {float(s.pulse_force):.2f} N at {np.degrees(float(s.pulse_angle)):.0f} deg)")

  mode = "released after the grasp" if release else "held by the set-up"
  return sweep.SweepStudy(
      fn=lambda s: run_one(base, m, s, horizon_s, release), scenarios=scen, in_axes=IN_AXES, config=config,
      columns={}, units=UNITS, histograms=HISTOGRAMS,
      scatter=dict(file="map_force_diameter_mass.png", x=("diameter", 1e3, "object diameter (mm)"),
                   y=("mass", 1e3, "object mass (g)"), c=("max_contact_force", 1.0, "largest contact force (N)"),
                   title="largest contact force over object diameter and mass (x: grasp lost)"),
      flag=("grasp_lost", "lost"), causes=CAUSES, title=f"gripper sweep: {n} scenarios, {horizon_s:g} s, object {mode}",
      meta={"horizon_s": horizon_s, "grasp_s": grasp_time(horizon_s), "release": release,
            "thresholds": {"contact_min_N": CONTACT_MIN, "displacement_max_m": DISPLACEMENT_MAX,
                           "state_bound": STATE_BOUND}, "ranges": sweep.labelled_ranges(RANGES, RANGE_UNITS)},
      worst=worst_row, trace=trace)
