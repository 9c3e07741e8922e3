"""`tendonsim sweep`: a robustness sweep over random scenarios, resumable, with a table, a summary and plots.

  tendonsim sweep --mechanism tensegrity [--n 4096] [--horizon 12] [--models DIR] [--mode 2] [--float32] ...
  tendonsim sweep --mechanism gripper [--n 4096] [--chunk 256] [--horizon 3.5] [--seed 0] [--out DIR]
                  [--params design|calibrated|PATH] [--supported] [--force] [--float32] [--no-progress]

DIR gets scenarios.csv (one row per scenario: its parameters, then its
metrics), summary.json (counts and statistics over the healthy rows, with the
run's meta), PNG plots, and the runner's manifest.json and chunks/. Rerunning
the same command after an interruption resumes from the finished chunks.
"""

import dataclasses
import os
import sys
import time

import numpy as np

from tendonsim import cliargs, limits, registry
from tendonsim.scripts import frontend
from tendonsim.errors import InputError

def add_arguments(parser) -> None:
  """The sweep subcommand's options (the command line's `sweep` parser)."""
  parser.add_argument("--mechanism", choices=registry.names(), required=True)
  parser.add_argument("--n", type=int, default=4096,
                      help=f"number of scenarios (default: 4096; their table at ~{limits.SWEEP_ROW_BYTES >> 10} KiB a scenario "
                           "within half this machine's memory)")
  parser.add_argument("--chunk", type=int, default=256,
                      help="scenarios per compiled call and per saved chunk (default: 256; cut to --n, rounded up "
                           "to a multiple of the device count; --chunk x --horizon at ~"
                           f"{limits.SWEEP_TRACE_BYTES_PER_S >> 10} KiB per scenario-second within half this machine's memory)")
  parser.add_argument("--horizon", type=float, default=None,
                      help="simulated seconds per scenario (gripper default: 3.5 = 1.5 s grasp + 2 s hold; "
                           "tensegrity: 12, at least 1)")
  parser.add_argument("--seed", type=int, default=0, help="seed of the scenario draws (default: 0)")
  parser.add_argument("--out", default="sweep-out", help="output directory (default: sweep-out)")
  parser.add_argument("--params", default=frontend.DEFAULT_PARAMS, help=frontend.PARAMS_HELP)
  cliargs.only(parser.add_argument("--supported", action="store_true",
                      help="gripper: the set-up keeps holding the object after the grasp (Exp. 4) instead of "
                           "letting go (Exp. 5)"), mechanism=registry.reading("sweep", "supported"))
  parser.add_argument("--force", action="store_true", help="discard a sweep already in --out and start afresh")
  parser.add_argument("--float32", action="store_true",
                      help="single precision (default: float64; rows with a finger snapping off the object differ "
                           "after it, see jaxgripper/scenarios.py)")
  cliargs.only(parser.add_argument("--models", default=None,
                      help="tensegrity: directory with pose_map/ and compensator/ checkpoints (e.g. a reproduce "
                           "output's models/) or an .npz of them (python -m tendonsim.scripts.bench_sweep --export); default: "
                           "train the small networks first"), mechanism=registry.reading("sweep", "models"))
  cliargs.only(parser.add_argument("--pose-inputs", choices=("imu", "imu+tension"), default="imu",
                      help="tensegrity, networks trained here (no --models): the pose map's inputs, the IMU alone "
                           "(default: the paper's z = g(R)) or with the tension readings (beyond the paper)"),
               mechanism=registry.reading("sweep", "pose_inputs"), models=(None,))
  cliargs.only(parser.add_argument("--mode", type=int, choices=(1, 2), default=2,
                                   help="tensegrity feedback mode: 1 model-based, 2 with the compensator (default: 2)"),
               mechanism=registry.reading("sweep", "mode"))
  parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _options(args):
  from tendonsim import mechanism
  return mechanism.SweepOptions(n=args.n, seed=args.seed, horizon=args.horizon, release=not args.supported,
                                mode="compensated" if args.mode == 2 else "model", models=args.models,
                                pose_inputs=args.pose_inputs, float32=args.float32)


def _check(args) -> None:
  from tendonsim import sweep
  cliargs.refuse_inapplicable(args)
  args.chunk = limits.sweep_chunk(args.n, args.chunk)  # no chunk larger than the sweep
  if args.horizon is not None and not args.horizon <= cliargs.FLOAT_MAX["horizon"]:
    raise InputError(f"--horizon: must be <= {cliargs.FLOAT_MAX['horizon']:g} s, got {args.horizon}")
  mech = registry.get(args.mechanism)
  limits.check_sweep(args.n, args.chunk, args.horizon or mech.default_config().horizon)
  try:
    mech.check_sweep(_options(args))
  except ValueError as e:
    raise cliargs.flag_error(e) from None
  from tendonsim import outputs
  outputs.check_inputs({"--params": frontend.params_path(args.params), "--models": args.models}, dirs=[args.out])
  out = os.path.abspath(args.out)
  if os.path.isdir(out) and os.listdir(out) and not args.force and not os.path.exists(os.path.join(out, sweep.MANIFEST)):
    raise InputError(f"output directory '{out}' exists and holds no sweep; pass --force to write into it")
  if os.path.exists(out) and not os.path.isdir(out):
    raise InputError(f"output '{out}' exists and is not a directory")


def _run_chunks(args, study, out):
  """`tendonsim.sweep.run` with a progress bar; Ctrl-C keeps the finished chunks. Returns (rows, info, seconds)."""
  from tqdm import tqdm

  from tendonsim import sweep
  bar = tqdm(total=args.n, desc=study.title.split(":")[0], unit="scenario", disable=args.no_progress,
             file=sys.stderr, dynamic_ncols=True)
  t0 = time.perf_counter()
  try:
    rows, stats = sweep.execute(study.fn, study.scenarios, chunk=args.chunk, out_dir=out, config=study.config,
                                progress=lambda done, total, elapsed: bar.update(done - bar.n),
                                in_axes=study.in_axes, overwrite=args.force)
  except KeyboardInterrupt:
    print(f"interrupted: finished chunks are kept in {out}/chunks; rerun the same command to resume", file=sys.stderr)
    raise
  finally:
    bar.close()
  info = dataclasses.asdict(stats)
  if info["recomputed_chunks"]:
    print(f"recomputed chunks {info['recomputed_chunks']} in {out}/chunks: unreadable, altered or not this sweep's "
          "(content hash mismatch)", file=sys.stderr)
  return sweep.as_read(study, rows), info, time.perf_counter() - t0


def run(args) -> int:
  from tendonsim.scripts import runtime
  _check(args)
  out = os.path.abspath(args.out)
  runtime.setup(x64=not args.float32)
  with runtime.quiet_stdout():
    import jax

    from tendonsim.scripts import frontend
    from tendonsim import __version__, plots, pytree_io, registry, sweep
  mech = registry.get(args.mechanism)
  p, name = frontend.load_params(args.params, args.mechanism)
  opts = _options(args)
  study = mech.sweep(p, opts, frontend.progress(args.no_progress))
  rows, info, wall = _run_chunks(args, study, out)
  table = sweep.table(study, rows)
  sweep.write_table(os.path.join(out, "scenarios.csv"), table, overwrite=True)
  summ = sweep.summary(rows)
  if study.causes:  # why each lost row was lost
    codes = np.asarray(rows["cause"]).astype(int)
    summ["causes"] = {name: int(np.sum(codes == k)) for k, name in study.causes.items()}
  worst = study.worst(rows)
  rate = info["steady_rows_per_s"]
  meta = {"mechanism": args.mechanism, "version": __version__, "git_commit": frontend.git_commit(), "params": name,
          "params_hash": study.config["params"], "seed": args.seed, "n": args.n, "chunk": info["chunk"],
          "dtype": study.config["dtype"], "wall_time_s": wall, "loaded": info["loaded"], "computed": info["computed"],
          "first_chunk_s": info["first_chunk_s"], "steady_scenarios_per_s": rate, "devices": info["devices"],
          "device_kind": str(jax.devices()[0].device_kind), "jax": jax.__version__, **study.meta}
  if "steps_per_scenario" in study.meta:
    meta["world_steps_per_s_steady"] = (rate or 0.0) * study.meta["steps_per_scenario"]
  if study.causes:
    meta["cause_codes"] = {str(k): v for k, v in study.causes.items()}
  doc = {"meta": meta, "units": study.units, "summary": summ,
         "worst_case": None if worst is None else {k: np.asarray(v)[worst].item() for k, v in table.items()}}
  flag, words = study.flag
  headline = f"{summ['flags'].get(flag, 0)} {words}, {summ['diverged']} diverged" + "".join(
      f", {summ['flags'][k]} {k}" for k in study.bool_rows if k not in (flag, "diverged") and k in summ["flags"])
  plots.histograms(os.path.join(out, "histograms.png"), rows, study.histograms, study.units,
                         f"{study.title}; {headline}")
  sc = study.scatter
  plots.scatter_map(os.path.join(out, sc["file"]), {**study.columns, **rows}, sc["x"], sc["y"], sc["c"],
                          sc["title"], **({"mark": sc["mark"]} if "mark" in sc else {}))
  if worst is not None:
    mech.sweep_trace(os.path.join(out, "worst_case.png"), study.trace(worst)[1])
  pytree_io.write_atomic(os.path.join(out, "summary.json"), pytree_io.dumps(doc), overwrite=True)  # last: complete
  print(f"wrote {out}/scenarios.csv, summary.json and plots: {args.n} scenarios ({info['computed']} computed, "
        f"{info['loaded']} loaded from finished chunks) in {wall:.1f} s"
        + (f", {rate:.1f} scenarios/s after compilation" if rate else "") + f"; {headline}", file=sys.stderr)
  return 0

