"""Small library functions that moved out of the command line: the registry, the chunked evaluation, the sweep
table, the statistics, the documents' figures, the feedback mode's one spelling."""

import jax.numpy as jnp
import numpy as np
import pytest


def test_registry_answers_for_both_mechanisms_under_the_same_names():
  from tendonsim import registry
  for name in ("tensegrity", "gripper"):
    m = registry.get(name)
    assert m.NAME == name and callable(m.reproduce) and callable(m.sweep) and callable(m.tune)
    assert m.params.design() is not None and hasattr(m.model, "mjcf"), name
  assert registry.get("gripper").GAINS == ("kp1", "kp2", "ramp_rate")
  with pytest.raises(ValueError, match="mechanism: expected one of tensegrity, gripper, got 'hand'"):
    registry.get("hand")


def test_chunked_equals_one_call_with_and_without_padding():
  from tendonsim import sweep
  batch = {"a": jnp.arange(10.0), "b": jnp.arange(20.0).reshape(10, 2)}
  shapes = []

  def fn(b):
    shapes.append(b["a"].shape[0])
    return {"s": b["a"] + b["b"].sum(axis=1), "pair": (b["a"] * 2, b["b"])}
  whole = fn(batch)
  for pad in (False, True):
    shapes.clear()
    out = sweep.chunked(fn, batch, 4, pad=pad)
    np.testing.assert_array_equal(out["s"], np.asarray(whole["s"]))
    np.testing.assert_array_equal(out["pair"][1], np.asarray(whole["pair"][1]))
    assert shapes == ([4, 4, 4] if pad else [4, 4, 2]), shapes


def test_sweep_table_reads_flags_as_booleans():
  from tendonsim import sweep
  study = sweep.SweepStudy(fn=None, scenarios=None, in_axes=0, config={}, columns={"amplitude": np.array([1.0, 2.0])},
                           units={}, histograms=(), scatter={}, flag=("diverged", "diverged"), title="", meta={},
                           worst=None, trace=None, bool_rows=("diverged",))
  t = sweep.table(study, {"diverged": np.array([0, 1]), "x": np.array([3.0, 4.0])})
  assert list(t) == ["scenario", "amplitude", "diverged", "x"]
  assert t["diverged"].dtype == bool and t["scenario"].tolist() == [0, 1]


def test_paired_statistics_skip_unmeasured_scenarios():
  from tendonsim import stats
  d = stats.paired([1.0, 2.0, np.nan, 4.0], [2.0, 1.0, 3.0, 5.0])
  assert d["n"] == 3 and d["mean"] == pytest.approx(-1.0 / 3) and d["fraction_improved"] == pytest.approx(2 / 3)
  assert stats.spread([np.nan])["n"] == 0


def test_the_documents_figures_are_written_once():
  from tendonsim.sysid import paper
  from tendonsim import targets
  assert paper.T1_PAPER == (targets.TENSEGRITY["T1"][3.0], targets.TENSEGRITY["T1"][12.0]) == (0.2873, 0.3554)
  assert paper.G1_PAPER["k1"] == targets.GRIPPER["G1.k1"]
  assert targets.rel_diff(1.1, 1.0) == pytest.approx(0.1) and targets.rel_diff(None, 1.0) is None


def test_feedback_mode_has_one_spelling():
  from jaxtensegrity import control
  assert control.compensation("model") == 0.0 and control.compensation("compensated") == 1.0
  with pytest.raises(ValueError, match="mode: expected one of model, compensated, got 2"):
    control.compensation(2)


def test_library_errors_name_no_flag(tmp_path):
  from tendonsim import pytree_io
  from tendonsim.errors import OutputExists
  path = tmp_path / "x.json"
  path.write_text("{}")
  with pytest.raises(OutputExists) as e:
    pytree_io.write_atomic(str(path), "{}")
  assert "--" not in str(e.value) and e.value.action == "overwrite it"


def test_both_mechanisms_draw_scenarios_through_the_same_interface():
  """default_config() and scenarios(key, config) -> (batch, in_axes) as one jax.vmap takes them (no simulation)."""
  import jax

  from tendonsim import registry
  for name in registry.names():
    m = registry.get(name)
    cfg = m.default_config()
    assert cfg.horizon > 0, name
    batch, in_axes = m.scenarios(jax.random.PRNGKey(0), dataclasses_replace(cfg, n=3))
    sizes = jax.tree.leaves(jax.tree.map(lambda x, a: x.shape[a], batch, in_axes))
    assert sizes and all(s == 3 for s in sizes), (name, sizes)


def dataclasses_replace(obj, **kw):
  import dataclasses
  return dataclasses.replace(obj, **kw)


def test_end_to_end_options_refuse_bad_values_naming_the_field():
  from tendonsim import cliargs
  from tendonsim.learn import end_to_end as e2e
  for kw, msg in (({"steps": 0}, "steps: must be >= 1, got 0"), ({"validation": -1}, "validation: must be >= 0"),
                  ({"horizon": 0.0}, "horizon: must be > 0 s, got 0.0"),
                  ({"estimate_weight": -1.0}, "estimate_weight: must be >= 0, got -1.0")):
    with pytest.raises(ValueError, match=msg) as e:
      e2e.Options(**kw)
  assert str(cliargs.flag_error(e.value)) == "--estimate-weight: must be >= 0, got -1.0"


def test_the_tune_modules_are_symmetric():
  import importlib

  from tendonsim import registry
  for name in registry.names():
    m = registry.get(name)
    tune = importlib.import_module(f"{m.PACKAGE}.tune")
    for attr in ("Gains", "NAMES", "to_log", "from_log", "tune_gradient", "tune_random", "study", "check"):
      assert hasattr(tune, attr), f"{m.package}.tune.{attr}"
    assert tune.NAMES == m.GAINS, name
