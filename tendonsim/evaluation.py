"""Controllers compared on one set of held-out scenarios: per-controller means, paired differences, a report.

A mechanism's evaluation (`jaxtensegrity.evaluation.evaluate`, `jaxgripper.evaluation.evaluate`) runs every
controller on the same N scenarios, drawn from a seed never used for tuning or training, each scenario on its own
plant (`--plant uncertain`: a draw of the mechanism's `uncertainty.Uncertainty`; `nominal`: the parameter set),
while every controller keeps the nominal model. It returns an `Outcome`: per controller and metric one value per
scenario (NaN where the scenario gives no measurement, counted in `measurable`). This module turns an outcome
into `evaluation.json`'s dictionary (`summarise`), a Markdown table and a PNG of the paired differences (`write`).

Paired statistics: for controllers A and B and a metric, d_i = A_i - B_i over the scenarios where both are
finite; mean, standard error s / sqrt(n) (s the sample standard deviation, ddof 1) and n. For a metric whose
`better` is "lower", a negative mean favours A.
"""

import dataclasses
import os

import numpy as np

from tendonsim import pytree_io, registry
from tendonsim.errors import InputError

BASELINE = "feedforward"  # the controller every other is paired against: no stiffness / force feedback


@dataclasses.dataclass(frozen=True)
class Metric:
  """One per-scenario quantity of an evaluation."""

  name: str
  units: str
  better: str  # "lower" or "higher"
  description: str


@dataclasses.dataclass(frozen=True)
class Outcome:
  """What a mechanism's evaluation returns.

  values: {controller: {metric name: (N,) float}} with NaN where unmeasurable; flags: {controller: {flag: (N,)
  bool}} (diverged, unmeasurable and the mechanism's own); scenarios: (N,) columns of the draws (disturbance,
  targets, the plant's factors); config: what identifies the run (mechanism, plant, n, seed, horizon, the
  uncertainty's ranges, each controller's origin); seconds: compile and run time.
  """

  metrics: tuple
  values: dict
  flags: dict
  scenarios: dict
  config: dict
  seconds: dict


def paired(a, b) -> dict:
  """Mean, standard error and n of a - b over the scenarios where both are finite, and the fraction where a < b."""
  d = np.asarray(a, float) - np.asarray(b, float)
  d = d[np.isfinite(d)]
  n = int(d.size)
  if n == 0:
    return {"mean": None, "se": None, "n": 0, "fraction_lower": None}
  se = float(np.std(d, ddof=1) / np.sqrt(n)) if n > 1 else None  # one pair has no spread: no s.e., never 0
  return {"mean": float(d.mean()), "se": se, "n": n, "fraction_lower": float(np.mean(d < 0))}


def spread(v) -> dict:
  """Mean, standard error (ddof 1), median and n over the finite values."""
  v = np.asarray(v, float)
  v = v[np.isfinite(v)]
  n = int(v.size)
  if n == 0:
    return {"mean": None, "se": None, "median": None, "n": 0}
  return {"mean": float(v.mean()), "se": float(np.std(v, ddof=1) / np.sqrt(n)) if n > 1 else None,
          "median": float(np.median(v)), "n": n}


def pairs(names) -> list:
  """(A, B) pairs reported: every controller against the baseline, then each later one against each earlier."""
  others = [c for c in names if c != BASELINE]
  out = [(c, BASELINE) for c in others] if BASELINE in names else []
  return out + [(others[j], others[i]) for i in range(len(others)) for j in range(i + 1, len(others))]


def summarise(o: Outcome) -> dict:
  """evaluation.json's content: per controller each metric's `spread` and each flag's count; per pair each
  metric's `paired`; with the outcome's config and seconds."""
  names = list(o.values)
  n = len(next(iter(o.scenarios.values())))
  ctrl = {c: {"metrics": {m.name: spread(o.values[c][m.name]) for m in o.metrics},
              "flags": {f: int(np.sum(v)) for f, v in o.flags[c].items()}} for c in names}
  pair = {f"{a}_vs_{b}": {m.name: paired(o.values[a][m.name], o.values[b][m.name]) for m in o.metrics}
          for a, b in pairs(names)}
  return {**o.config, "n": n, "metrics": [dataclasses.asdict(m) for m in o.metrics], "controllers": ctrl,
          "paired": pair, "seconds": o.seconds}


def _num(v, digits=4):
  return "-" if v is None else f"{v:.{digits}g}"


def verdict(p: dict, better: str) -> str:
  """'A better', 'B better' (|mean| > 2 s.e.) or 'no difference' for one paired entry."""
  if p["mean"] is None or p["se"] is None:
    return "not measured"
  if p["se"] == 0.0:
    return "no difference" if p["mean"] == 0.0 else "not measured"  # identical pairs, or one constant offset
  z = (-1.0 if better == "lower" else 1.0) * p["mean"] / p["se"]
  return "A better" if z > 2 else "B better" if z < -2 else "within 2 s.e."


def markdown(s: dict) -> str:
  """The evaluation as Markdown: a table of controllers x metrics (mean ± s.e., n), flags, then the pairs."""
  ms = s["metrics"]
  lines = [f"# Evaluation: {s['mechanism']}, plant {s['plant']}, {s['n']} scenarios, seed {s['seed']}", "",
           f"Commit {s.get('commit', '?')}. Lower is better for " +
           ", ".join(m["name"] for m in ms if m["better"] == "lower") + "; higher for " +
           (", ".join(m["name"] for m in ms if m["better"] == "higher") or "none") + ".", "",
           "| controller | " + " | ".join(f"{m['name']} ({m['units']})" for m in ms) + " | flags |",
           "|---" * (len(ms) + 2) + "|"]
  for c, v in s["controllers"].items():
    cells = [f"{_num(v['metrics'][m['name']]['mean'])} ± {_num(v['metrics'][m['name']]['se'], 2)} "
             f"(n {v['metrics'][m['name']]['n']})" for m in ms]
    flags = ", ".join(f"{k} {n}" for k, n in v["flags"].items() if n) or "none"
    lines.append(f"| {c} | " + " | ".join(cells) + f" | {flags} |")
  lines += ["", "Paired differences A − B on the same scenarios (mean ± s.e., n; verdict at 2 s.e.):", "",
            "| A vs B | " + " | ".join(m["name"] for m in ms) + " |", "|---" * (len(ms) + 1) + "|"]
  for k, v in s["paired"].items():
    cells = [f"{_num(v[m['name']]['mean'])} ± {_num(v[m['name']]['se'], 2)} (n {v[m['name']]['n']}; "
             f"{verdict(v[m['name']], m['better'])})" for m in ms]
    lines.append(f"| {k.replace('_vs_', ' vs ')} | " + " | ".join(cells) + " |")
  return "\n".join(lines) + "\n"


def plot(s: dict, path: str) -> None:
  """PNG: one panel per metric, each pair's mean paired difference with a 2 s.e. bar."""
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  ms = s["metrics"]
  keys = list(s["paired"])
  fig, axes = plt.subplots(1, len(ms), figsize=(4.5 * len(ms), 0.6 * len(keys) + 1.6), squeeze=False)
  for ax, m in zip(axes[0], ms):
    y = np.arange(len(keys))
    mean = [s["paired"][k][m["name"]]["mean"] for k in keys]
    se = [s["paired"][k][m["name"]]["se"] for k in keys]
    mean = np.array([np.nan if v is None else v for v in mean])
    se = np.array([np.nan if v is None else v for v in se])
    ax.errorbar(mean, y, xerr=2 * se, fmt="o", capsize=3)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_yticks(y, [k.replace("_vs_", " − ") for k in keys])
    ax.set_xlabel(f"Δ {m['name']} ({m['units']}; {m['better']} is better)")
  fig.suptitle(f"{s['mechanism']}: paired differences on {s['n']} scenarios ({s['plant']} plant, seed {s['seed']}), "
               "±2 s.e.", fontsize=9)
  fig.tight_layout()
  fig.savefig(path, dpi=110)
  plt.close(fig)


FILES = ("evaluation.json", "evaluation.md", "paired.png", "scenarios.csv")  # what `write` puts in a directory


def rows_csv(o: Outcome) -> str:
  """One row per scenario: the draws, then each controller's metrics and flags."""
  cols = {k: np.asarray(v) for k, v in o.scenarios.items()}
  for c in o.values:
    cols.update({f"{c}.{k}": np.asarray(v, float) for k, v in o.values[c].items()})
    cols.update({f"{c}.{k}": np.asarray(v, int) for k, v in o.flags[c].items()})
  n = len(next(iter(cols.values())))
  lines = [",".join(cols)]
  for i in range(n):
    lines.append(",".join(repr(float(v[i])) if v.dtype.kind == "f" else str(v[i]) for v in cols.values()))
  return "\n".join(lines) + "\n"


def write(out_dir: str, o: Outcome) -> dict:
  """evaluation.json (written last: the set's marker), evaluation.md, paired.png and scenarios.csv in out_dir,
  each atomically. Returns the summary."""
  s = summarise(o)
  os.makedirs(out_dir, exist_ok=True)
  pytree_io.write_atomic(os.path.join(out_dir, "scenarios.csv"), rows_csv(o), overwrite=True)
  pytree_io.write_atomic(os.path.join(out_dir, "evaluation.md"), markdown(s), overwrite=True)
  pytree_io.replace_via(os.path.join(out_dir, "paired.png"), lambda tmp: plot(s, tmp))
  pytree_io.write_atomic(os.path.join(out_dir, "evaluation.json"), pytree_io.dumps(s), overwrite=True)
  return s


def parse_controllers(specs, builtin) -> dict:
  """{name: path or None}: the mechanism's built-in controllers (`builtin`, in order), then each NAME=PATH of
  specs (a tuned gain file or trained networks, which the mechanism loads). InputError names a spec without '=',
  an empty or repeated name, or a name that shadows a built-in."""
  out = {c: None for c in builtin}
  for spec in specs or ():
    name, sep, path = str(spec).partition("=")
    if not sep or not name or not path:
      raise InputError(f"--controller: expected NAME=PATH, got {spec!r}")
    if name in out:
      raise InputError(f"--controller: name {name!r} is taken (built-in: {', '.join(builtin)})")
    if not name.replace("_", "").replace("-", "").isalnum():
      raise InputError(f"--controller: name {name!r}: letters, digits, '_' and '-' only")
    out[name] = path
  return out


def check_n(n) -> int:
  """N of an evaluation: a positive int; InputError otherwise."""
  if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n <= 0:
    raise InputError(f"n: the number of scenarios must be a positive integer, got {n!r}")
  return int(n)


def check_plant(plant: str) -> str:
  if plant not in ("nominal", "uncertain"):
    raise InputError(f"plant: expected 'nominal' or 'uncertain', got {plant!r}")
  return plant


@dataclasses.dataclass(frozen=True)
class Options:
  """One evaluation's options: the same for both mechanisms (models: the joint's networks only)."""

  plant: str = "uncertain"  # "uncertain": each scenario on its own drawn plant; "nominal": the parameter set
  n: int = 256  # held-out scenarios
  seed: int = 1  # of the scenario and plant draws: never a seed used to tune or train
  controllers: tuple = ()  # NAME=PATH specs beyond the built-in controllers
  horizon: float | None = None  # s per scenario; None: the mechanism's default
  models: str | None = None  # tensegrity: trained networks (a directory or .npz); None: trained here
  train_seed: int = 0  # tensegrity, networks trained here: their seed (their data come from other draws)
  plants: int | None = None  # tensegrity: the n scenarios grouped on this many drawn plants; None: one plant each
  calibration: str = "nominal"  # tensegrity, networks trained here: "nominal" (one set for every plant) or
  # "per-plant" (each drawn plant's own pose map and compensator, from its own locked-spring poses and static loads)


def run(mechanism: str, p, opts: Options, progress=None) -> Outcome:
  """The registered mechanism's `evaluate` after the checks common to all (n, plant, controller specs)."""
  check_n(opts.n)
  check_plant(opts.plant)
  try:
    mech = registry.get(mechanism)
  except ValueError as e:
    raise InputError(str(e)) from None
  parse_controllers(opts.controllers, mech.CONTROLLERS)
  return mech.evaluate(p, opts, progress)
