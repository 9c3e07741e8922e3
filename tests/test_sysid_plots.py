"""Residual plots of a fit: the residuals they draw, and the files they write."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from matplotlib import image

from jaxgripper import params as gparams
from tendonsim.sysid import experiments, fit, logs, plots


def _logs(tmp_path, p):
  out = []
  for k, protocol in enumerate(("spring_force_deflection", "tension_route")):
    cols, noise = experiments.simulate(p, "gripper", protocol, jax.random.PRNGKey(30 + k))
    path = str(tmp_path / f"{protocol}.csv")
    logs.write(path, "gripper", protocol, cols, noise, {"truth": "test"})
    out.append(logs.load(path))
  return out


def _residuals(p, loaded):
  """The stacked residual vector of the logs at p (nothing fitted)."""
  return np.asarray(experiments.log_residual(p, loaded, [], fit.apply)(jnp.zeros(0)))


def test_tables_recover_the_prediction_and_the_noise(tmp_path):
  start = gparams.design()
  items = fit.parse(gparams.GripperParams, ["spring_a", "spring_b", "pin_mu"])  # one moves each log
  truth = fit.apply(start, items, jnp.asarray(fit.values(start, items) * np.array([1.2, 0.8, 1.5])))
  loaded = _logs(tmp_path, truth)
  parts = experiments.split_residual(loaded, _residuals(truth, loaded))
  parts0 = experiments.split_residual(loaded, _residuals(start, loaded))
  for lg, r_log, r0 in zip(loaded, parts, parts0):
    table = plots.residual_table(lg, r_log)
    assert list(table) == [c for c in logs.LAYOUTS[("gripper", lg.protocol)] if c not in logs.INPUTS[lg.protocol]]
    pred = experiments.predict(truth, lg.protocol, {c: lg.columns[c] for c in logs.INPUTS[lg.protocol]})
    for c, (meas, predicted, res) in table.items():
      np.testing.assert_allclose(predicted, np.asarray(pred[c]), rtol=1e-9, atol=1e-12,
                                 err_msg=f"{lg.protocol} {c}: the plotted prediction is predict()'s")
      np.testing.assert_allclose(res, (meas - predicted) / lg.noise(c), err_msg=f"{c}: (measured - predicted) / noise")
    rms = np.sqrt(np.mean(np.concatenate([t[2] for t in table.values()]) ** 2))
    assert 0.6 < rms < 1.5, f"{lg.protocol}: rms residual at the truth {rms:.2f} sigma, the log's noise is 1"
    rms0 = np.sqrt(np.mean(np.concatenate([t[2] for t in plots.residual_table(lg, r0).values()]) ** 2))
    assert rms0 > 5.0, f"{lg.protocol}: the start's residuals ({rms0:.2f} sigma) should stand out of the noise"
  with pytest.raises(ValueError, match="residuals for logs"):
    experiments.split_residual(loaded, np.zeros(3))


def test_axis_choice():
  lg = logs.Log("x.csv", {"mechanism": "gripper", "protocol": "tension_route"},
                {"spring": np.tile(np.linspace(10, 100, 5), 2), "q1": np.repeat([0.0, 0.4], 5)})
  name, _, group, values = plots.axis(lg)
  assert (name, group) == ("spring", "q1") and len(np.unique(values)) == 2, "sweep on the axis, one curve per q1"
  lg = logs.Log("s.csv", {"mechanism": "tensegrity", "protocol": "static_loads"},
                {"fx": np.ones(4), "fy": np.zeros(4), "fz": np.zeros(4)})
  assert plots.axis(lg)[0] == "sample"


def test_residual_plots_write_one_png_per_log(tmp_path):
  p = gparams.design()
  loaded = _logs(tmp_path, p)
  prefix = str(tmp_path / "fitted.json")
  paths = plots.residual_plots(prefix, loaded, _residuals(p, loaded),
                               initial=_residuals(p.replace(spring_a=np.float64(3e4)), loaded))
  assert paths == [f"{prefix}.residuals-0-spring_force_deflection.png", f"{prefix}.residuals-1-tension_route.png"]
  for path in paths:
    img = image.imread(path)
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 300, f"{path}: {img.shape}"
  assert not [f for f in tmp_path.iterdir() if f.name.startswith(".tmp-")], "no temporary files left behind"
