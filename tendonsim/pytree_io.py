"""Parameter pytrees <-> JSON, with validation at the point of entry.

A mechanism's parameters are one `flax.struct.dataclass`. Each array field is
declared with `param(units, lo, hi, shape, limit=...)` and each static float
with `static_param(default, units, lo, hi)`; every field has a lower and an
upper bound (`bounds`; the upper one argued in its comment). They are checked once, when a set is made or
loaded, and a violation raises `InputError` with a one-line message naming the
field and the value. The file format (strict types, units, `base`) is
`tendonsim.schema`'s.
"""

import dataclasses
import hashlib
import json
import math
import os
import re
import stat
import tempfile
from typing import Any, TypeVar

import numpy as np
from flax import struct

from tendonsim import schema
from tendonsim.errors import InputError, OutputExists

T = TypeVar("T")


def param(units: str, lo: float | None = None, hi: float | None = None,
          shape: tuple[int, ...] = (), lo_open: bool = False, doc: str = "",
          limit: float | tuple[float, float] | None = None):
  """A differentiable array field with its units, bounds and shape.

  lo, hi: the model's own bounds (a friction ratio below 1, a bend beyond 90
  deg); fits stay inside them. limit: the plausibility range, an upper bound
  or (lower, upper) where the model has none, argued in the field's comment;
  a value outside is an input error, but fits are not bounded by it.
  """
  lim = limit if isinstance(limit, tuple) else (None, limit)
  return struct.field(pytree_node=True, metadata=dict(
      units=units, lo=lo, hi=hi, shape=shape, lo_open=lo_open, doc=doc, limit_lo=lim[0], limit_hi=lim[1]))


def bounds(meta: dict) -> tuple[float | None, float | None]:
  """The accepted range of a field: its own bounds, narrowed by its plausibility limit."""
  lo, hi = meta.get("lo"), meta.get("hi")
  if meta.get("limit_lo") is not None:
    lo = meta["limit_lo"] if lo is None else max(lo, meta["limit_lo"])
  if meta.get("limit_hi") is not None:
    hi = meta["limit_hi"] if hi is None else min(hi, meta["limit_hi"])
  return lo, hi


def static_param(default: float, units: str, lo: float, hi: float, lo_open: bool = True):
  """A static (non-differentiable) float field, e.g. a timestep: changing it recompiles."""
  return struct.field(pytree_node=False, default=default, metadata=dict(
      units=units, lo=lo, hi=hi, shape=(), lo_open=lo_open, static=True))


def static_fields(cls) -> list[dataclasses.Field]:
  return [f for f in dataclasses.fields(cls) if f.metadata.get("static")]


def array_fields(cls) -> list[dataclasses.Field]:
  return [f for f in dataclasses.fields(cls) if f.metadata.get("pytree_node", True)
          and "units" in f.metadata]


def check_field(name: str, value: Any, meta: dict) -> np.ndarray:
  """Converts one field to float64 and checks its shape, finiteness and bounds."""
  if isinstance(value, (bool, np.bool_, str, bytes)) or value is None:
    raise InputError(f"parameter '{name}': expected a number or list of numbers, got {schema.show(value)}")
  try:
    arr = np.asarray(value, dtype=np.float64)
  except (TypeError, ValueError, OverflowError):
    raise InputError(f"parameter '{name}': expected a number or list of numbers, got {schema.show(value)}") from None
  shape = tuple(meta.get("shape", ()))
  if arr.shape != shape:
    raise InputError(f"parameter '{name}': expected shape {list(shape)}, got {list(arr.shape)} ({schema.show(value)})")
  if not np.all(np.isfinite(arr)):
    raise InputError(f"parameter '{name}': must be finite, got {schema.show(arr)}")
  lo, hi = bounds(meta)
  if lo is not None:
    bad = arr <= lo if meta.get("lo_open") and lo == meta.get("lo") else arr < lo
    if np.any(bad):
      rel = ">" if meta.get("lo_open") and lo == meta.get("lo") else ">="
      raise InputError(f"parameter '{name}': must be {rel} {lo} {meta['units']}, got {schema.show(arr)}")
  if hi is not None and np.any(arr > hi):
    raise InputError(f"parameter '{name}': must be <= {hi} {meta['units']}, got {schema.show(arr)}")
  return arr


def from_dict(cls: type[T], data: dict, name: str, units: dict | None = None, base: Any = None) -> T:
  """Builds `cls` from JSON values (see `tendonsim.schema`): strict types and shapes, values given in
  `units` converted to each field's unit, every field present unless `base` (a `cls`) supplies it."""
  if not isinstance(data, dict):
    raise InputError(f"{name}: expected a JSON object of parameters, got {type(data).__name__}")
  fields = {f.name: f for f in dataclasses.fields(cls)}
  for key in list(data) + list(units or {}):
    if key not in fields:
      raise schema.unknown_key(name, key, fields)
  values = {}
  for f in dataclasses.fields(cls):
    if f.name not in data:
      if base is None:
        raise InputError(f"{name}: missing parameter '{f.name}' (or name a base set, \"base\": \"design\")")
      values[f.name] = getattr(base, f.name)
      continue
    meta = f.metadata
    if "units" not in meta:
      values[f.name] = data[f.name]
      continue
    factor = schema.conversion(f.name, units[f.name], meta["units"]) if f.name in (units or {}) else 1.0
    arr = schema.strict_array(f.name, data[f.name], tuple(meta.get("shape", ()))) * factor
    arr = check_field(f.name, arr, meta)
    values[f.name] = float(arr) if meta.get("static") else arr
  return cls(**values)


def to_dict(params: Any) -> dict:
  """Plain-JSON view of a parameter pytree (arrays become lists)."""
  out = {}
  for f in dataclasses.fields(params):
    v = getattr(params, f.name)
    if "units" in f.metadata and not f.metadata.get("static"):
      arr = np.asarray(v, dtype=np.float64)
      out[f.name] = arr.tolist() if arr.ndim else float(arr)
    else:
      out[f.name] = v
  return out


def units(cls) -> dict[str, str]:
  return {f.name: f.metadata["units"] for f in dataclasses.fields(cls) if "units" in f.metadata}


def content_hash(params: Any) -> str:
  """A short, stable hash of a parameter set's values."""
  blob = json.dumps(to_dict(params), sort_keys=True, separators=(",", ":"))
  return hashlib.sha256(blob.encode()).hexdigest()[:16]


JSON_BYTES = 4 * 2**20  # a parameter file, sidecar or target: a few KiB in practice; 4 MiB is far beyond any
LOG_BYTES = 256 * 2**20  # a bench log's CSV: 10^6+ rows of a few columns
STATE_BYTES = 64 * 2**20  # the tool's own state files (a sweep manifest, a checkpoint's config.json)
INT_DIGITS = 4300  # Python's int-string conversion limit (sys.get_int_max_str_digits()); no parameter comes near it


def read_json(path: str, what: str, limit: int = JSON_BYTES) -> Any:
  """Reads a JSON file of at most `limit` bytes; a missing, oversized or malformed file gives a one-line InputError."""
  text = read_text(path, what, limit)
  try:
    return json.loads(text, object_pairs_hook=_no_duplicates, parse_int=_int)  # NaN/Infinity parse: field
  except json.JSONDecodeError as e:  # validation names the field
    raise InputError(f"{what} '{path}': not valid JSON (line {e.lineno}, column {e.colno}: {e.msg})") from None
  except RecursionError:
    raise InputError(f"{what} '{path}': JSON nested too deeply") from None
  except _Duplicate as e:
    raise InputError(f"{what} '{path}': key '{schema.show(e.args[0], 40)[1:-1]}' appears twice") from None
  except _HugeInt as e:
    raise InputError(f"{what} '{path}': key '{_key_before(text, e.args[0])}': an integer of {len(e.args[0])} "
                     f"digits, beyond the {INT_DIGITS} digits read (no value comes near that)") from None


class _Duplicate(Exception):
  pass


class _HugeInt(Exception):
  pass


def _int(text: str) -> int:
  """json's integer parser, with a one-line error (not Python's ValueError) past INT_DIGITS digits."""
  if len(text.lstrip("-")) > INT_DIGITS:
    raise _HugeInt(text)
  return int(text)


def _key_before(text: str, number: str) -> str:
  """The last object key before `number` in `text` (where a JSON parser met it), shown short; '?' if none."""
  keys = re.findall(r'"((?:[^"\\]|\\.)*)"\s*:', text[:max(text.find(number), 0)])
  return schema.show(keys[-1], 40)[1:-1] if keys else "?"


def _no_duplicates(pairs):
  out = {}
  for k, v in pairs:
    if k in out:
      raise _Duplicate(k)
    out[k] = v
  return out


def _size(n: int) -> str:
  return f"{n >> 20} MiB" if n >= 2**20 else f"{n >> 10} KiB"


def read_text(path: str, what: str, limit: int = JSON_BYTES) -> str:
  """A regular UTF-8 text file of at most `limit` bytes; a device, pipe or directory, an unreadable, oversized,
  binary or non-UTF-8 file gives a one-line InputError. At most limit + 1 bytes are ever read."""
  try:
    st = os.stat(path)
    if stat.S_ISDIR(st.st_mode):
      raise InputError(f"{what} '{path}': is a directory")
    if not stat.S_ISREG(st.st_mode):
      raise InputError(f"{what} '{path}': not a regular file (a device, pipe or socket)")
    if st.st_size > limit:
      raise InputError(f"{what} '{path}': {st.st_size} bytes, larger than the {_size(limit)} read")
    with open(path, "rb") as fh:
      raw = fh.read(limit + 1)
  except OSError as e:
    raise InputError(f"{what} '{path}': cannot read ({e.strerror})") from None
  if len(raw) > limit:
    raise InputError(f"{what} '{path}': larger than the {_size(limit)} read")
  try:
    text = raw.decode("utf-8")
  except UnicodeDecodeError as e:
    raise InputError(f"{what} '{path}': not UTF-8 text (byte {e.start})") from None
  if "\x00" in text:
    raise InputError(f"{what} '{path}': binary (NUL byte), not text")
  return text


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


def load_file(cls: type[T], path: str, mechanism: str, bases: dict | None = None) -> T:
  """Reads a parameter file (`tendonsim.schema`'s format, or a bare dict of every parameter).

  bases: name -> function returning that shipped set, for files that name a
  `base`. Cross-field validation is the caller's.
  """
  where = f"parameter file '{path}'"
  base, units_, data = schema.split_file(read_json(path, "parameter file"), where, mechanism)
  start = None
  if base is not None:
    if base not in (bases or {}):
      raise InputError(f"{where}: base '{base}' is not available for the {mechanism}")
    start = bases[base]()
  return from_dict(cls, data, where, units_, start)


def file_text(mechanism: str, cls, p) -> str:
  """The parameter file the tool writes for p, checked to reload to the same values (no null, no rounding)."""
  text = dumps({"mechanism": mechanism, "units": units(cls), "params": to_dict(p)})
  again = from_dict(cls, json.loads(text)["params"], "written parameter file")
  if to_dict(again) != to_dict(p):
    raise InputError(f"parameter set for the {mechanism} does not survive a JSON round trip")
  return text


def set_values(cls, data: dict, assignments: list[str], where: str = "--set") -> dict:
  """data (a `to_dict` view) with NAME=VALUE assignments applied; VALUE is JSON, a scalar fills a vector field."""
  fields = {f.name: f for f in dataclasses.fields(cls) if "units" in f.metadata}
  out = dict(data)
  for item in assignments:
    name, sep, value = item.partition("=")
    name = name.strip()
    if not sep:
      raise InputError(f"{where}: expected NAME=VALUE, got {schema.show(item)}")
    if name not in fields:
      raise schema.unknown_key(where, name, fields)
    try:
      parsed = json.loads(value, parse_constant=lambda c: float(c), parse_int=_int)
    except (json.JSONDecodeError, RecursionError, _HugeInt):
      raise InputError(f"{where} {name}: value {schema.show(value)} is not a number or JSON list") from None
    out[name] = schema.broadcast(name, parsed, tuple(fields[name].metadata.get("shape", ())))
  return out
