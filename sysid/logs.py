"""Bench-log format: a CSV of numeric columns with a JSON sidecar (LOG.csv + LOG.csv.json).

The sidecar says what the columns are:

  {"format": "tendonsim-log/1", "mechanism": "gripper", "protocol": "tension_route",
   "units": {"spring": "N", ...}, "noise": {"pos2": 0.05, ...},
   "sample_rate_hz": null, "sensors": ["ATI Mini-40"], "metadata": {...}}

One layout per protocol (LAYOUTS: column -> unit). `noise` gives each measured
column's standard deviation, which weights its residuals in a fit. Loading
checks the sidecar, the columns and their units, NaN rows, empty files and,
where there is a `time` column, that time increases; each problem is a one-line
InputError naming the file and the column. A cell is a plain decimal number
(`NUMBER`: no `1_4`, hex or `nan`); a header names each column once; every
value lies in its column's range (RANGES: an input within what the protocol
sets, docs/logs.md; a measurement within what any bench could read). Every
measured column needs a finite, positive noise. Optional columns (VALIDITY): `valid` (1/0) marks rows
a simulation found collapsed or unconverged, with its `solve_residual`; rows
with valid 0 are dropped at loading and listed in `Log.masked`.
"""

import csv
import hashlib
import io
import math
import os
import re

import numpy as np

from tendonsim import pytree_io, schema
from tendonsim.errors import InputError, OutputExists

FORMAT = "tendonsim-log/1"
LAYOUTS = {
    ("tensegrity", "load_deflection"): {"tension_set": "N", "deflection": "m", "force": "N"},
    ("tensegrity", "frequency_response"): {"freq": "Hz", "magnitude": "m"},
    ("tensegrity", "static_loads"): {"fx": "N", "fy": "N", "fz": "N", "t1": "N", "t2": "N", "t3": "N", "t4": "N",
                                     "roll": "rad", "pitch": "rad", "yaw": "rad"},
    ("tensegrity", "dynamic_disturbance"): {"time": "s", "displacement": "m", "force": "N"},
    ("gripper", "spring_force_deflection"): {"deflection": "m", "force": "N"},
    ("gripper", "tension_route"): {"spring": "N", "q1": "rad", "pos2": "N", "pos3": "N", "pos4": "N"},
    ("gripper", "torque_deflection"): {"f_st": "N", "q2": "rad", "torque": "N m"},
    ("gripper", "stiffening_grasp"): {"time": "s", "contact": "N", "q2": "rad"},
}
VALIDITY = {"valid": "1", "solve_residual": "N"}  # optional in every layout: rows with valid 0 are not fitted
INPUTS = {  # columns that are set, not measured
    "load_deflection": ("tension_set", "deflection"), "frequency_response": ("freq",),
    "static_loads": ("fx", "fy", "fz"), "dynamic_disturbance": ("time", "displacement"),
    "spring_force_deflection": ("deflection",), "tension_route": ("spring", "q1"),
    "torque_deflection": ("f_st", "q2"), "stiffening_grasp": ("time",),
}
PROTOCOL_RANGES = {  # input column -> (lo, hi), SI: what the protocol sets (docs/logs.md, SPEC.md)
    "load_deflection": {"tension_set": (3.0, 12.0), "deflection": (0.0, 0.005)},  # T1: 3-12 N, pushed 0-5 mm
    "static_loads": {"fx": (-5.0, 5.0), "fy": (-5.0, 5.0), "fz": (-5.0, 5.0)},  # paper 2.3: loads of 0.5-5 N
    "frequency_response": {"freq": (0.1, 15.0)},  # T2: 0.1-15 Hz
    "dynamic_disturbance": {"time": (0.0, 3600.0), "displacement": (0.0, 0.008)},  # T3: 0-8 mm; at most an hour
    "spring_force_deflection": {"deflection": (0.005, 0.075)},  # the thesis's spring test: 5-75 mm
    "tension_route": {"spring": (10.0, 100.0), "q1": (0.0, 0.4)},  # thesis Exp. 2: 10-100 N, q1 0-0.4 rad
    "torque_deflection": {"f_st": (10.0, 110.0), "q2": (-0.2, 0.2)},  # G1: 10-110 N, +-0.2 rad
    "stiffening_grasp": {"time": (0.0, 3600.0)},  # at most an hour
}
READING_LIMITS = {  # unit -> largest |value| of a measured column: far beyond either bench, short of absurd
    "N": 1e4,  # the gripper's spring at 75 mm reads ~600 N on the calibrated set; no load cell here reads 10 kN
    "N m": 1e3,  # joint torques are below 1 N m
    "m": 1.0,  # both mechanisms are under 0.3 m across
    "rad": math.pi,  # an angle (Euler angles, q2) within one turn
}
NUMBER = re.compile(r"\s*[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\s*")  # a plain decimal number: no 1_4, 0x1, nan


class Log:
  def __init__(self, path, meta, columns, masked=(), digest=None):
    self.path, self.meta, self.columns = path, meta, columns
    self.masked = list(masked)  # file lines (1 = header) of rows left out for valid = 0
    self.digest = digest  # sha256 of the CSV's text (`check_distinct`), None for a log made in memory

  def masked_note(self) -> str:
    """One line saying which rows are left out, or ''."""
    if not self.masked:
      return ""
    lines = ", ".join(str(k) for k in self.masked[:12]) + (" ..." if len(self.masked) > 12 else "")
    return (f"log '{self.path}': {len(self.masked)} of {len(self.masked) + self.n_rows} rows marked invalid "
            f"(collapsed or unconverged equilibrium) are not fitted: lines {lines}")

  @property
  def n_rows(self) -> int:
    return len(next(iter(self.columns.values())))

  @property
  def protocol(self):
    return self.meta["protocol"]

  @property
  def mechanism(self):
    return self.meta["mechanism"]

  def noise(self, column):
    return float(self.meta.get("noise", {}).get(column, 1.0))


def sidecar_path(csv_path):
  return csv_path + ".json"


def load(csv_path: str) -> Log:
  side = sidecar_path(csv_path)
  if not os.path.exists(side):
    raise InputError(f"log '{csv_path}': no sidecar '{side}' describing its columns")
  meta = pytree_io.read_json(side, "log sidecar")
  if not isinstance(meta, dict) or meta.get("format") != FORMAT:
    raise InputError(f"log sidecar '{side}': 'format' must be '{FORMAT}'")
  key = (meta.get("mechanism"), meta.get("protocol"))
  if key not in LAYOUTS:
    raise InputError(f"log sidecar '{side}': unknown mechanism/protocol {list(key)}")
  layout = LAYOUTS[key]
  units = meta.get("units", {})
  if not isinstance(units, dict):
    raise InputError(f"log sidecar '{side}': 'units' must be an object of column -> unit, got {schema.show(units)}")
  for col, unit in layout.items():
    if units.get(col) != unit:
      raise InputError(f"log '{csv_path}': column '{col}' must be in {unit}, sidecar says {schema.show(units.get(col), 40)}")
  _check_noise(side, meta.get("noise", {}), layout, INPUTS[key[1]])
  text = pytree_io.read_text(csv_path, "log", pytree_io.LOG_BYTES)
  try:
    rows = list(csv.reader(io.StringIO(text, newline="")))
  except csv.Error as e:
    raise InputError(f"log '{csv_path}': not a CSV file ({e})") from None
  if len(rows) < 2:
    raise InputError(f"log '{csv_path}': empty (no data rows)")
  header = [h.strip() for h in rows[0]]
  twice = _first_repeat(header)
  if twice is not None:
    raise InputError(f"log '{csv_path}': column '{schema.show(twice, 40)[1:-1]}' appears twice in the header")
  missing = [c for c in layout if c not in header]
  if missing:
    raise InputError(f"log '{csv_path}': missing column '{missing[0]}'")
  data = {}
  for col in list(layout) + [c for c in VALIDITY if c in header]:
    j = header.index(col)
    data[col] = np.array([_cell(csv_path, k, col, row[j] if j < len(row) else "")
                          for k, row in enumerate(rows[1:], start=2)])
  for col in layout:
    _check_range(csv_path, col, data[col], layout[col], *_range(key[1], col, layout[col]))
  if "time" in data and np.any(np.diff(data["time"]) <= 0):
    k = int(np.argmax(np.diff(data["time"]) <= 0)) + 3
    raise InputError(f"log '{csv_path}': line {k}, column 'time': time does not increase")
  masked = []
  if "valid" in data:
    valid = data.pop("valid")
    data.pop("solve_residual", None)
    if not np.all((valid == 0) | (valid == 1)):
      k = int(np.argmax((valid != 0) & (valid != 1))) + 2
      raise InputError(f"log '{csv_path}': line {k}, column 'valid': {valid[k - 2]} is not 0 or 1")
    if not np.any(valid == 1):
      raise InputError(f"log '{csv_path}': every row is marked invalid (column 'valid'): nothing to fit")
    masked = [int(k) + 2 for k in np.flatnonzero(valid == 0)]
    data = {c: v[valid == 1] for c, v in data.items()}
  data.pop("solve_residual", None)
  return Log(csv_path, meta, data, masked, hashlib.sha256(text.encode()).hexdigest())


def _first_repeat(names):
  """The first name that appeared before it in `names`, or None."""
  seen = set()
  for name in names:
    if name in seen:
      return name
    seen.add(name)
  return None


def _cell(path: str, line: int, col: str, text: str) -> float:
  """One CSV cell as a float: a plain decimal number (NUMBER), finite; else a one-line error naming it."""
  where = f"log '{path}': line {line}, column '{col}'"
  try:
    v = float(text)
  except ValueError:
    raise InputError(f"{where}: not a number ({schema.show(text, 40)})") from None
  if not math.isfinite(v):
    raise InputError(f"{where}: {schema.show(text.strip(), 40)} is not finite")
  if not NUMBER.fullmatch(text):  # float() also reads '1_4' as 14
    raise InputError(f"{where}: {schema.show(text, 40)} is not a plain decimal number (digits, one '.', an exponent)")
  return v


def _range(protocol: str, col: str, unit: str) -> tuple[float, float, str]:
  """(lo, hi, why) of a column: the protocol's setting for an input, READING_LIMITS for a measurement."""
  if col in PROTOCOL_RANGES.get(protocol, {}):
    return (*PROTOCOL_RANGES[protocol][col], f"the range {protocol} sets (docs/logs.md)")
  lim = READING_LIMITS.get(unit, math.inf)
  return -lim, lim, "beyond any reading of this bench"


def _check_range(path: str, col: str, vals: np.ndarray, unit: str, lo: float, hi: float, why: str) -> None:
  """Every value of a column within [lo, hi], else a one-line error naming the first one outside."""
  bad = (vals < lo) | (vals > hi)
  if np.any(bad):
    k = int(np.argmax(bad))
    raise InputError(f"log '{path}': line {k + 2}, column '{col}': {float(vals[k])!r} {unit} is outside "
                     f"[{lo:g}, {hi:g}] {unit}, {why}")


def check_distinct(loaded) -> None:
  """Each log counts once: no file given twice, no two files with the same CSV text (a one-line error)."""
  for k, lg in enumerate(loaded):
    for prev in loaded[:k]:
      if os.path.realpath(lg.path) == os.path.realpath(prev.path):
        raise InputError(f"log '{lg.path}': given twice (each log counts once in a fit)")
      if lg.digest is not None and lg.digest == prev.digest:
        raise InputError(f"log '{lg.path}': the same data as '{prev.path}' (identical CSV); each log counts once "
                         "in a fit")


def _check_noise(side, noise, layout, inputs) -> None:
  """The sidecar's noise: an object giving every measured column a finite, positive standard deviation."""
  if not isinstance(noise, dict):
    raise InputError(f"log sidecar '{side}': 'noise' must be an object of column -> standard deviation, "
                     f"got {schema.show(noise)}")
  measured = [c for c in layout if c not in inputs]
  for col, v in noise.items():
    if col not in measured:
      raise InputError(f"log sidecar '{side}': noise of unknown or input column '{col}'"
                       f"{schema.nearest(col, measured)}")
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
      raise InputError(f"log sidecar '{side}': noise of '{col}' must be a finite number > 0, got {schema.show(v)}")
  for col in measured:
    if col not in noise:
      raise InputError(f"log sidecar '{side}': no noise for measured column '{col}' (its standard deviation, "
                       f"in {layout[col]})")


def write(csv_path: str, mechanism: str, protocol: str, columns: dict, noise: dict, metadata: dict,
          overwrite: bool = False, sensors=()) -> None:
  """Writes a log and its sidecar, each through a temporary file and a rename."""
  layout = LAYOUTS[(mechanism, protocol)]
  if os.path.exists(csv_path) and not overwrite:
    raise OutputExists(f"output '{csv_path}' exists")
  names = list(layout) + [c for c in VALIDITY if c in columns]
  buf = io.StringIO()
  w = csv.writer(buf)
  w.writerow(names)
  for row in zip(*(np.asarray(columns[c]).ravel() for c in names)):
    w.writerow([repr(float(v)) for v in row])
  meta = {"format": FORMAT, "mechanism": mechanism, "protocol": protocol,
          "units": dict(layout, **{c: u for c, u in VALIDITY.items() if c in columns}), "noise": noise,
          "sample_rate_hz": None, "sensors": list(sensors), "metadata": metadata}
  pytree_io.write_atomic(sidecar_path(csv_path), pytree_io.dumps(meta), overwrite=True)
  pytree_io.write_atomic(csv_path, buf.getvalue(), overwrite=True)
