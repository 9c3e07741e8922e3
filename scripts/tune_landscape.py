"""Diagnostic: the tensegrity's held-out landscape around the default gains, and the smoothed plant's gradient there.

Evaluates a fixed set of gain points (one gain at a time by factors 2-3, and a few combinations) on N held-out
scenarios of 8 s (the tuner's held-out draw for seed 0, mode 2) and prints each one's mean relative stiffness RMSE
with its paired difference from the default gains; then the gradient of the tuner's loss (mean squared and mean
relative RMSE) w.r.t. the log-gains at the default, through the smoothed plant (`jaxtensegrity.tune.smoothed`),
over N training scenarios, with its standard error. As run for docs/data/tune_tensegrity_landscape_cpu.json:

  python -m tendonsim.scripts.tune_landscape --n 256 --models DIR --out F.json

With --run DIR [DIR ...] (`tendonsim tune --mechanism tensegrity` outputs, calibrated set): each run's gain sets,
the point both tuners started from (kp raised to its floor) and every --every-th iterate of its gradient descent,
on N scenarios of the run's held-out key (its own draw when N is its --held-out), on the plant and on the smoothed
plant the gradient was taken through, paired against the initial gains (or the first of --points); and the smoothed
plant's gradient at the start over --gradient-n scenarios from its training key. Where a descent lost, it tells
whether the smoothed plant misled it or its minibatch gradient was noise:

  python -m tendonsim.scripts.tune_landscape --run DIR [DIR ...] --n 256 --every 10 --models DIR --out F.json
"""

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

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
  from tendonsim.scripts import runtime
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    import jax

    from jaxtensegrity import landscape as ls_
    from tendonsim.learn import setup as ls
    from tendonsim.scripts import frontend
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
      runs.append((d, run, ls_.points(run, args.every, args.points.split(",") if args.points else None)))
    except ValueError as e:
      ap.error(f"--points: {d}: {e}")
    if run["meta"]["horizon_s"] != runs[0][1]["meta"]["horizon_s"]:  # one compilation serves them all
      ap.error(f"--run: '{d}' has a {run['meta']['horizon_s']} s horizon, '{runs[0][0]}' "
               f"{runs[0][1]['meta']['horizon_s']} s")
  p, _ = frontend.load_params("calibrated", "tensegrity")
  pose, comp, origin = ls.estimators(p, models=args.models, seed=0, pose_inputs="imu")
  setup = ls.control_setup(p, pose, comp, t1_points=11)
  device = str(jax.devices()[0].device_kind)
  if runs:  # one compilation serves every run
    horizon = float(runs[0][1]["meta"]["horizon_s"])
    plants = ls_.evaluators(setup, horizon, plant_names)
    out = {"runs": []}
    for d, run, pts in runs:
      meta = {"run": os.path.abspath(d), "seed": int(run["meta"]["seed"]), "n": args.n, "horizon_s": horizon,
              "estimators": origin, "device": device, "paired_against": next(iter(pts))}
      res = ls_.diagnose(run, pts, plants, setup, n=args.n, gradient_n=args.gradient_n,
                         report=lambda rec: print(json.dumps({"run": d, **rec}), flush=True))
      out["runs"].append({"meta": meta, **res})
  else:
    horizon = 8.0
    out = {"meta": {"device": device, "n": args.n, "horizon_s": horizon, "estimators": origin,
                    "gains": ["ki", "kp", "bandwidth", "excitation"]},
           **ls_.landscape(setup, args.n, horizon, report=lambda rec: print(json.dumps(rec), flush=True))}
  if args.out:
    from tendonsim import pytree_io
    pytree_io.write_atomic(args.out, json.dumps(out, indent=1))  # refuses to replace an existing file
  return 0


if __name__ == "__main__":
  sys.exit(main())
