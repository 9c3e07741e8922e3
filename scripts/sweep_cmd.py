"""`tendonsim sweep`: a robustness sweep over random scenarios, resumable, with a table, a summary and plots.

  tendonsim sweep --mechanism tensegrity [--n 4096] [--horizon 12] [--models DIR] [--mode 2] [--float32] ...
  tendonsim sweep --mechanism gripper [--n 4096] [--chunk 256] [--horizon 3.5] [--seed 0] [--out DIR]
                  [--params design|calibrated|PATH] [--supported] [--force] [--float32] [--no-progress]

DIR gets scenarios.csv (one row per scenario: its parameters, then its
metrics), summary.json (counts and statistics over the healthy rows, with the
run's meta), PNG plots, and the runner's manifest.json and chunks/. Rerunning
the same command after an interruption resumes from the finished chunks.
"""

import os
import sys
import time

import numpy as np

from tendonsim.errors import InputError

GRIPPER_HISTOGRAMS = ("max_contact_force", "grasp_force", "final_force_error", "time_to_loss", "max_displacement",
                      "q2_deviation")


def add_arguments(parser) -> None:
  """The sweep subcommand's options (the command line's `sweep` parser)."""
  parser.add_argument("--mechanism", choices=("tensegrity", "gripper"), required=True)
  parser.add_argument("--n", type=int, default=4096, help="number of scenarios (default: 4096)")
  parser.add_argument("--chunk", type=int, default=256,
                      help="scenarios per compiled call and per saved chunk (default: 256; rounded up to a "
                           "multiple of the device count)")
  parser.add_argument("--horizon", type=float, default=None,
                      help="simulated seconds per scenario (gripper default: 3.5 = 1.5 s grasp + 2 s hold)")
  parser.add_argument("--seed", type=int, default=0, help="seed of the scenario draws (default: 0)")
  parser.add_argument("--out", default="sweep-out", help="output directory (default: sweep-out)")
  parser.add_argument("--params", default="design", help="design | calibrated | PATH (default: design)")
  parser.add_argument("--supported", action="store_true",
                      help="gripper: the set-up keeps holding the object after the grasp (Exp. 4) instead of "
                           "letting go (Exp. 5)")
  parser.add_argument("--force", action="store_true", help="discard a sweep already in --out and start afresh")
  parser.add_argument("--float32", action="store_true",
                      help="single precision (default: float64; rows with a finger snapping off the object differ "
                           "after it, see jaxgripper/sweep.py)")
  parser.add_argument("--models", default=None,
                      help="tensegrity: directory with pose_map/ and compensator/ checkpoints (e.g. a reproduce "
                           "output's models/) or an .npz of them (python -m scripts.bench_sweep --export); default: "
                           "train the small networks first")
  parser.add_argument("--pose-inputs", choices=("imu", "imu+tension"), default="imu+tension",
                      help="tensegrity, networks trained here (no --models): the pose map's inputs, the IMU alone "
                           "(the paper's z = g(R)) or with the tension readings (default; holds under load)")
  parser.add_argument("--mode", type=int, choices=(1, 2), default=2,
                      help="tensegrity feedback mode: 1 model-based, 2 with the compensator (default: 2)")
  parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def worst_row(rows) -> int | None:
  """The healthy row that failed worst: the earliest grasp loss (ties: largest contact force); if none was lost,
  the largest final force error. None if every row diverged."""
  ok = ~np.asarray(rows["diverged"], bool)
  if not ok.any():
    return None
  idx = np.flatnonzero(ok)
  lost = np.asarray(rows["grasp_lost"], bool)[idx]
  if lost.any():
    idx = idx[lost]
    order = np.lexsort((-np.asarray(rows["max_contact_force"])[idx], np.asarray(rows["time_to_loss"])[idx]))
    return int(idx[order[0]])
  return int(idx[np.argmax(np.abs(np.asarray(rows["final_force_error"])[idx]))])


def _check_out(out: str, force: bool) -> None:
  from tendonsim import sweep
  if os.path.isdir(out) and os.listdir(out) and not force and not os.path.exists(os.path.join(out, sweep.MANIFEST)):
    raise InputError(f"output directory '{out}' exists and holds no sweep; pass --force to write into it")
  if os.path.exists(out) and not os.path.isdir(out):
    raise InputError(f"output '{out}' exists and is not a directory")


def run_chunks(args, fn, scen, out, config, in_axes, desc):
  """The runner with a progress bar; Ctrl-C keeps the finished chunks. Returns (rows, info, wall seconds)."""
  from tqdm import tqdm

  from tendonsim import sweep
  bar = tqdm(total=args.n, desc=desc, unit="scenario", disable=args.no_progress, file=sys.stderr, dynamic_ncols=True)
  info = {}
  t0 = time.perf_counter()
  try:
    rows = sweep.run(fn, scen, chunk=args.chunk, out_dir=out, config=config,
                     progress=lambda done, total, elapsed: bar.update(done - bar.n), in_axes=in_axes,
                     overwrite=args.force, info=info)
  except KeyboardInterrupt:
    bar.close()
    print(f"interrupted: finished chunks are kept in {out}/chunks; rerun the same command to resume", file=sys.stderr)
    raise
  bar.close()
  return rows, info, time.perf_counter() - t0


def run_gripper(args) -> int:
  from scripts import runtime
  if args.mechanism != "gripper":
    raise InputError(f"--mechanism {args.mechanism}: run_gripper sweeps the gripper only")
  if args.n < 1:
    raise InputError(f"--n: must be >= 1, got {args.n}")
  if args.chunk < 1:
    raise InputError(f"--chunk: must be >= 1, got {args.chunk}")
  out = os.path.abspath(args.out)
  _check_out(out, args.force)
  runtime.setup(x64=not args.float32)
  with runtime.quiet_stdout():
    import jax

    from jaxgripper import model
    from jaxgripper import sweep as gsweep
    from scripts import cli, sweep_plots
    from tendonsim import __version__, pytree_io, sweep
  horizon = gsweep.HORIZON_S if args.horizon is None else args.horizon
  p, name = cli.load_params(args.params, "gripper")
  base = gsweep.base_params(p)
  release = not args.supported
  dtype = "float32" if args.float32 else "float64"
  gsweep.cycles(base, horizon)  # a bad horizon is an error before any work
  scen = gsweep.scenarios(jax.random.PRNGKey(args.seed), args.n, base, horizon)
  m = model.put_model(base)
  fn = lambda s: gsweep.run_one(base, m, s, horizon, release)
  config = {"mechanism": "gripper", "params": pytree_io.content_hash(p), "horizon_s": horizon, "seed": args.seed,
            "release": release, "dtype": dtype, "version": __version__}
  rows, info, wall = run_chunks(args, fn, scen, out, config, gsweep.IN_AXES, "gripper sweep")

  table = {"scenario": np.arange(args.n), **rows}
  sweep.write_table(os.path.join(out, "scenarios.csv"), table, overwrite=True)
  summ = sweep.summary(rows)
  worst = worst_row(rows)
  meta = {"mechanism": "gripper", "version": __version__, "git_commit": cli._git_commit(), "params": name,
          "params_hash": config["params"], "seed": args.seed, "n": args.n, "chunk": info["chunk"],
          "horizon_s": horizon, "grasp_s": gsweep.grasp_time(horizon), "release": release, "dtype": dtype,
          "wall_time_s": wall, "loaded": info["loaded"], "computed": info["computed"],
          "first_chunk_s": info["first_chunk_s"], "steady_scenarios_per_s": info["steady_rows_per_s"],
          "devices": info["devices"], "device_kind": str(jax.devices()[0].device_kind), "jax": jax.__version__,
          "thresholds": {"contact_min_N": gsweep.CONTACT_MIN, "displacement_max_m": gsweep.DISPLACEMENT_MAX,
                         "state_bound": gsweep.STATE_BOUND}, "ranges": gsweep.RANGES}
  codes = np.asarray(rows["cause"]).astype(int)
  summ["causes"] = {name: int(np.sum(codes == k)) for k, name in gsweep.CAUSES.items()}
  meta["cause_codes"] = {str(k): v for k, v in gsweep.CAUSES.items()}
  doc = {"meta": meta, "units": gsweep.UNITS, "summary": summ,
         "worst_case": None if worst is None else {k: v[worst].item() for k, v in table.items()}}
  pytree_io.write_atomic(os.path.join(out, "summary.json"), pytree_io.dumps(doc), overwrite=True)

  mode = "released after the grasp" if release else "held by the set-up"
  sweep_plots.histograms(os.path.join(out, "histograms.png"), rows, GRIPPER_HISTOGRAMS, gsweep.UNITS,
                         f"gripper sweep: {args.n} scenarios, {horizon:g} s, object {mode}; "
                         f"{summ['flags'].get('grasp_lost', 0)} lost, {summ['diverged']} diverged")
  sweep_plots.scatter_map(os.path.join(out, "map_force_diameter_mass.png"), rows,
                          ("diameter", 1e3, "object diameter (mm)"), ("mass", 1e3, "object mass (g)"),
                          ("max_contact_force", 1.0, "largest contact force (N)"),
                          "largest contact force over object diameter and mass (x: grasp lost)")
  if worst is not None:
    s = jax.tree_util.tree_map(lambda x: x[worst], scen)
    tr, n1 = jax.jit(lambda s: gsweep.simulate(base, m, s, horizon, release))(s)
    tr = {k: np.asarray(getattr(tr, k)) for k in ("t", "contact", "obj", "qA", "qB")}
    start, dur = float(s.pulse_start), float(s.pulse_duration)
    sweep_plots.trace(os.path.join(out, "worst_case.png"), tr, tr["t"][n1 - 1], float(s.force), (start, start + dur),
                      f"worst case: scenario {worst} (d = {1e3 * float(s.diameter):.1f} mm, "
                      f"m = {1e3 * float(s.mass):.0f} g, x0 = {1e3 * float(s.offset):+.1f} mm, "
                      f"pulse {float(s.pulse_force):.2f} N at {np.degrees(float(s.pulse_angle)):.0f} deg)")
  rate = info["steady_rows_per_s"]
  print(f"wrote {out}/scenarios.csv, summary.json and plots: {args.n} scenarios ({info['computed']} computed, "
        f"{info['loaded']} loaded from finished chunks) in {wall:.1f} s"
        + (f", {rate:.1f} scenarios/s after compilation" if rate else "")
        + f"; {summ['flags'].get('grasp_lost', 0)} grasps lost, {summ['diverged']} diverged", file=sys.stderr)
  return 0


TENSEGRITY_HISTOGRAMS = ("stiffness_rmse", "stiffness_rel_rmse", "max_force", "max_bend", "min_tension",
                         "max_pose_error")
TENSEGRITY_UNITS = {"stiffness_rmse": "N/m", "stiffness_rel_rmse": "1", "max_force": "N", "max_bend": "rad",
                    "min_tension": "N", "max_pose_error": "m", "amplitude": "m", "frequency": "Hz", "phase": "rad",
                    "drift": "m/s", "bump_time": "s", "bump_height": "m", "bump_width": "s",
                    "probe_mass_scale": "1", "target_1": "N/m", "target_2": "N/m"}
PERTURBED = ("spring_k", "d_fix", "mu_sheath")  # the parameters `sysid --target paper` fitted


def perturbation_sigmas(names=PERTURBED):
  """Relative 1-sigma of each fitted parameter from the shipped fit's 95 % intervals (independent draws)."""
  import json

  from sysid import paper  # noqa: F401  (the fit's home; its data file sits beside it)
  path = os.path.join(os.path.dirname(paper.__file__), "data", "paper_fit.json")
  with open(path) as f:
    fit = json.load(f)["tensegrity"]
  sig = []
  for n in names:
    i = fit["names"].index(n)
    sig.append(fit["ci95"][i] / 1.96 / abs(fit["fitted"][i]))
  return tuple(sig)


def tensegrity_estimators(args, p, progress, float32: bool | None = None):
  """The pose map and compensator: restored from --models DIR (DIR/pose_map, DIR/compensator, as
  `tendonsim reproduce` writes them under models/) or from an .npz export of them, else trained here
  (seeded, the small default size, the pose map's inputs from --pose-inputs)."""
  from learn import checkpoint
  from learn import tensegrity as lt
  float32 = args.float32 if float32 is None else float32
  dtype = "float32" if float32 else None
  if args.models and args.models.endswith(".npz"):  # `python -m scripts.bench_sweep --export`: no orbax needed
    pose, comp = checkpoint.import_npz(args.models, ("pose_map", "compensator"), dtype)
  elif args.models:
    pose, _, _ = checkpoint.restore(os.path.join(args.models, "pose_map"), dtype=dtype)
    comp, _, _ = checkpoint.restore(os.path.join(args.models, "compensator"), dtype=dtype)
  if args.models:
    inputs = {v: k for k, v in lt.POSE_INPUTS.items()}.get(pose.config.in_dim, "?")
    return pose, comp, f"restored from {args.models} (pose map inputs {inputs})"
  if float32:
    raise InputError("--float32 for the tensegrity needs --models DIR (networks trained in float64, e.g. by "
                     "`tendonsim reproduce`, under DIR/models)")
  from scripts import control_figures
  inputs = args.pose_inputs
  pose, comp, _, _ = control_figures.train_maps(p, args.seed, lt.TrainSettings(), None, progress, pose_inputs=inputs)
  return pose, comp, (f"trained here (seed {args.seed}, {lt.TrainSettings().layers} x {lt.TrainSettings().hidden}, "
                      f"pose map inputs {inputs})")


def run_tensegrity(args) -> int:
  from scripts import runtime
  if args.n < 1:
    raise InputError(f"--n: must be >= 1, got {args.n}")
  if args.chunk < 1:
    raise InputError(f"--chunk: must be >= 1, got {args.chunk}")
  horizon = 12.0 if args.horizon is None else args.horizon
  if not 1.0 <= horizon <= 600.0:
    raise InputError(f"--horizon: must be in [1, 600] s, got {horizon}")
  out = os.path.abspath(args.out)
  _check_out(out, args.force)
  runtime.setup(x64=not args.float32)
  with runtime.quiet_stdout():
    import jax
    import jax.numpy as jnp

    from jaxtensegrity import model, protocols, scenarios
    from jaxtensegrity import stiffness_tests as st
    from learn import tensegrity as lt
    from scripts import cli, sweep_plots
    from tendonsim import __version__, pytree_io, sweep
  p, name = cli.load_params(args.params if args.params != "design" else "calibrated", "tensegrity")
  progress = cli._progress(args.no_progress)
  pose, comp, origin = tensegrity_estimators(args, p, progress)
  nets, pose_fn, comp_fn = lt.estimator_fns(pose, comp)
  m = model.put_model(p)
  t1 = protocols.t1(p, n_points=11)
  sm = st.stiffness_model(p, t1.stiffness, t1.tensions)
  sig = perturbation_sigmas()
  scen = scenarios.draw(jax.random.PRNGKey(args.seed), args.n, horizon, perturb_sigma=sig)
  mode = 1.0 if args.mode == 2 else 0.0
  fn = lambda s: scenarios.run(p, p, m, sm, s, nets, pose_fn, comp_fn, horizon, mode, perturb_names=PERTURBED)
  dtype = "float32" if args.float32 else "float64"
  config = {"mechanism": "tensegrity", "params": pytree_io.content_hash(p), "horizon_s": horizon, "seed": args.seed,
            "mode": args.mode, "dtype": dtype, "version": __version__, "estimators": origin,
            "weights": [float(jnp.sum(jnp.abs(x))) for x in jax.tree.leaves(nets)]}
  rows, info, wall = run_chunks(args, fn, scen, out, config, 0, "tensegrity sweep")
  params = {k: np.asarray(getattr(scen, k)) for k in ("amplitude", "frequency", "phase", "drift", "bump_time",
                                                       "bump_height", "bump_width", "probe_mass_scale")}
  tg = np.asarray(scen.targets)
  for j in range(tg.shape[1]):
    params[f"target_{j + 1}"] = tg[:, j]
  pert = np.asarray(scen.perturb)
  for j, n in enumerate(PERTURBED):
    params[f"{n}_factor"] = pert[:, j]
  rows = {k: (np.asarray(v).astype(bool) if k in ("diverged", "slack_or_collapse") else v) for k, v in rows.items()}
  table = {"scenario": np.arange(args.n), **params, **rows}
  sweep.write_table(os.path.join(out, "scenarios.csv"), table, overwrite=True)
  summ = sweep.summary(rows)
  steps = args.n * int(round(horizon / p.timestep))
  meta = {"mechanism": "tensegrity", "version": __version__, "git_commit": cli._git_commit(), "params": name,
          "params_hash": config["params"], "seed": args.seed, "n": args.n, "chunk": info["chunk"],
          "horizon_s": horizon, "feedback_mode": args.mode, "dtype": dtype, "estimators": origin,
          "perturbed": dict(zip(PERTURBED, sig)), "wall_time_s": wall, "loaded": info["loaded"],
          "computed": info["computed"], "first_chunk_s": info["first_chunk_s"],
          "steady_scenarios_per_s": info["steady_rows_per_s"],
          "world_steps_per_s_steady": (info["steady_rows_per_s"] or 0.0) * int(round(horizon / p.timestep)),
          "world_steps": steps, "devices": info["devices"], "device_kind": str(jax.devices()[0].device_kind),
          "jax": jax.__version__, "ranges": {k: list(map(float, v)) for k, v in scenarios.RANGES.items()}}
  ok = ~np.asarray(rows["diverged"], bool)
  rel = np.where(ok, np.asarray(rows["stiffness_rel_rmse"], float), np.nan)
  worst = int(np.nanargmax(rel)) if np.isfinite(rel).any() else None
  doc = {"meta": meta, "units": TENSEGRITY_UNITS, "summary": summ,
         "worst_case": None if worst is None else {k: np.asarray(v)[worst].item() for k, v in table.items()}}
  pytree_io.write_atomic(os.path.join(out, "summary.json"), pytree_io.dumps(doc), overwrite=True)
  sweep_plots.histograms(os.path.join(out, "histograms.png"), rows, TENSEGRITY_HISTOGRAMS, TENSEGRITY_UNITS,
                         f"tensegrity sweep: {args.n} scenarios, {horizon:g} s, mode {args.mode}; "
                         f"{summ['flags'].get('slack_or_collapse', 0)} slack/collapse, {summ['diverged']} diverged")
  sweep_plots.scatter_map(os.path.join(out, "map_rmse_amplitude_frequency.png"), {**rows, **params},
                          ("amplitude", 1e3, "disturbance amplitude (mm)"), ("frequency", 1.0, "frequency (Hz)"),
                          ("stiffness_rel_rmse", 1.0, "relative stiffness RMSE"),
                          "relative stiffness error over the disturbance (x: slack or collapse)",
                          mark="slack_or_collapse")
  if worst is not None:
    s = jax.tree_util.tree_map(lambda x: x[worst], scen)
    from jaxtensegrity import control
    q = scenarios.plant(p, s, PERTURBED)
    d0 = st.start_state(q, m)
    rec = jax.jit(lambda s: control.closed_loop(q, p, m, d0, sm, control.default_gains(), scenarios.disturbance(s),
                                                s.targets, horizon / s.targets.shape[0], int(round(horizon / 0.05)),
                                                s.noise_key, nets, pose_fn, comp_fn, mode)[1])(s)
    sweep_plots.tensegrity_trace(os.path.join(out, "worst_case.png"), jax.tree.map(np.asarray, rec),
                                 f"worst case: scenario {worst} (A = {1e3 * float(s.amplitude):.1f} mm, "
                                 f"f = {float(s.frequency):.2f} Hz)")
  rate = info["steady_rows_per_s"]
  print(f"wrote {out}/scenarios.csv, summary.json and plots: {args.n} scenarios in {wall:.1f} s"
        + (f", {rate:.1f} scenarios/s ({rate * horizon / p.timestep:.3g} world-steps/s) after compilation" if rate else "")
        + f"; {summ['flags'].get('slack_or_collapse', 0)} slack/collapse, {summ['diverged']} diverged", file=sys.stderr)
  return 0
