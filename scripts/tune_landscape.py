"""Diagnostic: the tensegrity's held-out landscape around the default gains, and the smoothed plant's gradient there.

Evaluates a fixed set of gain points (one gain at a time by factors 2-3, and a few combinations) on N held-out
scenarios of 8 s (the tuner's held-out draw for seed 0, mode 2) and prints each one's mean relative stiffness RMSE
with its paired difference from the default gains; then the gradient of the tuner's loss (mean squared and mean
relative RMSE) w.r.t. the log-gains at the default, through the smoothed plant (`jaxtensegrity.tune.smoothed`),
over N training scenarios, with its standard error. As run for scripts/data/tune_tensegrity_landscape_cpu.json:

  python -m scripts.tune_landscape --n 256 --models DIR --out F.json
"""

import argparse
import json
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
  args = ap.parse_args(argv)
  if args.n < 1:
    ap.error(f"--n: must be >= 1, got {args.n}")
  if args.out and os.path.exists(args.out):  # before the work, not after it
    ap.error(f"--out: '{args.out}' exists; choose another path")
  from scripts import runtime
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxtensegrity import control, model, protocols, scenarios, tune
    from jaxtensegrity import stiffness_tests as st
    from learn import end_to_end as e2e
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
    d = e2e.paired(r, base)  # over the scenarios measurable under both gain sets
    row = {"gains": g, "mean": float(np.nanmean(r)), "n": int(np.isfinite(r).sum()), "paired": d["mean"],
           "se": d["std"] / np.sqrt(d["n"]) if d["n"] else None}
    out["grid"].append(row)
    print(json.dumps(row), flush=True)
  pg = tune.smoothed(p)
  z0 = tune.to_log(control.default_gains())
  for squared in (True, False):
    def loss(z, s):
      l, ok = tune.scenario_loss(z, pg, m, sm, s, nets, pose_fn, comp_fn, horizon)
      return (l if squared else jnp.sqrt(l)), ok
    grad = jax.jit(jax.vmap(jax.value_and_grad(loss, has_aux=True), in_axes=(None, 0)))
    t0 = time.perf_counter()
    parts = [grad(z0, jax.tree.map(lambda x: x[i:i + 128], train)) for i in range(0, args.n, 128)]
    g = np.concatenate([np.asarray(q[1]) for q in parts])
    ok = np.concatenate([np.asarray(q[0][1]) for q in parts])
    good = ok & np.all(np.isfinite(g), axis=1) & (np.linalg.norm(g, axis=1) < 1e3)
    key = "gradient_mean_squared" if squared else "gradient_mean"
    out[key] = {"mean": g[good].mean(0).tolist(), "se": (g[good].std(0) / np.sqrt(good.sum())).tolist(),
                "kept": int(good.sum()), "seconds": time.perf_counter() - t0}
    print(json.dumps({key: out[key]}), flush=True)
  if args.out:
    from tendonsim import pytree_io
    pytree_io.write_atomic(args.out, json.dumps(out, indent=1))  # refuses to replace an existing file
  return 0


if __name__ == "__main__":
  sys.exit(main())
