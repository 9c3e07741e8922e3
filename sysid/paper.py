"""Fits to the documents' reported figures (`tendonsim sysid --target paper`).

Tensegrity: T1, the stiffness at 3 and 12 N (`tendonsim.targets`); the paper
regresses stiffness on tension linearly, so its line gives the targets at 6 and
9 N. Gripper: G1's stiffness ranges (joints 1 and 2 at 10 and 110 N) and G3's
efficiencies (positions 2-4 at 20 and 90 N). Residuals are divided by a
tolerance that plays the role of the measurement noise.

The bench data are declared once, in BENCH (document figure -> figures.json rows), with one residual block per row
(BLOCKS); a fit sees only the rows it is given (`residual`), which `sysid.crossval` uses to hold each out.
"""

import json
import os

import jax
import jax.numpy as jnp
import numpy as np

from jaxgripper import protocols as gprot
from jaxtensegrity import protocols as tprot
from tendonsim.sysid import fit
from tendonsim import targets

T1_PAPER = (targets.TENSEGRITY["T1"][3.0], targets.TENSEGRITY["T1"][12.0])  # N/mm at 3 and 12 N
T1_SIGMA = 0.002  # N/mm: the last digit the paper reports, with margin
G1_PAPER = {"k1": targets.GRIPPER["G1.k1"], "k2": targets.GRIPPER["G1.k2"]}  # N m/rad at 10 and 110 N
G1_SIGMA = 0.02  # relative
G3_PAPER = (targets.GRIPPER["G3"][20.0], targets.GRIPPER["G3"][90.0])  # at 20 and 90 N
G3_SIGMA = 0.01  # absolute efficiency

TENSEGRITY_FIT = ("spring_k", "d_fix", "mu_sheath")
# The fixation radius, which T1 cannot determine (a narrower rim trades against a stiffer spring there), chosen
# from a scan of the closed loop (a tuning of an open parameter, not an identification): it sets how far the
# distal frame translates rather than tilts under a transverse push, so whether z = g(R) sees the push. 17.4 mm
# is the radius of the rescan (after the loop's hold and command top) at which mode 1's T3 RMSE lay within 35 %
# of the paper's on each of 8 noise seeds; the scans, their seed spread and the sheath friction T1 forces to 0
# are in docs/results.md, "The fixation radius from T3".
TENSEGRITY_OPEN = {"r_distal": 0.0174}  # m
TENSEGRITY_BOUNDS = {"spring_k": (100.0, 5000.0), "d_fix": (0.020, 0.045), "mu_sheath": (0.0, 0.3)}
GRIPPER_FIT = ("spring_a", "spring_b", "constant_loss[0:2]", "constant_loss[2:4]", "constant_loss[4:8]", "bushing_mu", "pin_mu")
GRIPPER_BOUNDS = {"spring_a": (1e3, 2e5), "spring_b": (0.0, 5e3), "constant_loss[0:2]": (0.0, 10.0),
                  "constant_loss[2:4]": (0.0, 10.0), "constant_loss[4:8]": (0.0, 10.0), "bushing_mu": (1e-4, 0.5),
                  "pin_mu": (0.0, 0.5)}


# The calibration data, declared once: per mechanism, each document figure a bench would give (its bench curve)
# and the figures.json rows whose document values are its data points. `fit_documents` fits on these alone;
# `sysid.crossval` holds each out in turn. The criteria files' calibration entry for this fit names the same rows.
BENCH = {"tensegrity": {"T1": ("T1",)},
         "gripper": {"G1": ("G1.k1", "G1.k2"), "G3": ("G3.20N", "G3.90N")}}
G1_FIT_FORCES = (10.0, 110.0)  # N, the co-contractions of G1's two ends


def t1_targets():
  lo, hi = T1_PAPER
  return jnp.array([lo + (t - 3.0) * (hi - lo) / 9.0 for t in tprot.T1_TENSIONS])


def _t1_block(q, target):
  """T1's stiffness at T1_TENSIONS against target (N/mm, (4,)), in units of T1_SIGMA."""
  deflections = jnp.linspace(0.0, tprot.T1_DEFLECTION, 21)
  d = jnp.array([1.0, 0.0, 0.0])
  k = jax.vmap(lambda t: tprot.t1_push(q, t, d, deflections)[1])(jnp.asarray(tprot.T1_TENSIONS))
  return (k / 1e3 - jnp.asarray(target)) / T1_SIGMA


def _g1_block(joint):
  def block(q, target):
    """G1's stiffness of one joint at G1_FIT_FORCES against target (N m/rad, (2,)), relative, in G1_SIGMA."""
    k = gprot.g1(q, forces=G1_FIT_FORCES)[joint]
    return (k - jnp.asarray(target)) / jnp.asarray(target) / G1_SIGMA
  return block


def _g3_block(tension):
  def block(q, target):
    """G3's efficiencies at positions 2-4 with the spring at `tension` against target ((3,)), in G3_SIGMA."""
    return (gprot.g3(q, tensions=(tension,))[0] - jnp.asarray(target)) / G3_SIGMA
  return block


# figures.json row -> (its document values as the fit uses them, the residual block (q, target) -> r)
BLOCKS = {
    "tensegrity": {"T1": (lambda: t1_targets(), _t1_block)},
    "gripper": {"G1.k1": (lambda: G1_PAPER["k1"], _g1_block("k1")), "G1.k2": (lambda: G1_PAPER["k2"], _g1_block("k2")),
                "G3.20N": (lambda: G3_PAPER[0], _g3_block(20.0)), "G3.90N": (lambda: G3_PAPER[1], _g3_block(90.0))},
}


def bench_rows(mechanism: str) -> tuple:
  """The figures.json rows the calibration of `mechanism` fits on, in the order of its residual."""
  return tuple(r for rows in BENCH[mechanism].values() for r in rows)


def bench_data(mechanism: str, leave_out=()) -> dict:
  """{row: its document values (a tuple of floats)} for the bench rows of `mechanism` not in leave_out: the data
  a fit of `residual` sees."""
  return {r: tuple(float(v) for v in np.ravel(np.asarray(BLOCKS[mechanism][r][0]())))
          for r in bench_rows(mechanism) if r not in leave_out}


def residual(mechanism: str, p, items, data: dict):
  """theta -> the residuals of `data` ({row: document values}, `bench_data`) in their noise units, stacked in
  the order of `bench_rows`. A row not in data contributes nothing."""
  blocks = [(BLOCKS[mechanism][r][1], jnp.asarray(data[r])) for r in bench_rows(mechanism) if r in data]

  def res(theta):
    q = fit.apply(p, items, theta)
    return jnp.concatenate([block(q, target) for block, target in blocks])
  return res


def tensegrity_residual(p, items):
  """theta -> T1 residuals (4,), in units of T1_SIGMA."""
  return residual("tensegrity", p, items, bench_data("tensegrity"))


def gripper_residual(p, items):
  """theta -> G1 (4) and G3 (6) residuals."""
  return residual("gripper", p, items, bench_data("gripper"))


def shipped_fit(mechanism: str) -> dict:
  """The shipped fit of `mechanism` to the documents (data/paper_fit.json): names, fitted values, intervals,
  covariance."""
  with open(os.path.join(os.path.dirname(__file__), "data", "paper_fit.json")) as f:
    return json.load(f)[mechanism]


def perturbation_sigmas(names=TENSEGRITY_FIT):
  """Relative 1-sigma of each fitted tensegrity parameter from the shipped fit's 95 % intervals
  (data/paper_fit.json; independent draws), for `jaxtensegrity.scenarios.draw`'s perturb_sigma."""
  fit_ = shipped_fit("tensegrity")
  sig = []
  for n in names:
    i = fit_["names"].index(n)
    value, half = fit_["fitted"][i], fit_["ci95"][i]
    # not perturbed: a parameter the fit leaves without an interval (NaN, stored as null: at a zero bound or
    # unidentifiable), or one fitted to exactly 0 (a relative draw of 0 stays 0)
    sig.append(0.0 if value == 0.0 or half is None or half != half else half / 1.96 / abs(value))
  return tuple(sig)


def fit_target(mechanism: str, p, names, bounds, make_residual, *, iterations: int = 40, on_step=None):
  """Levenberg-Marquardt fit of the parameters `names` of p to the documents' figures (`make_residual(p, items)`),
  from p (moved inside its bounds). on_step(step, parameters, cost) after each accepted step.
  Returns (summary dict: names, initial, fitted, ci95, corr, eig, directions, residuals_sigma, cost history,
  seconds, bounds; the fitted parameters)."""
  import time

  items = fit.parse(type(p), list(names), bounds)
  theta0 = fit.start_inside(items, fit.values(p, items))
  res = make_residual(p, items)

  def callback(k, z, cost):
    if on_step is not None:
      on_step(k, fit.apply(p, items, fit.decode(items, z)), cost)

  t0 = time.perf_counter()
  z, history = fit.levenberg_marquardt(lambda z: res(fit.decode(items, z)), fit.encode(items, jnp.asarray(theta0)),
                                       iterations=iterations, callback=callback)
  theta = np.asarray(fit.decode(items, z))
  fitted = fit.apply(p, items, jnp.asarray(theta))
  stats = fit.statistics(res, jnp.asarray(theta))
  return {"mechanism": mechanism, "names": [it.name for it in items], "initial": fit.values(p, items).tolist(),
          "fitted": theta.tolist(), "ci95": stats["ci95"].tolist(), "corr": stats["corr"].tolist(),
          "eig": stats["eig"].tolist(), "directions": stats["directions"].tolist(),
          "residuals_sigma": stats["r"].tolist(), "chi2": stats["chi2"], "dof": stats["dof"],
          "reduced_chi2": stats["reduced_chi2"], "p_value": stats["p_value"],
          "cost": history, "seconds": time.perf_counter() - t0,
          "bounds": [[it.lo, it.hi] for it in items]}, fitted


FITS = {"tensegrity": (TENSEGRITY_FIT, TENSEGRITY_BOUNDS), "gripper": (GRIPPER_FIT, GRIPPER_BOUNDS)}  # names, bounds


OPEN = {"tensegrity": TENSEGRITY_OPEN, "gripper": {}}  # set before the fit, not by its bench data


def design(mechanism: str):
  """The design set of `mechanism` (`jaxtensegrity.params.design`, `jaxgripper.params.design`)."""
  from jaxgripper import params as gparams
  from jaxtensegrity import params as tparams
  return {"tensegrity": tparams.design, "gripper": gparams.design}[mechanism]()


def start(mechanism: str, p):
  """The set a fit of `mechanism` starts from: p with its open parameters (OPEN) set, which no bench figure of
  this fit determines."""
  return p.replace(**{k: np.full_like(getattr(p, k), v) for k, v in OPEN[mechanism].items()})


def fit_documents(on_step=None) -> dict:
  """Both mechanisms' design sets fitted to the documents' figures (`fit_target` on `bench_data`): {mechanism:
  (summary, fitted parameters)}. on_step(mechanism, step, parameters, cost) after each accepted step."""
  cb = lambda mech: None if on_step is None else (lambda k, q, cost: on_step(mech, k, q, cost))
  out = {}
  for mech, (names, bounds) in FITS.items():
    p0 = design(mech)
    data = bench_data(mech)
    summary, fitted = fit_target(mech, start(mech, p0), names, bounds,
                                 lambda p, items, m=mech, d=data: residual(m, p, items, d), on_step=cb(mech))
    summary["data"] = {r: list(v) for r, v in data.items()}
    if OPEN[mech]:
      summary["fixed"] = {k: {"design": float(getattr(p0, k)), "value": v} for k, v in OPEN[mech].items()}
    out[mech] = (summary, fitted)
  return out
