"""Runs the gripper thesis's protocols on a parameter set and assembles their figures."""

import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxgripper import contact, control, friction, model, protocols, springs
from jaxgripper.params import GripperParams
from tendonsim import progress as progress_
from tendonsim import targets

PAPER = targets.GRIPPER


G5_DIAMETERS = [0.03, 0.04, 0.05, 0.06]  # m, G5's map over object size (thesis §III-F: 25-65 mm)


def _fig(fid, quantity, units, paper, sim, note="", params=None, x=None):
  rel = [targets.rel_diff(s, q) for s, q in zip(sim, paper)] if isinstance(sim, list) else targets.rel_diff(sim, paper)
  f = {"id": fid, "quantity": quantity, "units": units, "paper": paper, "sim": sim, "rel_diff": rel,
       "params": params or {}, "note": note}
  if x is not None:
    f["x"] = x
  return f


def fig21_grasps(p: GripperParams, cases: dict, out: dict) -> dict:
  """Thesis Fig. 21's grasps as JSON-ready dicts: cases (`protocols.fig21_cases`) and their `grasp_release`
  results batched in that order, with the fingers' outlines and the object's centre at the grasp and at the end."""
  out = dict(out)
  tr1, tr2 = out.pop("traces")
  res = {}
  for i, (name, case) in enumerate(cases.items()):
    r = {k: (np.asarray(v[i], float).tolist() if np.ndim(v[i]) else float(v[i])) for k, v in out.items()}
    r["held"] = bool(out["held"][i])
    r["case"] = {k: float(getattr(case, k)) for k in ("diameter", "mass", "object_b", "offset", "height", "proximal_force",
                                                      "distal_force", "q2", "q1_start")}
    for when, tr in (("grasp", tr1), ("end", tr2)):
      r["obj_" + when] = np.asarray(tr.obj[i, -1]).tolist()
      r["outlines_" + when] = [_outline(p, tr.qA[i, -1], -1), _outline(p, tr.qB[i, -1], 1)]
    r["t"] = np.concatenate([np.asarray(tr1.t[i]), np.asarray(tr1.t[i, -1] + tr2.t[i])]).tolist()
    r["rot_trace"] = np.concatenate([np.asarray(tr1.rot[i]), np.asarray(tr2.rot[i])]).tolist()
    r["y_trace"] = np.concatenate([np.asarray(tr1.obj[i, :, 1]), np.asarray(tr2.obj[i, :, 1])]).tolist()
    res[name] = r
  return res


def _outline(p: GripperParams, q, side: int):
  joints, (d1, _), (d2, _) = contact.frames(p, q, side)
  return np.asarray(jnp.stack([joints[0], joints[1], joints[1] + (p.L2 + p.width) * d2])).tolist()


g1_run = jax.jit(protocols.g1)  # G1's torque-deflection, compiled once per process (reproduce, `sysid.crossval`)


def g1_rows(g1) -> list[dict]:
  """The figures G1.k1, G1.k2 (stiffness ranges over `protocols.G1_FORCES`) and G1.ratio from `protocols.g1`'s
  result."""
  k1, k2 = np.asarray(g1["k1"]), np.asarray(g1["k2"])
  x = {"name": "co-contraction tendon force", "units": "N", "values": list(protocols.G1_FORCES)}
  ratio = k1 / k2
  return [_fig("G1.k1", "joint 1 stiffness range (min, max)", "N m/rad", list(PAPER["G1.k1"]),
               [float(k1.min()), float(k1.max())], "least-squares slope over +-0.2 rad, joint friction off", x=x),
          _fig("G1.k2", "joint 2 stiffness range (min, max)", "N m/rad", list(PAPER["G1.k2"]),
               [float(k2.min()), float(k2.max())], "", x=x),
          _fig("G1.ratio", "stiffness ratio k1/k2 (min, max)", "1", list(PAPER["G1.ratio"]),
               [float(ratio.min()), float(ratio.max())], "Eq. (11) gives exactly 2 at q1 = 0")]


def g3_rows(g3) -> list[dict]:
  """The figures G3.20N and G3.90N from `protocols.g3`'s efficiencies ((2, 3): 20 and 90 N by positions 2-4)."""
  g3 = np.asarray(g3)
  return [_fig(f"G3.{int(t)}N", f"tension efficiency at positions 2, 3, 4, spring at {t:g} N", "1",
               list(PAPER["G3"][t]), g3[i].tolist(), "positions: after 2 wrist pulleys, after 2 double-wound "
               "pulleys, at joint 2 (thesis Exp. 2)") for i, t in enumerate((20.0, 90.0))]


def _cam(p: GripperParams) -> tuple[list, dict]:
  """The cam of Eq. (23) for a = 2 and 4 N/cm^2: its contour's force against the desired quadratic.
  Returns (figures rows, raw)."""
  raw, figs = {}, []
  cams = {}
  for a in (2.0, 4.0):
    cam = springs.thesis_cam(a)
    branches = springs.cam_branches(cam)
    out = []
    for s0 in branches:
      xc, yc, sl = jax.jit(springs.cam_contour, static_argnums=(0,))(cam, s0)
      xr = jnp.linspace(0.0, 0.08, 401)
      f_geo = springs.cam_force_geometric(cam, xc, yc, xr)[1:-1]
      want = (cam.a * xr**2 + cam.c)[1:-1]
      err = np.asarray(jnp.abs(f_geo - want) / want)
      xr_np = np.asarray(xr[1:-1])
      out.append({"start_slope": s0, "x_c": np.asarray(xc).tolist(), "y_c": np.asarray(yc).tolist(),
                  "x_r": xr_np.tolist(), "force": np.asarray(f_geo).tolist(), "desired": np.asarray(want).tolist(),
                  "max_rel_err": float(err.max()), "max_rel_err_beyond_2mm": float(err[xr_np > 0.002].max())})
    cams[a] = out
  raw["cam"] = cams
  b1 = cams[2.0][0]
  figs.append(_fig("CAM", "cam contour (Eq. 23) force vs desired quadratic, branch 1, a = 2 N/cm^2: max relative error",
                   "1", None, b1["max_rel_err"], f"{len(cams[2.0])} branches of Eq. (23) with positive slope found; "
                   "force recovered by roller geometry and virtual work, independent of Eq. (21)"))
  return figs, raw


def _g1(p: GripperParams) -> tuple[list, dict]:
  """Exp. 1 (G1): the joint stiffnesses over the co-contraction forces.
  Returns (figures rows, raw)."""
  raw, figs = {}, []
  g1 = g1_run(p)
  raw["G1"] = {"forces": list(protocols.G1_FORCES), **{k: np.asarray(g1[k]).tolist() for k in
                                                       ("k1", "k2", "dq", "tau1", "tau2", "eq11", "autodiff")}}
  figs += g1_rows(g1)
  return figs, raw


def _g3(p: GripperParams) -> tuple[list, dict]:
  """Exp. 2 (G3): tension efficiency along the route, and the line's relaxation over a motor pause (Fig. 17).
  Returns (figures rows, raw)."""
  raw, figs = {}, []
  g3 = np.asarray(protocols.g3(p))
  along = {t: np.asarray(friction.along_route(p, t, 0.0)).tolist() for t in (20.0, 90.0)}
  raw["G3"] = {"eta": g3.tolist(), "along": along}
  figs += g3_rows(g3)
  m3 = model.put_model(p)
  t3, f_spring, f_line = (np.asarray(v) for v in jax.jit(lambda q: protocols.g3_pause(q, m3))(p))
  i_stop = int(np.searchsorted(t3, 2.0))  # the ramp's 2 s end, where the motor stops
  raw["G3"]["pause"] = {"t": t3.tolist(), "spring": f_spring.tolist(), "line": f_line.tolist()}
  figs.append(_fig("G3.relax", "line tension lost at the joint over a 3 s motor pause at 90 N (Fig. 17)", "N", None,
                   float(f_line[i_stop] - f_line[-1]),
                   f"the spring (encoders) holds {f_spring[-1]:.1f} N; relax_fraction {float(p.relax_fraction):g}, "
                   f"relax_time {float(p.relax_time):g} s (assumed: the thesis shows the drop, gives no number)"))
  return figs, raw


def _g4(p: GripperParams) -> tuple[list, dict]:
  """Exp. 4 (G4): stiffening a pinch by co-contraction, with and without the lines' relaxation.
  Returns (figures rows, raw)."""
  raw, figs = {}, []
  p4 = protocols.g4_params(p)
  y4 = float(protocols.g4_object_y(p4))
  m4 = model.put_model(p4, y4)
  d0 = protocols.g4_start(p4, m4, y4)
  g4_run = jax.jit(lambda q, d0: protocols.g4_run(q, m4, d0, y4))
  # the judged rows run as the thesis's simulation, which holds 10 N: lines without viscoelastic loss
  tr, f_st4 = g4_run(p4.replace(relax_fraction=jnp.zeros_like(p4.relax_fraction)), d0)
  g4 = {k: float(v) for k, v in protocols.g4_metrics(tr).items()}
  tr_relaxed, _ = g4_run(p4, d0)
  g4["force_relaxed"] = float(protocols.g4_metrics(tr_relaxed)["force_at_15s"])
  g4["f_st_end"] = float(f_st4)
  x_end = np.asarray(springs.deflection_for(p4, tr.F[-1]))
  raw["G4"] = dict(g4, x_end=x_end.tolist(), travel=float(p4.spring_travel), t=np.asarray(tr.t).tolist(), contact=np.asarray(jnp.mean(tr.contact, axis=1)).tolist(),
                   q2=np.asarray(0.5 * (tr.qA[:, 1] + tr.qB[:, 1])).tolist(), k2=np.asarray(tr.k[:, 1]).tolist(),
                   F=np.asarray(tr.F).tolist(), qA=np.asarray(tr.qA[-1]).tolist(), obj=np.asarray(tr.obj[-1]).tolist())
  figs.append(_fig("G4.force", "pinch contact force at t = 15 s, 10 N setpoint, lines without relaxation", "N",
                   PAPER["G4.force"], g4["force_at_15s"], "thesis: its simulation (no viscoelastic loss) holds 10 N; "
                   "the rows below use this run", {"object": protocols.G4_OBJECT, "relax_fraction": 0.0,
                                                   "f_st_end_N": g4["f_st_end"]}))
  figs.append(_fig("G4.force_relaxed", "pinch contact force at t = 15 s, 10 N setpoint, the set's line relaxation",
                   "N", PAPER["G4.force_prototype"], g4["force_relaxed"],
                   f"thesis prototype 7.08 N; relax_fraction {float(p4.relax_fraction):g}",
                   {"object": protocols.G4_OBJECT}))
  figs.append(_fig("G4.change", "largest contact-force change while stiffening, relative", "1", PAPER["G4.change_rel"],
                   g4["force_change_rel"], "thesis prototype +-0.65 N (9.2 %); thesis claims < 10 %"))
  figs.append(_fig("G4.k2_factor", "joint-2 stiffness factor over the ramp (Eq. 11)", "1", PAPER["G4.k_factor"],
                   g4["k2_factor"], f"co-contraction ramp 0 -> {g4['f_st_end']:.1f} N on springs 1, 2 (twice on spring 3), "
                   "set from the force setpoint at 15 s so that Eq. (11) triples k2 (the operator's target)"))
  figs.append(_fig("G4.q2_dev", "largest joint-2 deviation while stiffening", "rad", PAPER["G4.q2_dev"],
                   g4["q2_deviation"], "thesis: < 0.025 rad"))
  return figs, raw


def _g5(p: GripperParams) -> tuple[list, dict]:
  """Exp. 5 (G5): the mass x diameter map of grasps held after release, then Fig. 21's off-centre and envelope grasps.
  Returns (figures rows, raw)."""
  raw, figs = {}, []
  m5 = model.put_model(p)
  diameters = G5_DIAMETERS
  grid_m, grid_d = np.meshgrid(np.asarray(protocols.G5_MASSES), np.asarray(diameters), indexing="ij")

  # one compiled call: G5's map over mass x diameter, then Fig. 21's two grasps
  fig21_cases = protocols.fig21_cases(p)
  cases = [protocols.g5_case(p, mm, diameter=dd) for mm, dd in zip(grid_m.ravel(), grid_d.ravel())]
  cases += list(fig21_cases.values())
  out = jax.jit(jax.vmap(lambda c: protocols.grasp_release(p, m5, c)))(
      jax.tree_util.tree_map(lambda *x: jnp.stack(x), *cases))
  n_map = grid_m.size
  held, drop, cf, lost = (np.asarray(v)[:n_map].reshape(grid_m.shape) for v in jax.vmap(protocols.g5_verdict)(out))
  j50 = diameters.index(2 * protocols.G5_OBJECT["object_radius"])
  i400 = protocols.G5_MASSES.index(0.4)
  row = lambda i: jax.tree_util.tree_map(lambda x: x[i], out["traces"])
  tr1, tr2 = row(i400 * len(diameters) + j50)
  outlines = [_outline(p, tr1.qA[-1], -1), _outline(p, tr1.qB[-1], 1)]  # the grasp, just before release
  held50, drop50 = held[:, j50], drop[:, j50]
  heaviest = max([mm for mm, h in zip(protocols.G5_MASSES, held50) if h], default=None)
  setpoints = [float(control.pinch_force(p, mm)) for mm in protocols.G5_MASSES]
  raw["G5"] = {"masses": list(protocols.G5_MASSES), "held": held50.tolist(), "drop": drop50.tolist(),
               "contact": cf[:, j50].tolist(), "lost_after_s": lost[:, j50].tolist(), "setpoint_N": setpoints,
               "map": {"masses": list(protocols.G5_MASSES), "diameters": list(diameters), "held": held.tolist(),
                       "drop": drop.tolist()},
               "grasp_force": float(jnp.mean(tr1.contact[-1])), "contact_mu": float(p.contact_mu),
               "hold_s": protocols.G5_HOLD_S, "safety": control.GRASP_SAFETY,
               "qA": np.asarray(tr2.qA[-1]).tolist(), "qB": np.asarray(tr2.qB[-1]).tolist(),
               "obj": np.asarray(tr1.obj[-1]).tolist(), "heaviest": heaviest, "outlines": outlines,
               "radius": float(protocols.G5_OBJECT["object_radius"])}
  figs.append(_fig("G5.mass", "heaviest object held 5 s after release (50 mm, 120 N/m cylinder)", "kg", PAPER["G5.mass"],
                   heaviest, f"pinch setpoint {control.GRASP_SAFETY:g} x m g / (2 mu) per mass (the operator's choice); "
                   "thesis value is the prototype's heaviest object tried; None: no mass tried was held",
                   x={"name": "mass tried", "units": "kg", "values": list(protocols.G5_MASSES)}))
  figs.append(_fig("G5.drop_400g", "drop of the 400 g, 50 mm cylinder 5 s after release", "m", 0.01,
                   float(drop50[i400]), f"held if under 10 mm; setpoint {setpoints[i400]:.2f} N; the thesis held it "
                   "(the 10 mm bound is the paper column)"))

  raw["G5"]["fig21"] = fig21 = fig21_grasps(p, fig21_cases, jax.tree_util.tree_map(lambda x: x[n_map:], out))
  off, env = fig21["off_centre"], fig21["envelope"]
  angles = lambda c, when: c["qA_" + when] + c["qB_" + when]
  figs.append(_fig("G5.offcentre_drop", "drop of a 30 mm, 200 g object placed 10 mm off centre, 5 s after release",
                   "m", 0.01, off["drop"], f"thesis Fig. 21: off-centre objects were grasped; q1 at the grasp A "
                   f"{off['qA_grasp'][0]:.3f}, B {off['qB_grasp'][0]:.3f} rad (the differential's common mode); "
                   f"the object turned {np.degrees(off['rotation']):.1f} deg after release"))
  figs.append(_fig("G5.offcentre_q", "off-centre pinch: q1, q2 of finger A, then B, 5 s after release", "rad",
                   [None] * 4, angles(off, "end"), f"at the grasp: {', '.join('%.3f' % v for v in angles(off, 'grasp'))}"))
  figs += _envelope_figures(env)
  return figs, raw


def _envelope_figures(env: dict) -> list:
  """Fig. 21's envelope rows from one `fig21_grasps` result."""
  angles = lambda c, when: c["qA_" + when] + c["qB_" + when]
  return [
      _fig("G5.envelope_drop", f"drop of a {1e3 * env['case']['diameter']:.0f} mm, 200 g object (contact b {env['case']['object_b']:g} N/m) in an "
           "envelope grasp, 5 s after release", "m", 0.01, env["drop"],
           "thesis §IV, Fig. 21: desired force on both phalanges; negative: drawn towards the palm; "
           f"fingertips {1e3 * env['tip_gap'][1]:.1f} mm apart"),
      _fig("G5.envelope_contact", "envelope grasp: smallest normal force of the four phalanx contacts, "
           "5 s after release", "N", None, float(min(env["normals_end"])),
           "both phalanges of both fingers in contact (A proximal, A tip, B proximal, B tip: "
           + ", ".join("%.2f" % v for v in env["normals_end"]) + " N)"),
      _fig("G5.envelope_gap", "envelope grasp: gap between the fingertips across the centre line, 5 s after "
           "release", "m", None, env["tip_gap"][1], "negative: the fingers passed through each other (the "
           "model has no finger-finger contact), no grasp"),
      _fig("G5.envelope_q", "envelope grasp: q1, q2 of finger A, then B, 5 s after release", "rad",
           [None] * 4, angles(env, "end"), f"at the grasp: {', '.join('%.3f' % v for v in angles(env, 'grasp'))}")]


def envelope_run(p: GripperParams, case: protocols.GraspCase) -> tuple[list, dict]:
  """Fig. 21's envelope rows (G5.envelope_drop, _contact, _gap, _q) for one grasp case alone, as `_g5` builds
  them. Returns (figures rows, the grasp's `fig21_grasps` result)."""
  m5 = model.put_model(p)
  batched = jax.tree_util.tree_map(lambda x: jnp.asarray(x)[None], case)
  out = jax.jit(jax.vmap(lambda c: protocols.grasp_release(p, m5, c)))(batched)
  env = fig21_grasps(p, {"envelope": case}, out)["envelope"]
  return _envelope_figures(env), env


def _g2(p: GripperParams) -> tuple[list, dict]:
  """Exp. 3 (G2): joint 2's torque-deflection loops, their slope against Eq. (11) and their hysteresis.
  Returns (figures rows, raw)."""
  raw, figs = {}, []
  m2 = model.put_model(p)
  t2, q2, tau2 = jax.jit(jax.vmap(lambda f: protocols.g2_loop(p, m2, f)))(jnp.asarray(protocols.G2_FORCES))
  g2m = [protocols.g2_metrics(t2[i], q2[i], tau2[i]) for i in range(len(protocols.G2_FORCES))]
  k2_eq11 = [float(p.r2**2 * jnp.sum(protocols.spring_rate_at(p, jnp.array([f, f, 2 * f]))[:2]))
             for f in protocols.G2_FORCES]
  raw["G2"] = {"forces": list(protocols.G2_FORCES), "q2": np.asarray(q2).tolist(), "tau": np.asarray(tau2).tolist(),
               "k2": [float(g["k2"]) for g in g2m], "hysteresis": [float(g["hysteresis_torque"]) for g in g2m],
               "k2_eq11": k2_eq11, "joint_mu": float(p.joint_mu)}
  k2s = raw["G2"]["k2"]
  figs.append(_fig("G2.k2", "joint-2 stiffness range, slope of the torque-deflection loop (Exp. 3)", "N m/rad",
                   list(PAPER["G2.k2"]), [min(k2s), max(k2s)],
                   "thesis range is the prototype's; its simulation gave 0.25-0.72 (mean error 61.7 %)"))
  err = float(np.mean([abs(k - e) / e for k, e in zip(k2s, k2_eq11)]))
  figs.append(_fig("G2.k2_err", "mean relative k2 difference, loop slope vs Eq. (11) without friction", "1",
                   PAPER["G2.k2_err"], err, "thesis: prototype vs its simulation, 61.7 % (33.3-92.0 %)"))
  hy = raw["G2"]["hysteresis"]
  figs.append(_fig("G2.hysteresis", "hysteresis of joint 2 (equivalent Coulomb torque), lowest and highest F_st", "N m",
                   [None, None], [hy[0], hy[-1]], f"bushing friction grows with load (joint_mu {float(p.joint_mu):g}); "
                   "the thesis reports hysteresis growing with stiffness, without a number"))
  return figs, raw


def g6(p: GripperParams) -> tuple[list, dict]:
  """Exp. 6 (G6): the remote sensing of q2 (Eqs. 12-13), slow and fast motion.
  Returns (figures rows, raw)."""
  raw, figs = {}, []
  g6 = {}
  for name, period in (("slow", 10.0), ("fast", 2.0)):
    t, err = protocols.g6(p, period)
    g6[name] = {"max_deg": float(np.degrees(jnp.max(jnp.abs(err)))), "mean_deg": float(np.degrees(jnp.mean(jnp.abs(err)))),
                "t": np.asarray(t).tolist(), "err_deg": np.degrees(np.asarray(err)).tolist()}
  tens = {t: float(np.degrees(jnp.mean(jnp.abs(protocols.g6(p, 10.0, tension=t)[1])))) for t in (10.0, 40.0, 70.0)}
  raw["G6"] = dict(g6, by_tension=tens)
  figs.append(_fig("G6.slow", "largest q2 remote-sensing error, slow motion (10 s period)", "deg", PAPER["G6.slow"],
                   g6["slow"]["max_deg"], "error sources modelled: 7 deg outlet, one-cycle delay, 14-bit encoders, line stretch "
                   f"(tendon_k {float(p.tendon_k):g} N/m) and plate bending (plate_k {float(p.plate_k):g} N/m) under the "
                   f"routing's direction-dependent tension, differential friction (diff_mu {float(p.diff_mu):g}), "
                   f"knot slip ({1e3 * float(p.knot_slip):g} mm)"))
  figs.append(_fig("G6.fast", "largest q2 remote-sensing error, fast motion (2 s period)", "deg", PAPER["G6.fast"],
                   g6["fast"]["max_deg"], ""))
  figs.append(_fig("G6.mean", "mean absolute q2 error, slow motion", "deg", PAPER["G6.mean"], g6["slow"]["mean_deg"],
                   "no trend with tension: " + ", ".join(f"{k:g} N {v:.2f}" for k, v in tens.items())))
  return figs, raw


STEPS = (("CAM", _cam), ("G1", _g1), ("G3", _g3), ("G4", _g4), ("G5", _g5), ("G2", _g2), ("G6", g6))  # in order


def run(p: GripperParams, seed: int, progress=None):
  """The thesis's protocols in order -> (figures rows, raw results, wall seconds per protocol)."""
  del seed  # the gripper protocols draw no noise: the same parameters give the same numbers
  timings, raw, figs = {}, {}, []
  fmax = max(protocols.G1_FORCES)
  springs.require_travel(p, jnp.array([fmax, fmax, 2 * fmax]), f"G1's {fmax:g} N co-contraction")
  bar = progress_.bar(progress, total=len(STEPS), desc="gripper protocols", unit="protocol")
  for name, step in STEPS:
    t0 = time.perf_counter()
    rows, step_raw = step(p)
    figs += rows
    raw.update(step_raw)
    timings[name] = time.perf_counter() - t0
    bar.update(1)
  bar.close()
  return figs, raw, timings
