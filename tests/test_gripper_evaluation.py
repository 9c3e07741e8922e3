"""The gripper's evaluation (issue 30): uncertain plants drawn as stated, the controller's model kept nominal,
controllers paired on the same scenarios, bad inputs refused. Small N and a short horizon: one compilation
(`batch_run`'s shapes are fixed by N_SMALL, HORIZON and the chunk) serves the whole file."""

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgripper import evaluation, params, protocols, uncertainty
from jaxgripper import scenarios as gscen
from tendonsim import evaluation as tev
from tendonsim.errors import InputError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
N_SMALL, HORIZON, SEED = 4, 1.0, 17


@pytest.fixture(scope="module")
def calibrated():
  return params.calibrated()


@pytest.fixture(scope="module")
def outcome(calibrated):
  return evaluation.evaluate(calibrated, n=N_SMALL, seed=SEED, horizon=HORIZON)


def test_same_seed_same_numbers_and_pairs_on_all_scenarios(calibrated, outcome):
  again = evaluation.evaluate(calibrated, n=N_SMALL, seed=SEED, horizon=HORIZON)
  for c in evaluation.BUILTIN:
    for m in evaluation.METRICS:
      np.testing.assert_array_equal(outcome.values[c][m.name], again.values[c][m.name],
                                    err_msg=f"{c} {m.name}: the same seed gave other numbers")
  s = tev.summarise(outcome)
  pair = s["paired"]["force_loop_vs_feedforward"]
  for m in evaluation.METRICS:
    assert pair[m.name]["n"] == N_SMALL, f"{m.name}: paired over {pair[m.name]['n']} of {N_SMALL} scenarios"
  assert s["mechanism"] == "gripper" and s["plant"] == "uncertain" and s["seed"] == SEED
  assert s["horizon_s"] == HORIZON and s["commit"]
  assert set(s["controllers"]) == set(evaluation.BUILTIN)
  assert {"fit", "springs", "routing", "bushings", "object_stiffness", "q2_bias", "delay"} <= set(s["uncertainty"])
  for k, v in s["uncertainty"].items():
    assert k == "hold_check" or v.get("source"), f"uncertainty range {k!r} has no source"
  # another seed draws other scenarios
  other = evaluation.draws(calibrated, N_SMALL, SEED + 1, "uncertain", HORIZON)[0]
  assert not np.array_equal(np.asarray(other.diameter), outcome.scenarios["diameter"])


def test_fit_covariance_is_the_sysid_file():
  with open(os.path.join(ROOT, "sysid", "data", "paper_fit.json")) as f:
    fit = json.load(f)["gripper"]
  idx = [fit["names"].index(n) for n in uncertainty.FIT_NAMES]
  np.testing.assert_allclose(uncertainty.FIT_CI95, [fit["ci95"][i] for i in idx], rtol=1e-12,
                             err_msg="uncertainty.FIT_CI95 is not paper_fit.json's ci95")
  corr = np.array([[fit["corr"][i][j] for j in idx] for i in idx])
  np.testing.assert_allclose(uncertainty.FIT_CORR, corr, atol=1e-12, err_msg="FIT_CORR is not the fit's corr")
  missing = [n for n, c in zip(fit["names"], fit["ci95"]) if c is not None and n not in uncertainty.FIT_NAMES]
  assert not missing, f"fitted parameters with an interval that the plant does not spread: {missing}"


def test_drawn_plant_has_the_stated_spreads(calibrated):
  """2000 draws: each bench factor's log has the stated sd (tolerance 4 s.e. of an sd, sd sqrt(1 / (2 n)) in
  relative terms, and the hold check's truncation, which touches contact_mu and object_mass only, at 10 %); the fit's
  deltas have ci95 / 1.96 and its correlations (4 s.e.: 1 / sqrt(n))."""
  u, n = uncertainty.Uncertainty(), 2000
  base = gscen.base_params(calibrated)
  d = uncertainty.draw(jax.random.PRNGKey(3), base, n, u)
  tol = 4 * np.sqrt(1 / (2 * n))
  for name, s in u.spreads().items():
    for field in s.fields:
      got = np.std(np.log(np.asarray(d.factor[field]).reshape(n, -1)[:, 0]))
      rel = 0.1 if name in ("contact", "object_mass") else tol
      assert abs(got / s.sd - 1) < rel, f"{field}: log-factor sd {got:.4f}, stated {s.sd}"
  fit = []
  for j, name in enumerate(uncertainty.FIT_NAMES):
    field, sl = uncertainty._fit_slot(name)
    v = np.asarray(d.delta[field]).reshape(n, -1)[:, 0 if sl is None else sl.start]
    want = uncertainty.FIT_CI95[j] / 1.96
    assert abs(np.std(v) / want - 1) < tol, f"{name}: delta sd {np.std(v):.4g}, fit's ci95 / 1.96 {want:.4g}"
    fit.append(v)
  np.testing.assert_allclose(np.corrcoef(np.stack(fit)), uncertainty.FIT_CORR, atol=4 / np.sqrt(n),
                             err_msg="the fit deltas' correlations are not the fit's")
  for j, sd in enumerate(u.bias_sd()):
    got = np.std(np.asarray(d.bias)[:, j])
    assert abs(got / sd - 1) < tol, f"reading bias {j}: sd {got:.3g}, stated {sd:.3g}"
  assert np.all((np.asarray(d.delay) >= 0) & (np.asarray(d.delay) <= u.delay_max))
  # every draw can be held at the operator's setpoint: safety x mu factor / mass factor >= 1
  ratio = u.safety * np.asarray(d.factor["contact_mu"]) / np.asarray(d.factor["object_mass"])
  assert ratio.min() >= 1.0 and d.redrawn > 0, f"hold check: min ratio {ratio.min():.3f}, {d.redrawn} redrawn"
  # the plant moves, the parameter set (the controller's model) does not
  one = uncertainty.plant(base, uncertainty.take(d, 0))
  assert float(one.spring_a) != float(base.spring_a)
  assert float(base.spring_a) == float(params.calibrated().spring_a)
  nom = uncertainty.draw(jax.random.PRNGKey(3), base, 3, uncertainty.nominal())
  same = uncertainty.plant(base, uncertainty.take(nom, 1))
  for f in set(nom.delta) | set(nom.factor):
    np.testing.assert_array_equal(np.asarray(getattr(same, f)), np.asarray(getattr(base, f)), err_msg=f)


def test_controller_keeps_the_nominal_model(calibrated, monkeypatch):
  """closed_loop hands velocity_command the controller's parameters, the physics the plant's."""
  seen = []
  real = protocols.control.velocity_command
  monkeypatch.setattr(protocols.control, "velocity_command",
                      lambda p, *a: (seen.append(float(p.spring_a)), real(p, *a))[1])
  base = gscen.base_params(calibrated)
  plant = base.replace(spring_a=1.3 * base.spring_a)
  m = protocols.model.put_model(base)
  d0 = protocols.model.make_data(base, m)
  one = jax.tree_util.tree_map(lambda x: x[0], gscen.scenarios(jax.random.PRNGKey(0), 1, base, HORIZON))
  sp = jax.tree_util.tree_map(lambda x: x[:2], gscen.setpoints(base, one, HORIZON))
  protocols.closed_loop(plant, m, d0, sp, ctrl=base)
  assert seen and all(a == float(base.spring_a) for a in seen), f"controller saw spring_a {seen}"


def test_feedforward_equals_the_loop_on_the_model_it_replays(calibrated):
  """On the nominal plant with the object centred and not pushed, the replayed motor trajectory is the force
  loop's own: the two controllers' numbers agree to rounding."""
  base = gscen.base_params(calibrated)
  scen, nom, _ = evaluation.draws(calibrated, N_SMALL, SEED, "nominal", HORIZON)
  scen = scen.replace(offset=0.0 * scen.offset, pulse_force=0.0 * scen.pulse_force)
  m = protocols.model.put_model(base)
  z = evaluation.tune.to_log(evaluation.tune.design_gains(base))
  cyc, _ = gscen.cycles(base, HORIZON)
  zeros = jnp.zeros((N_SMALL, cyc, 2))
  loop, q = evaluation.batch_run(z, jnp.asarray(False), base, m, scen, nom, zeros, HORIZON)
  ff, _ = evaluation.batch_run(z, jnp.asarray(True), base, m, scen, nom, q, HORIZON)
  np.testing.assert_allclose(np.asarray(ff["contact_force_rmse"]), np.asarray(loop["contact_force_rmse"]),
                             rtol=1e-9, err_msg="feed-forward on its own model differs from the loop it replays")


def _tune_file(tmp_path, mechanism="gripper", gains=None):
  doc = {"meta": {"mechanism": mechanism, "seed": 0},
         "gains": {"gradient": gains or {"kp1": 500.0, "kp2": 1.0, "ramp_rate": 3.0}}}
  path = tmp_path / f"tune_{mechanism}.json"
  path.write_text(json.dumps(doc))
  return str(path)


def test_tuned_gain_file_runs_beside_the_builtins(calibrated, outcome, tmp_path):
  path = _tune_file(tmp_path)
  ctrl = tev.parse_controllers([f"tuned={path}"], evaluation.BUILTIN)
  o = evaluation.evaluate(calibrated, n=N_SMALL, seed=SEED, horizon=HORIZON, controllers=ctrl)
  for c in evaluation.BUILTIN:
    np.testing.assert_array_equal(o.values[c]["contact_force_rmse"], outcome.values[c]["contact_force_rmse"],
                                  err_msg=f"{c}: adding a controller changed its numbers")
  s = tev.summarise(o)
  assert s["paired"]["tuned_vs_feedforward"]["contact_force_rmse"]["n"] == N_SMALL
  assert s["controllers"]["tuned"] and o.config["controllers"]["tuned"]["gains"]["kp1"] == 500.0


@pytest.mark.parametrize("case", ["wrong_mechanism", "missing", "not_json", "bad_gain", "no_set"])
def test_bad_gain_file_is_one_line_input_error(calibrated, tmp_path, case):
  if case == "wrong_mechanism":
    path, field = _tune_file(tmp_path, "tensegrity"), "meta.mechanism"
  elif case == "missing":
    path, field = str(tmp_path / "none.json"), "no such file"
  elif case == "not_json":
    (tmp_path / "x.json").write_text("{not json")
    path, field = str(tmp_path / "x.json"), "not a tune.json"
  elif case == "bad_gain":
    path, field = _tune_file(tmp_path, gains={"kp1": -1.0, "kp2": 1.0, "ramp_rate": 1.0}), "gains.gradient.kp1"
  else:
    path, field = _tune_file(tmp_path) + "#best", "gain set"
  with pytest.raises(InputError) as e:
    evaluation.evaluate(calibrated, n=N_SMALL, seed=SEED, horizon=HORIZON,
                        controllers={**{c: None for c in evaluation.BUILTIN}, "mine": path})
  msg = str(e.value)
  assert "\n" not in msg and field in msg and path.partition("#")[0] in msg, msg


@pytest.mark.parametrize("n", [0, -3, 2.5, True])
def test_n_not_positive_is_input_error(calibrated, n):
  with pytest.raises(InputError, match="n:"):
    evaluation.evaluate(calibrated, n=n, seed=SEED, horizon=HORIZON)


def test_unknown_builtin_and_bad_plant_are_input_errors(calibrated):
  with pytest.raises(InputError, match="mode1"):
    evaluation.evaluate(calibrated, n=N_SMALL, horizon=HORIZON, controllers={"mode1": None})
  with pytest.raises(InputError, match="plant"):
    evaluation.evaluate(calibrated, n=N_SMALL, horizon=HORIZON, plant="perturbed")
