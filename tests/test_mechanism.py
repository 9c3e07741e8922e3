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
