"""CMA-ES as a tuner (`tendonsim.tuning.cmaes`, `jaxgripper.tune.tune_cmaes`, `jaxtensegrity.tune.tune_cmaes`):
the evaluation budget spent exactly, a toy quadratic solved to a stated tolerance, the same seed the same gains.

The mechanisms' tuners run here on stand-in losses (the simulator's batch function replaced by a quadratic that
counts its rows), so that what is checked is the tuners' accounting and search, not the physics.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from tendonsim import tuning

# An ill-conditioned quadratic (condition number 1e3, rotated) in log-gain space.
_ROT = np.linalg.qr(np.random.default_rng(5).standard_normal((4, 4)))[0]
_H = _ROT @ np.diag([1.0, 10.0, 100.0, 1000.0]) @ _ROT.T
_OPT = np.array([0.7, -1.2, 0.4, 2.0])


def _quad(z, k=4):
  d = np.asarray(z, float)[:k] - _OPT[:k]
  return float(d @ _H[:k, :k] @ d)


QUAD_TOL = 1e-6  # loss after 800 candidates (100-114 generations) from a start at loss 400-720; measured with pycma
# 4.5.0 over seeds 0-5: at most 1.1e-8 (4 gains) and 2.6e-14 (3 gains); 400 candidates leave 1.5e-4


@pytest.mark.parametrize("k", [3, 4])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cmaes_solves_an_ill_conditioned_quadratic(k, seed):
  z0 = np.zeros(k)
  sizes = tuning.cma_generations(800, 1, tuning.cma_popsize(k))
  z, hist = tuning.cmaes(lambda z, idx: _quad(z, k), z0, sizes, ([0] for _ in sizes), sigma=0.5, seed=seed)
  assert _quad(z0, k) > 1.0, "the start must be far from the optimum for the test to mean anything"
  assert _quad(z, k) < QUAD_TOL, f"loss {_quad(z, k):.3g} at the final mean {z} (optimum {_OPT[:k]}), tol {QUAD_TOL}"
  assert hist["evaluations"][-1] == 800


def test_cmaes_bounds_hold_at_the_constrained_optimum():
  upper = np.array([0.2, np.inf, np.inf])  # the optimum's first coordinate (0.7) lies beyond its bound
  sizes = tuning.cma_generations(600, 1, 7)
  z, _ = tuning.cmaes(lambda z, idx: float(np.sum((np.asarray(z) - _OPT[:3]) ** 2)), np.zeros(3), sizes,
                      ([0] for _ in sizes), sigma=0.5, seed=0, bounds=([-np.inf] * 3, upper))
  assert z[0] <= 0.2 + 1e-12, f"log-gain 0 at {z[0]} beyond its bound 0.2"
  np.testing.assert_allclose(z, [0.2, -1.2, 0.4], atol=1e-3, err_msg="constrained optimum of a separable quadratic")


@pytest.mark.parametrize("budget,batch,popsize", [(64, 8, 7), (24, 8, 7), (72, 4, 7), (40, 8, 4), (56, 8, 3)])
def test_generations_spend_the_budget(budget, batch, popsize):
  sizes = tuning.cma_generations(budget, batch, popsize)
  assert sum(sizes) * batch == budget and min(sizes) >= 3 and max(sizes) <= popsize + 2, sizes


@pytest.mark.parametrize("bad", [(20, 8, 7), (16, 8, 7), (64, 8, 2)])
def test_generations_refuse_what_they_cannot_spend(bad):
  with pytest.raises(ValueError):
    tuning.cma_generations(*bad)


# --- the gripper's tuner on a stand-in loss -------------------------------------------------------------------------


@pytest.fixture
def gripper(monkeypatch):
  """(tune, base, m, train, counter): jaxgripper.tune with batch_rows replaced by a counting quadratic whose rows
  differ by scenario (a minibatch's mean depends on which scenarios it holds)."""
  from jaxgripper import scenarios as gscen
  from jaxgripper import tune
  from jaxgripper import params
  base = gscen.base_params(params.design())
  train = gscen.scenarios(__import__("jax").random.PRNGKey(0), 16, base, 2.5)
  count = {"rows": 0, "calls": 0}

  def rows(z, p_base, m, s, horizon_s, release=True, draws=None):
    n = s.force.shape[0]
    count["rows"] += n
    count["calls"] += 1
    noise = 0.05 * np.asarray(s.force, float) / np.max(np.asarray(train.force))
    return {"loss": jnp.asarray(_quad(z, 3) + noise), "diverged": jnp.zeros(n, bool)}
  monkeypatch.setattr(tune, "batch_rows", rows)
  return tune, base, None, train, count


@pytest.mark.parametrize("budget,batch", [(64, 8), (72, 8), (36, 4)])
def test_gripper_cmaes_spends_its_budget_exactly(gripper, budget, batch):
  tune, base, m, train, count = gripper
  g, hist = tune.tune_cmaes(tune.Problem(base, m, train, 2.5), tune.design_gains(base),
                            tune.CmaesRun(budget, batch, seed=0))
  assert count["rows"] == budget, f"{count['rows']} scenario runs for a budget of {budget}"
  assert hist["evaluations"][-1] == budget and len(hist["loss"]) == budget // batch
  with pytest.raises(ValueError):
    tune.tune_cmaes(tune.Problem(base, m, train, 2.5), tune.design_gains(base),
                    tune.CmaesRun(budget + 1, batch, seed=0))


def test_gripper_cmaes_same_seed_same_gains_and_the_kp1_bound(gripper):
  tune, base, m, train, _ = gripper
  run = lambda seed: tune.tune_cmaes(tune.Problem(base, m, train, 2.5), tune.design_gains(base),
                                     tune.CmaesRun(8 * 28, 8, seed=seed))[0]
  a, b, c = run(3), run(3), run(4)
  assert tune.as_dict(a) == tune.as_dict(b), "the same seed gave other gains"
  assert tune.as_dict(a) != tune.as_dict(c), "another seed gave the same gains: the seed reaches nothing"
  # the stand-in's optimum has log Kp1 = 0.7, far below the bound: the bound must not bind; with the optimum moved
  # above log kp1_max it must hold
  assert float(a.kp1) < tune.kp1_max(base)
  z_opt = np.log(tune.kp1_max(base)) + 1.0
  global _OPT
  saved = _OPT.copy()
  try:
    _OPT = np.concatenate([[z_opt], saved[1:]])
    g = tune.tune_cmaes(tune.Problem(base, m, train, 2.5), tune.design_gains(base), tune.CmaesRun(8 * 28, 8, seed=0))[0]
  finally:
    _OPT = saved
  assert float(g.kp1) <= tune.kp1_max(base) * (1 + 1e-12), f"Kp1 {float(g.kp1)} beyond kp1_max {tune.kp1_max(base)}"


def test_gripper_training_draws():
  from jaxgripper import scenarios as gscen
  from jaxgripper import tune
  from jaxgripper import params
  import jax
  base = gscen.base_params(params.design())
  assert tune.training_draws(jax.random.PRNGKey(0), base, 8, "nominal") is None
  d = tune.training_draws(jax.random.PRNGKey(0), base, 8, "uncertain")
  f = np.asarray(d.factor["spring_a"]).reshape(8, -1)[:, 0]
  assert f.shape == (8,) and np.unique(f).size == 8, "each training scenario must get its own spring factor"
  with pytest.raises(ValueError):
    tune.training_draws(jax.random.PRNGKey(0), base, 8, "perturbed")


# --- the joint's tuner on a stand-in loss ---------------------------------------------------------------------------


def test_tensegrity_cmaes_spends_its_budget_exactly_and_repeats():
  import jax
  from jaxtensegrity import scenarios, tune
  train = scenarios.training_batch(jax.random.PRNGKey(0), 32, 8.0)
  count = {"rows": 0}
  g0 = tune.control.default_gains()
  target = np.asarray(tune.to_log(g0)) + np.array([0.5, 0.5, 0.5, -0.5])  # the stand-in's optimum, loss 1 at g0
  # (kp up: `to_log` raises kp to its floor, where the start sits)
  loss = lambda z: float(np.sum((np.asarray(z) - target) ** 2))

  def fn(z, sd):
    s, d = sd
    n = s.amplitude.shape[0]
    count["rows"] += n
    return jnp.full(n, loss(z)) + 0.01 * s.amplitude / 0.008, jnp.ones(n, bool)
  runs = []
  for seed in (1, 1, 2):
    count["rows"] = 0
    g, hist = tune.tune_cmaes(tune.Problem(None, train, 8.0), g0, tune.CmaesRun(8 * 81, 8, seed=seed), fn=fn)
    assert count["rows"] == 648 and hist["evaluations"][-1] == 648, f"{count['rows']} runs for a budget of 648"
    runs.append(np.asarray(tune.to_log(g)))
  np.testing.assert_array_equal(runs[0], runs[1], err_msg="the same seed gave other gains")
  assert not np.array_equal(runs[0], runs[2]), "another seed gave the same gains"
  # ten generations on a minibatch-noisy stand-in: measured 0.046 (seed 1); ten-fold below the start is the bar
  assert loss(runs[0]) < 0.1, f"stand-in loss {loss(runs[0]):.3g} after 81 candidates from 1 (tolerance 0.1)"


# --- tune.json's default set ----------------------------------------------------------------------------------------


def test_evaluations_take_the_tune_files_default_set_and_cmaes(tmp_path):
  import json
  from jaxgripper import evaluation as gev
  from jaxtensegrity import evaluation as tev
  g = {"gradient": {"kp1": 500.0, "kp2": 1.0, "ramp_rate": 3.0}, "random": {"kp1": 400.0, "kp2": 2.0, "ramp_rate": 4.0},
       "cmaes": {"kp1": 300.0, "kp2": 3.0, "ramp_rate": 5.0}}
  path = tmp_path / "g.json"
  path.write_text(json.dumps({"meta": {"mechanism": "gripper", "seed": 0, "default_set": "random"}, "gains": g}))
  assert float(gev.load_gains("x", str(path))[0].kp1) == 400.0, "no #SET: the file's default_set (random)"
  assert float(gev.load_gains("x", f"{path}#cmaes")[0].kp1) == 300.0, "#cmaes: the CMA-ES set"
  path.write_text(json.dumps({"meta": {"mechanism": "gripper", "seed": 0}, "gains": g}))
  assert float(gev.load_gains("x", str(path))[0].kp1) == 500.0, "no default_set: the gradient set, as before"
  j = {k: {"gains": {"ki": v, "kp": 0.001, "bandwidth": 2.0, "excitation": 0.001}}
       for k, v in (("gradient", 0.01), ("cmaes", 0.02), ("random_search", 0.03))}
  path = tmp_path / "j.json"
  path.write_text(json.dumps({"meta": {"mechanism": "tensegrity", "default_set": "cmaes"}, "held_out": j}))
  assert float(tev.load_controller(str(path), None).gains.ki) == 0.02, "no #SET: the file's default_set (cmaes)"
  assert float(tev.load_controller(f"{path}#random_search", None).gains.ki) == 0.03
