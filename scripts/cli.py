"""The `tendonsim` command line: each command's options and work live in its own module (scripts/*_cmd.py).

  tendonsim reproduce [--mechanism tensegrity] [--params design|calibrated|PATH] [--out DIR] [--seed S]
  tendonsim export-mjcf [--params ...] [--out FILE]
  tendonsim replay [--mechanism tensegrity|gripper] [--seconds S] [--out FILE.gif] [--viewer]
  tendonsim sysid | simulate | params | train | sweep | tune | evaluate | design | bench ...   (tendonsim COMMAND --help)

Bad input ends with a one-line `error: ...` and exit status 2.
"""

import argparse
import sys
import warnings

from tendonsim.scripts import bench_cmd, design_cmd, evaluate_cmd, frontend, params_cmd, replay_cmd, reproduce_cmd, sweep_cmd, sysid_cmd, train_cmd, tune_cmd
from tendonsim import cliargs
from tendonsim.errors import InputError, OutputExists

HANDLERS = {"reproduce": reproduce_cmd.run, "export-mjcf": params_cmd.run_export_mjcf, "sysid": sysid_cmd.run,
            "params": params_cmd.run_params, "simulate": params_cmd.run_simulate, "train": train_cmd.run,
            "sweep": sweep_cmd.run, "tune": tune_cmd.run,
            "replay": lambda args: replay_cmd.run(args, frontend.load_params),
            "design": lambda args: design_cmd.run(args, frontend.load_params), "bench": bench_cmd.run,
            "evaluate": evaluate_cmd.run}


def _parser() -> argparse.ArgumentParser:
  ap = argparse.ArgumentParser(prog="tendonsim", description="Differentiable simulation of tendon-driven mechanisms.")
  sub = ap.add_subparsers(dest="command", required=True)
  reproduce_cmd.add_arguments(sub)
  params_cmd.add_arguments(sub)
  sysid_cmd.add_arguments(sub)
  train_cmd.add_arguments(sub)
  sw = sub.add_parser("sweep", help="robustness sweep: thousands of closed-loop scenarios in one vmapped, sharded call",
                      description="Run a batch of random disturbance scenarios through the closed loop, chunked, "
                                  "sharded over every device and resumable; writes scenarios.csv, summary.json, plots.")
  sweep_cmd.add_arguments(sw)
  tu = sub.add_parser("tune", help="tune controller gains by gradient through the closed loop, against random search",
                      description="Gradient tuning of the controller gains over training scenarios, a random-search "
                                  "baseline with the same number of closed-loop evaluations, held-out metrics of both.")
  tune_cmd.add_arguments(tu)
  replay_cmd.add_arguments(sub, frontend.MECHANISMS)
  de = sub.add_parser("design", help="optimise a mechanism's design (springs, cam, radii; joint geometry) by gradient",
                      description="SLSQP on JAX gradients of the design targets through the statics and the cam ODE.")
  design_cmd.add_arguments(de)
  bench_cmd.add_arguments(sub)
  evaluate_cmd.add_arguments(sub)
  return cliargs.harden(ap)  # finite floats, bounded seeds, positive counts; one-line argparse errors


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
  print(f"warning: {message}", file=sys.stderr if file is None else file)


def main(argv=None) -> int:
  args = _parser().parse_args(argv)
  warnings.showwarning = _one_line_warning  # a library warning is one line for a user, without a source path
  try:
    cliargs.refuse_inapplicable(args)  # an option given where it does not apply (`cliargs.only`)
    return HANDLERS[args.command](args)
  except OutputExists as e:
    print(f"error: {e}; pass --force to {e.action}", file=sys.stderr)
    return 2
  except InputError as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  except KeyboardInterrupt:
    print("interrupted: finished outputs are complete; a fit keeps its last good parameter file (resume with --init)",
          file=sys.stderr)
    return 130


if __name__ == "__main__":
  sys.exit(main())
