"""The tuner core shared by both mechanisms (`tendonsim.tuning`) on problems with known answers."""

import jax.numpy as jnp
import numpy as np
import optax
import pytest

from tendonsim import tuning


def test_robust_mean_drops_nonfinite_and_outlier_rows():
  g = jnp.array([[1.0, 0.0, 0.0], [1.2, 0.0, 0.0], [jnp.nan, 0.0, 0.0], [500.0, 0.0, 0.0], [0.8, 0.0, 0.0]])
  tx = tuning.robust_mean(median_factor=10.0)
  mean, st = tx.update(g, tx.init(jnp.zeros(3)), ok=jnp.ones(5, bool))
  assert int(st.kept) == 3 and float(mean[0]) == pytest.approx(1.0), (mean, st)
  mean, st = tx.update(g, st, ok=jnp.zeros(5, bool))
  assert int(st.kept) == 0 and np.all(np.asarray(mean) == 0), "no row kept: a zero step"
  mean, st = tuning.robust_mean(max_norm=100.0).update(g, None, ok=jnp.array([True, False, True, True, True]))
  assert int(st.kept) == 2 and float(mean[0]) == pytest.approx(0.9), "the norm bound and the ok mask both drop rows"


def test_robust_mean_reduces_a_pytree_and_chains_before_adam():
  g = {"w": jnp.ones((4, 2, 3)), "b": jnp.arange(4.0)[:, None] * jnp.ones((4, 3))}
  tx = optax.chain(tuning.robust_mean(max_norm=1e3), optax.sgd(1.0))
  params = {"w": jnp.zeros((2, 3)), "b": jnp.zeros(3)}
  upd, st = tx.update(g, tx.init(params), params, ok=jnp.array([True, True, False, True]))
  np.testing.assert_allclose(np.asarray(upd["b"]), -np.full(3, (0.0 + 1.0 + 3.0) / 3), err_msg="mean of kept rows")
  np.testing.assert_allclose(np.asarray(upd["w"]), -np.ones((2, 3)))
  assert tuning.kept(st) == 3


def test_descend_finds_the_minimum_of_a_quadratic():
  target = jnp.array([0.5, -1.0])
  vg = lambda z, idx: (jnp.full(len(idx), jnp.sum((z - target) ** 2)), jnp.ones(len(idx), bool),
                       jnp.tile(2 * (z - target), (len(idx), 1)))
  z, hist = tuning.descend(vg, jnp.zeros(2), [np.arange(4)] * 60, optax.chain(tuning.robust_mean(), optax.adam(0.1)))
  np.testing.assert_allclose(np.asarray(z), np.asarray(target), atol=0.05)
  assert hist["evaluations"][-1] == 240 and len(hist["log_gains"]) == 61 and hist["used"][-1] == 4


def test_evolve_spends_the_budget_and_never_loses_the_incumbent():
  sizes = tuning.generations(40, 4, 3)
  assert sizes == [3, 3, 4] and sum(sizes) * 4 == 40, sizes
  loss = lambda z, idx: float(np.sum((np.asarray(z) - 2.0) ** 2))
  z, hist = tuning.evolve(loss, np.zeros(2), sizes, [np.arange(4)] * len(sizes), np.random.default_rng(0), sigma=0.5)
  assert hist["evaluations"][-1] == 40
  assert all(b <= a for a, b in zip(hist["incumbent_loss"], hist["incumbent_loss"][1:])), "the incumbent only improves"
  assert loss(z, None) == hist["incumbent_loss"][-1] <= loss(np.zeros(2), None)
  with pytest.raises(ValueError, match="population"):
    tuning.generations(40, 4, 1)


def test_timed_runs_keep_their_order_and_the_equal_wall_budget_scales_cmaes_to_the_gradient():
  from tendonsim import tuning
  hist = lambda n: {"evaluations": [n // 2, n]}
  gains, histories, cost = tuning.run_timed({"gradient": lambda: ("g", hist(16)), "cmaes": lambda: ("c", hist(32))})
  assert list(gains) == ["gradient", "cmaes"] and gains["cmaes"] == "c" and cost["cmaes"]["evaluations"] == 32
  assert all(c["seconds"] >= 0 for c in cost.values()) and histories["gradient"]["evaluations"][-1] == 16
  # CMA-ES took 4 s for 4 minibatches of 8: 1 s each; the gradient's 10 s buy 10 minibatches
  assert tuning.equal_wall_budget({"gradient": {"seconds": 10.0}, "cmaes": {"seconds": 4.0}}, 32, 8) == 80
  assert tuning.equal_wall_budget({"gradient": {"seconds": 0.1}, "cmaes": {"seconds": 4.0}}, 32, 8) == 24
