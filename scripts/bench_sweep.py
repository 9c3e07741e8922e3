"""Benchmark: the closed-loop sweeps of both mechanisms in MJX against `mujoco.rollout` on all CPU cores.

Prints (and writes as JSON with --out) from one run on one machine, for --mechanism tensegrity or gripper:
  - world-steps per second of the closed-loop sweep (tensegrity: `jaxtensegrity.scenarios.run`, mode 2 with
    both networks, 12 s; gripper: `jaxgripper.scenarios.run_one`, the released grasp, 3.5 s), vmapped, per batch
    size, compile time, peak device memory;
  - tensegrity: the reverse-mode gradient (w.r.t. the controller gains) over the closed loop relative to the
    forward pass, per --grad-batch size over the full horizon;
  - the baseline: the same mechanism in the MuJoCo C engine through `mujoco.rollout` on every CPU core, with
    MuJoCo-native stand-ins for the custom force laws, which it cannot express (tensegrity: its four tendons as
    native springs, the actuation tendons one-sided through a deadband, open loop; gripper:
    `jaxgripper.benchmark.native_mjcf`);
  - with --compare F.npz (an earlier run's --save-rows in the other precision on the same machine), the largest
    per-scenario metric differences between float32 and float64 and the share of rows whose flags agree;
  - with --profile DIR, a `jax.profiler` trace (perfetto JSON) of one short batched run.

  python -m tendonsim.scripts.bench_sweep --models DIR [--mechanism tensegrity] [--dtype float32] [--batches 64,256]
      [--horizon S] [--unroll K] [--out F.json]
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


FLAGS = {"tensegrity": ("diverged", "slack_or_collapse"), "gripper": ("diverged", "grasp_lost", "cause")}
COMPARED = {"tensegrity": ("stiffness_rmse", "stiffness_rel_rmse", "max_force", "max_bend", "min_tension"),
            "gripper": ("max_contact_force", "grasp_force", "final_force_error", "max_displacement", "q2_deviation")}


def compare_rows(mechanism: str, a, b) -> dict:
  """Per-metric largest and median |a - b| over the rows neither run flagged, and the share of rows whose every flag
  agrees."""
  import numpy as np
  bad = np.zeros(len(a["diverged"]), bool)
  for f in FLAGS[mechanism]:
    if a[f].dtype == bool:
      bad |= a[f] | b[f]
  out = {}
  for k in COMPARED[mechanism]:
    d = np.abs(a[k].astype(float) - b[k].astype(float))[~bad]
    d = d[np.isfinite(d)]
    out[k] = {"max": float(d.max()) if d.size else None, "median": float(np.median(d)) if d.size else None}
  same = np.ones(len(bad), bool)
  for f in FLAGS[mechanism]:
    same &= a[f] == b[f]
  out["flags_equal"] = float(np.mean(same))
  out["flags"] = list(FLAGS[mechanism])
  return out


def _sweep_tensegrity(args, H):
  """(batched run, scenarios(key, n), steps per scenario, setup, the tensegrity's parameter set)."""
  import jax

  from jaxtensegrity import params, scenarios
  from tendonsim.learn import setup as ls
  p = params.load(os.path.join(os.path.dirname(params.__file__), "data", "calibrated.json"))
  pose, comp, _ = ls.restore_maps(args.models, "float32" if args.dtype == "float32" else None)
  setup = ls.control_setup(p, pose, comp, t1_points=11)
  setup = setup.replace(cfg=setup.cfg.replace(unroll=args.unroll))
  run = jax.jit(jax.vmap(lambda s: scenarios.run(setup, s, H)))
  return run, lambda key, n: scenarios.draw(key, n, H), int(round(H / p.timestep)), setup, p


def _sweep_gripper(args, H):
  from jaxgripper import benchmark, params, scenarios
  p = params.calibrated()
  run, base, steps = benchmark.sweep_run(p, H, args.unroll)
  return run, lambda key, n: scenarios.scenarios(key, n, base, H), steps, None, p


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--mechanism", choices=("tensegrity", "gripper"), default="tensegrity")
  ap.add_argument("--models", default=None, help="directory with pose_map/ and compensator/ checkpoints, or an "
                                                 ".npz written by --export (needed by the tensegrity)")
  ap.add_argument("--export", default=None, help="write --models as one .npz here and stop")
  ap.add_argument("--dtype", choices=("float32", "float64"), default="float64")
  ap.add_argument("--batches", default="64", help="comma-separated batch sizes")
  ap.add_argument("--horizon", type=float, default=None, help="s per scenario (default: tensegrity 12, gripper 3.5)")
  ap.add_argument("--unroll", type=int, default=1, help="physics steps per iteration of the compiled inner loop")
  ap.add_argument("--grad-batch", default="4", help="comma-separated scenario counts of the gradient-cost "
                                                    "measurement, tensegrity only (0: skip)")
  ap.add_argument("--remat", default="period",
                  help="comma-separated checkpointing policies of the reverse-mode gradient (jaxtensegrity.control.REMAT; "
                       "'forward' for forward mode), each measured (default: period)")
  ap.add_argument("--rollout-batch", type=int, default=256)
  ap.add_argument("--rollout-steps", type=int, default=2000)
  ap.add_argument("--threads", type=int, default=os.cpu_count())
  ap.add_argument("--seed", type=int, default=0)
  ap.add_argument("--out", default=None, help="write the results here (JSON)")
  ap.add_argument("--save-rows", default=None, help="write per-scenario metrics of the first batch (.npz)")
  ap.add_argument("--compare", default=None, help=".npz of the other precision's --save-rows, same seed")
  ap.add_argument("--profile", default=None, help="write a jax.profiler trace of one short run here")
  ap.add_argument("--profile-batch", type=int, default=4096)
  ap.add_argument("--profile-horizon", type=float, default=0.2, help="s per scenario of the profiled run")
  args = ap.parse_args(argv)
  if args.models is None and (args.export or args.mechanism == "tensegrity"):
    ap.error("--models is required for --export and for the tensegrity")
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

    from tendonsim import bench
  tens = args.mechanism == "tensegrity"
  H = args.horizon if args.horizon is not None else (12.0 if tens else 3.5)
  build = _sweep_tensegrity if tens else _sweep_gripper
  run, draw, steps, setup, p = build(args, H)
  dev = jax.devices()[0]
  res = {"mechanism": args.mechanism, "device": str(dev.device_kind), "platform": dev.platform,
         "devices": len(jax.devices()), "host_cpus": os.cpu_count(), "dtype": args.dtype, "horizon_s": H,
         "steps_per_scenario": steps, "unroll": args.unroll, "jax": jax.__version__, "sweep": [],
         "timestep_s": p.timestep}
  def dump():  # after every measurement, so that a run stopped part-way keeps what it measured
    if args.out:
      with open(args.out, "w") as f:
        json.dump(res, f, indent=1)

  batches = [int(x) for x in args.batches.split(",") if int(x) > 0]
  for i, b in enumerate(batches):
    out, row = bench.throughput(run, draw(jax.random.PRNGKey(args.seed), b), steps)
    res["sweep"].append(row)
    print(json.dumps(row), flush=True)
    dump()
    if i == 0 and args.save_rows:
      np.savez(args.save_rows, **{k: np.asarray(v) for k, v in out.items()})
  if args.compare and args.save_rows:
    res["float32_vs_float64"] = compare_rows(args.mechanism, np.load(args.save_rows), np.load(args.compare))
    print(json.dumps({"float32_vs_float64": res["float32_vs_float64"]}), flush=True)

  if args.profile:  # a short run at one batch, traced on its second call
    run_p, draw_p, steps_p, _, _ = build(args, args.profile_horizon)
    scen = draw_p(jax.random.PRNGKey(args.seed), args.profile_batch)
    jax.block_until_ready(run_p(scen))
    with jax.profiler.trace(args.profile, create_perfetto_trace=True):
      jax.block_until_ready(run_p(scen))
    res["profile"] = {"dir": args.profile, "batch": args.profile_batch, "horizon_s": args.profile_horizon,
                      "steps": steps_p}

  grad_batches = [int(x) for x in args.grad_batch.split(",") if int(x) > 0]
  if tens and grad_batches:
    from jaxtensegrity import benchmark, scenarios
    res["gradient"] = []
    for g in grad_batches:
      for pol in args.remat.split(","):
        row = benchmark.gradient_cost(setup, scenarios.draw(jax.random.PRNGKey(args.seed + 1), g, H), H,
                                      remat="none" if pol == "forward" else pol,
                                      mode="forward" if pol == "forward" else "reverse")
        row.update(bench.peak_memory())
        res["gradient"].append(row)
        print(json.dumps({"gradient": row}), flush=True)
        dump()

  if args.rollout_batch > 0:
    from jaxgripper import benchmark as gbench
    from jaxtensegrity import benchmark as tbench
    res["mujoco_rollout"] = (tbench if tens else gbench).rollout_baseline(p, args.rollout_batch, args.rollout_steps,
                                                                          args.threads)
    print(json.dumps({"mujoco_rollout": res["mujoco_rollout"]}), flush=True)
    c = res["mujoco_rollout"]["world_steps_per_s"]
    res["speedup_vs_rollout"] = {str(r["batch"]): r["world_steps_per_s"] / c for r in res["sweep"]}
    print(json.dumps({"speedup_vs_rollout": res["speedup_vs_rollout"]}), flush=True)
  dump()
  return 0


if __name__ == "__main__":
  sys.exit(main())
