"""`tendonsim evaluate`: every controller on the same held-out scenarios of the uncertain plant, paired.

  tendonsim evaluate --mechanism tensegrity|gripper [--plant uncertain|nominal] [--n 256] [--seed 1]
                     [--controller NAME=PATH ...] [--models DIR] [--out DIR] [--force]

DIR gets evaluation.json (per controller the mean and s.e. of each metric, flag counts; paired differences
A_vs_B with mean, s.e. and n), evaluation.md, paired.png and scenarios.csv (one row per scenario).
"""

import dataclasses
import os
import sys

from tendonsim import cliargs, evaluation, outputs, provenance, pytree_io, registry
from tendonsim.scripts import frontend


def add_arguments(sub) -> None:
  e = sub.add_parser("evaluate", help="compare controllers on the same held-out scenarios of the uncertain plant",
                     description="Run the feed-forward, the documents' feedback loops and any tuned gain set on the "
                                 "same N held-out scenarios, each on its own drawn plant, while every controller keeps "
                                 "the nominal model; paired differences with standard errors.")
  e.add_argument("--mechanism", choices=registry.names(), required=True)
  e.add_argument("--plant", choices=("uncertain", "nominal"), default="uncertain",
                 help="uncertain: each scenario on a plant drawn around the parameter set (docs/uncertainty.md); "
                      "nominal: the parameter set itself (default: uncertain)")
  e.add_argument("--n", type=int, default=256, help="held-out scenarios (default: 256)")
  e.add_argument("--seed", type=int, default=1, help="seed of the scenarios and plants (default: 1)")
  e.add_argument("--controller", action="append", default=[], metavar="NAME=PATH",
                 help="a further controller: a `tendonsim tune` result (tune.json, or tune.json#SET); repeatable")
  e.add_argument("--horizon", type=float, default=None, help="s per scenario (default: the mechanism's)")
  e.add_argument("--params", default=frontend.DEFAULT_PARAMS, help=frontend.PARAMS_HELP)
  cliargs.only(e.add_argument("--models", default=None,
                              help="tensegrity: trained networks (pose_map/ and compensator/, or an .npz); default: "
                                   "train them here, the compensator on drawn plants"),
               mechanism=registry.reading("evaluate", "models"))
  cliargs.only(e.add_argument("--plants", type=int, default=None,
                              help="tensegrity: group the N scenarios on this many drawn plants, scenario i on plant "
                                   "i %% PLANTS (default: one plant per scenario)"),
               mechanism=registry.reading("evaluate", "plants"))
  cliargs.only(e.add_argument("--calibration", choices=("nominal", "per-plant"), default="nominal",
                              help="tensegrity: nominal: one pose map (nominal joint) and compensator for every "
                                   "plant; per-plant: each drawn plant's own, trained on its own locked-spring poses "
                                   "and static loads, as a user calibrates their joint (default: nominal)"),
               mechanism=registry.reading("evaluate", "calibration"))
  e.add_argument("--out", default="evaluate-out", help="output directory (default: evaluate-out)")
  e.add_argument("--force", action="store_true", help="replace an evaluation already in --out")
  e.add_argument("--no-progress", action="store_true", help="no progress lines")


def run(args) -> int:
  from tendonsim.scripts import runtime
  opts = evaluation.Options(plant=args.plant, n=args.n, seed=args.seed, controllers=tuple(args.controller),
                            horizon=args.horizon, models=args.models, plants=args.plants,
                            calibration=args.calibration)
  evaluation.check_n(opts.n)
  outputs.check_inputs({"--params": frontend.params_path(args.params), "--models": args.models,
                        **{f"--controller {c}": c.partition("=")[2].partition("#")[0] for c in args.controller}},
                       dirs=[args.out])
  outputs.check_files([os.path.join(args.out, f) for f in evaluation.FILES], args.force,
                      marker=os.path.join(args.out, "evaluation.json"))
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    evaluation.parse_controllers(opts.controllers, registry.get(args.mechanism).CONTROLLERS)
  p, name = frontend.load_params(args.params, args.mechanism)
  out = evaluation.run(args.mechanism, p, opts, frontend.progress(args.no_progress))
  record = provenance.produced_by(
      "tendonsim evaluate " + " ".join(sys.argv[2:] if len(sys.argv) > 2 else [f"--mechanism {args.mechanism}"]),
      ["scripts/evaluate_cmd.py", "tendonsim/evaluation.py", *registry.get(args.mechanism).EVALUATION_SOURCES],
      {"params": name, "params_hash": pytree_io.content_hash(p), **dataclasses.asdict(opts)})
  out = dataclasses.replace(out, config={**out.config, "params": name, "produced_by": record})
  s = evaluation.write(args.out, out)
  print(f"wrote {args.out}/evaluation.json: " + "; ".join(
      f"{k} {m}: {v[m]['mean']:+.4g} ± {v[m]['se'] or float('nan'):.2g}" for k, v in s["paired"].items()
      for m in [s["metrics"][0]["name"]] if v[m]["mean"] is not None), file=sys.stderr)
  return 0
