"""Leave-one-figure-out cross-validation of the document calibrations (`sysid.paper`).

Each bench figure of a calibration (`paper.BENCH`: T1 for the joint, G1 and G3 for the gripper, and each row of a
figure with several) is held out in turn; the calibration is refitted from the design set on the remaining bench
data alone, and the held-out rows are predicted at the refit. A parameter that the remaining data do not
determine (its column of the residual's Jacobian is zero there, or no data remain) is not fitted: it keeps its
design value, and the fold says so. The error of a row is the one its criterion judges (`tendonsim.criteria`):
max |sim - doc| / |doc| for a relative tolerance, max |sim - doc| for an absolute one, over the elements the
document gives.

Only the statics figures take part (T1, T1.gain; G1.k1, G1.k2, G1.ratio, G3.20N, G3.90N): the dynamic ones
(T2-T5, Fig. 9, G2, G4-G6) are not evaluated at the refits. The open parameters (`paper.OPEN`: the joint's
r_distal, scanned on T3) are set before every fit and are not cross-validated.
"""

import jax
import numpy as np

from jaxgripper import figures as gfigures
from jaxgripper import protocols as gprot
from jaxtensegrity import figures as tfigures
from tendonsim import criteria, verdicts
from tendonsim import progress as progress_
from tendonsim.sysid import fit, paper

NULL_COLUMN = 1e-9  # a parameter's scaled Jacobian column below this fraction of the largest: not determined
DYNAMIC = {"tensegrity": "T2-T5 and Fig. 9 (closed-loop and dynamic runs): not evaluated at the refits",
           "gripper": "G2, G3.relax, G4-G6 (dynamic runs): not evaluated at the refits"}


# mechanism -> p -> its statics figures, as reproduce builds them
STATICS = {"tensegrity": lambda p: tfigures.t1_rows(tfigures.t1_stiffness(p)),
           "gripper": lambda p: gfigures.g1_rows(gfigures.g1_run(p)) + gfigures.g3_rows(gprot.g3(p))}


def statics_rows(mechanism: str, p) -> list[dict]:
  """The statics figures of `mechanism` at p (`STATICS`)."""
  return STATICS[mechanism](p)


def error(f) -> dict:
  """A row's error under its criterion: {"value", "quantity", "tolerance", "kind", "verdict"}."""
  c = verdicts.CRITERIA[f["id"]]
  ps = verdicts.pairs(f)
  if c.kind == "rel":
    value, quantity = max(abs(s - d) / abs(d) for s, d in ps), "max |sim - doc| / |doc|"
  elif c.kind == "abs":
    value, quantity = max(abs(s - d) for s, d in ps), "max |sim - doc|"
  else:
    raise ValueError(f"{f['id']}: a {c.kind} criterion has no error to cross-validate")
  return {"value": float(value), "quantity": quantity, "kind": c.kind, "tolerance": c.value,
          "verdict": verdicts.verdict(f, c)}


def _held_with(c: criteria.Criteria, held: tuple, data: dict, evaluated) -> list[str]:
  """The evaluated rows out of sample in a fold: the held rows, and every other row that is not bench data
  itself and shares no data (`tendonsim.targets` keys) with the bench rows left in."""
  keys = lambda r: set(c.rows[r].get("data", []))
  left = set().union(*(keys(r) for r in data)) if data else set()
  bench = set(data) | set(held)
  return [r for r in evaluated if r in held or (r not in bench and not keys(r) & left and
                                                 keys(r) & set().union(*(keys(h) for h in held)))]


def refit(mechanism: str, data: dict) -> dict:
  """The calibration of `mechanism` refitted from the design set (with `paper.OPEN`) on `data` ({row: document
  values}, `paper.bench_data`). Returns {"parameters" {name: value}, "fitted" [names], "undetermined" [names, at
  their design values], "not_identified" [fitted names without a 95 % interval], "chi2", "dof", "p_value"} and,
  under "set", the refitted parameter set."""
  names, bounds = paper.FITS[mechanism]
  p0 = paper.start(mechanism, paper.design(mechanism))
  items = fit.parse(type(p0), list(names), bounds)
  design = fit.values(p0, items)
  out = {"data": {r: list(v) for r, v in data.items()}, "undetermined": list(names), "fitted": [],
         "not_identified": [], "chi2": None, "dof": None, "p_value": None}
  if data:
    theta0 = fit.start_inside(items, design)
    _, J = jax.jit(fit.value_and_jacobian(paper.residual(mechanism, p0, items, data)))(theta0)
    col = np.linalg.norm(np.asarray(J) * np.where(theta0 != 0, np.abs(theta0), 1.0), axis=0)
    determined = col > NULL_COLUMN * col.max()
    fitted_names = [it.name for it, d in zip(items, determined) if d]
    out["undetermined"] = [it.name for it, d in zip(items, determined) if not d]
    summary, q = paper.fit_target(mechanism, p0, fitted_names, {n: bounds[n] for n in fitted_names},
                                  lambda p, its: paper.residual(mechanism, p, its, data))
    out.update(fitted=fitted_names, chi2=summary["chi2"], dof=summary["dof"], p_value=summary["p_value"],
               not_identified=[n for n, h in zip(summary["names"], summary["ci95"]) if not np.isfinite(h)])
  else:
    q = p0
  out["parameters"] = dict(zip([it.name for it in items], fit.values(q, items).tolist()))
  out["design"] = dict(zip([it.name for it in items], design.tolist()))
  out["set"] = q
  return out


def folds(mechanism: str) -> list[tuple[str, str, tuple]]:
  """(name, level, held-out rows): each document figure of the calibration, then each row of a figure with
  several."""
  out = [(fig, "figure", rows) for fig, rows in paper.BENCH[mechanism].items()]
  out += [(r, "row", (r,)) for rows in paper.BENCH[mechanism].values() if len(rows) > 1 for r in rows]
  return out


def shipped_fit(mechanism: str) -> dict:
  """The full calibration's statistics from sysid/data/paper_fit.json: its fitted values, the parameters it
  leaves without a 95 % interval or at a bound, chi^2, dof and p."""
  import json
  import os
  with open(os.path.join(os.path.dirname(__file__), "data", "paper_fit.json"), encoding="utf-8") as f:
    s = json.load(f)[mechanism]
  at_bound = [n for n, v, (lo, hi) in zip(s["names"], s["fitted"], s["bounds"]) if v <= lo or v >= hi]
  r, k, by_row = np.asarray(s["residuals_sigma"]), 0, {}
  for row, values in paper.bench_data(mechanism).items():  # the residual's order (`paper.residual`)
    by_row[row] = {"residuals_sigma": r[k:k + len(values)].tolist(), "chi2": float(r[k:k + len(values)] @ r[k:k + len(values)])}
    k += len(values)
  return {"parameters": dict(zip(s["names"], s["fitted"])), "misfit": by_row,
          "not_identified": [n for n, h in zip(s["names"], s["ci95"]) if h is None or h != h],
          "at_bound": at_bound, "chi2": s["chi2"], "dof": s["dof"], "p_value": s["p_value"]}


def run(mechanism: str, calibrated, progress=None) -> dict:
  """The leave-one-figure-out run of `mechanism`'s calibration. calibrated: the full calibration's set (the
  shipped calibrated.json), where the in-sample errors are taken. progress: a bar factory
  (`tendonsim.progress`).

  Returns {"bench": {figure: rows}, "fitted_rows": {row: in-sample error}, "folds": [{"held_out", "level",
  "rows" (held-out rows), "refit" (`refit`, without its set), "errors" {row: held-out error}}], "table": one line
  per (fold, held-out row) with both errors, "not_in_crossval"}."""
  c = criteria.load(criteria.path(mechanism))
  inside = {f["id"]: f for f in statics_rows(mechanism, calibrated)}
  fitted_rows = {rid: {**error(f), "sim": f["sim"], "basis": criteria.basis(c, rid)["basis"]}
                 for rid, f in inside.items() if rid in verdicts.CRITERIA}
  out_folds, table = [], []
  todo = folds(mechanism)
  bar = progress_.bar(progress, total=len(todo), desc=f"{mechanism} cross-validation", unit="fold")
  for name, level, held in todo:
    data = paper.bench_data(mechanism, leave_out=held)
    r = refit(mechanism, data)
    rows = {f["id"]: f for f in statics_rows(mechanism, r.pop("set"))}
    out_rows = _held_with(c, held, data, [rid for rid in rows if rid in fitted_rows])
    errors = {rid: {**error(rows[rid]), "sim": rows[rid]["sim"]} for rid in out_rows}
    out_folds.append({"held_out": name, "level": level, "rows": list(held), "refit": r, "errors": errors})
    for rid in out_rows:
      table.append({"held_out": name, "level": level, "row": rid, "quantity": errors[rid]["quantity"],
                    "tolerance": errors[rid]["tolerance"], "fitted_error": fitted_rows[rid]["value"],
                    "fitted_verdict": fitted_rows[rid]["verdict"], "held_out_error": errors[rid]["value"],
                    "held_out_verdict": errors[rid]["verdict"], "undetermined": r["undetermined"]})
    bar.update(1)
  bar.close()
  return {"mechanism": mechanism, "bench": {k: list(v) for k, v in paper.BENCH[mechanism].items()},
          "open": {k: v for k, v in paper.OPEN[mechanism].items()}, "full_fit": shipped_fit(mechanism),
          "fitted_rows": fitted_rows,
          "folds": out_folds, "table": table, "not_in_crossval": DYNAMIC[mechanism]}
