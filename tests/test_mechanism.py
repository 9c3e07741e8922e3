"""Both mechanisms implement `tendonsim.mechanism.Mechanism` with the protocol's names and signatures."""

import inspect

import pytest

from tendonsim import mechanism, registry


def _shape(fn, drop_self: bool):
  """A function's parameters as (name, kind, default) with the protocol's `self` dropped."""
  params = list(inspect.signature(fn).parameters.values())[1 if drop_self else 0:]
  return [(p.name, p.kind, p.default) for p in params]


@pytest.mark.parametrize("name", registry.names())
def test_mechanism_module_implements_the_protocol_name_by_name(name):
  m = registry.get(name)
  missing = [n for n in mechanism.NAMES + mechanism.FUNCTIONS if not hasattr(m, n)]
  assert not missing, f"{name}: missing {missing}"
  assert isinstance(m, mechanism.Mechanism)
  for fn in mechanism.FUNCTIONS:
    want = _shape(getattr(mechanism.Mechanism, fn), drop_self=True)
    assert _shape(getattr(m, fn), drop_self=False) == want, f"{name}.{fn}{inspect.signature(getattr(m, fn))}"
  assert m.NAME == name and m.CONTROLLERS[0] == "feedforward" and len(m.GAINS) >= 1


def test_the_registry_holds_names_only():
  assert all(isinstance(k, str) and isinstance(v, str) for k, v in registry.REGISTRY.items())
  with pytest.raises(ValueError, match="mechanism: expected one of tensegrity, gripper, got 'hand'"):
    registry.get("hand")


@pytest.fixture
def pendulum(monkeypatch):
  """The toy mechanism of tests/toy_pendulum.py, registered by one entry as docs/mechanisms.md says."""
  monkeypatch.setitem(registry.REGISTRY, "pendulum", "toy_pendulum")
  return registry.get("pendulum")


def test_a_third_mechanism_runs_sweep_and_evaluate_through_the_interface(pendulum):
  import numpy as np

  from tendonsim import evaluation, sweep
  test_mechanism_module_implements_the_protocol_name_by_name("pendulum")
  p, _ = pendulum.load_params("design")
  study = pendulum.sweep(p, pendulum.default_config().__class__(n=6, seed=2), None)
  rows = sweep.run(study.fn, study.scenarios, chunk=4, out_dir=None, config=study.config, in_axes=study.in_axes)
  assert rows["angle_rmse"].shape == (6,) and not rows["diverged"].any()
  out = evaluation.run("pendulum", p, evaluation.Options(n=6, seed=2))
  s = evaluation.summarise(out)
  d = s["paired"]["integral_vs_feedforward"]["angle_rmse"]
  assert d["n"] == 6
  # feedback beats the nominal feed-forward on plants it does not know: +-20 % spring and mass
  assert d["mean"] < -2 * d["se"], d
  np.testing.assert_allclose(out.values["integral"]["angle_rmse"], rows["angle_rmse"], rtol=1e-6)
