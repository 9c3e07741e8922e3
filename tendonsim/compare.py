"""Comparison of two `tendonsim reproduce` figures.json documents, figure by figure, to a relative tolerance."""

import math


def _flat(v, prefix=""):
  """(path, number or None or str) leaves of a figure's value."""
  if isinstance(v, dict):
    for k in sorted(v):
      yield from _flat(v[k], f"{prefix}.{k}")
  elif isinstance(v, (list, tuple)):
    for i, x in enumerate(v):
      yield from _flat(x, f"{prefix}[{i}]")
  else:
    yield prefix, v


def differences(old: dict, new: dict, rtol: float = 1e-9, keys=("sim", "paper", "rel_diff")) -> list[str]:
  """One line per figure whose `keys` differ beyond rtol (relative, or absolute below 1e-300), or that one side
  lacks."""
  a = {f["id"]: f for f in old["figures"]}
  b = {f["id"]: f for f in new["figures"]}
  out = [f"{i}: only in the first" for i in a if i not in b] + [f"{i}: only in the second" for i in b if i not in a]
  for i in (i for i in a if i in b):
    for k in keys:
      la, lb = list(_flat(a[i].get(k))), list(_flat(b[i].get(k)))
      if [p for p, _ in la] != [p for p, _ in lb]:
        out.append(f"{i}.{k}: shapes differ")
        continue
      for (p, x), (_, y) in zip(la, lb):
        if isinstance(x, (int, float)) and isinstance(y, (int, float)) and not isinstance(x, bool):
          same = (math.isnan(x) and math.isnan(y)) or abs(x - y) <= rtol * max(abs(x), abs(y), 1e-300)
        else:
          same = x == y
        if not same:
          out.append(f"{i}.{k}{p}: {x!r} vs {y!r}")
  return out
