"""Runs the joint paper's protocols on a parameter set and assembles their figures."""

import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxtensegrity import model, protocols
from jaxtensegrity.params import JointParams
from tendonsim import progress as progress_
from tendonsim import targets

PAPER = targets.TENSEGRITY
SENSITIVITY = ("spring_k", "cable_k", "d_fix", "central_bend", "mu_hole", "r_distal")


def run(p: JointParams, seed: int, progress=None) -> tuple[list[dict], dict, dict]:
  """T1 and T2 on p (T2's sensor noise from seed). Returns (figures, raw results for plots and report, wall time
  per protocol). progress: a bar factory (`tendonsim.progress`)."""
  timings, raw, figures = {}, {}, []
  t1(p, progress, timings, raw, figures)
  t2(p, seed, progress, timings, raw, figures)
  return figures, raw, timings


# T1's push, compiled once per process (reproduce and `sysid.crossval` share it): the slope of one 5 mm push
_DEFLECTIONS = np.linspace(0.0, protocols.T1_DEFLECTION, 21)
push = jax.jit(lambda p, t: protocols.t1_push(p, t, jnp.array([1.0, 0.0, 0.0]), jnp.asarray(_DEFLECTIONS)))


def t1_stiffness(p: JointParams) -> np.ndarray:
  """T1's stiffness (N/m) at each of `protocols.T1_TENSIONS`, from `push`."""
  return np.array([float(push(p, t)[1]) for t in protocols.T1_TENSIONS])


def t1_rows(k) -> list[dict]:
  """The figures T1 (stiffness over tension) and T1.gain (the slope of K = c + d T) from the stiffness k (N/m) at
  each of `protocols.T1_TENSIONS`."""
  tm = protocols.tension_model(jnp.asarray(np.asarray(k) / 1e3), jnp.asarray(protocols.T1_TENSIONS))
  gain = float(tm["K_of_tension"][1])
  paper = [PAPER["T1"].get(t) for t in protocols.T1_TENSIONS]
  sim = (np.asarray(k) / 1e3).tolist()
  gain_paper = (PAPER["T1"][12.0] - PAPER["T1"][3.0]) / 9.0
  return [{
      "id": "T1", "quantity": "joint stiffness (least-squares slope of force over a 5 mm push)", "units": "N/mm",
      "x": {"name": "tendon tension", "units": "N", "values": list(protocols.T1_TENSIONS)},
      "paper": paper, "sim": sim, "rel_diff": [targets.rel_diff(s, q) for s, q in zip(sim, paper)],
      "params": {"push_direction_base": [1.0, 0.0, 0.0], "deflection_m": protocols.T1_DEFLECTION,
                 "points": 21, "fit_range_m": [protocols.T1_FIT_FROM, protocols.T1_DEFLECTION], "friction": "quasi-static, mobilised by sliding since the push began"},
      "note": f"paper gives the end points only ({PAPER['T1'][3.0]} at 3 N, {PAPER['T1'][12.0]} at 12 N)"}, {
      "id": "T1.gain", "quantity": "stiffness gain dK/dT (regression K = c + d T)", "units": "N/mm per N",
      "paper": gain_paper, "sim": gain, "rel_diff": targets.rel_diff(gain, gain_paper),
      "params": {}, "note": "paper value from its two end points"}]


def t1(p: JointParams, progress, timings: dict, raw: dict, figures: list) -> None:
  """T1's stiffness over tension, its gain, the sensitivities to six parameters (+10 %) and the frictionless
  stiffness, into raw["T1"], figures and timings["T1"]."""
  t0 = time.perf_counter()
  deflections = jnp.asarray(_DEFLECTIONS)
  rows = []
  bar = progress_.bar(progress, total=len(protocols.T1_TENSIONS), desc="T1 load-deflection", unit="tension")
  for tension in protocols.T1_TENSIONS:
    force, slope, icpt, eq = push(p, tension)
    rows.append((np.asarray(force), float(slope), float(icpt), eq))
    bar.set_postfix(T=f"{tension:g} N", K=f"{float(slope) / 1e3:.4f} N/mm")
    bar.update(1)
  bar.close()
  k = np.array([r[1] for r in rows])
  t1 = {"tensions": list(protocols.T1_TENSIONS), "deflection": np.asarray(deflections).tolist(),
        "force": [r[0].tolist() for r in rows], "stiffness": k.tolist(), "intercept": [r[2] for r in rows],
        "residual": float(max(float(jnp.max(r[3].residual_norm)) for r in rows)),
        "collapsed": [bool(jnp.any(r[3].collapsed)) for r in rows],
        "min_tension": [float(jnp.min(r[3].tension[:, :3])) for r in rows],
        "bend_deg": [float(np.degrees(r[3].bend[-1])) for r in rows]}
  tm = protocols.tension_model(jnp.asarray(k / 1e3), jnp.asarray(protocols.T1_TENSIONS))
  t1["tension_of_K"] = [float(v) for v in tm["tension_of_K"]]
  t1["K_of_tension"] = [float(v) for v in tm["K_of_tension"]]
  raw["T1"] = t1
  figures += t1_rows(k)

  # sensitivities: the same compiled push, parameters moved by +10 %
  bar = progress_.bar(progress, total=len(SENSITIVITY), desc="T1 sensitivities", unit="param")
  sens = {}
  for name in SENSITIVITY:
    v = getattr(p, name)
    moved = p.replace(**{name: np.asarray(v) * 1.1 if np.any(np.asarray(v) != 0) else np.asarray(v) + 0.01})
    k3 = float(push(moved, 3.0)[1])
    sens[name] = (k3 - k[0]) / k[0]
    bar.update(1)
  bar.close()
  t1["sensitivity_3N"] = sens
  no_friction = p.replace(mu_sheath=np.zeros(3), mu_hole=np.zeros(3))
  t1["stiffness_frictionless"] = [float(push(no_friction, t)[1]) for t in protocols.T1_TENSIONS]
  timings["T1"] = time.perf_counter() - t0


def t2(p: JointParams, seed: int, progress, timings: dict, raw: dict, figures: list) -> None:
  """T2's tip frequency response and -3 dB bandwidth, into raw["T2"], figures and timings["T2"]."""
  t0 = time.perf_counter()
  p2 = protocols.t2_params(p)
  m = model.put_model(p2)
  freqs = np.asarray(protocols.T2_FREQS)
  horizon = protocols.t2_horizon(protocols.T2_FREQS)
  key = jax.random.PRNGKey(seed)
  mag_fn = jax.jit(lambda p, m, key, f: protocols.t2_magnitude(p, m, key, f, horizon))
  chunks = np.array_split(freqs, 3)
  bar = progress_.bar(progress, total=len(freqs), desc="T2 frequency response", unit="freq")
  mags, tmins, bads = [], [], []
  for c in chunks:
    mg, tmn, bd = mag_fn(p2, m, key, jnp.asarray(c))
    mags.append(np.asarray(mg)); tmins.append(np.asarray(tmn)); bads.append(np.asarray(bd))
    bar.set_postfix(f=f"{c[-1]:g} Hz")
    bar.update(len(c))
  bar.close()
  r2 = protocols.t2_result(jnp.asarray(freqs), jnp.asarray(np.concatenate(mags)),
                           jnp.asarray(np.concatenate(tmins)), jnp.asarray(np.concatenate(bads)))
  bw = float(r2.bandwidth)
  t2 = {"freqs": freqs.tolist(), "magnitude_m": np.asarray(r2.magnitude).tolist(),
        "magnitude_db": np.asarray(r2.magnitude_db).tolist(), "bandwidth": bw,
        "min_tension": np.asarray(r2.min_tension).tolist(), "diverged": np.asarray(r2.diverged).tolist(),
        "peak_db": float(np.max(r2.magnitude_db)), "peak_hz": float(freqs[int(np.argmax(r2.magnitude_db))])}
  raw["T2"] = t2
  raw["motor_bandwidth_hz"] = float(p.motor_bandwidth)
  figures.append({
      "id": "T2", "quantity": "-3 dB bandwidth of the tip position", "units": "Hz",
      "paper": PAPER["T2"], "sim": bw if np.isfinite(bw) else None,
      "rel_diff": targets.rel_diff(bw, PAPER["T2"]) if np.isfinite(bw) else None,
      "params": {"pretension_N": 2.0, "slider_amplitude_m": 0.001, "tip_extension_m": 0.1,
                 "payload_kg": 0.015, "horizon_s": horizon},
      "note": "None: no -3 dB crossing below 15 Hz" if not np.isfinite(bw) else ""})
  figures.append({
      "id": "T2.bode", "quantity": "tip position magnitude re 0.1 Hz", "units": "dB",
      "x": {"name": "frequency", "units": "Hz", "values": freqs.tolist()},
      "paper": None, "sim": t2["magnitude_db"], "rel_diff": None, "params": {},
      "note": "the paper plots this curve (Fig. 5) without tabulating it"})
  timings["T2"] = time.perf_counter() - t0
