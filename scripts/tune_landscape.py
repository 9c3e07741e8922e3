"""Diagnostic: the tensegrity's held-out landscape around the default gains, and the smoothed plant's gradient there.

Evaluates a fixed set of gain points (one gain at a time by factors 2-3, and a few combinations) on N held-out
scenarios of 8 s (the tuner's held-out draw for seed 0, mode 2) and prints each one's mean relative stiffness RMSE
with its paired difference from the default gains; then the gradient of the tuner's loss (mean squared and mean
relative RMSE) w.r.t. the log-gains at the default, through the smoothed plant (`jaxtensegrity.tune.smoothed`),
over N training scenarios, with its standard error. As run for docs/data/tune_tensegrity_landscape_cpu.json:

  python -m scripts.tune_landscape --n 256 --models DIR --out F.json

With --run DIR [DIR ...] (`tendonsim tune --mechanism tensegrity` outputs, calibrated set): each run's gain sets,
the point both tuners started from (kp raised to its floor) and every --every-th iterate of its gradient descent,
on N scenarios of the run's held-out key (its own draw when N is its --held-out), on the plant and on the smoothed
plant the gradient was taken through, paired against the initial gains (or the first of --points); and the smoothed
plant's gradient at the start over --gradient-n scenarios from its training key. Where a descent lost, it tells
whether the smoothed plant misled it or its minibatch gradient was noise:

  python -m scripts.tune_landscape --run DIR [DIR ...] --n 256 --every 10 --models DIR --out F.json
"""

import argparse
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

GRID = [  # ki N/(N/m)/s, kp N/(N/m), bandwidth Hz, excitation m; the first is control.default_gains()
    (0.03, 0.0, 2.0, 1e-3), (0.0, 0.0, 2.0, 1e-3), (0.015, 0.0, 2.0, 1e-3), (0.06, 0.0, 2.0, 1e-3),
    (0.1, 0.0, 2.0, 1e-3), (0.03, 0.003, 2.0, 1e-3), (0.03, 0.01, 2.0, 1e-3), (0.03, 0.03, 2.0, 1e-3),
    (0.03, 0.0, 1.0, 1e-3), (0.03, 0.0, 4.0, 1e-3), (0.03, 0.0, 8.0, 1e-3), (0.03, 0.0, 2.0, 5e-4),
    (0.03, 0.0, 2.0, 2e-3), (0.06, 0.01, 2.0, 1e-3), (0.06, 0.0, 4.0, 1e-3), (0.03, 0.01, 4.0, 1e-3),
    (0.06, 0.01, 4.0, 1e-3), (0.1, 0.01, 4.0, 1e-3), (0.06, 0.03, 4.0, 1e-3)]


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--n", type=int, default=256, help="held-out and training scenarios (default: 256)")
  ap.add_argument("--models", default=None, help="pose_map/ and compensator/ checkpoints (default: train them)")
  ap.add_argument("--out", default=None, help="write the results here (JSON)")
  ap.add_argument("--run", nargs="+", default=None, help="diagnose these tune output directories instead (see above)")
  ap.add_argument("--every", type=int, default=5, help="with --run: every how many gradient iterates (default: 5)")
  ap.add_argument("--points", default=None,
                  help="with --run: which points, comma-separated, the first the one paired against, of initial, "
                       "gradient, random_search, default, start_as_tuned, iterate_K (default: all, initial first)")
  ap.add_argument("--plants", default="plant,smoothed", help="with --run: plant, smoothed or both (default: both)")
  ap.add_argument("--gradient-n", type=int, default=64,
                  help="with --run: training scenarios for the gradient at the start (default: 64; 0 skips it)")
  args = ap.parse_args(argv)
  if args.n < 1:
    ap.error(f"--n: must be >= 1, got {args.n}")
  if args.every < 1:
    ap.error(f"--every: must be >= 1, got {args.every}")
  if args.gradient_n < 0:
    ap.error(f"--gradient-n: must be >= 0, got {args.gradient_n}")
  plant_names = args.plants.split(",")
  if set(plant_names) - {"plant", "smoothed"}:
    ap.error(f"--plants: expected plant, smoothed or plant,smoothed, got '{args.plants}'")
  if args.out and os.path.exists(args.out):  # before the work, not after it
    ap.error(f"--out: '{args.out}' exists; choose another path")
  runs = []
  for d in args.run or ():
    try:
      with open(os.path.join(d, "tune.json")) as fh:
        run = json.load(fh)
      if (run["meta"]["mechanism"], run["meta"]["params"]) != ("tensegrity", "calibrated"):
        raise ValueError(f"mechanism {run['meta']['mechanism']}, params {run['meta']['params']}")
      run["history"]["gradient"]["log_gains"], run["held_out"]["initial"]["gains"]  # the parts used below
    except (OSError, ValueError, KeyError, TypeError) as e:
      ap.error(f"--run: '{d}' holds no tensegrity tune.json ({type(e).__name__}: {e})")
    try:
      runs.append((d, run, _points(run, args.every, args.points.split(",") if args.points else None)))
    except ValueError as e:
      ap.error(f"--points: {d}: {e}")
    if run["meta"]["horizon_s"] != runs[0][1]["meta"]["horizon_s"]:  # one compilation serves them all
      ap.error(f"--run: '{d}' has a {run['meta']['horizon_s']} s horizon, '{runs[0][0]}' "
               f"{runs[0][1]['meta']['horizon_s']} s")
  from scripts import runtime
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    from jaxtensegrity import model, protocols
    from jaxtensegrity import stiffness_tests as st
    from learn import tensegrity as lt
    from scripts import cli, sweep_cmd
  p, _ = cli.load_params("calibrated", "tensegrity")
  ns = argparse.Namespace(models=args.models, float32=False, seed=0, pose_inputs="imu+tension")
  pose, comp, origin = sweep_cmd.tensegrity_estimators(ns, p, cli._progress(True), float32=False)
  nets, pose_fn, comp_fn = lt.estimator_fns(pose, comp)
  m = model.put_model(p)
  t1 = protocols.t1(p, n_points=11)
  sm = st.stiffness_model(p, t1.stiffness, t1.tensions)
  horizon = 8.0
  if runs:  # one compilation serves every run
    horizon = float(runs[0][1]["meta"]["horizon_s"])
    plants = evaluators(p, m, sm, pose_fn, comp_fn, horizon, plant_names)
    out = {"runs": [diagnose(d, run, points, plants, args, p, m, sm, nets, pose_fn, comp_fn, origin)
                    for d, run, points in runs]}
  else:
    out = landscape(args, p, m, sm, nets, pose_fn, comp_fn, origin, horizon)
  if args.out:
    from tendonsim import pytree_io
    pytree_io.write_atomic(args.out, json.dumps(out, indent=1))  # refuses to replace an existing file
  return 0


def _row(gains, r, base) -> dict:
  """One gain point's mean held-out relative RMSE r and its paired difference from base (the scenarios measurable
  under both)."""
  import numpy as np

  from learn import end_to_end as e2e
  d = e2e.paired(r, base)
  return {"gains": gains, "mean": float(np.nanmean(r)), "n": int(np.isfinite(r).sum()), "paired": d["mean"],
          "se": d["std"] / np.sqrt(d["n"]) if d["n"] else None}


def _smoothed_gradient(z, pg, m, sm, train, nets, pose_fn, comp_fn, horizon, squared=True, chunk=128):
  """Per-scenario gradient of the tuner's loss at log-gains z through the plant pg: mean, s.e., kept, seconds."""
  import jax
  import jax.numpy as jnp
  import numpy as np

  from jaxtensegrity import tune

  def loss(z, s):
    l, ok = tune.scenario_loss(z, pg, m, sm, s, nets, pose_fn, comp_fn, horizon)
    return (l if squared else jnp.sqrt(l)), ok
  grad = jax.jit(jax.vmap(jax.value_and_grad(loss, has_aux=True), in_axes=(None, 0)))
  n = train.amplitude.shape[0]
  t0 = time.perf_counter()
  parts = [grad(z, jax.tree.map(lambda x: x[i:i + chunk], train)) for i in range(0, n, chunk)]
  g = np.concatenate([np.asarray(q[1]) for q in parts])
  ok = np.concatenate([np.asarray(q[0][1]) for q in parts])
  good = ok & np.all(np.isfinite(g), axis=1) & (np.linalg.norm(g, axis=1) < 1e3)  # tune_gradient's filter
  return {"mean": g[good].mean(0).tolist(), "se": (g[good].std(0) / np.sqrt(good.sum())).tolist(),
          "kept": int(good.sum()), "seconds": time.perf_counter() - t0}


NAMES = ("ki", "kp", "bandwidth", "excitation")  # jaxtensegrity.tune.NAMES (importing it pulls JAX into --help)


def _points(run, every: int, want=None) -> dict:
  """The gain points of a tune run to evaluate, the one to pair against first ("initial", or want[0]); ValueError
  if `want` names one it lacks."""
  zs = run["history"]["gradient"]["log_gains"]
  points = {k: v["gains"] for k, v in run["held_out"].items() if k != "feedforward_only"}
  # where both tuners began: the initial gains with kp raised to its floor (`tune.to_log`)
  points["start_as_tuned"] = dict(zip(NAMES, map(math.exp, zs[0])))
  for i in range(every, len(zs) - 1, every):
    points[f"iterate_{i}"] = dict(zip(NAMES, map(math.exp, zs[i])))
  if want:
    if set(want) - set(points):
      raise ValueError(f"'{','.join(want)}' names others than {', '.join(points)}")
    points = {k: points[k] for k in want}  # paired against the first
  return points


def evaluators(p, m, sm, pose_fn, comp_fn, horizon, which):
  """scenarios.evaluator on the plant and on the smoothed plant (those named in `which`), in tune's own chunks
  (the evaluator's default): the batch shape changes the rounding, which this chaotic loop amplifies (seed 17's
  gradient gains at 240 evaluations: 0.0987 in chunks of 64, 0.0981 in one of 256)."""
  from jaxtensegrity import scenarios, tune
  pg = tune.smoothed(p)
  return {k: scenarios.evaluator(q, q, m, sm, pose_fn, comp_fn, horizon)
          for k, q in (("plant", p), ("smoothed", pg)) if k in which}


def diagnose(path, run, points, plants, args, p, m, sm, nets, pose_fn, comp_fn, origin):
  import jax
  import jax.numpy as jnp
  import numpy as np

  from jaxtensegrity import control, tune
  from learn import end_to_end as e2e
  meta = run["meta"]
  horizon, seed = float(meta["horizon_s"]), int(meta["seed"])
  held = e2e.training_batch(jax.random.PRNGKey(50_000 + seed), args.n, horizon)  # tune's held-out draw
  pg = tune.smoothed(p)  # the gradient's plant (controller model too, as in tune.scenario_loss)
  zs = run["history"]["gradient"]["log_gains"]
  out = {"meta": {"run": os.path.abspath(path), "seed": seed, "n": args.n, "horizon_s": horizon,
                  "estimators": origin, "device": str(jax.devices()[0].device_kind),
                  "paired_against": next(iter(points))},
         "points": {}}
  for plant, ev in plants.items():
    base = None
    for k, g in points.items():
      gains = control.Gains(**{n: jnp.asarray(g[n]) for n in tune.NAMES})
      r = np.asarray(ev(nets, held, gains)["stiffness_rel_rmse"])
      base = r if base is None else base  # the first point
      row = _row(g, r, base)
      out["points"].setdefault(k, {})[plant] = row
      print(json.dumps({"run": path, "point": k, "plant": plant, **row}), flush=True)
  if args.gradient_n:
    train = e2e.training_batch(jax.random.PRNGKey(seed), args.gradient_n, horizon)  # from its training key
    out["gradient_at_start"] = _smoothed_gradient(jnp.asarray(zs[0]), pg, m, sm, train, nets, pose_fn, comp_fn,
                                                  horizon, chunk=16)
    print(json.dumps({"gradient_at_start": out["gradient_at_start"]}), flush=True)
  return out


def landscape(args, p, m, sm, nets, pose_fn, comp_fn, origin, horizon):
  import jax
  import jax.numpy as jnp
  import numpy as np

  from jaxtensegrity import control, scenarios, tune
  from learn import end_to_end as e2e
  held = e2e.training_batch(jax.random.PRNGKey(50_000), args.n, horizon)  # tune's held-out draw, seed 0
  train = e2e.training_batch(jax.random.PRNGKey(0), args.n, horizon)  # and its training draw
  ev = scenarios.evaluator(p, p, m, sm, pose_fn, comp_fn, horizon, chunk=min(args.n, 512))
  out = {"meta": {"device": str(jax.devices()[0].device_kind), "n": args.n, "horizon_s": horizon,
                  "estimators": origin, "gains": list(tune.NAMES)}, "grid": []}
  base = None
  for g in GRID:
    gains = control.Gains(**{k: jnp.asarray(v) for k, v in zip(tune.NAMES, g)})
    r = np.asarray(ev(nets, held, gains)["stiffness_rel_rmse"])
    base = r if base is None else base
    row = _row(g, r, base)
    out["grid"].append(row)
    print(json.dumps(row), flush=True)
  pg = tune.smoothed(p)
  z0 = tune.to_log(control.default_gains())
  for squared in (True, False):
    key = "gradient_mean_squared" if squared else "gradient_mean"
    out[key] = _smoothed_gradient(z0, pg, m, sm, train, nets, pose_fn, comp_fn, horizon, squared=squared)
    print(json.dumps({key: out[key]}), flush=True)
  return out


if __name__ == "__main__":
  sys.exit(main())
