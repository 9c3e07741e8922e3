"""The `tendonsim` command line.

  tendonsim reproduce [--mechanism tensegrity] [--params design|calibrated|PATH] [--out DIR] [--seed S]
  tendonsim export-mjcf [--params ...] [--out FILE]

Bad input ends with a one-line `error: ...` and exit status 2.
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile

from tendonsim.errors import InputError

MECHANISMS = ("tensegrity", "gripper")


def _parser() -> argparse.ArgumentParser:
  ap = argparse.ArgumentParser(prog="tendonsim", description="Differentiable simulation of tendon-driven mechanisms.")
  sub = ap.add_subparsers(dest="command", required=True)

  r = sub.add_parser("reproduce", help="run the documents' protocols and write figures.json, report.md and plots",
                     description="Run the documents' experiments in simulation and compare with their figures.")
  r.add_argument("--mechanism", choices=MECHANISMS + ("all",), default="all", help="which mechanism (default: all built)")
  r.add_argument("--params", default="design", help="design | calibrated | PATH to a parameter file (default: design)")
  r.add_argument("--out", default="reproduce-out", help="output directory (default: reproduce-out)")
  r.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default: 0)")
  r.add_argument("--force", action="store_true", help="replace an existing output directory")
  r.add_argument("--no-progress", action="store_true", help="no progress bars")
  r.add_argument("--paper-size", action="store_true", help="T3-T5 with the paper's 10 x 100 networks (slower)")
  r.add_argument("--pose-inputs", choices=("imu", "imu+tension"), default="imu",
                 help="T3-T5 pose map: z = g(R) from the IMU (the paper's, default) or g(R, F_t) with the tension "
                      "readings too, trained on the static loads as well (beyond the paper; holds under load)")

  e = sub.add_parser("export-mjcf", help="write the generated MJCF (opens in `python -m mujoco.viewer`)",
                     description="Write the MJCF generated from a parameter set.")
  e.add_argument("--mechanism", choices=MECHANISMS, default="tensegrity")
  e.add_argument("--params", default="design", help="design | calibrated | PATH (default: design)")
  e.add_argument("--out", default=None, help="output file (default: MECHANISM.xml)")
  e.add_argument("--seed", type=int, default=0, help="unused; accepted for uniformity")
  e.add_argument("--force", action="store_true", help="overwrite an existing file")
  s = sub.add_parser("sysid", help="identify parameters from bench logs, or from the documents' figures",
                     description="Fit parameters by Levenberg-Marquardt on the JAX Jacobian, float64, CPU. "
                                 "Either LOG.csv files (each with its LOG.csv.json sidecar) or --target paper.")
  s.add_argument("logs", nargs="*", help="bench logs (CSV with a JSON sidecar)")
  s.add_argument("--target", choices=("paper",), default=None, help="paper: fit T1 (tensegrity) and G1, G3 (gripper)")
  s.add_argument("--mechanism", choices=MECHANISMS, default=None, help="mechanism of the logs")
  s.add_argument("--fit", default=None, help="comma-separated parameters to identify, e.g. spring_a,constant_loss[0:2]")
  s.add_argument("--init", default=None, help="starting parameter file (default: design); also resumes a fit")
  s.add_argument("--out", default="sysid-out", help="output directory (--target paper) or parameter file (logs)")
  s.add_argument("--seed", type=int, default=0, help="unused by --target paper (deterministic); accepted for uniformity")
  s.add_argument("--force", action="store_true", help="replace an existing output directory")
  s.add_argument("--no-progress", action="store_true")

  sm = sub.add_parser("simulate", help="run a protocol and write a bench log with the set's sensor noise",
                      description="Simulate a protocol and write LOG.csv with its JSON sidecar.")
  sm.add_argument("--mechanism", choices=MECHANISMS, required=True)
  sm.add_argument("--protocol", required=True, help="tensegrity: load_deflection; gripper: spring_force_deflection, "
                                                      "tension_route, torque_deflection")
  sm.add_argument("--params", default="design", help="design | calibrated | PATH (default: design)")
  sm.add_argument("--seed", type=int, default=0, help="noise seed (default: 0)")
  sm.add_argument("--out", required=True, help="LOG.csv to write (LOG.csv.json beside it)")
  sm.add_argument("--force", action="store_true", help="overwrite an existing log")

  pp = sub.add_parser("params", help="print or write a full parameter file",
                      description="Print or write a full parameter file (design defaults, optionally changed).")
  pp.add_argument("--mechanism", choices=MECHANISMS, required=True)
  pp.add_argument("--params", default="design", help="design | calibrated | PATH (default: design)")
  pp.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="change a parameter (JSON value)")
  pp.add_argument("--out", default=None, help="write here instead of printing")
  pp.add_argument("--seed", type=int, default=0, help="unused; accepted for uniformity")
  pp.add_argument("--force", action="store_true", help="overwrite an existing file")
  from scripts import sweep_cmd, train_cmd
  train_cmd.add_arguments(sub)
  sw = sub.add_parser("sweep", help="robustness sweep: thousands of closed-loop scenarios in one vmapped, sharded call",
                      description="Run a batch of random disturbance scenarios through the closed loop, chunked, "
                                  "sharded over every device and resumable; writes scenarios.csv, summary.json, plots.")
  sweep_cmd.add_arguments(sw)
  from scripts import tune_cmd
  tu = sub.add_parser("tune", help="tune controller gains by gradient through the closed loop, against random search",
                      description="Gradient tuning of the controller gains over training scenarios, a random-search "
                                  "baseline with the same number of closed-loop evaluations, held-out metrics of both.")
  tune_cmd.add_arguments(tu)
  return ap


def _params_module(mechanism: str):
  if mechanism == "tensegrity":
    from jaxtensegrity import params
  else:
    from jaxgripper import params
  return params


def load_params(spec: str, mechanism: str = "tensegrity"):
  """design | calibrated | a path: the mechanism's parameter set and its name."""
  params = _params_module(mechanism)
  if spec == "design":
    return params.design(), "design"
  if spec == "calibrated":
    path = os.path.join(os.path.dirname(params.__file__), "data", "calibrated.json")
    if not os.path.exists(path):
      raise InputError(f"parameter set 'calibrated' for the {mechanism} is not shipped yet: it comes from "
                       "`tendonsim sysid --target paper`; use --params design or a file")
    return params.load(path), "calibrated"
  return params.load(spec), os.path.abspath(spec)


def _git_commit() -> str:
  here = os.path.dirname(os.path.abspath(__file__))
  try:
    out = subprocess.run(["git", "-C", here, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5)
    return out.stdout.strip() or "unknown"
  except (OSError, subprocess.SubprocessError):
    return "unknown"


def _progress(disabled):
  from tqdm import tqdm
  return lambda **kw: tqdm(disable=disabled, file=sys.stderr, dynamic_ncols=True, **kw)


def cmd_reproduce(args) -> int:
  from scripts import runtime
  out = os.path.abspath(args.out)
  if os.path.exists(out) and not args.force:
    raise InputError(f"output directory '{args.out}' exists; pass --force to replace it")
  mechanisms = MECHANISMS if args.mechanism == "all" else (args.mechanism,)
  if args.params not in ("design", "calibrated") and len(mechanisms) > 1:
    raise InputError("--params PATH holds one mechanism's parameters: pass --mechanism tensegrity or gripper with it")
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    import jax
    from scripts import plots, report
    from tendonsim import __version__, pytree_io
  sets = {m: load_params(args.params, m) for m in mechanisms}  # validate every input before any work
  parent = os.path.dirname(out)
  os.makedirs(parent, exist_ok=True)
  work = tempfile.mkdtemp(dir=parent, prefix=".tmp-reproduce-")
  try:
    progress = _progress(args.no_progress)
    figures, sections, timings, param_meta = [], [], {}, {}
    if "tensegrity" in mechanisms:
      from scripts import tensegrity_figures as tf
      p, name = sets["tensegrity"]
      figs, raw, t = tf.run(p, args.seed, progress)
      raw["T1"]["set"] = name
      plots.t1_curves(os.path.join(work, "t1_force_deflection.png"), raw["T1"], tf.PAPER["T1"])
      plots.t2_bode(os.path.join(work, "t2_bode.png"), raw["T2"], tf.PAPER["T2"])
      sections.append(report.tensegrity_section(figs, raw, name))
      figures += figs
      timings.update(t)
      from learn import tensegrity as lt
      from scripts import control_figures as cf
      settings = lt.TrainSettings.paper() if args.paper_size else lt.TrainSettings()
      figs, raw, t = cf.run(p, args.seed, progress, os.path.join(work, "models"), settings, args.pose_inputs)
      plots.t3_control(os.path.join(work, "t3_stiffness_control.png"), raw["T3"])
      plots.t5_impulse(os.path.join(work, "t5_impulse.png"), raw["T5"])
      sections.append(report.control_section(figs, raw))
      figures += figs
      timings.update(t)
      param_meta["tensegrity"] = {"name": name, "hash": pytree_io.content_hash(p)}
    if "gripper" in mechanisms:
      from scripts import gripper_figures as gf
      p, name = sets["gripper"]
      figs, raw, t = gf.run(p, args.seed, progress)
      plots.cam(os.path.join(work, "cam_spring.png"), raw["cam"])
      plots.g1_family(os.path.join(work, "g1_torque_deflection.png"), raw["G1"])
      plots.g3_route(os.path.join(work, "g3_tension_route.png"), raw["G3"], gf.PAPER["G3"])
      plots.g4_traces(os.path.join(work, "g4_stiffening.png"), raw["G4"])
      plots.grasp(os.path.join(work, "g5_grasp.png"), raw["G5"]["outlines"], raw["G5"]["obj"], raw["G5"]["radius"],
                  "G5: pinch of the 400 g, 50 mm, 120 N/m cylinder before release")
      plots.g5_map(os.path.join(work, "g5_map.png"), raw["G5"])
      plots.g2_loops(os.path.join(work, "g2_hysteresis.png"), raw["G2"], gf.PAPER["G2.k2"], gf.PAPER["G2.k2_err"])
      sections.append(report.gripper_section(figs, raw, name))
      figures += figs
      timings.update(t)
      param_meta["gripper"] = {"name": name, "hash": pytree_io.content_hash(p)}
    first = next(iter(param_meta.values()))
    meta = {"version": __version__, "git_commit": _git_commit(),
            "params": dict(first, by_mechanism=param_meta), "seed": args.seed,
            "mechanisms": list(mechanisms), "wall_time_s": timings, "jax": jax.__version__,
            "device": str(jax.devices()[0].device_kind), "x64": bool(jax.config.jax_enable_x64)}
    pytree_io.write_atomic(os.path.join(work, "figures.json"), pytree_io.dumps({"meta": meta, "figures": figures}))
    pytree_io.write_atomic(os.path.join(work, "report.md"), report.report(meta, sections))
    if os.path.exists(out):
      old = out + ".old-" + str(os.getpid())
      os.rename(out, old)
      os.rename(work, out)
      shutil.rmtree(old, ignore_errors=True)
    else:
      os.rename(work, out)
  except BaseException:
    shutil.rmtree(work, ignore_errors=True)
    raise
  print(f"wrote {out}/figures.json, report.md and plots", file=sys.stderr)
  return 0


def cmd_export_mjcf(args) -> int:
  from scripts import runtime
  from tendonsim import pytree_io
  args.out = args.out or f"{args.mechanism}.xml"
  if os.path.exists(args.out) and not args.force:
    raise InputError(f"output '{args.out}' exists; pass --force to overwrite it")
  with runtime.quiet_stdout():
    if args.mechanism == "tensegrity":
      from jaxtensegrity import model
    else:
      from jaxgripper import model
  p, _ = load_params(args.params, args.mechanism)
  text = model.mjcf(p)
  model.mj_model(p)  # fails loudly here, not in the viewer, if the MJCF is bad
  pytree_io.write_atomic(args.out, text, overwrite=True)
  print(f"wrote {args.out}; view it with: python -m mujoco.viewer --mjcf={args.out}", file=sys.stderr)
  return 0


def cmd_simulate(args) -> int:
  from scripts import runtime
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    import jax
    from sysid import experiments, logs
  if args.protocol not in experiments.SIMULATED[args.mechanism]:
    raise InputError(f"--protocol: '{args.protocol}' is not simulated for the {args.mechanism} "
                     f"(choose from {', '.join(experiments.SIMULATED[args.mechanism])})")
  if os.path.exists(args.out) and not args.force:
    raise InputError(f"output '{args.out}' exists; pass --force to overwrite it")
  p, name = load_params(args.params, args.mechanism)
  cols, noise = experiments.simulate(p, args.mechanism, args.protocol, jax.random.PRNGKey(args.seed))
  logs.write(args.out, args.mechanism, args.protocol, cols, noise,
             {"simulated": True, "params": name, "seed": args.seed}, overwrite=True)
  print(f"wrote {args.out} and {args.out}.json", file=sys.stderr)
  return 0


def cmd_sysid_logs(args) -> int:
  from scripts import runtime
  if not args.mechanism or not args.fit:
    raise InputError("sysid with logs needs --mechanism and --fit NAME[,NAME...]")
  if os.path.exists(args.out) and not args.force and args.init != args.out:
    raise InputError(f"output '{args.out}' exists; pass --force to overwrite it (or --init it to resume)")
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    import jax
    import jax.numpy as jnp
    import numpy as np
    from sysid import experiments, fit, logs
    from tendonsim import pytree_io
  loaded = [logs.load(pth) for pth in args.logs]  # every log validated before any work
  for lg in loaded:
    if lg.mechanism != args.mechanism:
      raise InputError(f"log '{lg.path}': mechanism '{lg.mechanism}', expected '{args.mechanism}'")
    if lg.protocol not in experiments.SIMULATED[args.mechanism]:
      raise InputError(f"log '{lg.path}': protocol '{lg.protocol}' cannot be fitted yet")
  p, _ = load_params(args.init or "design", args.mechanism)
  mod = _params_module(args.mechanism)
  items = fit.parse(type(p), [n for n in args.fit.split(",") if n])
  theta0 = fit.start_inside(items, fit.values(p, items))
  res = experiments.log_residual(p, loaded, items, fit.apply)
  bar = _progress(args.no_progress)(total=60, desc="sysid", unit="step")
  np_tree = lambda q: jax.tree_util.tree_map(lambda x: np.asarray(x, dtype=np.float64), q)

  def checkpoint(k, z, cost):
    bar.set_postfix(cost=f"{cost:.5g}")
    bar.update(1)
    mod.save(np_tree(fit.apply(p, items, fit.decode(items, z))), args.out, overwrite=True)  # last good, atomically

  try:
    z, hist = fit.levenberg_marquardt(lambda z: res(fit.decode(items, z)), fit.encode(items, jnp.asarray(theta0)),
                                      iterations=60, callback=checkpoint)
  finally:
    bar.close()
  theta = fit.decode(items, z)
  mod.save(np_tree(fit.apply(p, items, theta)), args.out, overwrite=True)
  st = fit.statistics(res, theta)
  summary = {"fit": [it.name for it in items], "initial": fit.values(p, items).tolist(),
             "fitted": [float(v) for v in theta], "ci95": st["ci95"].tolist(), "corr": st["corr"].tolist(),
             "cost": hist, "logs": args.logs}
  pytree_io.write_atomic(args.out + ".fit.json", pytree_io.dumps(summary), overwrite=True)
  from sysid import plots as sysid_plots
  pngs = sysid_plots.residual_plots(args.out, loaded, np.asarray(st["r"]))  # the fit's residuals: nothing recompiled
  for n, v, c in zip(summary["fit"], summary["fitted"], summary["ci95"]):
    print(f"{n} = {v:.6g} +- {c:.3g} (95 %)", file=sys.stderr)
  print(f"wrote {args.out}, {args.out}.fit.json and {len(pngs)} residual plots ({args.out}.residuals-*.png)",
        file=sys.stderr)
  return 0


def cmd_sysid(args) -> int:
  from scripts import runtime
  if args.target is None:
    if not args.logs:
      raise InputError("sysid needs bench logs or --target paper")
    return cmd_sysid_logs(args)
  out = os.path.abspath(args.out)
  if os.path.exists(out) and not args.force:
    raise InputError(f"output directory '{args.out}' exists; pass --force to replace it")
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    from scripts import sysid_paper
    from tendonsim import pytree_io
  os.makedirs(out, exist_ok=True)
  results = sysid_paper.run(out, _progress(args.no_progress))
  pytree_io.write_atomic(os.path.join(out, "fit.json"), pytree_io.dumps(results), overwrite=True)
  pytree_io.write_atomic(os.path.join(out, "report.md"), sysid_paper.report(results), overwrite=True)
  print(f"wrote {out}/tensegrity.json, gripper.json, fit.json, report.md", file=sys.stderr)
  return 0


def cmd_params(args) -> int:
  import json

  from scripts import runtime
  from tendonsim import pytree_io
  with runtime.quiet_stdout():
    p, _ = load_params(args.params, args.mechanism)
  mod = _params_module(args.mechanism)
  data = pytree_io.to_dict(p)
  for item in args.set:
    name, sep, value = item.partition("=")
    if not sep or name not in data:
      raise InputError(f"--set: expected NAME=VALUE with a known parameter name, got '{item}'")
    try:
      data[name] = json.loads(value)
    except json.JSONDecodeError:
      raise InputError(f"--set {name}: value '{value}' is not a number or JSON list") from None
  q = mod.validate(pytree_io.from_dict(type(p), data, "--set"))
  text = mod.to_json(q)
  if args.out:
    pytree_io.write_atomic(args.out, text, overwrite=args.force)
    print(f"wrote {args.out}", file=sys.stderr)
  else:
    sys.stdout.write(text)
  return 0


def cmd_sweep(args) -> int:
  from scripts import sweep_cmd
  return sweep_cmd.run_tensegrity(args) if args.mechanism == "tensegrity" else sweep_cmd.run_gripper(args)


def cmd_tune(args) -> int:
  if args.mechanism == "tensegrity":
    from scripts import tune_tensegrity
    return tune_tensegrity.run(args)
  from scripts import tune_cmd
  return tune_cmd.run_gripper(args)


def cmd_train(args) -> int:
  from scripts import train_cmd
  return train_cmd.cmd_train(args, load_params, _progress(args.no_progress))


def main(argv=None) -> int:
  args = _parser().parse_args(argv)
  handlers = {"reproduce": cmd_reproduce, "export-mjcf": cmd_export_mjcf, "sysid": cmd_sysid, "params": cmd_params,
              "simulate": cmd_simulate, "train": cmd_train,
              "sweep": cmd_sweep, "tune": cmd_tune}
  try:
    return handlers[args.command](args)
  except InputError as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  except KeyboardInterrupt:
    print("interrupted: finished outputs are complete; a fit keeps its last good parameter file (resume with --init)", file=sys.stderr)
    return 130


if __name__ == "__main__":
  sys.exit(main())
