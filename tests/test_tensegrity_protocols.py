"""The paper's protocols: T2's bandwidth read-off, determinism by seed, and `tendonsim reproduce`."""

import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from command import tendonsim
from jaxtensegrity import model, protocols


def test_bandwidth_of_first_order_lowpass():
  fc = 7.0
  f = jnp.asarray(protocols.T2_FREQS)
  db = -10 * jnp.log10(1 + (f / fc) ** 2) + 10 * jnp.log10(1 + (f[0] / fc) ** 2)
  bw = float(protocols.bandwidth_3db(f, db))
  assert abs(bw - fc) / fc < 0.01, f"-3 dB read-off {bw:.3f} Hz for a {fc} Hz first-order low-pass"
  assert np.isnan(float(protocols.bandwidth_3db(f, 0 * db))), "a flat response has no -3 dB crossing"


@pytest.mark.slow
def test_t2_same_seed_same_numbers(design):
  p = protocols.t2_params(design)
  m = model.put_model(p)
  run = jax.jit(lambda key: protocols.t2_magnitude(p, m, key, jnp.array([2.0, 9.0]), 2.0, protocols.T2Drive(settle=1.0)))
  a, b, c = run(jax.random.PRNGKey(3)), run(jax.random.PRNGKey(3)), run(jax.random.PRNGKey(4))
  np.testing.assert_array_equal(np.asarray(a[0]), np.asarray(b[0]), err_msg="same seed, same magnitudes")
  assert not np.array_equal(np.asarray(a[0]), np.asarray(c[0])), "another seed draws other EM noise"
  assert np.all(np.asarray(a[1]) > 0.5), "no tendon goes slack at 2 N pretension and 1 mm amplitude"


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
  out = tmp_path_factory.mktemp("rep") / "out"
  rc = tendonsim(["reproduce", "--mechanism", "tensegrity", "--params", "design", "--out", str(out), "--no-progress",
                  "--seed", "1"])
  assert rc == 0
  return out


@pytest.mark.slow
def test_reproduce_writes_figures(reproduced):
  doc = json.loads((reproduced / "figures.json").read_text())
  meta = doc["meta"]
  for key in ("version", "git_commit", "params", "seed", "wall_time_s"):
    assert key in meta, f"meta.{key}"
  assert meta["params"]["name"] == "design" and len(meta["params"]["hash"]) == 16 and meta["seed"] == 1
  assert set(meta["wall_time_s"]) >= {"T1", "T2"}
  figs = {f["id"]: f for f in doc["figures"]}
  for f in figs.values():
    assert set(f) >= {"id", "quantity", "units", "paper", "sim", "rel_diff", "params", "note"}, f["id"]
  t1 = figs["T1"]
  assert t1["x"]["values"] == [3.0, 6.0, 9.0, 12.0] and t1["paper"][0] == 0.2873 and t1["paper"][3] == 0.3554
  assert all(0.05 < k < 5.0 for k in t1["sim"]), f"T1 stiffness in a physical range (N/mm): {t1['sim']}"
  assert np.all(np.diff(t1["sim"]) > 0), "stiffness rises with tension (paper §3.1)"
  assert abs(t1["rel_diff"][0] - (t1["sim"][0] - 0.2873) / 0.2873) < 1e-12
  assert figs["T2"]["paper"] == 11.0 and figs["T2"]["sim"] is not None and 1.0 < figs["T2"]["sim"] < 15.0
  assert all(f["verdict"] in ("met", "missed") for i, f in figs.items() if i != "T2.bode"), "every figure judged"
  assert figs["T4"]["document"] == "< 6" and figs["T4"]["rel_diff"] is None, "T4 is a bound"
  for png in ("t1_force_deflection.png", "t2_bode.png"):
    assert (reproduced / png).stat().st_size > 10_000, png
  report = (reproduced / "report.md").read_text()
  assert "0.2873" in report and "11 Hz" in report and "Why the gap" in report


@pytest.mark.slow
def test_reproduce_writes_the_figures_of_before_the_interface_refactor(reproduced):
  """Issue 32: `tendonsim reproduce` at this seed writes 1572211's figures value for value (tests/data)."""
  from tendonsim import compare
  before = json.loads((pathlib.Path(__file__).parent / "data" / "figures_1572211_tensegrity_design_seed1.json")
                      .read_text())
  now = json.loads((reproduced / "figures.json").read_text())
  assert compare.differences(before, now, rtol=1e-9) == [], "figures.json differs from 1572211's"


@pytest.mark.slow
def test_reproduce_writes_crossval(reproduced):
  """crossval.json (sysid.crossval) beside figures.json: the T1 fold with its held-out rows, both errors, the
  parameters the remaining data leave at design values; the in-sample error is the one figures.json gives for the
  calibrated set (the row built by jaxtensegrity.figures.t1, as reproduce builds it), to 1e-12."""
  from jaxtensegrity import figures as tfigures
  from tendonsim import registry
  from tendonsim.sysid import crossval
  cv = json.loads((reproduced / "crossval.json").read_text())["tensegrity"]
  (fold,) = cv["folds"]
  assert fold["held_out"] == "T1" and fold["refit"]["data"] == {}, "T1 is the joint's only bench figure"
  assert fold["refit"]["undetermined"] == ["spring_k", "d_fix", "mu_sheath"] and fold["refit"]["fitted"] == []
  assert {r["row"] for r in cv["table"]} == {"T1", "T1.gain"}, "T1.gain rests on T1's data alone: held out with it"
  calibrated = registry.get("tensegrity").load_params("calibrated")[0]
  held_set = crossval.paper.start("tensegrity", crossval.paper.design("tensegrity"))  # design, r_distal 17.4 mm
  for k in ("spring_k", "d_fix"):
    assert fold["refit"]["parameters"][k] == float(np.mean(getattr(held_set, k))), f"T1 held out: {k} at its design value"
  for where, p, got in (("in-sample", calibrated, cv["fitted_rows"]), ("held-out", held_set, fold["errors"])):
    rows = []
    tfigures.t1(p, None, {}, {}, rows)  # the T1 and T1.gain rows of figures.json at p
    for f in rows:
      want = max(abs(d) for d in np.ravel(np.asarray(f["rel_diff"], dtype=float)) if np.isfinite(d))
      assert abs(got[f["id"]]["value"] - want) <= 1e-12, f"{where} {f['id']}: max |rel_diff| {want} vs crossval"
  doc = {f["id"]: f for f in json.loads((reproduced / "figures.json").read_text())["figures"]}
  mine = {f["id"]: f for f in crossval.statics_rows("tensegrity", registry.get("tensegrity").load_params("design")[0])}
  for rid in ("T1", "T1.gain"):  # the fixture runs the design set: crossval's rows are figures.json's
    assert np.allclose(mine[rid]["sim"], doc[rid]["sim"], rtol=1e-12, atol=0), f"{rid}: crossval's row != figures.json's"
  report = (reproduced / "report.md").read_text()
  assert "## Calibration hold-out" in report and "| tensegrity | T1 (figure) | T1 |" in report
  held = {e.get("fold"): e for e in cv["held_out"] if e["how"] == "run"}
  assert set(held) == {"r_distal", "arm_mass"} and all("design" in e["not_run"] for e in held.values()), \
      "the hold-out runs are made beside the calibrated set only: a design-set reproduction says so"
