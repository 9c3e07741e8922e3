"""Bench logs: the format's validation, and recovery of gripper parameters from simulated logs."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgripper import params as gparams
from sysid import experiments, fit, logs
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
  loaded = [logs.load(pth) for pth in paths]
  res = experiments.log_residual(base, loaded, items, fit.apply)
  z0 = fit.encode(items, jnp.asarray(fit.start_inside(items, fit.values(base, items))))
  z, _ = fit.levenberg_marquardt(lambda z: res(fit.decode(items, z)), z0, iterations=60)
  theta = np.asarray(fit.decode(items, z))
  st = fit.statistics(res, jnp.asarray(theta))
  for name, got, want, ci in zip(RECOVER, theta, truth, st["ci95"]):
    assert abs(got - want) / want < 0.02, f"{name}: fitted {got:.6g}, truth {want:.6g}"
    assert abs(got - want) <= ci, f"{name}: truth {want:.6g} outside the 95 % interval {got:.6g} +- {ci:.3g}"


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
