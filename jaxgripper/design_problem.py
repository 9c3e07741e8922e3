"""Design of the gripper's springs, cam and pulleys by gradient: targets, constraints and the problem.

Design variables: the spring law a, b, c (thesis Eq. 7), the cam's linear
spring k, its length x0, preload F_p and roller radius R (Eq. 21-23), and
the pulley radii r_a, r1, r2. Targets:
- the joint-2 stiffness range over the co-contraction range, measured as G1
  measures it (least-squares slope of the torque over +-0.2 rad,
  `protocols.g1`; thesis §VI: 0.25-0.72 N m/rad over 10-110 N);
- the k1/k2 ratio band (thesis: 1.84-1.93);
- stiffening at a contact force: the joint-2 stiffness factor that
  co-contraction adds to a pinch at that force (thesis Exp. 4: x3 at 10 N)
  before a spring reaches its travel (spring 3 first: it carries 2 F_st)
  or a motor its torque.
Constraints, each relative to its limit (g <= 0 met): spring travel over
the G1 sweep; the MX-64's 6 N m on the actuator pulley at G1's top tension;
the cam plate with its rollers inside the Ultimaker S5's 330 x 240 mm bed;
the linear springs' stretch within their 8 cm (thesis §4.1); a contour the
roller can follow: curvature radius at least 1/CURVATURE_MAX roller radii
where the contour bends towards the roller, and the pressure angle below
PRESSURE_ANGLE_MAX.
The objective is the squared relative misfit of the two stiffness ends plus
a small pull towards the starting design (so the optimum is unique: the
cam's variables do not change the realised law). The optimiser also sees
the target as constraints (each k2 end within the target's tolerance) and
keeps every constraint `tdesign.MARGIN` inside its limit; `constraints` and
the report keep the limits themselves.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxgripper import cam, control, kinematics, protocols, springs
from jaxgripper.params import GripperParams
from tendonsim import design as tdesign

NAMES = ("spring_a", "spring_b", "spring_c", "cam_k", "cam_x0", "cam_F_p", "cam_R", "r_a", "r1", "r2")
UNITS = ("N/m^2", "N/m", "N", "N/m", "m", "N", "m", "m", "m", "m")
# Bounds: a >= 0.1 N/cm^2 (a twentieth of the thesis's 2 N/cm^2; with a = 0 at b's bound 0 the law is a
# constant force with no stiffness, where k1/k2 is 0/0); b >= 0 (b = 0 is the thesis's cam, Eq. 23); c >= 0.5 N (the
# thesis: offsets near zero are hard to make); rollers 3-20 mm radius (thesis: 10 and 19 mm OD bearings); pulleys
# 4-15 mm radius (the 10 mm phalanx carries joint pulleys of 4-10 mm).
LO = np.array([1e3, 0.0, 0.5, 300.0, 0.02, 2.0, 0.003, 0.004, 0.004, 0.004])
HI = np.array([3e5, 5e3, 10.0, 6000.0, 0.12, 150.0, 0.02, 0.015, 0.010, 0.010])
CONSTRAINTS = ("ratio k1/k2 low", "ratio k1/k2 high", "stiffening factor", "spring travel (G1 sweep)",
               "motor torque (MX-64)", "cam length (build volume x)", "cam width (build volume y)",
               "linear spring stretch", "roller curvature", "pressure angle")
TARGET_ROWS = ("k2 low end above target", "k2 high end above target", "k2 low end below target",
               "k2 high end below target")

MOTOR_TORQUE = 6.0  # N m, Dynamixel MX-64 (thesis §VIII)
BUILD_X, BUILD_Y = 0.330, 0.240  # m, Ultimaker S5 bed (thesis §2)
LINEAR_TRAVEL = 0.08  # m, the linear springs' largest deflection (thesis §4.1)
CURVATURE_MAX = 0.9  # R / (curvature radius) where the contour bends towards the roller
PRESSURE_ANGLE_MAX = np.deg2rad(60.0)  # rad
CAM_POINTS = 400  # RK4 steps of the contour inside the optimisation
CSV_POINTS = 3600  # RK4 steps of the contour written for CAD
# b = 0 (the thesis's cam) is a stationary point of every stiffness target: Eq. (7) gives k^2 = b^2 + 4 a (F - c)
# on the rising branch, so dk/db = b / k = 0 there, and the misfit and the target band give b no gradient (only
# the stiffening and travel rows do), though b is what the stiffness range needs (with b = 0 the ratio
# k(110 N) / k(10 N) is at least sqrt(11) = 3.3, above the target's 2.9). From b = 0 SLSQP reached the target on
# one thread count and not the other (docs/results.md). The start is moved to b = B_START, a tenth of b's range.
B_START = 0.1 * 5e3  # N/m
K2_FLOOR = 1e-6  # N m/rad, denominator floor of the reported stiffening factor (a slack spring gives k2 = 0)
REGULARISATION = 1e-4  # weight of the pull towards the start, per unit of the [0, 1]-scaled variables


@dataclasses.dataclass(frozen=True)
class Target:
  """What the design must achieve (the JSON schema of `--target FILE`, keys as here)."""

  k2_range: tuple = (0.25, 0.72)  # N m/rad, joint-2 stiffness at the lowest and highest co-contraction force
  forces: tuple = (10.0, 110.0)  # N, co-contraction forces of those ends (G1's range)
  ratio: tuple = (1.84, 1.93)  # band of k1/k2 at both ends
  contact_force: float = 10.0  # N, pinch force of the stiffening target (distal point, straight fingers)
  stiffening: float = 3.0  # least joint-2 stiffness factor co-contraction must add at that force
  tolerance: float = 0.05  # relative error of each stiffness end that counts as reached


THESIS = Target()


def load_target(path: str) -> Target:
  """Reads a target JSON file (keys of `Target`; missing keys keep the thesis's values)."""
  return tdesign.read_target(path, THESIS, ranges=("k2_range", "forces", "ratio"),
                             positive=("contact_force", "stiffening", "tolerance"))


def start_vector(p: GripperParams, cam_design: springs.CamDesign, raise_b: bool = True) -> np.ndarray:
  """The design vector of a parameter set and cam; raise_b: with b moved to at least B_START (see there), as the
  optimiser starts (the report names both)."""
  b = max(float(p.spring_b), B_START) if raise_b else float(p.spring_b)
  return np.array([float(p.spring_a), b, float(p.spring_c), cam_design.k, cam_design.x0,
                   cam_design.F_p, cam_design.R, float(p.r_a), float(p.r1), float(p.r2)])


def unpack(base: GripperParams, z):
  """Parameters, cam design and the law's b for a design vector z (10,)."""
  a, b, c, k, x0, F_p, R, r_a, r1, r2 = (z[i] for i in range(10))
  p = base.replace(spring_a=a, spring_b=b, spring_c=c, r_a=r_a, r1=r1, r2=r2)
  return p, springs.CamDesign(k=k, x0=x0, F_p=F_p, R=R, a=a, c=c), b


def stiffening_factor(p: GripperParams, contact_force):
  """Joint-2 stiffness factor co-contraction adds to a distal pinch at `contact_force` (straight fingers).

  The co-contraction F_st (springs 1, 2; 2 F_st on spring 3) rises until a
  spring reaches its travel or a motor its torque limit. Returns (factor,
  largest F_st in N, (k2 without, k2 with co-contraction) in N m/rad).
  """
  q = jnp.zeros(2)
  sp = control.Setpoint(contact_force=jnp.stack([0.0, contact_force]), f_st=jnp.asarray(0.0), q2=jnp.nan)
  f0 = control.actuator_setpoint(p, q, sp)  # thesis Eq. (20)
  cap = jnp.minimum(springs.force(p, jnp.full(3, p.spring_travel)), MOTOR_TORQUE / p.r_a)
  f_st = jnp.min((cap - f0) / control.COCONTRACTION)

  def k2(f):
    theta = (springs.deflection_for(p, f) - kinematics.tendon_jacobian(p) @ q) / p.r_a
    return kinematics.stiffness_autodiff(p, theta, q)[1]
  k_without, k_with = k2(f0), k2(f0 + f_st * control.COCONTRACTION)
  return k_with / jnp.maximum(k_without, K2_FLOOR), f_st, jnp.stack([k_without, k_with])


def evaluate(base: GripperParams, target: Target, z, law_scale=(1.0, 1.0), cam_points: int = CAM_POINTS):
  """Every quantity the design is judged by, for design z; law_scale multiplies a and b as built."""
  p, cm, b = unpack(base, z)
  built = p.replace(spring_a=p.spring_a * law_scale[0], spring_b=p.spring_b * law_scale[1])
  forces = jnp.asarray(target.forces)
  g1 = protocols.g1(built, forces)
  ratio = g1["k1"] / jnp.maximum(g1["k2"], K2_FLOOR)
  factor, f_st, k2_pair = stiffening_factor(built, target.contact_force)
  f_top = forces[-1]
  x_top = jnp.max(springs.deflection_for(built, f_top * control.COCONTRACTION)) + protocols.G1_SPAN * jnp.maximum(p.r1, p.r2)
  torque = 2.0 * f_top * p.r_a  # spring 3 carries 2 F at G1's top
  geo = cam.contour(cm, b, p.spring_travel + cm.R, cam_points)
  length, width = cam.extent(cm, geo)
  return {"k2": g1["k2"], "k1": g1["k1"], "ratio": ratio, "stiffening": factor, "stiffening_f_st": f_st,
          "stiffening_k2": k2_pair,
          "x_top": x_top, "torque": torque, "cam_length": length, "cam_width": width,
          "stretch": jnp.max(geo.spring_force) / (2 * cm.k), "curvature": jnp.max(geo.curvature_R),
          "pressure_angle": jnp.max(jnp.arctan(geo.slope)), "cam_residual": jnp.max(jnp.abs(geo.residual))}


def k2_built(base: GripperParams, target: Target, z, law_scale):
  """G1's joint-2 stiffness at the target's forces with a and b scaled by law_scale as built."""
  p, _, _ = unpack(base, z)
  built = p.replace(spring_a=p.spring_a * law_scale[0], spring_b=p.spring_b * law_scale[1])
  return protocols.g1(built, jnp.asarray(target.forces))["k2"]


def constraints(base: GripperParams, target: Target, m):
  """g (10,) <= 0 met, each relative to its limit (order of CONSTRAINTS). The ratio and the stiffening factor
  divide by a k2 floored at K2_FLOOR (`evaluate`), never reached inside the bounds (k2 >= 6e-3 N m/rad there):
  finite where a spring would be slack."""
  lo, hi = target.ratio
  return jnp.stack([
      (lo - jnp.min(m["ratio"])) / lo, (jnp.max(m["ratio"]) - hi) / hi,
      (target.stiffening - m["stiffening"]) / target.stiffening,
      (m["x_top"] - base.spring_travel) / base.spring_travel,
      (m["torque"] - MOTOR_TORQUE) / MOTOR_TORQUE,
      (m["cam_length"] - BUILD_X) / BUILD_X, (m["cam_width"] - BUILD_Y) / BUILD_Y,
      (m["stretch"] - LINEAR_TRAVEL) / LINEAR_TRAVEL,
      (m["curvature"] - CURVATURE_MAX) / CURVATURE_MAX,
      (m["pressure_angle"] - PRESSURE_ANGLE_MAX) / PRESSURE_ANGLE_MAX])


def misfit(target: Target, m):
  """Squared relative error of the joint-2 stiffness at the two ends of the co-contraction range."""
  want = jnp.asarray(target.k2_range)
  return jnp.sum(((m["k2"] - want) / want) ** 2)


def problem(base: GripperParams, target: Target, start=None, law_draws=None) -> tdesign.Problem:
  """The gripper's design problem. law_draws: optional (n, 2) factors on (a, b) as built; the
  misfit is then averaged over them (the robust design), the constraints kept at the nominal law."""
  z0 = start_vector(base, springs.thesis_cam(float(base.spring_a) / 1e4)) if start is None else np.asarray(start)
  lo, hi = LO, HI
  u0 = jnp.asarray((z0 - lo) / (hi - lo))
  draws = None if law_draws is None else jnp.asarray(law_draws)

  def fg(z):
    m = evaluate(base, target, z)
    if draws is None:
      f = misfit(target, m)
    else:
      f = jnp.mean(jax.vmap(lambda s: misfit(target, {"k2": k2_built(base, target, z, s)}))(draws))
    u = (z - lo) / (hi - lo)
    g = jnp.concatenate([constraints(base, target, m),
                         tdesign.target_band(m["k2"], jnp.asarray(target.k2_range), target.tolerance)])
    return f + REGULARISATION * jnp.sum((u - u0) ** 2), g + tdesign.MARGIN

  def full(z):
    f, g = fg(z)
    jf, jg = jax.jacfwd(fg)(z)
    return f, g, jf, jg

  value = jax.jit(fg)
  value_and_grad = jax.jit(full)
  metrics = jax.jit(lambda z: evaluate(base, target, z))

  def reached(z):
    m = metrics(jnp.asarray(z))
    want = np.asarray(target.k2_range)
    ok = np.all(np.abs(np.asarray(m["k2"]) - want) / want <= target.tolerance)
    return bool(ok and np.max(np.asarray(constraints(base, target, m))) <= tdesign.FEASIBLE_TOL)

  return tdesign.Problem(names=NAMES, units=UNITS, start=z0, lo=lo, hi=hi, constraint_names=CONSTRAINTS + TARGET_ROWS,
                         value=value, value_and_grad=value_and_grad, reached=reached,
                         # measured (docs/results.md): unscaled, SLSQP stalled from the design set (KKT residual
                         # 0.15; the cam's four variables move only the pull towards the start); scaled, it
                         # converged from every one of 10 starts on one and two threads
                         objective_scale=1.0 / REGULARISATION)


def law_draws_from_sysid(fit: dict, n: int, seed: int) -> np.ndarray:
  """(n, 2) factors on (a, b) drawn from the sysid fit's 95 % intervals (relative half-widths as 1.96 sigma)."""
  names = list(fit["names"])
  rel = []
  for key in ("spring_a", "spring_b"):
    i = names.index(key)
    rel.append(abs(fit["ci95"][i] / fit["fitted"][i]) / 1.96)
  rng = np.random.default_rng(seed)
  return 1.0 + rng.standard_normal((n, 2)) * np.array(rel)


def cam_contour_for_cad(base: GripperParams, z, points: int = CSV_POINTS):
  """The final contour at CAD resolution: (CamDesign, b, CamGeometry)."""
  p, cm, b = unpack(base, jnp.asarray(z))
  return cm, b, cam.contour(cm, b, p.spring_travel + cm.R, points)


def round_trip_error(cm: springs.CamDesign, b, x_c, y_c, travel: float, n: int = 401):
  """Largest relative error of the force recovered from a contour (x_c, y_c in m) by the independent
  route (`springs.cam_force_geometric`: roller envelope and virtual work) against the law a x^2 + b x + c."""
  x_r = jnp.linspace(0.0, travel, n)
  f = springs.cam_force_geometric(cm, jnp.asarray(x_c), jnp.asarray(y_c), x_r)[1:-1]
  want = (cm.a * x_r**2 + b * x_r + cm.c)[1:-1]
  return float(jnp.max(jnp.abs(f - want) / want))


def _numbers(m):
  return {k: np.asarray(v).tolist() for k, v in m.items()}


def study(base: GripperParams, target: Target, budget: int = 200, robust_draws=None, starts: int = 0,
          seed: int = 0) -> dict:
  """Optimises the design from `base` with SLSQP; returns before/after metrics, the run, the active set,
  the optimised parameters, the CAD contour and its round trip through the independent force route."""
  pr = problem(base, target, law_draws=robust_draws)
  run, start_rows = tdesign.multi_start(pr, budget, starts, seed)
  metrics = jax.jit(lambda z: evaluate(base, target, z))
  g1 = jax.jit(protocols.g1)
  before, after = metrics(jnp.asarray(pr.start)), metrics(jnp.asarray(run.z))
  p_after, _, _ = unpack(base, jnp.asarray(run.z))
  p_after = p_after.replace(**{k: np.asarray(getattr(p_after, k), dtype=np.float64)
                               for k in ("spring_a", "spring_b", "spring_c", "r_a", "r1", "r2")})
  cams = {}
  for name, z in (("before", pr.start), ("after", run.z)):
    cm, b, geo = cam_contour_for_cad(base, z)
    x_c, y_c = np.round(np.asarray(geo.x_c) * 1e3, 6), np.round(np.asarray(geo.y_c) * 1e3, 6)  # mm, as written
    err = round_trip_error(cm, b, x_c / 1e3, y_c / 1e3, float(base.spring_travel))
    cams[name] = {"x_mm": x_c, "y_mm": y_c, "x_r": np.asarray(geo.x_r), "force": np.asarray(geo.force),
                  "law": {"a": float(cm.a), "b": float(b), "c": float(cm.c)}, "round_trip_max_rel_err": err,
                  "cam": {"k": float(cm.k), "x0": float(cm.x0), "F_p": float(cm.F_p), "R": float(cm.R)}}
  sweep = {name: {k: np.asarray(v).tolist() for k, v in g1(pp).items() if k in ("k1", "k2")}
           for name, pp in (("before", unpack(base, jnp.asarray(pr.start))[0]), ("after", p_after))}
  fs = list(protocols.G1_FORCES)
  curves = [
      {"title": "joint-2 stiffness (G1)", "xlabel": "co-contraction force (N)", "ylabel": "k2 (N m/rad)",
       "series": {n: (fs, sweep[n]["k2"]) for n in sweep}, "target": (list(target.forces), list(target.k2_range))},
      {"title": "cam contour (Eq. 23 + b)", "xlabel": "x_c (mm)", "ylabel": "y_c (mm)",
       "series": {n: (cams[n]["x_mm"].tolist(), cams[n]["y_mm"].tolist()) for n in cams}, "target": None},
      {"title": "spring law, Eq. (7)", "xlabel": "deflection x_r (mm)", "ylabel": "force (N)",
       "series": {n: ((1e3 * cams[n]["x_r"]).tolist(), cams[n]["force"].tolist()) for n in cams}, "target": None}]
  set_vector = start_vector(base, springs.thesis_cam(float(base.spring_a) / 1e4), raise_b=False)
  return {"set_vector": set_vector, "problem": pr, "run": run, "curves": curves, "before": _numbers(before), "after": _numbers(after),
          "constraints_after": dict(zip(CONSTRAINTS, np.asarray(constraints(base, target, after)).tolist())),
          "active": tdesign.active_set(pr, run, tdesign.MARGIN), "reached_at": tdesign.first_reached(pr, run),
          "reached": bool(pr.reached(run.z)), "starts": start_rows,
          "stationarity": tdesign.stationarity(pr, run.z), "params": p_after, "cams": cams, "g1_sweep": sweep,
          "g1_forces": list(protocols.G1_FORCES)}
