"""The criteria files (tendonsim/data/criteria_*.json): bad files rejected with one line, no tolerance wider than
before issue 31 without a dated reason, and a basis that no fit contradicts."""

import copy
import json

import numpy as np
import pytest

from tendonsim import criteria, targets, verdicts
from tendonsim.errors import InputError

# The tolerances on main at b1d61c7 (scripts/report.py's CRITERIA then): (kind, value).
BEFORE = {
    "T1": ("rel", 0.10), "T1.gain": ("rel", 0.25), "T2": ("rel", 0.20), "T3.mode1": ("rel", 0.35),
    "T3.mode2": ("rel", 0.35), "T3.reduction": ("min", 0.5), "T3.limit.mode1": ("max", 0.20),
    "T3.limit.mode2": ("max", 0.20), "T3.rise.mode1": ("min", 0.5), "T3.rise.mode2": ("min", 0.5),
    "T3.estimate.mode1": ("max", 0.30), "T3.estimate.mode2": ("max", 0.30), "T4": ("max", 6.0), "T5": ("rel", 0.30),
    "Fig9.rc": ("rel", 0.02), "Fig9.ol": ("max", 3.20), "Fig9.cl": ("max", 3.20), "CAM": ("max", 0.01),
    "G1.k1": ("rel", 0.10), "G1.k2": ("rel", 0.10), "G1.ratio": ("rel", 0.05), "G3.20N": ("abs", 0.05),
    "G3.90N": ("abs", 0.05), "G4.force": ("rel", 0.05), "G4.change": ("max", 0.10), "G4.k2_factor": ("rel", 0.01),
    "G4.q2_dev": ("max", 0.025), "G5.mass": ("min", 0.4), "G5.drop_400g": ("max", 0.01),
    "G5.offcentre_drop": ("max", 0.01), "G5.envelope_drop": ("max", 0.01), "G5.envelope_contact": ("min", 0.05),
    "G5.envelope_gap": ("min", 0.0), "G6.slow": ("factor", 2.0), "G6.fast": ("factor", 2.0), "G6.mean": ("factor", 2.0)}


@pytest.fixture(scope="module")
def shipped():
  return criteria.load_all()


def _doc(mechanism="gripper"):
  with open(criteria.path(mechanism), encoding="utf-8") as f:
    return json.load(f)


@pytest.mark.parametrize("row, field, value, needle", [
    ("G4.force", "source", None, "row G4.force: `source` missing"),
    ("G4.force", "source", "  ", "row G4.force: `source` missing"),
    ("G4.force", "value", "5 %", "row G4.force: `value` (the tolerance) must be a finite number, got '5 %'"),
    ("G1.k1", "value", True, "row G1.k1: `value` (the tolerance) must be a finite number"),
    ("G1.k1", "value", float("nan"), "row G1.k1: `value` (the tolerance) must be a finite number"),
    ("G6.slow", "value", 0.5, "row G6.slow: `value` 0.5 is not a factor tolerance"),
    ("G3.20N", "kind", "about", "row G3.20N: `kind` must be one of"),
    ("G2.k2", "target", "0.02-0.48", "row G2.k2: `target` must be a number"),
])
def test_a_bad_criteria_file_is_one_line_naming_row_and_field(tmp_path, row, field, value, needle):
  doc = _doc()
  if value is None:
    del doc["rows"][row][field]
  else:
    doc["rows"][row][field] = value
  bad = tmp_path / "criteria_gripper.json"
  bad.write_text(json.dumps(doc))
  with pytest.raises(InputError) as e:
    criteria.load(str(bad))
  msg = str(e.value)
  assert needle in msg and "\n" not in msg, f"a one-line error naming {row} and `{field}`: {msg!r}"


def test_a_history_line_says_when_and_why(tmp_path):
  doc = _doc("tensegrity")
  doc["history"].append({"date": "yesterday", "rows": ["T2"], "change": "+-20 % -> +-30 %", "why": "x"})
  with pytest.raises(InputError, match=r"history\[\d+\]: `date` must be YYYY-MM-DD"):
    criteria.parse(doc, "criteria_tensegrity.json")
  doc["history"][-1].update(date="2026-12-22", why="")
  with pytest.raises(InputError, match=r"history\[\d+\]: `why` missing"):
    criteria.parse(doc, "criteria_tensegrity.json")


def test_no_tolerance_wider_than_before_issue_31(shipped):
  judged = {rid: c for c in shipped.values() for rid, c in c.judged.items()}
  assert set(BEFORE) <= set(judged), f"rows judged at b1d61c7 no longer judged: {sorted(set(BEFORE) - set(judged))}"
  for rid, (kind, value) in BEFORE.items():
    c = judged[rid]
    assert c.kind == kind and c.value == value, \
        f"{rid}: tolerance {c.kind} {c.value} against {kind} {value} at b1d61c7 (a change needs a dated history line)"
  for rid in ("T5.joint_peak", "T5.rigid_peak", "G2.k2", "G4.force_relaxed"):
    assert rid in judged and judged[rid].source, f"{rid} is a judged row with its source (issue 31)"
  history = {r for c in shipped.values() for h in c.history for r in h["rows"]}
  assert set(judged) <= history, f"rows with no history line: {sorted(set(judged) - history)}"


def test_targets_are_the_documents_figures(shipped):
  """The criteria files' targets restate tendonsim.targets (the one place the documents' figures are written)."""
  t, g = targets.TENSEGRITY, targets.GRIPPER
  want = {"T1": [t["T1"][3.0], None, None, t["T1"][12.0]], "T2": t["T2"], "T3.mode1": t["T3.mode1"],
          "T3.mode2": t["T3.mode2"], "T5": t["T5.rigid_over_joint"], "T5.joint_peak": t["T5.joint"],
          "T5.rigid_peak": t["T5.joint"] * (1 + t["T5.rigid_over_joint"]), "Fig9.rc": t["Fig9.rc"],
          "Fig9.ol": t["Fig9.joint"], "T4": t["T4"], "G1.k1": list(g["G1.k1"]), "G1.ratio": list(g["G1.ratio"]),
          "G2.k2": list(g["G2.k2"]), "G3.90N": list(g["G3"][90.0]), "G4.force_relaxed": g["G4.force_prototype"],
          "G4.k2_factor": g["G4.k_factor"], "G6.fast": g["G6.fast"], "G5.mass": g["G5.mass"]}
  rows = {rid: c for c in shipped.values() for rid, c in c.judged.items()}
  for rid, v in want.items():
    np.testing.assert_allclose(np.array(rows[rid].target, float), np.array(v, float), rtol=1e-9,
                               err_msg=f"{rid}: the criteria file's target against tendonsim.targets")
  for rid, c in rows.items():
    if c.kind in ("rel", "abs", "factor"):
      assert shipped_data(shipped, rid), f"{rid}: compared with a document value, its `data` names none"
  keys = set(t) | set(g) | {"Fig21.offcentre", "Fig21.envelope"}
  for c in shipped.values():
    for rid, row in c.rows.items():
      assert set(row.get("data", [])) <= keys, f"{rid}: data names no document figure: {row['data']}"


def shipped_data(shipped, rid):
  return next(c.rows[rid].get("data", []) for c in shipped.values() if rid in c.rows)


def _numbers(v):
  if isinstance(v, dict):
    return [x for w in v.values() for x in _numbers(w)]
  if isinstance(v, (list, tuple)):
    return [x for w in v for x in _numbers(w)]
  return [float(v)] if isinstance(v, (int, float)) else []


def test_no_predicted_row_rests_on_a_fit_of_its_data(shipped):
  """Walks sysid.paper's fit inputs (its *_PAPER constants) back to the documents' figures they are, and every
  calibration entry's figures to their data: a row marked predicted whose data entered a fit fails."""
  from tendonsim.sysid import paper
  fed = set(x for name in dir(paper) if name.endswith("_PAPER") for x in _numbers(getattr(paper, name)))
  fits = {"tensegrity": (targets.TENSEGRITY, paper.TENSEGRITY_FIT + tuple(paper.TENSEGRITY_OPEN)),
          "gripper": (targets.GRIPPER, paper.GRIPPER_FIT)}
  for mech, (table, names) in fits.items():
    c = shipped[mech]
    used = {k for k, v in table.items() if _numbers(v) and set(_numbers(v)) <= fed}
    assert used, f"{mech}: no document figure found among sysid.paper's fit inputs"
    declared = {n for e in c.calibration for n in e["parameters"]}
    assert set(names) <= declared, f"{mech}: sysid.paper fits {sorted(set(names) - declared)}, not in the calibration table"
    for rid, row in c.rows.items():
      b = criteria.basis(c, rid)
      if set(row.get("data", [])) & used:
        assert b["basis"] != "predicted", f"{rid} marked predicted; its data {sorted(set(row['data']) & used)} feed sysid.paper"
        got = {n for e in b["fitted_on"] for n in e["parameters"]}
        assert set(paper.TENSEGRITY_FIT if mech == "tensegrity" else paper.GRIPPER_FIT) <= got, (rid, got)
    for e in c.calibration:
      data = set().union(*(set(c.rows[f].get("data", [])) for f in e["figures"]))
      for rid, row in c.rows.items():
        if rid in e["figures"] or set(row.get("data", [])) & data:
          assert criteria.basis(c, rid)["basis"] != "predicted", \
              f"{rid} marked predicted; {', '.join(e['parameters'])} was fitted on data it shares ({e['how'][:60]})"


def test_basis_counts_and_the_judged_rows(shipped):
  """At least 10 judged rows are predictions; T5's arm (fitted to the ratio) makes the ratio fitted, the joint's own
  peak not; the fitted rows name what was fitted on them."""
  assert verdicts.CRITERIA == {rid: c for c in shipped.values() for rid, c in c.judged.items()}, \
      "the report reads its criteria from the files alone"
  kinds = {rid: criteria.basis(c, rid)["basis"] for c in shipped.values() for rid in c.judged}
  predicted = sorted(r for r, k in kinds.items() if k == "predicted")
  assert len(predicted) >= 10, f"predicted judged rows: {predicted}"
  t = shipped["tensegrity"]
  assert kinds["T5"] == "fitted" and kinds["T5.rigid_peak"] == "fitted" and kinds["T5.joint_peak"] == "predicted"
  assert kinds["Fig9.rc"] == "construction" and kinds["CAM"] == "construction" and kinds["G1.ratio"] == "fitted"
  assert "r_distal" in criteria.basis(t, "T3.mode1")["fitted_on"][0]["parameters"]
  g = verdicts.judged({"id": "G4.force_relaxed", "quantity": "q", "units": "N", "paper": 7.08, "sim": 9.45,
                     "rel_diff": None, "params": {}, "note": ""})
  assert g["verdict"] == "missed" and g["basis"] == "predicted" and g["tolerance"]["value"] == 0.65, \
      f"9.45 N is 2.37 N from the prototype's 7.08, beyond its +-0.65 N: {g['verdict']}"
  with pytest.raises(InputError, match="G4.force_relaxed: document value 7.5 is not the criteria file's target 7.08"):
    verdicts.judged(dict(g, paper=7.5))
  figs = [dict(g), verdicts.judged({"id": "T2", "quantity": "q", "units": "Hz", "paper": 11.0, "sim": 12.0,
                                  "rel_diff": None, "params": {}, "note": ""})]
  assert verdicts.basis_line(figs) == "predicted 2 (1 met, 1 missed).", verdicts.basis_line(figs)
