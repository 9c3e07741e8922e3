"""Bench-log format: a CSV of numeric columns with a JSON sidecar (LOG.csv + LOG.csv.json).

The sidecar says what the columns are:

  {"format": "tendonsim-log/1", "mechanism": "gripper", "protocol": "tension_route",
   "units": {"spring": "N", ...}, "noise": {"pos2": 0.05, ...},
   "sample_rate_hz": null, "sensors": ["ATI Mini-40"], "metadata": {...}}

One layout per protocol (LAYOUTS: column -> unit). `noise` gives each measured
column's standard deviation, which weights its residuals in a fit. Loading
checks the sidecar, the columns and their units, NaN rows, empty files and,
where there is a `time` column, that time increases; each problem is a one-line
InputError naming the file and the column. Every measured column needs a
finite, positive noise. Optional columns (VALIDITY): `valid` (1/0) marks rows
a simulation found collapsed or unconverged, with its `solve_residual`; rows
with valid 0 are dropped at loading and listed in `Log.masked`.
"""

import csv
import io
import math
import os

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


class Log:
  def __init__(self, path, meta, columns, masked=()):
    self.path, self.meta, self.columns = path, meta, columns
    self.masked = list(masked)  # file lines (1 = header) of rows left out for valid = 0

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
  try:
    rows = list(csv.reader(io.StringIO(pytree_io.read_text(csv_path, "log", pytree_io.LOG_BYTES), newline="")))
  except csv.Error as e:
    raise InputError(f"log '{csv_path}': not a CSV file ({e})") from None
  if len(rows) < 2:
    raise InputError(f"log '{csv_path}': empty (no data rows)")
  header = [h.strip() for h in rows[0]]
  missing = [c for c in layout if c not in header]
  if missing:
    raise InputError(f"log '{csv_path}': missing column '{missing[0]}'")
  data = {}
  for col in list(layout) + [c for c in VALIDITY if c in header]:
    j = header.index(col)
    vals = []
    for k, row in enumerate(rows[1:], start=2):
      try:
        v = float(row[j])
      except (IndexError, ValueError):
        raise InputError(f"log '{csv_path}': line {k}, column '{col}': not a number ({row[j] if j < len(row) else ''!r})") from None
      if not math.isfinite(v):
        raise InputError(f"log '{csv_path}': line {k}, column '{col}': {v} is not finite")
      vals.append(v)
    data[col] = np.array(vals)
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
  return Log(csv_path, meta, data, masked)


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
