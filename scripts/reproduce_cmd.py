"""`tendonsim reproduce`: the documents' experiments in simulation, figures.json, report.md and the plots."""

import os
import shutil
import sys
import tempfile
import time

from tendonsim import cliargs
from tendonsim.scripts import frontend
from tendonsim.errors import InputError


def add_arguments(sub) -> None:
  r = sub.add_parser("reproduce", help="run the documents' protocols and write figures.json, report.md and plots",
                     description="Run the documents' experiments in simulation and compare with their figures.")
  r.add_argument("--mechanism", choices=frontend.MECHANISMS + ("all",), default="all",
                 help="which mechanism (default: all built)")
  r.add_argument("--params", default=frontend.DEFAULT_PARAMS, help=frontend.PARAMS_HELP)
  r.add_argument("--out", default="reproduce-out", help="output directory (default: reproduce-out)")
  r.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default: 0)")
  r.add_argument("--force", action="store_true", help="replace an existing output directory")
  r.add_argument("--no-progress", action="store_true", help="no progress bars")
  r.add_argument("--paper-size", action="store_true", help="T3-T5 with the paper's 10 x 100 networks (slower)")
  r.add_argument("--pose-inputs", choices=("imu", "imu+tension"), default="imu",
                 help="T3-T5 pose map: z = g(R) from the IMU alone (default: the paper's inputs, which hold under "
                      "load on the calibrated joint, as on the prototype) or g(R, F_t) from the IMU and the tension "
                      "readings, trained on the static loads as well (beyond the paper)")
  for action in r._actions:
    if action.dest in ("paper_size", "pose_inputs"):
      cliargs.only(action, "applies to the tensegrity's T3-T5 only", mechanism=("tensegrity", "all"))


def run(args) -> int:
  from tendonsim.scripts import runtime
  out = os.path.abspath(args.out)
  from tendonsim import outputs
  outputs.check_inputs({"--params": frontend.params_path(args.params)}, dirs=[args.out])
  outputs.check_dir(args.out, args.force, owned=("figures.json", "crossval.json", "report.md", "*.png",
                                                             "models"))
  mechanisms = frontend.MECHANISMS if args.mechanism == "all" else (args.mechanism,)
  if args.params not in ("design", "calibrated") and len(mechanisms) > 1:
    raise InputError("--params PATH holds one mechanism's parameters: pass --mechanism tensegrity or gripper with it")
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    import jax

    from tendonsim import mechanism, registry, report
    from tendonsim.sysid import crossval
    from tendonsim import __version__, pytree_io
  sets = {m: frontend.load_params(args.params, m) for m in mechanisms}  # validate every input before any work
  os.makedirs(os.path.dirname(out), exist_ok=True)
  work = tempfile.mkdtemp(dir=os.path.dirname(out), prefix=".tmp-reproduce-")
  try:
    progress = frontend.progress(args.no_progress)
    figures, sections, timings, param_meta = [], [], {}, {}
    options = mechanism.ReproduceOptions(paper_size=args.paper_size, pose_inputs=args.pose_inputs,
                                         models_dir=os.path.join(work, "models"))
    for mech in mechanisms:
      p, name = sets[mech]
      for part in registry.get(mech).reproduce(p, args.seed, options, progress):
        sections.append(registry.get(mech).report_part(work, part, name))
        figures += part.figures
        timings.update(part.timings)
      param_meta[mech] = {"name": name, "hash": pytree_io.content_hash(p)}
    meta = {"version": __version__, "git_commit": frontend.git_commit(),
            "params": dict(next(iter(param_meta.values())), by_mechanism=param_meta), "seed": args.seed,
            "mechanisms": list(mechanisms), "wall_time_s": timings, "jax": jax.__version__,
            "device": str(jax.devices()[0].device_kind), "x64": bool(jax.config.jax_enable_x64)}
    figures = [report.judged(f) for f in figures]  # each with its tolerance, verdict and basis
    undeclared = [f["id"] for f in figures if f["basis"] is None]
    if undeclared:
      raise RuntimeError(f"figures without a row in the criteria files (tendonsim/data): {', '.join(undeclared)}")
    meta.update(basis=report.basis_counts(figures), basis_line=report.basis_line(figures))
    cv = {}
    for m in mechanisms:
      t0 = time.perf_counter()
      cv[m] = crossval.run(m, frontend.load_params("calibrated", m)[0], progress,
                           registry.get(m).held_out(param_meta[m]["name"], figures, args.seed, options, progress))
      timings[f"crossval.{m}"] = time.perf_counter() - t0
    meta["calibration_lines"] = report.calibration_lines(cv)
    sections.append(report.crossval_section(cv))
    cv_meta = {k: meta[k] for k in ("version", "git_commit", "jax", "device", "x64")}
    cv_meta["wall_time_s"] = {k: v for k, v in timings.items() if k.startswith("crossval.")}
    cv_meta["note"] = ("in-sample errors at the shipped calibrated sets; figures.json's rows are at "
                       + ", ".join(f"{m} `{v['name']}`" for m, v in param_meta.items()))
    pytree_io.write_atomic(os.path.join(work, "crossval.json"), pytree_io.dumps({"meta": cv_meta, **cv}))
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
  print(f"wrote {out}/figures.json, crossval.json, report.md and plots", file=sys.stderr)
  return 0
