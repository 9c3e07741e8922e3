"""The calibration's hold-out (sysid.crossval): a held-out figure never enters its refit, a parameter its remaining
data cannot determine keeps its design value, and the in-sample error is the one figures.json judges. That
reproduce writes crossval.json is checked beside the reproduce fixture (test_tensegrity_protocols.py)."""

import jax
import numpy as np
import pytest

from tendonsim import criteria, verdicts
from tendonsim.sysid import crossval, fit, paper


def _numbers(v):
  return [x for x in np.ravel(np.asarray(v, dtype=float)) if np.isfinite(x)]


@pytest.mark.parametrize("mechanism", ["tensegrity", "gripper"])
def test_no_held_out_row_enters_its_refit(mechanism):
  """Walks each fold's refit inputs: the data dict the residual is built from, and the residual's length (its
  blocks, by jax.eval_shape: nothing is compiled)."""
  c = criteria.load(criteria.path(mechanism))
  names, bounds = paper.FITS[mechanism]
  p0 = paper.start(mechanism, paper.design(mechanism))
  items = fit.parse(type(p0), list(names), bounds)
  full = paper.bench_data(mechanism)
  declared = next(e for e in c.calibration if e["where"].startswith("sysid/paper.py"))
  assert set(full) == set(declared["figures"]), \
      f"{mechanism}: sysid.paper BENCH rows {sorted(full)} != the criteria file's calibration {declared['figures']}"
  for row, values in full.items():  # each bench row's data are its document values
    target = [v for v in np.ravel(np.asarray(c.rows[row]["target"], dtype=float)) if np.isfinite(v)]
    assert set(target) <= set(values), f"{row}: fitted values {values} do not hold the document's {target}"
  for name, level, held in crossval.folds(mechanism):
    data = paper.bench_data(mechanism, leave_out=held)
    assert not set(held) & set(data), f"fold {name}: held-out rows {held} in the refit's data {sorted(data)}"
    assert set(data) == set(full) - set(held), f"fold {name}: the refit's data are the other bench rows"
    if data:
      n = jax.eval_shape(paper.residual(mechanism, p0, items, data), jax.numpy.zeros(len(items))).shape[0]
      assert n == sum(len(v) for v in data.values()) == sum(len(full[r]) for r in full if r not in held), \
          f"fold {name}: residual length {n} is not that of the remaining rows' data alone"


def test_a_held_out_figure_s_values_never_reach_its_refit(monkeypatch):
  """Gripper, G1 held out: the refit is the same (1e-12 relative, each parameter) when G1's document values are
  NaN, and the spring, which only G1 determines, keeps its design value exactly."""
  held = paper.BENCH["gripper"]["G1"]
  clean = crossval.refit("gripper", paper.bench_data("gripper", leave_out=held))
  for row in held:
    block = paper.BLOCKS["gripper"][row][1]
    monkeypatch.setitem(paper.BLOCKS["gripper"], row, (lambda: (float("nan"), float("nan")), block))
  poisoned = crossval.refit("gripper", paper.bench_data("gripper", leave_out=held))
  for k, v in clean["parameters"].items():
    assert np.isfinite(poisoned["parameters"][k]), f"{k}: a NaN in the held-out G1 reached the refit"
    assert poisoned["parameters"][k] == pytest.approx(v, rel=1e-12, abs=1e-15), f"refit {k} moved with G1's values"
  assert set(clean["data"]) == set(paper.BENCH["gripper"]["G3"]), f"the refit's data: {sorted(clean['data'])}"
  assert clean["undetermined"] == ["spring_a", "spring_b"], f"only G1 determines the spring: {clean['undetermined']}"
  for k in clean["undetermined"]:
    assert clean["parameters"][k] == clean["design"][k], f"{k} undetermined, so at its design value"
  assert not set(clean["undetermined"]) & set(clean["fitted"]), "an undetermined parameter is not fitted"
  assert clean["chi2"] is not None and clean["chi2"] >= 0.0


def test_error_is_the_criterion_s_quantity():
  """crossval.error: the max relative difference for a relative row, the max absolute one for an absolute row,
  over the document's elements only (T1's 6 and 9 N are not given), and the verdict figures.json gives."""
  t1 = {"id": "T1", "paper": [0.2873, None, None, 0.3554], "sim": [0.30, 9.9, 9.9, 0.3554]}
  e = crossval.error(t1)
  assert e["value"] == pytest.approx((0.30 - 0.2873) / 0.2873, rel=1e-12), "T1: max |sim - doc| / |doc|"
  assert e["verdict"] == verdicts.verdict(t1, verdicts.CRITERIA["T1"]) == "met"
  g3 = {"id": "G3.20N", "paper": [0.72, 0.61, 0.54], "sim": [0.70, 0.67, 0.54]}
  assert crossval.error(g3)["value"] == pytest.approx(0.06, abs=1e-12), "G3: max |sim - doc| (abs tolerance)"
  assert crossval.error(g3)["verdict"] == "missed", "0.06 beyond G3's +-0.05"


@pytest.mark.parametrize("mechanism", ["tensegrity", "gripper"])
def test_every_fitted_row_has_a_held_out_answer(mechanism):
  """Each calibration entry says how its rows are predicted with the fit left out (a bench refit, one run at a
  sourced value, or why there is none); every judged fitted row rests on such entries; each run has its own fold."""
  c = criteria.load(criteria.path(mechanism))
  entries = crossval.held_out_entries(mechanism)
  assert all(e["held_out"].get("how") in criteria.HELD_OUT for e in entries), "an entry without `held_out`"
  covered = {r for e in entries for r in e["rows"]}
  fitted = {r for r in c.judged if criteria.basis(c, r)["basis"] == "fitted"}
  assert fitted == covered, f"fitted rows on no calibration entry: {sorted(fitted - covered)}"
  folds = [e["held_out"]["fold"] for e in entries if e["held_out"]["how"] == "run"]
  assert len(folds) == len(set(folds)) and all(crossval.held_out_spec(mechanism, f)["value"] for f in folds)


def test_a_held_out_entry_without_its_source_is_one_line(tmp_path):
  import json
  doc = json.loads(open(criteria.path("tensegrity"), encoding="utf-8").read())
  doc["calibration"][1]["held_out"].pop("source")
  path = tmp_path / "criteria_tensegrity.json"
  path.write_text(json.dumps(doc))
  with pytest.raises(criteria.InputError, match=r"calibration\[1\]: `held_out.source` missing") as e:
    criteria.load(str(path))
  assert "\n" not in str(e.value)


def test_errors_of_bounds_and_factors():
  """crossval.error for the kinds beyond rel/abs: a factor row's largest factor either way, a bound's simulated
  value (largest against a max, smallest against a min), None for a missing value, with figures.json's verdict."""
  g6 = {"id": "G6.fast", "paper": 10.0, "sim": 3.5}
  assert crossval.error(g6)["value"] == pytest.approx(10.0 / 3.5, rel=1e-12) and crossval.error(g6)["verdict"] == "missed"
  gap = {"id": "G5.envelope_gap", "paper": None, "sim": -0.076}
  assert crossval.error(gap)["value"] == -0.076 and crossval.error(gap)["verdict"] == "missed"
  drop = {"id": "G5.envelope_drop", "paper": 0.01, "sim": None}
  assert crossval.error(drop)["value"] is None and crossval.error(drop)["verdict"] == "missed"


def test_dynamic_sets_each_runs_rows_beside_the_fitted_ones():
  """crossval.dynamic on stub runs: a run entry's rows carry the criterion's error at the fit and at the held-out
  value; an entry whose run is absent says why; a refit entry points to the bench folds; a none entry keeps why."""
  fitted = [{"id": "T5", "paper": 0.435, "sim": 0.438}, {"id": "T5.rigid_peak", "paper": 10.3894, "sim": 6.12}]
  runs = {"arm_mass": {"figures": [{"id": "T5", "paper": 0.435, "sim": 0.86},
                                   {"id": "T5.rigid_peak", "paper": 10.3894, "sim": 7.94}], "seconds": 1.0}}
  out = {tuple(e["parameters"]): e for e in crossval.dynamic("tensegrity", {"figures": fitted, "runs": runs,
                                                                           "not_run": None})}
  arm = out[("impulse_setup.arm_mass",)]
  assert arm["rows"]["T5"]["fitted"]["value"] == pytest.approx(0.003 / 0.435, rel=1e-9)
  assert arm["rows"]["T5"]["held_out"]["value"] == pytest.approx(0.425 / 0.435, rel=1e-9)
  assert arm["rows"]["T5"]["held_out"]["verdict"] == "missed" and arm["source"]
  assert out[("r_distal",)]["not_run"] == "not run", "no run given for the r_distal fold"
  assert out[("spring_k", "d_fix", "mu_sheath")]["rows"] == {}, "the bench fit is held out by the refits"
  assert out[("scan_setup.rise",)]["why"], "an entry with nothing to hold out says why"


@pytest.mark.parametrize("mechanism", ["tensegrity", "gripper"])
def test_hold_out_runs_only_beside_the_calibrated_set(mechanism):
  """A reproduction of another set runs none of the hold-out runs (their fitted errors are the calibrated set's)
  and says so, in every run entry of crossval.json's held_out."""
  from tendonsim import registry
  from tendonsim.mechanism import ReproduceOptions
  assert crossval.not_calibrated("calibrated") is None
  got = registry.get(mechanism).held_out("design", [], 0, ReproduceOptions())
  assert got["runs"] == {} and "'design'" in got["not_run"]
  runs = [e for e in crossval.dynamic(mechanism, got) if e["how"] == "run"]
  assert runs and all(e["not_run"] == got["not_run"] and "held_out" not in str(e["rows"]) for e in runs)
