"""The mechanisms by name: each entry names the module that implements `tendonsim.mechanism.Mechanism` for it."""

import importlib

REGISTRY = {"tensegrity": "jaxtensegrity.mechanism", "gripper": "jaxgripper.mechanism"}


def names() -> tuple:
  return tuple(REGISTRY)


def get(name: str):
  """The registered mechanism `name` (its module, imported on first use); ValueError names the known ones."""
  if name not in REGISTRY:
    raise ValueError(f"mechanism: expected one of {', '.join(REGISTRY)}, got {name!r}")
  return importlib.import_module(REGISTRY[name])
