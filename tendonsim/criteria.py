"""What each reproduced figure is held to, and on what its simulated value rests, from one file per mechanism
(`data/criteria_<mechanism>.json`).

A file holds `rows` (per figure id: the document's `target`, the tolerance's `kind` and `value`, `why`, the
`source` in the document or the rule used, the `data` it is compared with as `tendonsim.targets` keys, and
`construction` where it holds for any parameters), `calibration` (each fit or scan: its `parameters`, the
`figures` whose data it was fitted to, `how`, `where` and `held_out`, the value its rows are predicted at when the
fit is left out) and `history` (a dated line per tolerance change).

A row's basis: "construction" where it says so; else "fitted" where a calibration entry names it or names a row
whose data it shares; else "predicted".
"""

import dataclasses
import json
import math
import os
import re

from tendonsim.errors import InputError

KINDS = ("rel", "abs", "max", "min", "factor")
MECHANISMS = ("tensegrity", "gripper")
DIR = os.path.join(os.path.dirname(__file__), "data")


@dataclasses.dataclass(frozen=True)
class Criterion:
  """What a figure is held to.

  kind: "rel" (|sim - doc| <= value |doc| for every element the document gives), "abs" (|sim - doc| <= value),
  "max" (sim < value: a bound the document states), "min" (sim >= value) or "factor" (doc / value <= sim <=
  doc x value). target: the document's value (the bound for max and min); source: where the document states it,
  or the rule used.
  """
  kind: str
  value: float
  why: str
  source: str = ""
  target: object = None


@dataclasses.dataclass(frozen=True)
class Criteria:
  """One mechanism's criteria file, checked."""
  mechanism: str
  rows: dict  # id -> the row's dict as in the file
  judged: dict  # id -> Criterion, the judged rows
  calibration: tuple  # the entries as in the file
  history: tuple


def path(mechanism: str) -> str:
  return os.path.join(DIR, f"criteria_{mechanism}.json")


def _number(v) -> bool:
  return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _target_ok(v) -> bool:
  return v is None or _number(v) or (isinstance(v, list) and all(x is None or _number(x) for x in v))


def _text(where, rid, row, field):
  v = row.get(field)
  if not isinstance(v, str) or not v.strip():
    raise InputError(f"{where}: row {rid}: `{field}` missing or empty (a criterion names its source in the document "
                     "or the rule used)" if field == "source" else f"{where}: row {rid}: `{field}` missing or empty")
  return v


def _row(where, rid, row) -> Criterion | None:
  if not isinstance(row, dict):
    raise InputError(f"{where}: row {rid}: an object expected, got {type(row).__name__}")
  _text(where, rid, row, "source")
  data = row.get("data", [])
  if not isinstance(data, list) or not all(isinstance(d, str) for d in data):
    raise InputError(f"{where}: row {rid}: `data` must be a list of tendonsim.targets keys, got {data!r:.60}")
  if "construction" in row:
    _text(where, rid, row, "construction")
  if row.get("judged", True) is False:
    return None
  kind, value = row.get("kind"), row.get("value")
  if kind not in KINDS:
    raise InputError(f"{where}: row {rid}: `kind` must be one of {', '.join(KINDS)}, got {kind!r:.40}")
  if not _number(value):
    raise InputError(f"{where}: row {rid}: `value` (the tolerance) must be a finite number, got {value!r:.40}")
  if kind == "factor" and value <= 1.0 or kind in ("rel", "abs") and value < 0:
    raise InputError(f"{where}: row {rid}: `value` {value!r} is not a {kind} tolerance")
  if not _target_ok(row.get("target")):
    raise InputError(f"{where}: row {rid}: `target` must be a number, a list of numbers or null, got "
                     f"{row.get('target')!r:.40}")
  return Criterion(kind, float(value), _text(where, rid, row, "why"), row["source"], row.get("target"))


HELD_OUT = ("refit", "run", "none")


def _held_out(where, name, h):
  """A calibration entry's `held_out`: how its rows are predicted with the fit left out ("refit": the bench
  folds of `sysid.crossval`; "run": one run at `value`, named `fold`; "none": `why` there is nothing to hold out
  to), and the value's `source`. Optional."""
  if h is None:
    return
  if not isinstance(h, dict) or h.get("how") not in HELD_OUT:
    raise InputError(f"{where}: {name}: `held_out.how` must be one of {', '.join(HELD_OUT)}, got "
                     f"{(h.get('how') if isinstance(h, dict) else h)!r:.40}")
  need = {"refit": ("source",), "run": ("source", "fold"), "none": ("source", "why")}[h["how"]]
  for field in need:
    if not isinstance(h.get(field), str) or not h[field].strip():
      raise InputError(f"{where}: {name}: `held_out.{field}` missing or empty")
  if h["how"] == "run" and not isinstance(h.get("value"), dict):
    raise InputError(f"{where}: {name}: `held_out.value` must map each held-out parameter to its value")


def _calibration(where, entries, rows):
  if not isinstance(entries, list):
    raise InputError(f"{where}: `calibration` must be a list")
  for i, e in enumerate(entries):
    name = f"calibration[{i}]"
    if not isinstance(e, dict) or not e.get("parameters") or not isinstance(e["parameters"], list):
      raise InputError(f"{where}: {name}: `parameters` missing (a list of what the fit sets)")
    for field in ("how", "where"):
      if not isinstance(e.get(field), str) or not e[field].strip():
        raise InputError(f"{where}: {name}: `{field}` missing or empty")
    _held_out(where, name, e.get("held_out"))
    missing = [f for f in e.get("figures", []) if f not in rows]
    if not e.get("figures") or missing:
      raise InputError(f"{where}: {name}: `figures` must name rows of this file, got {missing or e.get('figures')!r:.80}")
  return tuple(entries)


def _history(where, lines):
  if not isinstance(lines, list):
    raise InputError(f"{where}: `history` must be a list")
  for i, h in enumerate(lines):
    if not isinstance(h, dict) or not re.fullmatch(r"\d{4}-\d{2}-\d{2}", str(h.get("date", ""))):
      raise InputError(f"{where}: history[{i}]: `date` must be YYYY-MM-DD")
    for field in ("change", "why"):
      if not isinstance(h.get(field), str) or not h[field].strip():
        raise InputError(f"{where}: history[{i}]: `{field}` missing or empty (each change says why)")
  return tuple(lines)


def parse(doc, where: str) -> Criteria:
  """A criteria file's content, checked: a one-line InputError naming the row and the field otherwise."""
  if not isinstance(doc, dict) or not isinstance(doc.get("rows"), dict):
    raise InputError(f"{where}: an object with `rows` expected")
  rows = doc["rows"]
  judged = {}
  for rid, row in rows.items():
    c = _row(where, rid, row)
    if c is not None:
      judged[rid] = c
  return Criteria(str(doc.get("mechanism", "")), rows, judged, _calibration(where, doc.get("calibration", []), rows),
                  _history(where, doc.get("history", [])))


def load(file: str) -> Criteria:
  """The criteria file at `file`, checked (`parse`)."""
  try:
    with open(file, encoding="utf-8") as f:
      doc = json.load(f)
  except (OSError, ValueError) as e:
    raise InputError(f"{file}: cannot read a criteria file: {e}") from None
  return parse(doc, os.path.basename(file))


def load_all() -> dict:
  """Both mechanisms' shipped criteria: {mechanism: Criteria}."""
  return {m: load(path(m)) for m in MECHANISMS}


def _data(c: Criteria, rid: str) -> set:
  return set(c.rows[rid].get("data", []))


def fitted_on(c: Criteria, rid: str) -> list[dict]:
  """The calibration entries fitted to data that include row rid: those naming it, or naming a row whose data
  (`tendonsim.targets` keys) it shares."""
  if rid not in c.rows:
    return []
  mine = _data(c, rid)
  out = []
  for e in c.calibration:
    theirs = set().union(*(_data(c, f) for f in e["figures"]))
    if rid in e["figures"] or mine & theirs:
      out.append({"parameters": list(e["parameters"]), "how": e["how"], "where": e["where"]})
  return out


def basis(c: Criteria, rid: str) -> dict:
  """{"basis": "predicted" | "fitted" | "construction", "fitted_on": [...]} for row rid, plus
  "construction" (why it holds for any parameters) where the row gives it; {"basis": None} for an id the file
  does not hold."""
  if rid not in c.rows:
    return {"basis": None, "fitted_on": []}
  fits = fitted_on(c, rid)
  why = c.rows[rid].get("construction")
  out = {"basis": "construction" if why else ("fitted" if fits else "predicted"), "fitted_on": fits}
  if why:
    out["construction"] = why
  return out
