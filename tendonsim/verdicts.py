"""Each reproduced figure judged: its tolerance and verdict under the criteria files (`tendonsim.criteria`), its
basis, and the counts of met and missed by basis. `tendonsim reproduce` writes the judged rows to figures.json."""

import numpy as np

from tendonsim import criteria
from tendonsim.errors import InputError


def fmt(v, digits=4):
  """A value as the report prints it: 4 significant digits, lists joined, None and non-finite as "-"."""
  if v is None:
    return "-"
  if isinstance(v, (list, tuple)):
    return ", ".join(fmt(x, digits) for x in v)
  if isinstance(v, float) and not np.isfinite(v):
    return "-"
  return f"{v:.{digits}g}" if isinstance(v, float) else str(v)


# The criteria, read only from the criteria files (`tendonsim.criteria`): a tolerance, its source and the
# calibration each row rests on, one file per mechanism.
Criterion = criteria.Criterion
_FILES = criteria.load_all()
CRITERIA = {rid: c for f in _FILES.values() for rid, c in f.judged.items()}
_OWNER = {rid: f for f in _FILES.values() for rid in f.rows}


def pairs(f):
  """(sim, doc) for every element the document gives."""
  sim, doc = f["sim"], f["paper"]
  if isinstance(doc, (list, tuple)):
    sims = sim if isinstance(sim, (list, tuple)) else [sim] * len(doc)
    return [(s, d) for s, d in zip(sims, doc) if d is not None]
  return [(sim, doc)]


def finite(v):
  """Not None and finite."""
  return v is not None and np.isfinite(v)


def verdict(f, c: Criterion):
  """"met" or "missed" for figure f under criterion c (a missing or non-finite simulated value misses)."""
  if c.kind in ("max", "min"):
    sims = f["sim"] if isinstance(f["sim"], (list, tuple)) else [f["sim"]]
    ok = all(finite(s) and (s < c.value if c.kind == "max" else s >= c.value) for s in sims)
  else:
    ps = pairs(f)
    if c.kind == "factor":
      within = lambda s, d: d / c.value <= s <= d * c.value
    else:
      scale = (lambda d: abs(d)) if c.kind == "rel" else (lambda d: 1.0)
      within = lambda s, d: abs(s - d) <= c.value * scale(d)
    ok = bool(ps) and all(finite(s) and within(s, d) for s, d in ps)
  return "met" if ok else "missed"


def _same_target(c: Criterion, paper) -> bool:
  """Whether the figure's document value is the criteria file's target (bounds: the bound is the target)."""
  if c.kind in ("max", "min"):
    return True
  a = c.target if isinstance(c.target, list) else [c.target]
  b = list(paper) if isinstance(paper, (list, tuple)) else [paper]
  return len(a) == len(b) and all((x is None and y is None) or (x is not None and y is not None and
                                                                abs(x - y) <= 1e-9 * max(abs(x), 1.0))
                                  for x, y in zip(a, b))


def judged(f) -> dict:
  """The figure with `document` (its value as the document states it), `tolerance`, `verdict`, `basis` and
  `fitted_on` added (`tendonsim.criteria`).

  A bound ("< 6 N") is shown as the bound and gets no relative difference; a figure without a criterion gets
  verdict None. A document value other than the criteria file's target is a one-line InputError.
  """
  c = CRITERIA.get(f["id"])
  g = dict(f)
  if c is not None and not _same_target(c, f["paper"]):
    raise InputError(f"figure {f['id']}: document value {f['paper']!r:.60} is not the criteria file's target "
                     f"{c.target!r:.60}")
  if c is None:
    g.update(document=fmt(f["paper"]), tolerance=None, verdict=None)
  elif c.kind in ("max", "min"):
    g.update(document=f"{'<' if c.kind == 'max' else '>='} {c.value:g}", rel_diff=None,
             tolerance={"kind": c.kind, "value": c.value, "text": "bound", "why": c.why, "source": c.source},
             verdict=verdict(f, c))
  else:
    text = {"rel": f"+-{100 * c.value:g} %", "factor": f"within x{c.value:g}"}.get(c.kind, f"+-{c.value:g}")
    g.update(document=fmt(f["paper"]),
             tolerance={"kind": c.kind, "value": c.value, "text": text, "why": c.why, "source": c.source},
             verdict=verdict(f, c))
  owner = _OWNER.get(f["id"])
  g.update(criteria.basis(owner, f["id"]) if owner is not None else {"basis": None, "fitted_on": []})
  return g


def basis_counts(figures) -> dict:
  """{basis: {"rows", "met", "missed", "not_judged"}} over the figures (the judged form, `judged`)."""
  out = {}
  for f in figures:
    if f["id"].endswith(".bode"):
      continue
    g = f if "verdict" in f else judged(f)
    n = out.setdefault(g.get("basis") or "undeclared", {"rows": 0, "met": 0, "missed": 0, "not_judged": 0})
    n["rows"] += 1
    n[g["verdict"] or "not_judged"] += 1
  return out


def basis_line(figures) -> str:
  """"predicted 12 (9 met, 3 missed), fitted 20 (19 met, 1 missed), construction 3 (3 met); not judged: ..." over
  the judged rows of figures."""
  counts = basis_counts(figures)
  parts, unjudged = [], []
  for b in ("predicted", "fitted", "construction", "undeclared"):
    n = counts.get(b)
    if n is None:
      continue
    judged_n = n["met"] + n["missed"]
    if judged_n:
      parts.append(f"{b} {judged_n} ({n['met']} met" + (f", {n['missed']} missed)" if n["missed"] else ")"))
    if n["not_judged"]:
      unjudged.append(f"{b} {n['not_judged']}")
  return ", ".join(parts) + ("; not judged: " + ", ".join(unjudged) if unjudged else "") + "."
