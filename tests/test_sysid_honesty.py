"""sysid says when it cannot be trusted: the chi^2 test, unidentifiable parameters, invalid rows, bad noise."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgripper import params as gparams
from tendonsim.sysid import experiments, fit, logs
from tendonsim.errors import InputError


def _fit(base, truth, protocols, names, mech="gripper", seed=0, inputs=None):
  loaded = []
  for k, pr in enumerate(protocols):
    cols, noise = experiments.simulate(truth, mech, pr, jax.random.PRNGKey(seed + k), inputs=(inputs or {}).get(pr))
    loaded.append(logs.Log(pr, {"mechanism": mech, "protocol": pr, "noise": noise}, cols))
  items = fit.parse(type(base), names)
  res = experiments.log_residual(base, loaded, items, fit.apply)
  z, _ = fit.levenberg_marquardt(lambda z: res(fit.decode(items, z)),
                                 fit.encode(items, jnp.asarray(fit.start_inside(items, fit.values(base, items)))),
                                 iterations=40)
  theta = fit.decode(items, z)
  st = fit.statistics(res, theta)
  test = fit.assess(base, items, st, lambda its: experiments.log_residual(base, loaded, its, fit.apply))
  return items, theta, st, test


def _moved(base, name, factor):
  it = fit.parse(type(base), [name])
  return fit.apply(base, it, jnp.asarray(fit.values(base, it) * factor))


@pytest.fixture(scope="module")
def gripper_spring_fits():
  base = gparams.design()
  truth = _moved(base, "spring_c", 1.33)  # the offset c moved 33 %
  return {"left_out": _fit(base, truth, ["spring_force_deflection"], ["spring_a"]),
          "fitted": _fit(base, truth, ["spring_force_deflection"], ["spring_a", "spring_c"]),
          "kp1": _fit(base, truth, ["spring_force_deflection"], ["spring_a", "spring_c", "kp1"])}


def test_misspecified_gripper_fit_is_rejected_and_names_the_missing_parameter(gripper_spring_fits):
  _, _, st, test = gripper_spring_fits["left_out"]
  assert test["rejected"] and test["p_value"] < 0.01 and test["reduced_chi2"] > 20
  assert test["warnings"][0].startswith("the model does not explain these logs (chi^2/dof ")
  assert "intervals are not trustworthy; consider fitting spring_c" in test["warnings"][0]


def test_correct_gripper_fit_passes(gripper_spring_fits):
  items, theta, st, test = gripper_spring_fits["fitted"]
  assert not test["rejected"] and test["p_value"] > 0.01 and test["warnings"] == []
  assert abs(float(theta[1]) - 1.33) < float(st["ci95"][1]) * 1.5, "c recovered within its interval"


def test_unidentifiable_parameter_is_said_never_plus_minus_zero(gripper_spring_fits):
  items, theta, st, test = gripper_spring_fits["kp1"]
  lines = fit.interval_lines([it.name for it in items], theta, st)
  assert lines[2].endswith("kp1 = 666.667: not identifiable from these logs") or "not identifiable" in lines[2]
  assert "+- 0 " not in " ".join(lines) and np.isnan(st["ci95"][2]) and st["identifiable"].tolist() == [1, 1, 0]
  assert any("kp1: not identifiable from these logs" in w for w in test["warnings"])
  assert not test["rejected"], "a null direction costs no degree of freedom and no misfit"


def test_chi2_p_value_matches_scipy():
  sp = pytest.importorskip("scipy.stats")
  A = np.random.default_rng(1).normal(size=(30, 2))
  res = lambda th: jnp.asarray(A) @ th - 1.0
  st = fit.statistics(res, jnp.zeros(2))
  assert st["p_value"] == pytest.approx(sp.chi2.sf(st["chi2"], 28), rel=1e-10)


def test_non_finite_residual_is_an_error():
  with pytest.raises(InputError, match="cannot be evaluated"):
    fit.statistics(lambda th: jnp.array([1.0, jnp.nan, 2.0]) * th[0], jnp.ones(1))


@pytest.mark.parametrize("names,needle", [(["spring_a", "spring_a"], "overlaps 'spring_a'"),
                                          (["constant_loss", "constant_loss[2]"], "overlaps"),
                                          (["constant_loss[0:3]", "constant_loss[2:4]"], "overlaps"),
                                          ([], "no parameter named")])
def test_fit_names_each_value_once(names, needle):
  with pytest.raises(InputError, match=needle):
    fit.parse(gparams.GripperParams, names)
  fit.parse(gparams.GripperParams, ["constant_loss[0:2]", "constant_loss[2:4]"])  # disjoint slices are fine


def _log(tmp_path, noise, rows="deflection,force\n0.01,1.0\n0.02,2.0\n", extra_units=None):
  path = tmp_path / "log.csv"
  path.write_text(rows)
  side = {"format": logs.FORMAT, "mechanism": "gripper", "protocol": "spring_force_deflection",
          "units": dict({"deflection": "m", "force": "N"}, **(extra_units or {})), "noise": noise}
  (tmp_path / "log.csv.json").write_text(json.dumps(side))
  return str(path)


@pytest.mark.parametrize("noise,needle", [({"force": 0}, "finite number > 0"), ({"force": -0.1}, "> 0"),
                                          ({"force": float("nan")}, "> 0"), ({"force": "0.02"}, "> 0, got '0.02'"),
                                          ({"force": True}, "> 0"), ({}, "no noise for measured column 'force'"),
                                          ({"force": 0.02, "forse": 1}, "unknown or input column 'forse'"),
                                          ([0.02], "'noise' must be an object")])
def test_noise_must_be_finite_and_positive(tmp_path, noise, needle):
  with pytest.raises(InputError, match=needle):
    logs.load(_log(tmp_path, noise))


def test_invalid_rows_are_masked_and_said(tmp_path):
  rows = "deflection,force,valid,solve_residual\n0.01,1.0,1,0\n0.02,2.0,0,1.08\n0.03,3.0,1,0\n"
  lg = logs.load(_log(tmp_path, {"force": 0.02}, rows, {"valid": "1", "solve_residual": "N"}))
  assert lg.columns["force"].tolist() == [1.0, 3.0] and lg.masked == [3]
  assert "1 of 3 rows marked invalid" in lg.masked_note() and "lines 3" in lg.masked_note()
  assert experiments.measured_columns(lg) == ["force"]
  for bad, needle in (("0.5", "not 0 or 1"), ("0", "every row is marked invalid")):
    rows = f"deflection,force,valid\n0.01,1.0,{bad}\n"
    with pytest.raises(InputError, match=needle):
      logs.load(_log(tmp_path, {"force": 0.02}, rows, {"valid": "1"}))


def test_written_log_with_validity_round_trips(tmp_path):
  path = str(tmp_path / "s.csv")
  cols = {"deflection": np.array([0.01, 0.02]), "force": np.array([1.0, 2.0]), "valid": np.array([1.0, 0.0]),
          "solve_residual": np.array([0.0, 1.08])}
  logs.write(path, "gripper", "spring_force_deflection", cols, {"force": 0.02}, {})
  lg = logs.load(path)
  assert lg.masked == [3] and lg.columns["force"].tolist() == [1.0]


def test_sysid_command_prints_the_verdict(tmp_path, capsys):
  """End to end: a log simulated with spring_c moved 33 %; fitting spring_a alone warns on the terminal and in
  .fit.json, with kp1 said to be unidentifiable; fitting spring_a and spring_c passes without a warning."""
  from command import tendonsim
  truth = tmp_path / "truth.json"
  truth.write_text(json.dumps({"mechanism": "gripper", "base": "design", "params": {"spring_c": 1.33}}))
  log = str(tmp_path / "spring.csv")
  assert tendonsim(["simulate", "--mechanism", "gripper", "--protocol", "spring_force_deflection", "--params",
                    str(truth), "--out", log]) == 0
  capsys.readouterr()
  out = str(tmp_path / "fit1.json")
  assert tendonsim(["sysid", log, "--mechanism", "gripper", "--fit", "spring_a,kp1", "--out", out, "--no-progress"]) == 0
  err = capsys.readouterr().err
  assert "warning: the model does not explain these logs (chi^2/dof " in err
  assert "consider fitting spring_c" in err and "kp1 = 666.667: not identifiable from these logs" in err
  doc = json.load(open(out + ".fit.json"))
  assert doc["test"]["rejected"] and doc["test"]["p_value"] < 0.01 and doc["ci95"][1] is None
  out = str(tmp_path / "fit2.json")
  assert tendonsim(["sysid", log, "--mechanism", "gripper", "--fit", "spring_a,spring_c", "--out", out,
                    "--no-progress"]) == 0
  err = capsys.readouterr().err
  assert "warning" not in err and "+- " in err
  doc = json.load(open(out + ".fit.json"))
  assert not doc["test"]["rejected"] and doc["test"]["p_value"] > 0.01
