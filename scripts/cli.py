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
import time

from tendonsim.errors import InputError

MECHANISMS = ("tensegrity",)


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

  e = sub.add_parser("export-mjcf", help="write the generated MJCF (opens in `python -m mujoco.viewer`)",
                     description="Write the MJCF generated from a parameter set.")
  e.add_argument("--mechanism", choices=MECHANISMS, default="tensegrity")
  e.add_argument("--params", default="design", help="design | calibrated | PATH (default: design)")
  e.add_argument("--out", default="tensegrity.xml", help="output file (default: tensegrity.xml)")
  e.add_argument("--seed", type=int, default=0, help="unused; accepted for uniformity")
  e.add_argument("--force", action="store_true", help="overwrite an existing file")
  return ap


def load_params(spec: str):
  """design | calibrated | a path: the tensegrity parameter set and its name."""
  from jaxtensegrity import params
  if spec == "design":
    return params.design(), "design"
  if spec == "calibrated":
    path = os.path.join(os.path.dirname(params.__file__), "data", "calibrated.json")
    if not os.path.exists(path):
      raise InputError("parameter set 'calibrated' is not shipped yet: it comes from `tendonsim sysid --target paper`; "
                       "use --params design or a file")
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
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    import jax
    from scripts import plots, report, tensegrity_figures
    from tendonsim import __version__, pytree_io
  p, name = load_params(args.params)
  parent = os.path.dirname(out)
  os.makedirs(parent, exist_ok=True)
  work = tempfile.mkdtemp(dir=parent, prefix=".tmp-reproduce-")
  try:
    progress = _progress(args.no_progress)
    figures, raw, timings = tensegrity_figures.run(p, args.seed, progress)
    meta = {"version": __version__, "git_commit": _git_commit(),
            "params": {"name": name, "hash": pytree_io.content_hash(p)}, "seed": args.seed,
            "mechanisms": ["tensegrity"], "wall_time_s": timings, "jax": jax.__version__,
            "device": str(jax.devices()[0].device_kind), "x64": bool(jax.config.jax_enable_x64)}
    pytree_io.write_atomic(os.path.join(work, "figures.json"), pytree_io.dumps({"meta": meta, "figures": figures}))
    raw["T1"]["set"] = name
    plots.t1_curves(os.path.join(work, "t1_force_deflection.png"), raw["T1"], tensegrity_figures.PAPER["T1"])
    plots.t2_bode(os.path.join(work, "t2_bode.png"), raw["T2"], tensegrity_figures.PAPER["T2"])
    section = report.tensegrity_section(figures, raw, name)
    pytree_io.write_atomic(os.path.join(work, "report.md"), report.report(meta, [section]))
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
  if os.path.exists(args.out) and not args.force:
    raise InputError(f"output '{args.out}' exists; pass --force to overwrite it")
  with runtime.quiet_stdout():
    from jaxtensegrity import model
  p, _ = load_params(args.params)
  text = model.mjcf(p)
  model.mj_model(p)  # fails loudly here, not in the viewer, if the MJCF is bad
  pytree_io.write_atomic(args.out, text, overwrite=True)
  print(f"wrote {args.out}; view it with: python -m mujoco.viewer --mjcf={args.out}", file=sys.stderr)
  return 0


def main(argv=None) -> int:
  args = _parser().parse_args(argv)
  handlers = {"reproduce": cmd_reproduce, "export-mjcf": cmd_export_mjcf}
  try:
    return handlers[args.command](args)
  except InputError as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  except KeyboardInterrupt:
    print("interrupted; nothing was written", file=sys.stderr)
    return 130


if __name__ == "__main__":
  sys.exit(main())
