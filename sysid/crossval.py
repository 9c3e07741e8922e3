"""Leave-one-figure-out cross-validation of the document calibrations (`sysid.paper`).

Each bench figure of a calibration (`paper.BENCH`: T1 for the joint, G1 and G3 for the gripper, and each row of a
figure with several) is held out in turn; the calibration is refitted from the design set on the remaining bench
data alone, and the held-out rows are predicted at the refit. A parameter that the remaining data do not
determine (its column of the residual's Jacobian is zero there, or no data remain) is not fitted: it keeps its
design value, and the fold says so. The error of a row is the one its criterion judges (`tendonsim.criteria`):
max |sim - doc| / |doc| for a relative tolerance, max |sim - doc| for an absolute one, over the elements the
document gives.

Only the statics figures take part in the refits (T1, T1.gain; G1.k1, G1.k2, G1.ratio, G3.20N, G3.90N). The
other calibration entries of the criteria files (the joint's r_distal scanned on T3, T5's arm; the gripper's G6
error sources, Fig. 21's envelope case, ...) are fitted on one figure each, so leaving that figure out leaves no
data to fit them: each entry's `held_out` names the value its rows are predicted at instead (the documents' value,
or the design set's where they give none) with its source, or why there is none. The mechanism runs those figures
once at that value (its `held_out`); `dynamic` sets the held-out error beside the fitted one, row by row.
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
DYNAMIC = {"tensegrity": "T2-T5 and Fig. 9 (closed-loop and dynamic runs): not evaluated at the bench refits; the "
                         "closed-loop figures' own fits are held out under `held_out`",
           "gripper": "G2, G3.relax, G4-G6 (dynamic runs): not evaluated at the bench refits; the dynamic figures' own "
                      "fits are held out under `held_out`"}


# mechanism -> p -> its statics figures, as reproduce builds them
STATICS = {"tensegrity": lambda p: tfigures.t1_rows(tfigures.t1_stiffness(p)),
           "gripper": lambda p: gfigures.g1_rows(gfigures.g1_run(p)) + gfigures.g3_rows(gprot.g3(p))}


def statics_rows(mechanism: str, p) -> list[dict]:
  """The statics figures of `mechanism` at p (`STATICS`)."""
  return STATICS[mechanism](p)


def _finite(v) -> bool:
  return v is not None and bool(np.isfinite(v))


def error(f) -> dict:
  """A row's error under its criterion: {"value", "quantity", "tolerance", "kind", "verdict"}. rel: max |sim - doc|
  / |doc|; abs: max |sim - doc|; factor: max(sim / doc, doc / sim); max and min: the simulated value against the
  bound (the largest element for max, the smallest for min). value None where a simulated element is missing or
  not finite."""
  c = verdicts.CRITERIA[f["id"]]
  if c.kind in ("max", "min"):
    sims = f["sim"] if isinstance(f["sim"], (list, tuple)) else [f["sim"]]
    ok = all(_finite(s) for s in sims) and bool(sims)
    value = (max(sims) if c.kind == "max" else min(sims)) if ok else None
    quantity = f"sim ({'<' if c.kind == 'max' else '>='} {c.value:g})"
  else:
    ps = verdicts.pairs(f)
    ok = bool(ps) and all(_finite(s) for s, _ in ps)
    if c.kind == "rel":
      value, quantity = (max(abs(s - d) / abs(d) for s, d in ps) if ok else None), "max |sim - doc| / |doc|"
    elif c.kind == "abs":
      value, quantity = (max(abs(s - d) for s, d in ps) if ok else None), "max |sim - doc|"
    else:
      value = max(max(s / d, d / s) if s * d > 0 else float("inf") for s, d in ps) if ok else None
      value = None if value is not None and not np.isfinite(value) else value
      quantity = "max(sim / doc, doc / sim)"
  return {"value": None if value is None else float(value), "quantity": quantity, "kind": c.kind,
          "tolerance": c.value, "verdict": verdicts.verdict(f, c)}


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


def run(mechanism: str, calibrated, progress=None, held_out: dict | None = None) -> dict:
  """The leave-one-figure-out run of `mechanism`'s calibration. calibrated: the full calibration's set (the
  shipped calibrated.json), where the in-sample errors are taken. progress: a bar factory
  (`tendonsim.progress`). held_out: the mechanism's hold-out runs of its other calibration entries (`dynamic`).

  Returns {"bench": {figure: rows}, "fitted_rows": {row: in-sample error}, "folds": [{"held_out", "level",
  "rows" (held-out rows), "refit" (`refit`, without its set), "errors" {row: held-out error}}], "table": one line
  per (fold, held-out row) with both errors, "held_out" (`dynamic`), "not_in_crossval"}."""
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
          "folds": out_folds, "table": table, "held_out": dynamic(mechanism, held_out),
          "not_in_crossval": DYNAMIC[mechanism]}


def not_calibrated(params_name: str) -> dict | None:
  """A mechanism's `held_out` result for a reproduction of the set params_name other than the calibrated one (the
  fitted errors are the calibrated set's, so nothing is run), or None for the calibrated set."""
  if params_name == "calibrated":
    return None
  return {"figures": None, "runs": {}, "not_run": f"reproduce ran the set {params_name!r}: the fitted errors are the "
          "calibrated set's, so the hold-out runs are made beside `tendonsim reproduce --params calibrated` (the "
          "default) only"}


def held_out_entries(mechanism: str) -> list[dict]:
  """The criteria file's calibration entries with their `held_out` and the judged rows fitted on each (a row
  sharing the entry's data included, construction rows not): [{"parameters", "held_out", "rows"}]."""
  c = criteria.load(criteria.path(mechanism))
  out = []
  for e in c.calibration:
    rows = [rid for rid in c.rows if rid in c.judged and criteria.basis(c, rid)["basis"] == "fitted"
            and any(f["parameters"] == list(e["parameters"]) for f in criteria.fitted_on(c, rid))]
    out.append({"parameters": list(e["parameters"]), "held_out": dict(e.get("held_out") or {}), "rows": rows})
  return out


def held_out_spec(mechanism: str, fold: str) -> dict:
  """The `held_out` of the calibration entry whose run is named `fold` (its `value`, `source`, ...)."""
  for e in held_out_entries(mechanism):
    if e["held_out"].get("fold") == fold:
      return e["held_out"]
  raise KeyError(f"{mechanism}: no calibration entry is held out as {fold!r}")


def refit_open(mechanism: str, values: dict):
  """The calibration fitted on all its bench data (`paper.bench_data`) from the design set with the open
  parameters at `values` in place of `paper.OPEN`'s. Returns (the set, {"fitted": {name: value}, "open": values,
  "chi2", "p_value"})."""
  names, bounds = paper.FITS[mechanism]
  p0 = paper.design(mechanism)
  p0 = p0.replace(**{k: np.full_like(getattr(p0, k), v) for k, v in values.items()})
  data = paper.bench_data(mechanism)
  summary, q = paper.fit_target(mechanism, p0, names, bounds, lambda p, its: paper.residual(mechanism, p, its, data))
  return q, {"fitted": dict(zip(summary["names"], summary["fitted"])), "open": dict(values),
             "chi2": summary["chi2"], "p_value": summary["p_value"]}


def _row_errors(rid, fitted: dict, held: dict) -> dict:
  out = {}
  for key, rows in (("fitted", fitted), ("held_out", held)):
    if rid in rows:
      out[key] = {**error(rows[rid]), "sim": rows[rid]["sim"]}
  return out


def dynamic(mechanism: str, held_out: dict | None) -> list[dict]:
  """Every calibration entry beside what its rows give when it is left out. held_out: the mechanism's
  `held_out` result ({"figures": the calibrated set's figures.json rows or None, "runs": {fold: {"figures",
  "seconds", "set"}}, "not_run": why none ran or None}). An entry held out by "refit" points to the bench folds;
  one by "none" says why; one by "run" gives, per fitted row, the error at the fit (fitted) and at the held-out
  value (held_out), each under the row's criterion (`error`)."""
  held_out = held_out or {"figures": None, "runs": {}, "not_run": "no hold-out runs were asked for"}
  fitted = {f["id"]: f for f in held_out.get("figures") or []}
  out = []
  for e in held_out_entries(mechanism):
    h = e["held_out"]
    rec = {"parameters": e["parameters"], **h, "rows": {}}
    run = held_out.get("runs", {}).get(h.get("fold")) if h.get("how") == "run" else None
    if h.get("how") == "run" and run is None:
      rec["not_run"] = held_out.get("not_run") or "not run"
    held = {f["id"]: f for f in (run or {}).get("figures", [])}
    if h.get("how") != "refit":
      rec["rows"] = {rid: _row_errors(rid, fitted, held) for rid in e["rows"]}
    if run is not None:
      rec.update(seconds=run.get("seconds"), set=run.get("set", {}))
    out.append(rec)
  return out
