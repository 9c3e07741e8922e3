"""`tendonsim sysid`: parameters from bench logs (`sysid.experiments.fit_logs`) or from the documents' figures
(`sysid.paper.fit_documents`), with the last good parameters kept on disk after every step."""

import os
import sys

from tendonsim import cliargs
from tendonsim.scripts import frontend
from tendonsim.errors import InputError

PAPER = "does not apply with --target paper (it fits both mechanisms to the documents' figures)"


def add_arguments(sub) -> None:
  s = sub.add_parser("sysid", help="identify parameters from bench logs, or from the documents' figures",
                     description="Fit parameters by Levenberg-Marquardt on the JAX Jacobian, float64, CPU. "
                                 "Either LOG.csv files (each with its LOG.csv.json sidecar) or --target paper.")
  cliargs.only(s.add_argument("logs", nargs="*", help="bench logs (CSV with a JSON sidecar)"), PAPER, target=(None,))
  s.add_argument("--target", choices=("paper",), default=None, help="paper: fit T1 (tensegrity) and G1, G3 (gripper)")
  s.add_argument("--mechanism", choices=frontend.MECHANISMS, default=None, help="mechanism of the logs")
  s.add_argument("--fit", default=None, help="comma-separated parameters to identify, e.g. spring_a,constant_loss[0:2]")
  s.add_argument("--init", default=None, help="starting parameter file (default: design); also resumes a fit")
  s.add_argument("--out", default="sysid-out", help="output directory (--target paper) or parameter file (logs)")
  s.add_argument("--seed", type=int, default=0, help="unused by --target paper (deterministic); accepted for uniformity")
  s.add_argument("--force", action="store_true", help="replace an existing output directory")
  s.add_argument("--no-progress", action="store_true")
  for action in s._actions:
    if action.dest in ("mechanism", "fit", "init"):
      cliargs.only(action, PAPER, target=(None,))


def _np_params(q):
  """A parameter set with NumPy float64 leaves (as saved and validated)."""
  import jax
  import numpy as np
  return jax.tree_util.tree_map(lambda x: np.asarray(x, dtype=np.float64), q)


def run_logs(args) -> int:
  from tendonsim.scripts import runtime
  if not args.mechanism or not args.fit:
    raise InputError("sysid with logs needs --mechanism and --fit NAME[,NAME...]")
  from tendonsim.sysid import plots as sysid_plots
  from tendonsim import outputs
  owned = [args.out, args.out + ".fit.json"] + sysid_plots.residual_paths(args.out, args.logs)
  resume = args.init == args.out
  outputs.check_inputs({"log": args.logs, "sidecar": [lg + ".json" for lg in args.logs],
                        "--init": None if resume else args.init}, owned)
  outputs.check_files(owned, args.force, replaceable=owned if resume else (), marker=owned[1])  # .fit.json: last
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    import numpy as np

    from tendonsim.sysid import experiments, fit, logs
    from tendonsim import pytree_io
  loaded = [logs.load(pth) for pth in args.logs]  # every log validated before any work
  logs.check_distinct(loaded)
  for note in filter(None, (lg.masked_note() for lg in loaded)):
    print(note, file=sys.stderr)
  for lg in loaded:
    if lg.mechanism != args.mechanism:
      raise InputError(f"log '{lg.path}': mechanism '{lg.mechanism}', expected '{args.mechanism}'")
    if lg.protocol not in experiments.SIMULATED[args.mechanism]:
      raise InputError(f"log '{lg.path}': protocol '{lg.protocol}' cannot be fitted yet")
  p, _ = frontend.load_params(args.init or "design", args.mechanism)
  names = [n for n in args.fit.split(",") if n]
  try:
    fit.parse(type(p), names)
    experiments.check_dof(p, loaded, names)
  except InputError as e:
    raise InputError(f"--{e}") from None
  mod = frontend.params_module(args.mechanism)
  bar = frontend.progress(args.no_progress)(total=60, desc="sysid", unit="step")

  def keep(k, q, cost):  # the last good parameters, atomically
    bar.set_postfix(cost=f"{cost:.5g}")
    bar.update(1)
    mod.save(_np_params(q), args.out, overwrite=True)

  existed = os.path.exists(args.out)
  try:
    fitted, summary, st = experiments.fit_logs(p, loaded, names, on_step=keep)
    fit.check_intervals(summary["fit"], np.asarray(summary["fitted"]), st)
  except InputError:
    if not existed and os.path.exists(args.out):
      os.unlink(args.out)  # the parameters kept during a fit that is refused: nothing written
    raise
  finally:
    bar.close()
  mod.save(_np_params(fitted), args.out, overwrite=True)
  summary["logs"] = args.logs
  pngs = sysid_plots.residual_plots(args.out, loaded, np.asarray(st["r"]))  # the fit's residuals: nothing recompiled
  pytree_io.write_atomic(args.out + ".fit.json", pytree_io.dumps(summary), overwrite=True)  # last: the set is whole
  for line in fit.interval_lines(summary["fit"], np.asarray(summary["fitted"]), st):
    print(line, file=sys.stderr)
  test = summary["test"]
  print(f"chi^2/dof {test['reduced_chi2']:.3g} on {test['dof']} dof, p = {test['p_value']:.3g}", file=sys.stderr)
  for line in test["warnings"]:
    print(f"warning: {line}", file=sys.stderr)
  print(f"wrote {args.out}, {args.out}.fit.json and {len(pngs)} residual plots ({args.out}.residuals-*.png)",
        file=sys.stderr)
  return 0


def run(args) -> int:
  from tendonsim.scripts import runtime
  if args.target is None:
    if not args.logs:
      raise InputError("sysid needs bench logs or --target paper")
    return run_logs(args)
  out = os.path.abspath(args.out)
  from tendonsim import outputs
  outputs.check_dir(args.out, args.force, owned=("*.json", "report.md", "*.png"), marker="report.md")
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    from tendonsim.scripts import sysid_report
    from tendonsim.sysid import paper
    from tendonsim import pytree_io
  os.makedirs(out, exist_ok=True)
  bars = {}

  def keep(mech, k, q, cost):  # the last good parameters, atomically
    if mech not in bars:
      bars[mech] = frontend.progress(args.no_progress)(total=40, desc=f"sysid {mech}", unit="step")
    bars[mech].set_postfix(cost=f"{cost:.4g}")
    bars[mech].update(1)
    frontend.params_module(mech).save(_np_params(q), os.path.join(out, f"{mech}.json"), overwrite=True)

  try:
    fits = paper.fit_documents(on_step=keep)
  finally:
    for b in bars.values():
      b.close()
  for mech, (_, fitted) in fits.items():
    frontend.params_module(mech).save(_np_params(fitted), os.path.join(out, f"{mech}.json"), overwrite=True)
  results = {mech: summary for mech, (summary, _) in fits.items()}
  pytree_io.write_atomic(os.path.join(out, "fit.json"), pytree_io.dumps(results), overwrite=True)
  pytree_io.write_atomic(os.path.join(out, "report.md"), sysid_report.report(results), overwrite=True)
  print(f"wrote {out}/tensegrity.json, gripper.json, fit.json, report.md", file=sys.stderr)
  return 0
