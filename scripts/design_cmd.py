"""`tendonsim design`: optimise a mechanism's design by gradient (SLSQP on JAX gradients).

  tendonsim design --mechanism gripper|tensegrity [--target thesis|paper|FILE] [--budget 200] [--robust N]
                   [--starts N] [--params design|calibrated|PATH] [--out DIR] [--seed S] [--force]

Gripper: spring law a, b, c, cam k, x0, F_p, R and pulley radii r_a, r1, r2
(jaxgripper/design_problem.py documents the targets, the constraints and the target
JSON schema). Tensegrity: see jaxtensegrity/design_problem.py. DIR gets params.json
(the optimised parameter file), design.json (variables, metrics before and
after, constraints, active set with multipliers, stationarity, evaluations,
and `starts`: each start's outcome), report.md,
design.png, and for the gripper cam_contour.csv (x, y in mm, for CAD) and cam.json.
"""

import json
import os
import shutil
import time

import numpy as np

from tendonsim import registry
from tendonsim.errors import InputError


def add_arguments(parser) -> None:
  parser.add_argument("--mechanism", choices=registry.names(), required=True)
  parser.add_argument("--target", default=None,
                      help="thesis (gripper) | paper, wide (tensegrity: T1's 0.287-0.355 N/mm, or 0.2-0.5 N/mm) | FILE, "
                           "a JSON target (default: the document's)")
  parser.add_argument("--budget", type=int, default=200,
                      help="most model evaluations of the optimiser per start, at least 2 (default: 200)")
  parser.add_argument("--starts", type=int, default=0,
                      help="perturbed starts besides the default one, each variable moved uniformly by up to 10 %% of its "
                           "range (seeded by --seed); the best result is written (default: 0)")
  parser.add_argument("--robust", type=int, default=0,
                      help="average the objective over N draws from the sysid 95 %% intervals (default: 0, nominal)")
  parser.add_argument("--params", default="design", help="design | calibrated | PATH: the starting set (default: design)")
  parser.add_argument("--out", default="design-out", help="output directory (default: design-out)")
  parser.add_argument("--seed", type=int, default=0, help="seed of the robust draws and the perturbed starts (default: 0)")
  parser.add_argument("--force", action="store_true", help="replace an existing output directory")


def run(args, load_params) -> int:
  from tendonsim.scripts import design_report, runtime
  runtime.setup(x64=True)
  if args.budget < 2:
    raise InputError(f"option '--budget': {args.budget} must be at least 2")
  if args.robust < 0:
    raise InputError(f"option '--robust': {args.robust} must be >= 0")
  if args.starts < 0:
    raise InputError(f"option '--starts': {args.starts} must be >= 0")
  out = os.path.abspath(args.out)
  if os.path.exists(out) and not args.force:
    raise InputError(f"option '--out': {out} exists (use --force to replace it)")
  from tendonsim import mechanism, registry
  mech = registry.get(args.mechanism)
  base, name = load_params(args.params, args.mechanism)
  t0 = time.perf_counter()
  options = mechanism.DesignOptions(args.target, args.budget, args.robust, args.starts, args.seed)
  target, res = mech.design(base, options)
  seconds = time.perf_counter() - t0
  if os.path.exists(out):
    shutil.rmtree(out)
  os.makedirs(out)
  mech.params.save(res["params"], os.path.join(out, "params.json"))
  summary = design_report.summary(args, name, target, res, seconds)
  if "cams" in res:
    after = res["cams"]["after"]
    np.savetxt(os.path.join(out, "cam_contour.csv"), np.stack([after["x_mm"], after["y_mm"]], axis=1), delimiter=",",
               header="x_mm,y_mm", comments="", fmt="%.6f")
    with open(os.path.join(out, "cam.json"), "w") as fh:
      json.dump({"linear_spring": after["cam"], "law": after["law"], "units": {"k": "N/m", "x0": "m", "F_p": "N", "R": "m",
                 "a": "N/m^2", "b": "N/m", "c": "N"}, "spring_3": "same contour with linear springs of 2k and preload 2 F_p",
                 "round_trip_max_rel_err": after["round_trip_max_rel_err"]}, fh, indent=1)
  with open(os.path.join(out, "design.json"), "w") as fh:
    json.dump(summary, fh, indent=1, allow_nan=False)  # a NaN is a bug in the problem, never written
  design_report.plot(os.path.join(out, "design.png"), args.mechanism, target, res)
  with open(os.path.join(out, "report.md"), "w") as fh:
    fh.write(design_report.markdown(summary))
  print(f"design: {'target reached' if res['reached'] else 'target NOT reached'} after {res['run'].evaluations} "
        f"evaluations ({seconds:.1f} s); wrote {out}")
  return 0 if res["reached"] else 1
