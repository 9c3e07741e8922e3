"""Bench logs: the format's validation, and recovery of gripper parameters from simulated logs."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgripper import params as gparams
from tendonsim.sysid import experiments, fit, logs
from tendonsim.errors import InputError

RECOVER = ("spring_a", "spring_b", "spring_c", "constant_loss[0:2]", "constant_loss[2:4]", "pin_mu")
FACTORS = (1.3, 0.7, 1.45, 1.25, 0.75, 1.35)  # truth = base x factor: moved 25-45 %


def _base():
  """The calibrated gripper with the design's proportional friction (so every recovered value is non-zero)."""
  import os
  p = gparams.load(os.path.join(os.path.dirname(gparams.__file__), "data", "calibrated.json"))
  return p.replace(pin_mu=np.float64(0.15), bushing_mu=np.float64(0.15))


def test_recover_gripper_parameters_from_logs(tmp_path):
  base = _base()
  items = fit.parse(gparams.GripperParams, list(RECOVER), {"pin_mu": (0.0, 1.0)})
  truth = fit.values(base, items) * np.array(FACTORS)
  p_true = fit.apply(base, items, jnp.asarray(truth))
  paths = []
  for k, protocol in enumerate(("spring_force_deflection", "tension_route")):
    cols, noise = experiments.simulate(p_true, "gripper", protocol, jax.random.PRNGKey(10 + k))
    path = str(tmp_path / f"{protocol}.csv")
    logs.write(path, "gripper", protocol, cols, noise, {"truth": "test"})
    paths.append(path)
  _fit_and_check(base, items, [logs.load(pth) for pth in paths], truth, iterations=60)


def _fit_and_check(base, items, loaded, truth, iterations):
  """Fits items from base to the logs; each within 2 % of the truth and the truth inside its 95 % interval."""
  res = experiments.log_residual(base, loaded, items, fit.apply)
  z0 = fit.encode(items, jnp.asarray(fit.start_inside(items, fit.values(base, items))))
  z, _ = fit.levenberg_marquardt(lambda z: res(fit.decode(items, z)), z0, iterations=iterations)
  theta = np.asarray(fit.decode(items, z))
  st = fit.statistics(res, jnp.asarray(theta))
  for it, got, want, ci in zip(items, theta, truth, st["ci95"]):
    assert abs(got - want) / abs(want) < 0.02, f"{it.name}: fitted {got:.6g}, truth {want:.6g}"
    assert abs(got - want) <= ci, f"{it.name}: truth {want:.6g} outside the 95 % interval {got:.6g} +- {ci:.3g}"


def _write(tmp_path, text, meta):
  path = tmp_path / "log.csv"
  path.write_text(text)
  (tmp_path / "log.csv.json").write_text(json.dumps(meta))
  return str(path)


META = {"format": "tendonsim-log/1", "mechanism": "gripper", "protocol": "stiffening_grasp",
        "units": {"time": "s", "contact": "N", "q2": "rad"}, "noise": {"contact": 0.1, "q2": 0.01}}


@pytest.mark.parametrize("case,text,meta,needle", [
    ("missing", "time,contact\n0,1\n", META, "missing column 'q2'"),
    ("units", "time,contact,q2\n0,1,0\n", dict(META, units={"time": "ms", "contact": "N", "q2": "rad"}), "'time' must be in s"),
    ("nan", "time,contact,q2\n0,1,0\n0.1,nan,0\n", META, "column 'contact'"),
    ("time", "time,contact,q2\n0,1,0\n0.1,1,0\n0.1,1,0\n", META, "time does not increase"),
    ("empty", "time,contact,q2\n", META, "empty"),
    ("text", "time,contact,q2\n0,abc,0\n", META, "not a number"),
    ("protocol", "time,contact,q2\n0,1,0\n", dict(META, protocol="juggling"), "unknown mechanism/protocol"),
])
def test_bad_logs_give_one_line_errors(tmp_path, case, text, meta, needle):
  path = _write(tmp_path, text, meta)
  with pytest.raises(InputError, match=needle) as e:
    logs.load(path)
  assert "\n" not in str(e.value)


def test_missing_sidecar(tmp_path):
  path = tmp_path / "x.csv"
  path.write_text("a\n1\n")
  with pytest.raises(InputError, match="no sidecar"):
    logs.load(str(path))


T_RECOVER = ("spring_k", "mu_sheath", "central_bend", "tension_cal_error[0]", "d_fix", "imu_bias[0]")
T_BOUNDS = {"spring_k": (100.0, 5000.0), "mu_sheath": (0.0, 0.3), "central_bend": (0.0, 0.2),
            "tension_cal_error[0]": (-0.5, 0.5), "d_fix": (0.02, 0.045), "imu_bias[0]": (None, None)}
T_FACTORS = (0.7, 1.3, 1.4, 1.5, 0.8, 1.3)


@pytest.mark.slow
def test_recover_tensegrity_parameters_from_logs():
  """A modulator spring, a friction coefficient, the central tendon's bending stiffness, a tension-sensor gain,
  the fixation depth and an IMU bias, from a load-deflection and a static-load log with their sensor noise."""
  from jaxtensegrity import params as tparams
  base = tparams.design()
  items = fit.parse(tparams.JointParams, list(T_RECOVER), T_BOUNDS)
  b0 = fit.values(base, items)
  b0[3], b0[5] = 0.02, 0.01  # a sensor gain error and an IMU bias to move (both zero in the design set)
  base = fit.apply(base, items, jnp.asarray(b0))
  truth = b0 * np.array(T_FACTORS)
  p_true = fit.apply(base, items, jnp.asarray(truth))
  loaded = []
  for k, protocol in enumerate(("load_deflection", "static_loads")):
    cols, noise = experiments.simulate(p_true, "tensegrity", protocol, jax.random.PRNGKey(20 + k))
    loaded.append(logs.Log(protocol, {"mechanism": "tensegrity", "protocol": protocol, "noise": noise}, cols))
  _fit_and_check(base, items, loaded, truth, iterations=40)


def test_interrupted_fit_keeps_last_good_file_and_resumes(tmp_path, monkeypatch, capsys):
  from command import tendonsim
  paths = []
  for k, protocol in enumerate(("spring_force_deflection", "tension_route")):
    path = str(tmp_path / f"{protocol}.csv")
    assert tendonsim(["simulate", "--mechanism", "gripper", "--protocol", protocol, "--params", "design", "--seed", str(k), "--out", path]) == 0
    paths.append(path)
  out = str(tmp_path / "fitted.json")
  real = fit.levenberg_marquardt

  def interrupted(*args, callback=None, **kw):
    calls = []

    def cb(k, z, cost):
      callback(k, z, cost)
      calls.append(k)
      if len(calls) == 2:
        raise KeyboardInterrupt
    return real(*args, callback=cb, **kw)
  monkeypatch.setattr(fit, "levenberg_marquardt", interrupted)
  args = ["sysid", "--mechanism", "gripper", *paths, "--fit", "spring_a,spring_b", "--out", out, "--no-progress"]
  assert tendonsim(args) == 130, "Ctrl-C ends with 130"
  gparams.load(out)  # the last good parameters, complete and valid (load validates)
  monkeypatch.setattr(fit, "levenberg_marquardt", real)
  assert tendonsim(args[:-3] + ["--init", out, "--out", out, "--no-progress"]) == 0, "resume from the saved file"
  p_end = gparams.load(out)
  assert abs(float(p_end.spring_a) - 2e4) / 2e4 < 0.02, "design a recovered from design-set logs"
  # the resumed fit ends where an uninterrupted one does (not judged by how far it got before the interrupt, a point
  # on the way): the same values to a thousandth of their 95 % intervals
  ref = str(tmp_path / "straight.json")
  assert tendonsim(args[:-3] + ["--out", ref, "--no-progress"]) == 0
  p_ref, ci = gparams.load(ref), json.load(open(ref + ".fit.json"))["ci95"]
  for name, half in zip(("spring_a", "spring_b"), ci):
    a, b = float(getattr(p_end, name)), float(getattr(p_ref, name))
    assert abs(a - b) <= 1e-3 * half, f"{name}: resumed {a:.9g}, uninterrupted {b:.9g} (95 % interval +- {half:.3g})"
