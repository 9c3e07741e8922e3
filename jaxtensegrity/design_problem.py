"""Design of the joint's geometry and modulators by gradient through the implicit statics.

Design variables: the fixations' depth d_fix and radius r_distal, the
modulator spring's stiffness spring_k and travel spring_travel (all three
modulators alike), and the central tendon's rest length central_length.
Everything is judged at static equilibria (`statics.pretension`,
`statics.equilibrium`, implicit gradients through `newton_root`):
- the stiffness range over tension: the tangent stiffness of the holder
  point along T1's push direction (x), K = 1 / (d^T C d) with C the holder's
  compliance dh/dF = dh/dx (-dr/dx)^-1 dr/dF at the pretension equilibrium
  (frictionless, the small-push limit of T1's slope; paper Eq. 1);
- a bandwidth: the lowest natural frequency of the distal body on that
  equilibrium's stiffness, with T2's tip extension and pretension (paper:
  -3 dB at about 11 Hz), at least `bandwidth` Hz;
- no collapse: under a contact force of `load` N at the holder within
  +-20 deg of the probe axis (along it and tilted at four azimuths), at the
  lowest tension, every tendon, the central one included, stays above
  `tension_margin` N and the bend stays within max_bend (paper §2-3.2);
- the spring keeps travel: at the highest tension it is compressed by at
  most TRAVEL_USE of its travel, and the slider within its stroke.
Objective: squared relative misfit of the stiffness at the two tensions plus
a small pull towards the starting design. The optimiser also sees the target
as constraints, each stiffness end within the target's tolerance (SQP then
steps onto the target along the constraints' linearisation, instead of
descending a misfit whose curvature it must first learn), and keeps every
constraint `tdesign.MARGIN` inside its limit (a design margin: the optimum sits 1 %
inside a binding limit, and iterates converging onto it count as meeting
it). `constraints` and the report keep the limits themselves.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxtensegrity import geometry, protocols, statics
from jaxtensegrity.params import JointParams
from tendonsim import design as tdesign

NAMES = ("d_fix", "r_distal", "spring_k", "spring_travel", "central_length")
UNITS = ("m", "m", "N/m", "m", "m")
# Bounds: fixations 20-45 mm deep and 20-32 mm out (inside the 35 mm rim, clear of the 12 mm column);
# springs 200-2000 N/m and 10-40 mm travel (guide shaft); central tendon 4-16 mm ("short").
LO = np.array([0.020, 0.020, 200.0, 0.010, 0.004])
HI = np.array([0.045, 0.032, 2000.0, 0.040, 0.016])
CONSTRAINTS = ("bandwidth", "tendon taut under load", "bend under load", "spring travel", "slider stroke")
TRAVEL_USE = 0.9  # largest fraction of the spring travel used at the highest tension
REGULARISATION = 1e-4  # weight of the pull towards the start, per unit of the [0, 1]-scaled variables
TARGET_ROWS = ("stiffness low end above target", "stiffness high end above target", "stiffness low end below target",
               "stiffness high end below target")
PUSH = jnp.array([1.0, 0.0, 0.0])  # T1's push direction in the base frame
LOAD_CONE = np.deg2rad(20.0)  # rad, contact forces within this angle of the probe axis
# A contact force pushes the probe back towards the base (-z; the probe points along +z, down): along the
# axis and tilted by LOAD_CONE at four azimuths.
LOAD_DIRECTIONS = jnp.array([[0.0, 0.0, -1.0]] + [[np.sin(LOAD_CONE) * np.cos(a), np.sin(LOAD_CONE) * np.sin(a),
                                                   -np.cos(LOAD_CONE)] for a in np.arange(4) * np.pi / 2])


@dataclasses.dataclass(frozen=True)
class Target:
  """What the design must achieve (the JSON schema of `--target FILE`, keys as here)."""

  stiffness_range: tuple = (287.3, 355.4)  # N/m, holder stiffness at the lowest and highest tension (paper T1)
  tensions: tuple = (3.0, 12.0)  # N, those tensions (T1's range)
  bandwidth: float = 10.0  # Hz, least lowest natural frequency at T2's 2 N pretension (paper T2: -3 dB at ~11 Hz)
  bandwidth_tension: float = 2.0  # N
  load: float = 5.0  # N, contact force at the holder (within 20 deg of the axis) that must not collapse the joint
  tension_margin: float = 0.3  # N, least tendon tension under that load
  tolerance: float = 0.05  # relative error of each stiffness end that counts as reached


PAPER = Target()
# An earlier issue's example. Not reachable: under the 10 Hz bandwidth floor the soft end cannot go below 276 N/m
# (`stiffness_floor`; docs/results.md), above the 210 N/m its 5 % tolerance allows.
WIDE = Target(stiffness_range=(200.0, 500.0))


def load_target(path: str) -> Target:
  """Reads a target JSON file (keys of `Target`; missing keys keep the defaults)."""
  return tdesign.read_target(path, PAPER, ranges=("stiffness_range", "tensions"),
                             positive=("bandwidth", "bandwidth_tension", "load", "tension_margin", "tolerance"))


def start_vector(p: JointParams) -> np.ndarray:
  return np.array([float(p.d_fix), float(p.r_distal), float(np.mean(p.spring_k)), float(np.mean(p.spring_travel)),
                   float(p.central_length)])


def unpack(base: JointParams, z, k_scale=1.0, d_fix_shift=0.0) -> JointParams:
  """Parameters for design z (5,); k_scale and d_fix_shift perturb the built joint (robust design)."""
  return base.replace(d_fix=z[0] + d_fix_shift, r_distal=z[1], spring_k=jnp.full(3, z[2] * k_scale),
                      spring_travel=jnp.full(3, z[3]), central_length=z[4])


def _residual(p, motor_pos, f_ext):
  return lambda x: statics.net_wrench(p, x, motor_pos, f_ext, geometry.D_holder(p), jnp.zeros(4))[0]


def tangent_stiffness(p: JointParams, eq: statics.Equilibrium):
  """Holder stiffness along PUSH (N/m) and the pose stiffness -dr/dx (6, 6) at an unloaded equilibrium."""
  x = jnp.concatenate([eq.B_o, eq.rotvec])
  r = _residual(p, eq.motor_pos, jnp.zeros(3))
  K = -jax.jacfwd(r)(x)
  dr_dF = jax.jacfwd(lambda f: _residual(p, eq.motor_pos, f)(x))(jnp.zeros(3))
  dx_dF = jnp.linalg.solve(K, dr_dF)
  holder = lambda xx: xx[:3] + geometry.rotvec_to_matrix(xx[3:6]) @ geometry.D_holder(p)
  C = jax.jacfwd(holder)(x) @ dx_dF
  return 1.0 / (PUSH @ C @ PUSH), K


def lowest_frequency(p: JointParams, K):
  """Lowest natural frequency (Hz) of the distal body on pose stiffness K, small motions about the straight pose."""
  m, c, I_c = geometry.mass_properties(p)
  cx = geometry.skew(c)
  M = jnp.block([[m * jnp.eye(3), -m * cx], [m * cx, I_c - m * cx @ cx]])  # about the distal origin
  Ks = 0.5 * (K + K.T)
  L = jnp.linalg.cholesky(M)
  A = jax.scipy.linalg.solve_triangular(L, jax.scipy.linalg.solve_triangular(L, Ks, lower=True).T, lower=True)
  w2 = jnp.linalg.eigvalsh(0.5 * (A + A.T))[0]
  return jnp.sqrt(jnp.maximum(w2, 0.0)) / (2 * jnp.pi)


def evaluate(base: JointParams, target: Target, z, k_scale=1.0, d_fix_shift=0.0):
  """Every quantity the design is judged by, for design z."""
  p = unpack(base, z, k_scale, d_fix_shift)
  lo_t, hi_t = target.tensions
  eq_lo, eq_hi = statics.pretension(p, lo_t), statics.pretension(p, hi_t)
  k_lo, _ = tangent_stiffness(p, eq_lo)
  k_hi, _ = tangent_stiffness(p, eq_hi)
  p2 = protocols.t2_params(p)
  _, K2 = tangent_stiffness(p2, statics.pretension(p2, target.bandwidth_tension))
  f_n = lowest_frequency(p2, K2)
  x0 = jnp.concatenate([eq_lo.B_o, eq_lo.rotvec])
  loaded = jax.vmap(lambda d: statics.equilibrium(p, eq_lo.motor_pos, target.load * d, x0=x0))(LOAD_DIRECTIONS)
  compression = eq_hi.motor_tension / p.spring_k
  return {"stiffness": jnp.stack([k_lo, k_hi]), "frequency": f_n, "min_tension_loaded": jnp.min(loaded.tension),
          "bend_loaded": jnp.max(1.0 - loaded.B_R_D[:, 2, 2]),  # 1 - cos(bend): smooth at zero bend
          "residual_loaded": jnp.max(loaded.residual_norm),
          "compression": jnp.max(compression), "slider": jnp.max(jnp.abs(eq_hi.motor_pos))}


def constraints(base: JointParams, target: Target, z, m):
  """g (5,) <= 0 met, each relative to its limit (order of CONSTRAINTS)."""
  travel, stroke, bend = z[3], base.motor_travel, 1.0 - jnp.cos(base.max_bend)
  return jnp.stack([(target.bandwidth - m["frequency"]) / target.bandwidth,
                    (target.tension_margin - m["min_tension_loaded"]) / target.tension_margin,
                    (m["bend_loaded"] - bend) / bend,
                    (m["compression"] - TRAVEL_USE * travel) / (TRAVEL_USE * travel),
                    (m["slider"] - stroke) / stroke])


def misfit(target: Target, stiffness):
  want = jnp.asarray(target.stiffness_range)
  return jnp.sum(((stiffness - want) / want) ** 2)


def target_band(target: Target, stiffness):
  """g (4,) <= 0 where each stiffness end lies within the target's tolerance (order of TARGET_ROWS)."""
  return tdesign.target_band(stiffness, jnp.asarray(target.stiffness_range), target.tolerance)


def problem(base: JointParams, target: Target, start=None, draws=None) -> tdesign.Problem:
  """The joint's design problem. draws: optional (n, 2) of (spring_k factor, d_fix shift in m) as built;
  the misfit is then averaged over them (the robust design), the target band and the constraints kept nominal."""
  z0 = start_vector(base) if start is None else np.asarray(start)
  u0 = jnp.asarray((z0 - LO) / (HI - LO))
  draws = None if draws is None else jnp.asarray(draws)

  def stiffness_only(z, s):
    p = unpack(base, z, s[0], s[1])
    return jnp.stack([tangent_stiffness(p, statics.pretension(p, t))[0] for t in target.tensions])

  def fg(z):
    m = evaluate(base, target, z)
    f = misfit(target, m["stiffness"]) if draws is None else jnp.mean(
        jax.vmap(lambda s: misfit(target, stiffness_only(z, s)))(draws))
    u = (z - LO) / (HI - LO)
    g = jnp.concatenate([constraints(base, target, z, m), target_band(target, m["stiffness"])]) + tdesign.MARGIN
    return f + REGULARISATION * jnp.sum((u - u0) ** 2), g

  def full(z):
    f, g = fg(z)
    jf, jg = jax.jacfwd(fg)(z)
    return f, g, jf, jg

  value, value_and_grad = jax.jit(fg), jax.jit(full)
  metrics = jax.jit(lambda z: evaluate(base, target, z))

  def reached(z):
    m = metrics(jnp.asarray(z))
    want = np.asarray(target.stiffness_range)
    ok = np.all(np.abs(np.asarray(m["stiffness"]) - want) / want <= target.tolerance)
    g = np.asarray(constraints(base, target, jnp.asarray(z), m))
    return bool(ok and np.max(g) <= tdesign.FEASIBLE_TOL and float(m["residual_loaded"]) < statics.RESIDUAL_TOL)

  return tdesign.Problem(names=NAMES, units=UNITS, start=z0, lo=LO, hi=HI, constraint_names=CONSTRAINTS + TARGET_ROWS,
                         value=value, value_and_grad=value_and_grad, reached=reached,
                         # measured (docs/results.md): unscaled, SLSQP converges from every one of 10 starts; scaled
                         # by 1e4 as the gripper's, 6 of 10 ended in line-search failures
                         objective_scale=1.0)


def stiffness_floor(base: JointParams, target: Target, budget: int = 150) -> dict:
  """The lowest holder stiffness at the target's low tension that a design inside the bounds reaches with every
  constraint met (the target band left out): where it lies above the target's soft end plus its tolerance,
  the target is out of reach. A local optimum (SLSQP with recovery, `tdesign.solve`, from the start, at most
  `budget` evaluations), not a global bound. Returns the floor (N/m), its stationarity (KKT residual), the
  binding constraints with their multipliers, and `reachable` (False only where a feasible floor lies above
  the soft end's tolerance)."""
  lo = target.stiffness_range[0]

  def fg(z):
    m = evaluate(base, target, z)
    return m["stiffness"][0] / lo, constraints(base, target, z, m)

  def full(z):
    f, g = fg(z)
    jf, jg = jax.jacfwd(fg)(z)
    return f, g, jf, jg

  pr = tdesign.Problem(names=NAMES, units=UNITS, start=start_vector(base), lo=LO, hi=HI, constraint_names=CONSTRAINTS,
                       value=jax.jit(fg), value_and_grad=jax.jit(full), reached=lambda z: False)
  run = tdesign.solve(pr, budget)
  kkt = tdesign.stationarity(pr, run.z)
  return {"floor": float(run.f * lo), "max_g": float(np.max(run.g)), "kkt_residual": kkt["residual"],
          "binding": {k: v for k, v in kkt["multipliers"].items() if v > 1e-9},
          "reachable": bool(run.f * lo <= lo * (1 + target.tolerance) or np.max(run.g) > tdesign.FEASIBLE_TOL)}


def draws_from_sysid(fit: dict, n: int, seed: int) -> np.ndarray:
  """(n, 2) (spring_k factor, d_fix shift in m) from the sysid fit's 95 % intervals (half-widths as 1.96 sigma)."""
  names = list(fit["names"])
  ik, idf = names.index("spring_k"), names.index("d_fix")
  rel_k = abs(fit["ci95"][ik] / fit["fitted"][ik]) / 1.96
  sd_d = abs(fit["ci95"][idf]) / 1.96
  rng = np.random.default_rng(seed)
  e = rng.standard_normal((n, 2))
  return np.stack([1.0 + rel_k * e[:, 0], sd_d * e[:, 1]], axis=1)


def study(base: JointParams, target: Target, budget: int = 200, robust_draws=None, starts: int = 0,
          seed: int = 0) -> dict:
  """Optimises the design from `base` with SLSQP; before/after metrics, the run, the active set, the parameters."""
  pr = problem(base, target, draws=robust_draws)
  run, start_rows = tdesign.multi_start(pr, budget, starts, seed)
  metrics = jax.jit(lambda z: evaluate(base, target, z))
  before, after = metrics(jnp.asarray(pr.start)), metrics(jnp.asarray(run.z))
  p_after = unpack(base, jnp.asarray(run.z))
  p_after = p_after.replace(**{k: np.asarray(getattr(p_after, k), dtype=np.float64) for k in
                               ("d_fix", "r_distal", "spring_k", "spring_travel", "central_length")})
  ts = np.linspace(target.tensions[0], target.tensions[1], 7)
  curve = jax.jit(lambda z: jax.vmap(lambda t: tangent_stiffness(unpack(base, z), statics.pretension(unpack(base, z), t))[0])(jnp.asarray(ts)))
  series = {n: (ts.tolist(), (np.asarray(curve(jnp.asarray(z))) / 1e3).tolist()) for n, z in (("before", pr.start), ("after", run.z))}
  curves = [{"title": "holder stiffness over tension", "xlabel": "tendon tension (N)", "ylabel": "K (N/mm)",
             "series": series, "target": (list(target.tensions), [k / 1e3 for k in target.stiffness_range])}]
  num = lambda m: {k: np.asarray(v).tolist() for k, v in m.items()}
  g_after = np.asarray(constraints(base, target, jnp.asarray(run.z), after))
  active = tdesign.active_set(pr, run, tdesign.MARGIN)
  reached = bool(pr.reached(run.z))
  floor = None if reached else stiffness_floor(base, target)
  return {"set_vector": start_vector(base), "stiffness_floor": floor, "problem": pr, "run": run, "curves": curves, "before": num(before), "after": num(after),
          "constraints_after": dict(zip(CONSTRAINTS, g_after.tolist())), "active": active,
          "reached_at": tdesign.first_reached(pr, run), "reached": bool(pr.reached(run.z)), "starts": start_rows,
          "stationarity": tdesign.stationarity(pr, run.z), "params": p_after}
