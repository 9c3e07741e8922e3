"""Benchmark: the closed-loop tensegrity sweep in MJX against open-loop `mujoco.rollout` on all CPU cores.

Prints (and writes as JSON with --out) from one run on one machine:
  - world-steps per second of the closed-loop sweep (`jaxtensegrity.scenarios.run`, vmapped, mode 2) per
    batch size, compile time, peak device memory;
  - the reverse-mode gradient (w.r.t. the controller gains) over the closed loop relative to the forward
    pass, for a small batch over the full horizon;
  - the baseline: the same joint's open-loop physics in the MuJoCo C engine through `mujoco.rollout` on
    every CPU core, its four tendons as native springs (the actuation tendons one-sided through a
    deadband: MuJoCo's native stand-in for the custom force laws, which it cannot express);
  - with --compare F.json (an earlier run of the other precision on the same machine), the largest
    per-scenario metric differences between float32 and float64.

  python -m tendonsim.scripts.bench_sweep --models DIR [--dtype float32] [--batches 64,256] [--horizon 12] [--out F.json]
"""

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def export_models(models: str, path: str) -> None:
  """Writes the two networks of DIR/pose_map, DIR/compensator to one .npz (`learn.checkpoint.export_npz`)."""
  from tendonsim.learn import checkpoint
  checkpoint.export_npz(path, {name: checkpoint.restore(os.path.join(models, name))[0]
                               for name in ("pose_map", "compensator")})


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--models", required=True, help="directory with pose_map/ and compensator/ checkpoints, or an "
                                                  ".npz written by --export")
  ap.add_argument("--export", default=None, help="write --models as one .npz here and stop")
  ap.add_argument("--dtype", choices=("float32", "float64"), default="float64")
  ap.add_argument("--batches", default="64", help="comma-separated batch sizes")
  ap.add_argument("--horizon", type=float, default=12.0)
  ap.add_argument("--grad-batch", type=int, default=4, help="scenarios in the gradient-cost measurement (0: skip)")
  ap.add_argument("--rollout-batch", type=int, default=256)
  ap.add_argument("--rollout-steps", type=int, default=2000)
  ap.add_argument("--threads", type=int, default=os.cpu_count())
  ap.add_argument("--seed", type=int, default=0)
  ap.add_argument("--out", default=None, help="write the results here (JSON)")
  ap.add_argument("--save-rows", default=None, help="write per-scenario metrics of the first batch (.npz)")
  ap.add_argument("--compare", default=None, help=".npz of the other precision's --save-rows, same seed")
  args = ap.parse_args(argv)
  if args.export:
    from tendonsim.scripts import runtime
    runtime.setup(x64=True)
    export_models(args.models, args.export)
    return 0

  from tendonsim.scripts import runtime
  runtime.setup(x64=args.dtype == "float64")
  with runtime.quiet_stdout():
    import jax
    import numpy as np

    from jaxtensegrity import benchmark, params, scenarios
    from tendonsim.learn import setup as ls
  p = params.load(os.path.join(os.path.dirname(params.__file__), "data", "calibrated.json"))
  pose, comp, _ = ls.restore_maps(args.models, "float32" if args.dtype == "float32" else None)
  setup = ls.control_setup(p, pose, comp, t1_points=11)
  H = args.horizon
  steps = int(round(H / p.timestep))
  dev = jax.devices()[0]
  res = {"device": str(dev.device_kind), "platform": dev.platform, "devices": len(jax.devices()),
         "host_cpus": os.cpu_count(), "dtype": args.dtype, "horizon_s": H, "steps_per_scenario": steps,
         "jax": jax.__version__, "sweep": [], "timestep_s": p.timestep}
  run = jax.jit(jax.vmap(lambda s: scenarios.run(setup, s, H)))
  for i, b in enumerate(int(x) for x in args.batches.split(",")):
    scen = scenarios.draw(jax.random.PRNGKey(args.seed), b, H)
    out, row = benchmark.throughput(run, scen, steps)
    res["sweep"].append(row)
    print(json.dumps(row), flush=True)
    if i == 0 and args.save_rows:
      np.savez(args.save_rows, **{k: np.asarray(v) for k, v in out.items()})
  if args.compare and args.save_rows:
    a, b = np.load(args.save_rows), np.load(args.compare)
    ok = ~(a["diverged"] | b["diverged"] | a["slack_or_collapse"] | b["slack_or_collapse"])
    cmp = {}
    for k in ("stiffness_rmse", "stiffness_rel_rmse", "max_force", "max_bend", "min_tension"):
      d = np.abs(a[k].astype(float) - b[k].astype(float))[ok]
      d = d[np.isfinite(d)]
      cmp[k] = {"max": float(d.max()) if d.size else None, "median": float(np.median(d)) if d.size else None}
    cmp["flags_equal"] = float(np.mean((a["slack_or_collapse"] == b["slack_or_collapse"]) &
                                       (a["diverged"] == b["diverged"])))
    res["float32_vs_float64"] = cmp
    print(json.dumps({"float32_vs_float64": cmp}), flush=True)

  if args.grad_batch > 0:
    scen = scenarios.draw(jax.random.PRNGKey(args.seed + 1), args.grad_batch, H)
    res["gradient"] = benchmark.gradient_cost(setup, scen, H)
    print(json.dumps({"gradient": res["gradient"]}), flush=True)

  if args.rollout_batch > 0:
    res["mujoco_rollout"] = benchmark.rollout_baseline(p, args.rollout_batch, args.rollout_steps, args.threads)
    print(json.dumps({"mujoco_rollout": res["mujoco_rollout"]}), flush=True)
    best = max(r["world_steps_per_s"] for r in res["sweep"])
    res["speedup_vs_rollout"] = best / res["mujoco_rollout"]["world_steps_per_s"]
    print(json.dumps({"speedup_vs_rollout": res["speedup_vs_rollout"]}), flush=True)
  if args.out:
    with open(args.out, "w") as f:
      json.dump(res, f, indent=1)
  return 0


if __name__ == "__main__":
  sys.exit(main())
