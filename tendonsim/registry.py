"""The mechanisms by name: each entry names the module that implements `tendonsim.mechanism.Mechanism` for it."""

import importlib

REGISTRY = {"tensegrity": "jaxtensegrity.mechanism", "gripper": "jaxgripper.mechanism"}
# name -> command -> the options (argparse dests) of that command it reads beyond those every mechanism reads;
# the command line refuses them for the others (`cliargs.only`) without importing any mechanism
READS = {
    "tensegrity": {"sweep": ("models", "pose_inputs", "mode"), "evaluate": ("models", "plants", "calibration"),
                   "tune": ("start", "friction_width", "perturbed", "models", "pose_inputs"),
                   "reproduce": ("paper_size", "pose_inputs")},
    "gripper": {"sweep": ("supported",), "tune": ("population", "starts", "supported")},
}


def names() -> tuple:
  return tuple(REGISTRY)


def reading(command: str, option: str) -> tuple:
  """The mechanisms whose `command` reads `option` (`READS`)."""
  return tuple(n for n in REGISTRY if option in READS.get(n, {}).get(command, ()))


def get(name: str):
  """The registered mechanism `name` (its module, imported on first use); ValueError names the known ones."""
  if name not in REGISTRY:
    raise ValueError(f"mechanism: expected one of {', '.join(REGISTRY)}, got {name!r}")
  return importlib.import_module(REGISTRY[name])
