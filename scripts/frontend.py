"""What every command of the front end shares: parameter sets by name, progress bars, the git commit."""

import os
import subprocess
import sys

from tendonsim import registry

MECHANISMS = registry.names()
# Every command's parameter set unless --params says otherwise: the sets identified against the documents'
# figures (`tendonsim sysid --target paper`). `tendonsim design` and `sysid --init` start from
# the design set (the documents' nominal values), since they optimise or fit from it.
DEFAULT_PARAMS = "calibrated"
PARAMS_HELP = "design | calibrated | PATH to a parameter file (default: calibrated)"


def params_module(mechanism: str):
  return registry.get(mechanism).params


def load_params(spec: str, mechanism: str):
  """design | calibrated | a path: the mechanism's parameter set and its name (the mechanism's `load_params`)."""
  return registry.get(mechanism).load_params(spec)


def params_path(spec: str) -> str | None:
  """The file a --params value names, or None for a shipped set (design, calibrated)."""
  return None if spec in ("design", "calibrated") else spec


def git_commit() -> str:
  here = os.path.dirname(os.path.abspath(__file__))
  try:
    out = subprocess.run(["git", "-C", here, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5)
    return out.stdout.strip() or "unknown"
  except (OSError, subprocess.SubprocessError):
    return "unknown"


def progress(disabled: bool):
  """A tqdm factory on stderr: progress(total=..., desc=..., unit=...) -> bar."""
  from tqdm import tqdm
  return lambda **kw: tqdm(disable=disabled, file=sys.stderr, dynamic_ncols=True, **kw)



def model_module(mechanism: str):
  return registry.get(mechanism).model
