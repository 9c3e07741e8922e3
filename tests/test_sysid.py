"""System identification: the fitter and its statistics, and the shipped `calibrated` sets."""

import json
import os

import jax
import jax.extend
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

from command import tendonsim
from jaxgripper import params as gparams
from jaxgripper import protocols as gprot
from jaxtensegrity import params as tparams
from jaxtensegrity import protocols as tprot
from tendonsim.sysid import fit, paper
from tendonsim.errors import InputError


def test_lm_and_statistics_on_linear_gaussian_problem():
  rng = np.random.default_rng(0)
  A = rng.normal(size=(40, 3))
  truth = np.array([1.5, -0.7, 0.3])
  sigma = 0.05
  y = A @ truth + sigma * rng.normal(size=40)
  res = lambda th: (jnp.asarray(A) @ th - jnp.asarray(y)) / sigma
  z, hist = fit.levenberg_marquardt(res, jnp.zeros(3), iterations=50)
  ls = np.linalg.lstsq(A, y, rcond=None)[0]
  np.testing.assert_allclose(np.asarray(z), ls, rtol=1e-8, err_msg="LM vs the least-squares solution")
  st = fit.statistics(res, z)
  s2 = float(np.sum(np.asarray(res(z)) ** 2) / 37)
  cov = np.linalg.inv(A.T @ A / sigma**2) * max(s2, 1.0)
  np.testing.assert_allclose(st["ci95"], 1.959964 * np.sqrt(np.diag(cov)), rtol=1e-8, err_msg="95 % half-widths")
  assert np.all(np.abs(np.asarray(z) - truth) < st["ci95"] * 1.5), "truth within the intervals (1.5x margin)"
  assert hist[-1] < hist[0]


def _loop_residual(z):
  """A residual with a solver loop inside (Newton for the cube root), like the equilibrium solves."""
  def body(_, y):
    return y - (y**3 - (2.0 + z**2)) / (3.0 * y**2)
  root = jax.lax.fori_loop(0, 30, body, jnp.ones_like(z))
  return jnp.concatenate([root - jnp.array([1.4, 1.3, 1.5]), 0.3 * (z - 0.5), jnp.array([z[0] * z[1] - 0.2])])


def _count_loops(jaxpr):
  n = 0
  for eqn in jaxpr.eqns:
    n += eqn.primitive.name in ("while", "scan")
    for sub in jax.extend.core.jaxprs_in_params(eqn.params):
      n += _count_loops(sub)
  return n


def test_value_and_jacobian_runs_the_residual_once():
  traces = []
  res = lambda z: (traces.append(1), _loop_residual(z))[1]
  z = jnp.array([0.3, -0.4, 0.8])
  rj = fit.value_and_jacobian(res)
  r, J = jax.jit(rj)(z)
  assert len(traces) == 1, f"the residual was traced {len(traces)} times for one value and Jacobian"
  np.testing.assert_allclose(np.asarray(r), np.asarray(_loop_residual(z)), rtol=1e-14, err_msg="value")
  np.testing.assert_allclose(np.asarray(J), np.asarray(jax.jacfwd(_loop_residual)(z)), rtol=1e-12, err_msg="Jacobian")
  _, J_rev = fit.value_and_jacobian(_loop_residual, mode="rev")(z)
  np.testing.assert_allclose(np.asarray(J_rev), np.asarray(J), rtol=1e-12, err_msg="reverse mode vs forward mode")
  one = _count_loops(jax.make_jaxpr(_loop_residual)(z).jaxpr)
  both = _count_loops(jax.make_jaxpr(fit.value_and_jacobian(_loop_residual))(z).jaxpr)
  assert both == one, f"value and Jacobian hold {both} solver loops, the residual {one}: the primal runs twice"


def test_lm_compiled_loop_and_stepped_fit_agree():
  z0 = jnp.array([1.0, 1.0, 1.0])
  z_loop, h_loop = fit.levenberg_marquardt(_loop_residual, z0, iterations=40)
  seen = []
  z_step, h_step = fit.levenberg_marquardt(_loop_residual, z0, iterations=40, callback=lambda k, z, c: seen.append(c))
  # Both are judged by where they end, not by the way there: near the optimum a step's acceptance and the tol stop
  # turn on cost changes at the rounding level, which two compiled programs may round apart (another CPU, another
  # thread count), so the number of accepted steps is no property of the method.
  np.testing.assert_allclose(np.asarray(z_step), np.asarray(z_loop), rtol=1e-12, err_msg="the same optimum")
  np.testing.assert_allclose(h_step[-1], h_loop[-1], rtol=1e-12, atol=1e-24, err_msg="the same cost at the optimum")
  np.testing.assert_allclose(h_step[:2], h_loop[:2], rtol=1e-10,
                             err_msg="the start's cost and the first accepted step's: the same arithmetic")
  for h in (h_loop, h_step):
    assert all(b < a for a, b in zip(h, h[1:])), f"the cost falls at every accepted step: {h}"
  ref = scipy.optimize.least_squares(lambda z: np.asarray(_loop_residual(jnp.asarray(z))), np.ones(3),
                                     xtol=1e-15, ftol=1e-15, gtol=1e-15)
  np.testing.assert_allclose(np.asarray(z_loop), ref.x, rtol=1e-7, err_msg="LM vs SciPy's least-squares optimum")
  assert len(seen) >= len(h_step) - 1, "the callback sees every step"
  rj = fit.value_and_jacobian(_loop_residual)
  s, tr = jax.jit(lambda z, lim: fit.lm_solve(rj, z, 40, limit=lim))(z0, 2)
  assert int(tr.steps) == 3 and float(tr.cost[0]) == h_loop[0], "limit 2: the start and two steps"


def test_bounded_reparameterisation_round_trip():
  items = fit.parse(tparams.JointParams, ["spring_k", "mu_sheath", "tendon_angles[1]"],
                    {"mu_sheath": (0.0, 0.3), "tendon_angles[1]": (None, None)})
  theta = jnp.array([640.0, 0.12, 3.6])
  np.testing.assert_allclose(np.asarray(fit.decode(items, fit.encode(items, theta))), np.asarray(theta), rtol=1e-12)
  wild = fit.decode(items, jnp.array([80.0, -80.0, 5.0]))
  assert float(wild[0]) > 0.0 and 0.0 <= float(wild[1]) <= 0.3, "decoded values stay inside their bounds"
  p = fit.apply(tparams.design(), items, theta)
  assert float(p.spring_k[2]) == 640.0 and float(p.tendon_angles[1]) == 3.6 and float(p.tendon_angles[0]) != 3.6


@pytest.mark.parametrize("name,needle", [("spring_kk", "unknown parameter"), ("spring_k[3]", "out of range"),
                                         ("spring_k[", "unknown parameter")])
def test_bad_fit_names(name, needle):
  with pytest.raises(InputError, match=needle):
    fit.parse(tparams.JointParams, [name])


def _calibrated(mod):
  return mod.load(os.path.join(os.path.dirname(mod.__file__), "data", "calibrated.json"))


def test_calibrated_tensegrity_meets_t1():
  p = _calibrated(tparams)
  target = np.asarray(paper.t1_targets())
  d = jnp.array([1.0, 0.0, 0.0])
  defl = jnp.linspace(0.0, tprot.T1_DEFLECTION, 21)
  k = np.asarray(jax.jit(jax.vmap(lambda t: tprot.t1_push(p, t, d, defl)[1], in_axes=0))(jnp.asarray(tprot.T1_TENSIONS))) / 1e3
  rel = np.abs(k - target) / target
  assert np.all(rel < 0.02), f"calibrated T1 vs the paper's line at 3, 6, 9, 12 N: {k} vs {target}"


def test_calibrated_gripper_meets_g1_g3():
  p = _calibrated(gparams)
  g1 = gprot.g1(p, forces=(10.0, 110.0))
  for key in ("k1", "k2"):
    rel = np.abs(np.asarray(g1[key]) - np.array(paper.G1_PAPER[key])) / np.array(paper.G1_PAPER[key])
    assert np.all(rel < 0.05), f"calibrated G1 {key}: {np.asarray(g1[key])} vs {paper.G1_PAPER[key]}"
  g3 = np.asarray(gprot.g3(p))
  assert np.all(np.abs(g3 - np.array(paper.G3_PAPER)) < 0.03), f"calibrated G3: {g3}"


def test_params_command(tmp_path, capsys):
  assert tendonsim(["params", "--mechanism", "gripper", "--set", "spring_a=30000"]) == 0
  out = capsys.readouterr().out
  doc = json.loads(out)  # stdout is machine-readable: nothing else on it
  assert doc["params"]["spring_a"] == 30000.0 and doc["mechanism"] == "gripper"
  assert tendonsim(["params", "--mechanism", "tensegrity", "--set", "spring_k=[1, -2, 3]"]) == 2
  assert "spring_k" in capsys.readouterr().err
  path = tmp_path / "p.json"
  assert tendonsim(["params", "--mechanism", "tensegrity", "--out", str(path)]) == 0
  assert tendonsim(["params", "--mechanism", "tensegrity", "--out", str(path)]) == 2, "no overwrite without --force"
  assert tparams.load(str(path)) is not None
