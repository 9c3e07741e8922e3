"""Statistics over per-scenario values that may hold NaN (a scenario without a measurable result)."""

import numpy as np


def spread(values) -> dict:
  """Mean, standard deviation, median and 90th percentile over the finite values."""
  v = np.asarray(values, dtype=float)
  v = v[np.isfinite(v)]
  if v.size == 0:
    return {"n": 0, "mean": None, "std": None, "median": None, "p90": None}
  return {"n": int(v.size), "mean": float(v.mean()), "std": float(v.std()), "median": float(np.median(v)),
          "p90": float(np.percentile(v, 90))}


def paired(new, old) -> dict:
  """`spread` of new - old over the scenarios where both are finite, and the fraction where new is lower (improved)."""
  d = np.asarray(new, dtype=float) - np.asarray(old, dtype=float)
  ok = np.isfinite(d)
  return {**spread(d), "fraction_improved": float(np.mean(d[ok] < 0)) if ok.any() else None}
