"""System identification: the fitter and its statistics, and the shipped `calibrated` sets."""

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgripper import params as gparams
from jaxgripper import protocols as gprot
from jaxtensegrity import params as tparams
from jaxtensegrity import protocols as tprot
from scripts import cli
from sysid import fit, paper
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
  assert cli.main(["params", "--mechanism", "gripper", "--set", "spring_a=30000"]) == 0
  out = capsys.readouterr().out
  doc = json.loads(out)  # stdout is machine-readable: nothing else on it
  assert doc["params"]["spring_a"] == 30000.0 and doc["mechanism"] == "gripper"
  assert cli.main(["params", "--mechanism", "tensegrity", "--set", "spring_k=[1, -2, 3]"]) == 2
  assert "spring_k" in capsys.readouterr().err
  path = tmp_path / "p.json"
  assert cli.main(["params", "--mechanism", "tensegrity", "--out", str(path)]) == 0
  assert cli.main(["params", "--mechanism", "tensegrity", "--out", str(path)]) == 2, "no overwrite without --force"
  assert tparams.load(str(path)) is not None
