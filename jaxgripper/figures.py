"""Runs the gripper thesis's protocols on a parameter set and assembles their figures."""

import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxgripper import contact, friction, model, protocols, springs
from jaxgripper.params import GripperParams
from tendonsim import progress as progress_
from tendonsim import targets

PAPER = targets.GRIPPER


def _fig(fid, quantity, units, paper, sim, note="", params=None, x=None):
  rel = [targets.rel_diff(s, q) for s, q in zip(sim, paper)] if isinstance(sim, list) else targets.rel_diff(sim, paper)
  f = {"id": fid, "quantity": quantity, "units": units, "paper": paper, "sim": sim, "rel_diff": rel,
       "params": params or {}, "note": note}
  if x is not None:
    f["x"] = x
  return f


def run(p: GripperParams, seed: int, progress=None):
  del seed  # the gripper protocols draw no noise: the same parameters give the same numbers
  timings, raw, figs = {}, {}, []
  fmax = max(protocols.G1_FORCES)
  springs.require_travel(p, jnp.array([fmax, fmax, 2 * fmax]), f"G1's {fmax:g} N co-contraction")
  bar = progress_.bar(progress, total=6, desc="gripper protocols", unit="protocol")

  t0 = time.perf_counter()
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
  timings["CAM"] = time.perf_counter() - t0
  bar.update(1)

  t0 = time.perf_counter()
  g1 = jax.jit(protocols.g1)(p)
  k1, k2 = np.asarray(g1["k1"]), np.asarray(g1["k2"])
  raw["G1"] = {"forces": list(protocols.G1_FORCES), "k1": k1.tolist(), "k2": k2.tolist(), "dq": np.asarray(g1["dq"]).tolist(),
               "tau1": np.asarray(g1["tau1"]).tolist(), "tau2": np.asarray(g1["tau2"]).tolist(),
               "eq11": np.asarray(g1["eq11"]).tolist(), "autodiff": np.asarray(g1["autodiff"]).tolist()}
  x = {"name": "co-contraction tendon force", "units": "N", "values": list(protocols.G1_FORCES)}
  figs.append(_fig("G1.k1", "joint 1 stiffness range (min, max)", "N m/rad", list(PAPER["G1.k1"]),
                   [float(k1.min()), float(k1.max())], "least-squares slope over +-0.2 rad, joint friction off",
                   x=x))
  figs.append(_fig("G1.k2", "joint 2 stiffness range (min, max)", "N m/rad", list(PAPER["G1.k2"]),
                   [float(k2.min()), float(k2.max())], "", x=x))
  ratio = k1 / k2
  figs.append(_fig("G1.ratio", "stiffness ratio k1/k2 (min, max)", "1", list(PAPER["G1.ratio"]),
                   [float(ratio.min()), float(ratio.max())], "Eq. (11) gives exactly 2 at q1 = 0"))
  timings["G1"] = time.perf_counter() - t0
  bar.update(1)

  t0 = time.perf_counter()
  g3 = np.asarray(protocols.g3(p))
  along = {t: np.asarray(friction.along_route(p, t, 0.0)).tolist() for t in (20.0, 90.0)}
  raw["G3"] = {"eta": g3.tolist(), "along": along}
  for i, t in enumerate((20.0, 90.0)):
    figs.append(_fig(f"G3.{int(t)}N", f"tension efficiency at positions 2, 3, 4, spring at {t:g} N", "1",
                     list(PAPER["G3"][t]), g3[i].tolist(), "positions: after 2 wrist pulleys, after 2 double-wound "
                     "pulleys, at joint 2 (thesis Exp. 2)"))
  timings["G3"] = time.perf_counter() - t0
  bar.update(1)

  t0 = time.perf_counter()
  p4 = protocols.g4_params(p)
  y4 = float(protocols.g4_object_y(p4))
  m4 = model.put_model(p4, y4)
  d0 = protocols.g4_start(p4, m4, y4)
  _, tr = jax.jit(lambda q, d0, sp: protocols.closed_loop(q, m4, d0, sp, anchor=jnp.array([0.0, y4])))(
      p4, d0, protocols.g4_setpoints(p4))
  g4 = {k: float(v) for k, v in protocols.g4_metrics(tr).items()}
  x_end = np.asarray(springs.deflection_for(p4, tr.F[-1]))
  raw["G4"] = dict(g4, x_end=x_end.tolist(), travel=float(p4.spring_travel), t=np.asarray(tr.t).tolist(), contact=np.asarray(jnp.mean(tr.contact, axis=1)).tolist(),
                   q2=np.asarray(0.5 * (tr.qA[:, 1] + tr.qB[:, 1])).tolist(), k2=np.asarray(tr.k[:, 1]).tolist(),
                   F=np.asarray(tr.F).tolist(), qA=np.asarray(tr.qA[-1]).tolist(), obj=np.asarray(tr.obj[-1]).tolist())
  figs.append(_fig("G4.force", "pinch contact force at t = 15 s, 10 N setpoint", "N", PAPER["G4.force"],
                   g4["force_at_15s"], "thesis: the simulation holds 10 N (prototype 7.08 N)",
                   {"object": protocols.G4_OBJECT, "f_st_end_N": 25.0}))
  figs.append(_fig("G4.change", "largest contact-force change while stiffening, relative", "1", PAPER["G4.change_rel"],
                   g4["force_change_rel"], "thesis prototype +-0.65 N (9.2 %); thesis claims < 10 %"))
  figs.append(_fig("G4.k2_factor", "joint-2 stiffness factor over the ramp (Eq. 11)", "1", PAPER["G4.k_factor"],
                   g4["k2_factor"], "co-contraction ramp 0 -> 25 N on springs 1, 2 (50 N on spring 3), limited by spring 3's travel"))
  figs.append(_fig("G4.q2_dev", "largest joint-2 deviation while stiffening", "rad", PAPER["G4.q2_dev"],
                   g4["q2_deviation"], "thesis: < 0.025 rad"))
  timings["G4"] = time.perf_counter() - t0
  bar.update(1)

  t0 = time.perf_counter()
  m5 = model.put_model(p)
  hold = jax.jit(jax.vmap(lambda mass: protocols.g5_hold(p, m5, mass)[:4]))
  held, drop, cf, lost = (np.asarray(v) for v in hold(jnp.asarray(protocols.G5_MASSES)))
  _, _, grasp_f, _, (tr1, tr2) = jax.jit(lambda: protocols.g5_hold(p, m5, jnp.asarray(0.1)))()
  outlines = []
  for q, side in ((tr1.qA[-1], -1), (tr1.qB[-1], 1)):  # the grasp, just before release
    joints, (d1, _), (d2, _) = contact.frames(p, q, side)
    outlines.append(np.asarray(jnp.stack([joints[0], joints[1], joints[1] + (p.L2 + p.width) * d2])).tolist())
  heaviest = max([mm for mm, h in zip(protocols.G5_MASSES, held) if h], default=None)
  raw["G5"] = {"masses": list(protocols.G5_MASSES), "held": held.tolist(), "drop": drop.tolist(), "contact": cf.tolist(),
               "lost_after_s": lost.tolist(), "grasp_force": float(jnp.mean(tr1.contact[-1])),
               "contact_mu": float(p.contact_mu),
               "qA": np.asarray(tr2.qA[-1]).tolist(), "qB": np.asarray(tr2.qB[-1]).tolist(),
               "obj": np.asarray(tr1.obj[-1]).tolist(), "heaviest": heaviest, "outlines": outlines,
               "radius": float(protocols.G5_OBJECT["object_radius"])}
  figs.append(_fig("G5.mass", "heaviest object held after release (50 mm, 120 N/m cylinder)", "kg", PAPER["G5.mass"],
                   heaviest, "thesis value is the prototype's; None: no mass tried was held", x={"name": "mass tried", "units": "kg", "values": list(protocols.G5_MASSES)}))
  timings["G5"] = time.perf_counter() - t0
  bar.update(1)

  t0 = time.perf_counter()
  g6 = {}
  for name, period in (("slow", 10.0), ("fast", 2.0)):
    t, err = protocols.g6(p, period)
    g6[name] = {"max_deg": float(np.degrees(jnp.max(jnp.abs(err)))), "mean_deg": float(np.degrees(jnp.mean(jnp.abs(err)))),
                "t": np.asarray(t).tolist(), "err_deg": np.degrees(np.asarray(err)).tolist()}
  tens = {t: float(np.degrees(jnp.mean(jnp.abs(protocols.g6(p, 10.0, tension=t)[1])))) for t in (10.0, 40.0, 70.0)}
  raw["G6"] = dict(g6, by_tension=tens)
  figs.append(_fig("G6.slow", "largest q2 remote-sensing error, slow motion (10 s period)", "deg", PAPER["G6.slow"],
                   g6["slow"]["max_deg"], "error sources modelled: 7 deg outlet, one-cycle delay, 14-bit encoders"))
  figs.append(_fig("G6.fast", "largest q2 remote-sensing error, fast motion (2 s period)", "deg", PAPER["G6.fast"],
                   g6["fast"]["max_deg"], ""))
  figs.append(_fig("G6.mean", "mean absolute q2 error, slow motion", "deg", PAPER["G6.mean"], g6["slow"]["mean_deg"],
                   "no trend with tension: " + ", ".join(f"{k:g} N {v:.2f}" for k, v in tens.items())))
  timings["G6"] = time.perf_counter() - t0
  bar.update(1)
  bar.close()
  return figs, raw, timings
