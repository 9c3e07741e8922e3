"""The parameter-file schema: strict JSON values, declared units, nearest-name hints.

A parameter file is

  {"mechanism": "tensegrity", "base": "design", "units": {"central_k": "N/mm"},
   "params": {"central_k": 100}}

- `params`: every field of the set, or only the changed ones when `base`
  names a shipped set ("design" or "calibrated") to start from.
- Values are JSON numbers (integers or floats) or nested lists of them in the
  field's shape. Strings, booleans and null are errors, never converted;
  NaN/Infinity and integers beyond the float range are errors too.
- `units` (optional): a field's unit as the file gives it. The field's own
  unit (see `param`) is accepted as is; a unit in `CONVERSIONS` is converted
  to it by the table's factor (N/mm -> N/m multiplies by 1000); any other unit
  is an error. Files the tool writes carry every field's own unit.
- An unknown key, in the file or in `params`/`units`, is an error naming the
  nearest known name.
"""

import difflib
import math
from typing import Any

import numpy as np

from tendonsim.errors import InputError

FILE_KEYS = ("mechanism", "base", "units", "params")
BASES = ("design", "calibrated")

# (unit in a file, field's unit) -> factor that converts the file's value to the field's unit. Explicit on
# purpose: no unit algebra, so a unit not listed is an error rather than a guess.
CONVERSIONS = {
    ("mm", "m"): 1e-3, ("cm", "m"): 1e-2, ("um", "m"): 1e-6,
    ("g", "kg"): 1e-3,
    ("ms", "s"): 1e-3,
    ("deg", "rad"): math.pi / 180.0,
    ("mN", "N"): 1e-3,
    ("N/mm", "N/m"): 1e3, ("N/cm", "N/m"): 1e2,
    ("N/mm^2", "N/m^2"): 1e6, ("N/cm^2", "N/m^2"): 1e4,
    ("N mm", "N m"): 1e-3, ("N mm/rad", "N m/rad"): 1e-3, ("N mm/deg", "N m/rad"): 1e-3 * 180.0 / math.pi,
    ("mm/s", "m/s"): 1e-3, ("deg/s", "rad/s"): math.pi / 180.0, ("rpm", "rad/s"): 2.0 * math.pi / 60.0,
    ("kHz", "Hz"): 1e3,
    ("g", "m/s^2"): 9.80665,
    ("%", "1"): 1e-2,
}


def show(value: Any, limit: int = 60) -> str:
  """repr(value) cut to `limit` characters, so that a huge array never floods an error message."""
  if isinstance(value, np.ndarray):
    value = value.tolist() if value.size <= 64 else f"<array of shape {list(value.shape)}>"
  text = repr(value)
  return text if len(text) <= limit else text[:limit - 4] + " ..."


def nearest(name: str, known) -> str:
  """' (did you mean 'x'?)' for the closest known name, or ''."""
  hit = difflib.get_close_matches(str(name), list(known), n=1, cutoff=0.6)
  return f" (did you mean '{hit[0]}'?)" if hit else ""


def unknown_key(where: str, name: Any, known) -> InputError:
  text = str(name) if len(str(name)) <= 40 else str(name)[:36] + " ..."
  return InputError(f"{where}: unknown key '{text}'{nearest(name, known)}")


def strict_number(name: str, value: Any) -> float:
  """A JSON number as a float: bool, str, null and out-of-range integers are errors."""
  if isinstance(value, bool) or not isinstance(value, (int, float)):
    raise InputError(f"parameter '{name}': expected a number, got {type(value).__name__} {show(value)}")
  try:
    out = float(value)
  except OverflowError:
    raise InputError(f"parameter '{name}': integer {show(value)} is too large for a float") from None
  if not math.isfinite(out):
    raise InputError(f"parameter '{name}': must be finite, got {out}")
  return out


def strict_array(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
  """A JSON number or nested list of numbers of exactly `shape`, as float64."""
  def walk(v, dims):
    if not dims:
      return strict_number(name, v)
    if not isinstance(v, list):
      raise InputError(f"parameter '{name}': expected a list of {dims[0]} numbers (shape {list(shape)}), "
                       f"got {type(v).__name__} {show(v)}")
    if len(v) != dims[0]:
      raise InputError(f"parameter '{name}': expected shape {list(shape)}, got a list of {len(v)} ({show(v)})")
    return [walk(x, dims[1:]) for x in v]
  return np.asarray(walk(value, tuple(shape)), dtype=np.float64)


def broadcast(name: str, value: Any, shape: tuple[int, ...]) -> Any:
  """A scalar given for a vector field, repeated to its shape (for `--set NAME=VALUE`); other values as given."""
  if shape and (isinstance(value, (int, float)) and not isinstance(value, bool)):
    strict_number(name, value)
    return np.full(shape, float(value)).tolist()
  return value


def conversion(name: str, given: Any, unit: str) -> float:
  """The factor that takes a value in the file's unit `given` to the field's `unit`."""
  if not isinstance(given, str):
    raise InputError(f"units of '{name}': expected a unit string such as '{unit}', got {show(given)}")
  if given.strip() == unit:
    return 1.0
  factor = CONVERSIONS.get((given.strip(), unit))
  if factor is None:
    known = [a for (a, b) in CONVERSIONS if b == unit]
    also = f" or {', '.join(repr(k) for k in known)}" if known else ""
    raise InputError(f"units of '{name}': {show(given, 30)} is not '{unit}'{also}")
  return factor


def split_file(data: Any, where: str, mechanism: str) -> tuple[str | None, dict, dict]:
  """A parameter file's (base, units, params), each checked for type; a bare dict is all params."""
  if not isinstance(data, dict):
    raise InputError(f"{where}: expected a JSON object of parameters, got {type(data).__name__}")
  if not any(k in data for k in FILE_KEYS):
    return None, {}, data
  for k in data:
    if k not in FILE_KEYS:
      raise unknown_key(where, k, FILE_KEYS)
  if data.get("mechanism", mechanism) != mechanism:
    raise InputError(f"{where}: mechanism is {show(data.get('mechanism'), 40)}, expected '{mechanism}'")
  base = data.get("base")
  if base is not None and base not in BASES:
    raise InputError(f"{where}: base {show(base, 40)} is not one of {', '.join(BASES)}")
  units = data.get("units", {})
  params = data.get("params", {} if base else None)
  if params is None:
    raise InputError(f"{where}: no 'params' (give every parameter, or name a 'base' set and the changes)")
  for key, v in (("units", units), ("params", params)):
    if not isinstance(v, dict):
      raise InputError(f"{where}: '{key}' must be a JSON object, got {type(v).__name__} {show(v)}")
  return base, units, params
