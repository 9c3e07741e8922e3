"""Parameter pytrees <-> JSON, with validation at the point of entry.

A mechanism's parameters are one `flax.struct.dataclass`. Each array field is
declared with `param(units, lo, hi, shape)`; those bounds are checked once,
when a set is made or loaded, and a violation raises `InputError` with a
one-line message naming the field and the value.
"""

import dataclasses
import hashlib
import json
import math
import os
import tempfile
from typing import Any, TypeVar

import numpy as np
from flax import struct

from tendonsim.errors import InputError, OutputExists

T = TypeVar("T")


def param(units: str, lo: float | None = None, hi: float | None = None,
          shape: tuple[int, ...] = (), lo_open: bool = False, doc: str = ""):
  """A differentiable array field with its units, bounds and shape."""
  return struct.field(pytree_node=True, metadata=dict(
      units=units, lo=lo, hi=hi, shape=shape, lo_open=lo_open, doc=doc))


def array_fields(cls) -> list[dataclasses.Field]:
  return [f for f in dataclasses.fields(cls) if f.metadata.get("pytree_node", True)
          and "units" in f.metadata]


def check_field(name: str, value: Any, meta: dict) -> np.ndarray:
  """Converts one field to float64 and checks its shape, finiteness and bounds."""
  try:
    arr = np.asarray(value, dtype=np.float64)
  except (TypeError, ValueError):
    raise InputError(f"parameter '{name}': expected a number or list of numbers, got {value!r}") from None
  shape = tuple(meta.get("shape", ()))
  if arr.shape != shape:
    raise InputError(f"parameter '{name}': expected shape {list(shape)}, got {list(arr.shape)} ({value!r})")
  if not np.all(np.isfinite(arr)):
    raise InputError(f"parameter '{name}': must be finite, got {arr.tolist()!r}")
  lo, hi = meta.get("lo"), meta.get("hi")
  if lo is not None:
    bad = arr <= lo if meta.get("lo_open") else arr < lo
    if np.any(bad):
      rel = ">" if meta.get("lo_open") else ">="
      raise InputError(f"parameter '{name}': must be {rel} {lo} {meta['units']}, got {arr.tolist()!r}")
  if hi is not None and np.any(arr > hi):
    raise InputError(f"parameter '{name}': must be <= {hi} {meta['units']}, got {arr.tolist()!r}")
  return arr


def from_dict(cls: type[T], data: dict, name: str) -> T:
  """Builds `cls` from a plain dict: every array field present, none unknown."""
  if not isinstance(data, dict):
    raise InputError(f"{name}: expected a JSON object of parameters, got {type(data).__name__}")
  fields = {f.name: f for f in dataclasses.fields(cls)}
  unknown = sorted(set(data) - set(fields))
  if unknown:
    raise InputError(f"{name}: unknown parameter '{unknown[0]}'")
  values = {}
  for f in dataclasses.fields(cls):
    if f.name not in data:
      raise InputError(f"{name}: missing parameter '{f.name}'")
    if "units" in f.metadata:
      values[f.name] = check_field(f.name, data[f.name], f.metadata)
    else:
      values[f.name] = data[f.name]
  return cls(**values)


def to_dict(params: Any) -> dict:
  """Plain-JSON view of a parameter pytree (arrays become lists)."""
  out = {}
  for f in dataclasses.fields(params):
    v = getattr(params, f.name)
    if "units" in f.metadata:
      arr = np.asarray(v, dtype=np.float64)
      out[f.name] = arr.tolist() if arr.ndim else float(arr)
    else:
      out[f.name] = v
  return out


def units(cls) -> dict[str, str]:
  return {f.name: f.metadata["units"] for f in array_fields(cls)}


def content_hash(params: Any) -> str:
  """A short, stable hash of a parameter set's values."""
  blob = json.dumps(to_dict(params), sort_keys=True, separators=(",", ":"))
  return hashlib.sha256(blob.encode()).hexdigest()[:16]


def read_json(path: str, what: str) -> Any:
  """Reads a JSON file; a missing or malformed file gives a one-line InputError."""
  try:
    with open(path, encoding="utf-8") as fh:
      text = fh.read()
  except OSError as e:
    raise InputError(f"{what} '{path}': cannot read ({e.strerror})") from None
  try:
    return json.loads(text)  # NaN/Infinity parse, so that field validation can name the field
  except json.JSONDecodeError as e:
    raise InputError(f"{what} '{path}': not valid JSON (line {e.lineno}, column {e.colno}: {e.msg})") from None


def write_atomic(path: str, text: str, overwrite: bool = False) -> None:
  """Writes `text` to `path` through a temporary file and a rename."""
  if os.path.exists(path) and not overwrite:
    raise OutputExists(f"output '{path}' exists")
  os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)

  def write(tmp):
    with open(tmp, "w", encoding="utf-8") as fh:
      fh.write(text)
  replace_via(path, write)


def replace_via(path: str, write) -> None:
  """Runs write(tmp) on a temporary file beside `path` (same name ending), then renames it onto `path`: the
  file is whole or absent, and gets the mode a new file would (0666 less the umask, not mkstemp's 0600)."""
  fd, tmp = tempfile.mkstemp(dir=os.path.dirname(os.path.abspath(path)), prefix=".tmp-",
                             suffix=os.path.basename(path))
  os.close(fd)
  try:
    os.chmod(tmp, 0o666 & ~_umask())
    write(tmp)
    os.replace(tmp, path)
  except BaseException:
    if os.path.exists(tmp):
      os.unlink(tmp)
    raise


def _umask() -> int:
  mask = os.umask(0o022)
  os.umask(mask)
  return mask


def dumps(obj: Any) -> str:
  """JSON text with finite numbers only (NaN/Inf become null)."""
  return json.dumps(_finite(obj), indent=2, sort_keys=False) + "\n"


def _finite(obj):
  if isinstance(obj, dict):
    return {k: _finite(v) for k, v in obj.items()}
  if isinstance(obj, (list, tuple)):
    return [_finite(v) for v in obj]
  if isinstance(obj, (float, np.floating)):
    return float(obj) if math.isfinite(obj) else None
  if isinstance(obj, np.integer):
    return int(obj)
  if isinstance(obj, np.ndarray):
    return _finite(obj.tolist())
  return obj


def load_file(cls: type[T], path: str, mechanism: str, static: tuple[str, ...] = ()) -> T:
  """Reads a parameter file written by a mechanism's `to_json` (or a bare dict of parameters).

  static: non-array fields (floats) converted here; validation of values is the caller's.
  """
  data = read_json(path, "parameter file")
  if isinstance(data, dict) and "params" in data:
    if data.get("mechanism", mechanism) != mechanism:
      raise InputError(f"parameter file '{path}': mechanism is '{data.get('mechanism')}', expected '{mechanism}'")
    data = data["params"]
  for key in static:
    if isinstance(data, dict) and key in data:
      try:
        data = dict(data, **{key: float(data[key])})
      except (TypeError, ValueError):
        raise InputError(f"parameter '{key}': expected a number, got {data[key]!r}") from None
  return from_dict(cls, data, f"parameter file '{path}'")
