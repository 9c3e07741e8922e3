"""The tensegrity tuner's held-out landscape: gain points evaluated on the tuner's held-out scenarios, paired
against a base point, and the smoothed plant's gradient there (`tune.scenario_loss`) with its standard error.

`landscape` scans `GRID` around the default gains; `diagnose` evaluates the points of one finished tuning run (its
gain sets, its start and its gradient iterates) on the plant and on the smoothed plant, and the gradient at its
start, to tell whether a descent that lost was misled by the smoothed plant or by minibatch noise.
"""

import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxtensegrity import control, scenarios, tune
from tendonsim import stats
from tendonsim import sweep

GRID = [  # ki N/(N/m)/s, kp N/(N/m), bandwidth Hz, excitation m; the first is control.default_gains()
    (0.03, 0.0, 2.0, 1e-3), (0.0, 0.0, 2.0, 1e-3), (0.015, 0.0, 2.0, 1e-3), (0.06, 0.0, 2.0, 1e-3),
    (0.1, 0.0, 2.0, 1e-3), (0.03, 0.003, 2.0, 1e-3), (0.03, 0.01, 2.0, 1e-3), (0.03, 0.03, 2.0, 1e-3),
    (0.03, 0.0, 1.0, 1e-3), (0.03, 0.0, 4.0, 1e-3), (0.03, 0.0, 8.0, 1e-3), (0.03, 0.0, 2.0, 5e-4),
    (0.03, 0.0, 2.0, 2e-3), (0.06, 0.01, 2.0, 1e-3), (0.06, 0.0, 4.0, 1e-3), (0.03, 0.01, 4.0, 1e-3),
    (0.06, 0.01, 4.0, 1e-3), (0.1, 0.01, 4.0, 1e-3), (0.06, 0.03, 4.0, 1e-3)]
HELD_OUT_KEY, TRAIN_KEY = 50_000, 0  # tune.study's held-out and training draws are PRNGKey(these + seed)


def row(gains, r, base) -> dict:
  """One gain point's mean held-out relative RMSE r and its paired difference from base (the scenarios measurable
  under both), with the difference's standard error."""
  d = stats.paired(r, base)
  return {"gains": gains, "mean": float(np.nanmean(r)), "n": int(np.isfinite(r).sum()), "paired": d["mean"],
          "se": d["std"] / np.sqrt(d["n"]) if d["n"] else None}


def gradient_spread(z, setup: control.ControlSetup, train, horizon: float, squared: bool = True,
                    chunk: int = 128) -> dict:
  """Per-scenario gradients of the tuner's loss (squared, or its root) at log-gains z through setup, filtered as
  `tune.tune_gradient` filters them: their mean, standard error, rows kept, seconds."""
  def loss(z, s):
    l, ok = tune.scenario_loss(z, setup, s, horizon)
    return (l if squared else jnp.sqrt(l)), ok
  grad = jax.jit(jax.vmap(jax.value_and_grad(loss, has_aux=True), in_axes=(None, 0)))
  t0 = time.perf_counter()
  (_, ok), g = sweep.chunked(lambda b: grad(z, b), train, chunk)
  good = ok & np.all(np.isfinite(g), axis=1) & (np.linalg.norm(g, axis=1) < 1e3)  # tune_gradient's filter
  return {"mean": g[good].mean(0).tolist(), "se": (g[good].std(0) / np.sqrt(good.sum())).tolist(),
          "kept": int(good.sum()), "seconds": time.perf_counter() - t0}


def points(run: dict, every: int, want=None) -> dict:
  """The gain points of a tune.json document to evaluate, the one to pair against first ("initial", or want[0]):
  its held-out gain sets but feed-forward, where both tuners began (kp raised to its floor) and every `every`-th
  gradient iterate. ValueError if `want` names one it lacks."""
  zs = run["history"]["gradient"]["log_gains"]
  out = {k: v["gains"] for k, v in run["held_out"].items() if k != "feedforward_only"}
  out["start_as_tuned"] = dict(zip(tune.NAMES, map(math.exp, zs[0])))
  for i in range(every, len(zs) - 1, every):
    out[f"iterate_{i}"] = dict(zip(tune.NAMES, map(math.exp, zs[i])))
  if want:
    if set(want) - set(out):
      raise ValueError(f"'{','.join(want)}' names others than {', '.join(out)}")
    out = {k: out[k] for k in want}  # paired against the first
  return out


def evaluators(setup: control.ControlSetup, horizon: float, which=("plant", "smoothed")) -> dict:
  """`scenarios.evaluator` on the plant and on the smoothed plant (those named in `which`), in the tuner's own
  chunks (the evaluator's default: the batch shape changes the rounding, which this chaotic loop amplifies)."""
  return {k: scenarios.evaluator(q, horizon)
          for k, q in (("plant", setup), ("smoothed", tune.smoothed_setup(setup))) if k in which}


def _gains(g) -> control.Gains:
  vals = [g[n] for n in tune.NAMES] if isinstance(g, dict) else g
  return control.Gains(**{n: jnp.asarray(v) for n, v in zip(tune.NAMES, vals)})


def diagnose(run: dict, pts: dict, plants: dict, setup: control.ControlSetup, *, n: int, gradient_n: int,
             report=None) -> dict:
  """Each point of `pts` (`points`) on n scenarios of the run's held-out draw under each evaluator of `plants`
  (`evaluators`), paired against the first point; and, for gradient_n > 0, the smoothed plant's gradient at the
  run's start over gradient_n scenarios of its training draw. report(record) after each result."""
  report = (lambda rec: None) if report is None else report
  horizon, seed = float(run["meta"]["horizon_s"]), int(run["meta"]["seed"])
  held = scenarios.training_batch(jax.random.PRNGKey(HELD_OUT_KEY + seed), n, horizon)
  out = {"points": {}}
  for plant, ev in plants.items():
    base = None
    for k, g in pts.items():
      r = np.asarray(ev(setup.nets, held, _gains(g))["stiffness_rel_rmse"])
      base = r if base is None else base  # the first point
      out["points"].setdefault(k, {})[plant] = row(g, r, base)
      report({"point": k, "plant": plant, **out["points"][k][plant]})
  if gradient_n:
    train = scenarios.training_batch(jax.random.PRNGKey(TRAIN_KEY + seed), gradient_n, horizon)
    zs = run["history"]["gradient"]["log_gains"]
    out["gradient_at_start"] = gradient_spread(jnp.asarray(zs[0]), tune.smoothed_setup(setup), train, horizon,
                                               chunk=16)
    report({"gradient_at_start": out["gradient_at_start"]})
  return out


def landscape(setup: control.ControlSetup, n: int, horizon: float, report=None) -> dict:
  """`GRID` on n scenarios of the tuner's held-out draw for seed 0, paired against the default gains, and the
  smoothed plant's gradient of the squared and of the plain relative RMSE at the default over n training
  scenarios. report(record) after each result."""
  report = (lambda rec: None) if report is None else report
  held = scenarios.training_batch(jax.random.PRNGKey(HELD_OUT_KEY), n, horizon)
  train = scenarios.training_batch(jax.random.PRNGKey(TRAIN_KEY), n, horizon)
  ev = scenarios.evaluator(setup, horizon, chunk=min(n, 512))
  out = {"grid": []}
  base = None
  for g in GRID:
    r = np.asarray(ev(setup.nets, held, _gains(g))["stiffness_rel_rmse"])
    base = r if base is None else base
    out["grid"].append(row(g, r, base))
    report(out["grid"][-1])
  z0 = tune.to_log(control.default_gains())
  for squared in (True, False):
    key = "gradient_mean_squared" if squared else "gradient_mean"
    out[key] = gradient_spread(z0, tune.smoothed_setup(setup), train, horizon, squared=squared)
    report({key: out[key]})
  return out
