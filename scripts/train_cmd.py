"""`tendonsim train pose-map|compensator`: the joint's two networks, with resumable checkpoints.

  tendonsim train pose-map --out runs/pose [--params calibrated] [--paper-size] [--resume]
  tendonsim train compensator --pose-map runs/pose --out runs/comp [--end-to-end] [--resume]

Checkpoints (orbax) land in OUT/step_NNNNNNNN after every --save-every epochs
(or end-to-end steps), atomically; --resume continues from the newest complete
one with its optimiser state. OUT/report.json holds the metrics.
"""

import dataclasses
import os
import sys

from tendonsim import cliargs
from tendonsim.scripts import frontend
from tendonsim.errors import InputError

E2E = "applies with --end-to-end only"
SUPERVISED = "applies to supervised training; --end-to-end fine-tunes the checkpoint's own network"
ONLY = {  # option -> (`cliargs.only` condition, why)
    "--pose-map": ({"network": ("compensator",)}, "applies to the compensator only (its inputs come from it)"),
    "--inputs": ({"network": ("pose-map",)}, "applies to the pose map only (the compensator's inputs are fixed)"),
    "--end-to-end": ({"network": ("compensator",)}, "applies to the compensator only"),
    "--force": ({"resume": (False,)}, "contradicts --resume: --force starts over, --resume continues"),
    "--resume": ({"end_to_end": (False,)}, "--end-to-end always starts from the supervised checkpoint in --out"),
    **{k: ({"end_to_end": (False,)}, SUPERVISED) for k in ("--paper-size", "--epochs", "--save-every")},
    **{k: ({"end_to_end": (True,)}, E2E) for k in ("--steps", "--batch", "--horizon", "--held-out", "--validation",
                                                     "--eval-every", "--layers", "--networks", "--estimate-weight")}}


def add_arguments(sub) -> None:
  t = sub.add_parser("train", help="train the pose map or the compensator of the tensegrity joint",
                     description="Train the joint paper's networks on simulator data (and end to end through the "
                                 "closed loop), with atomic, resumable orbax checkpoints.")
  t.add_argument("network", choices=("pose-map", "compensator"))
  t.add_argument("--out", required=True, help="checkpoint directory")
  t.add_argument("--params", default=frontend.DEFAULT_PARAMS, help=frontend.PARAMS_HELP)
  t.add_argument("--pose-map", default=None, help="compensator: directory of the trained pose map")
  t.add_argument("--inputs", choices=("imu", "imu+tension"), default=None,
                 help="pose map: z = g(R) from the IMU alone (default: the paper's inputs, as reproduce's) or "
                      "g(R, F_t) from the IMU and the tension readings, trained on the static-load equilibria as "
                      "well (beyond the paper)")
  t.add_argument("--paper-size", action="store_true", help="10 hidden layers of 100 (default 4 x 64)")
  t.add_argument("--epochs", type=int, default=None, help="epochs (default 300; 400 with --paper-size)")
  t.add_argument("--save-every", type=int, default=50, help="epochs between checkpoints (default 50)")
  t.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
  t.add_argument("--end-to-end", action="store_true",
                 help="compensator: fine-tune through the closed loop from the supervised checkpoint in --out")
  t.add_argument("--steps", type=int, default=24, help="end-to-end optimiser steps (default 24)")
  t.add_argument("--batch", type=int, default=8, help="end-to-end scenarios per step (default 8)")
  t.add_argument("--horizon", type=float, default=8.0, help="end-to-end scenario length, s (default 8)")
  t.add_argument("--lr", type=float, default=None, help="learning rate (default 3e-3, also end to end)")
  t.add_argument("--held-out", type=int, default=320,
                 help="end-to-end: held-out scenarios (default 320; ~85 %% have a measurable cycle)")
  t.add_argument("--validation", type=int, default=64,
                 help="end-to-end: validation scenarios for early stopping (default 64; 0: keep the last step)")
  t.add_argument("--eval-every", type=int, default=4, help="end-to-end: steps between validations (default 4)")
  t.add_argument("--layers", choices=("last", "all"), default="last",
                 help="end-to-end: fine-tune the output layers only (default) or every weight")
  t.add_argument("--networks", choices=("both", "compensator"), default="both",
                 help="end-to-end: train the pose map and the compensator jointly (default; the tuned pose map goes "
                      "to OUT/end_to_end_pose_map) or the compensator alone")
  t.add_argument("--estimate-weight", type=float, default=1.0,
                 help="end-to-end: weight of the stiffness-estimate error in the loss (default 1)")
  t.add_argument("--seed", type=int, default=0)
  t.add_argument("--force", action="store_true", help="replace an existing --out")
  t.add_argument("--no-progress", action="store_true")
  for action in t._actions:
    if action.option_strings and action.option_strings[0] in ONLY:
      cliargs.only(action, ONLY[action.option_strings[0]][1], **ONLY[action.option_strings[0]][0])


def _settings(args, lt):
  s = lt.TrainSettings.paper() if args.paper_size else lt.TrainSettings()
  if args.epochs is not None:
    if args.epochs < 1:
      raise InputError(f"--epochs: must be >= 1, got {args.epochs}")
    s = dataclasses.replace(s, epochs=args.epochs)
  if args.lr is not None and not args.end_to_end:
    if not args.lr > 0:
      raise InputError(f"--lr: must be > 0, got {args.lr}")
    s = dataclasses.replace(s, lr=args.lr)
  return s


def _prepare_out(args):
  from tendonsim import outputs
  from tendonsim.learn import supervised
  outputs.check_inputs({"--pose-map": args.pose_map, "--params": frontend.params_path(args.params)}, dirs=[args.out])
  outputs.check_dir(args.out, args.force, resume=args.resume or args.end_to_end)
  if args.force and not args.end_to_end:
    outputs.clear_owned(args.out, supervised.OWNED)  # only what train wrote: other files in --out stay
  os.makedirs(args.out, exist_ok=True)


def run(args) -> int:
  from tendonsim.scripts import frontend
  return cmd_train(args, frontend.load_params, frontend.progress(args.no_progress))


def cmd_train(args, load_params, progress) -> int:
  from tendonsim.scripts import runtime
  if args.network == "compensator" and not args.pose_map:
    raise InputError("train compensator needs --pose-map DIR (a trained pose map)")
  cliargs.refuse_inapplicable(args)
  args.inputs = args.inputs or "imu"
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    from tendonsim.learn import supervised
    from tendonsim.learn import tensegrity as lt
    from tendonsim import pytree_io
  p, name = load_params(args.params, "tensegrity")
  settings = _settings(args, lt)
  _prepare_out(args)
  if args.end_to_end:
    return _end_to_end(args, p, progress)
  job = supervised.Job(network=args.network, out=args.out, seed=args.seed, settings=settings, inputs=args.inputs,
                       pose_map=args.pose_map, save_every=args.save_every, resume=args.resume)
  meta = {"params": name, "seed": args.seed, "settings": settings.__dict__}
  if args.network == "pose-map":
    meta["inputs"] = args.inputs
  model, report, start = supervised.run(p, job, meta, progress)
  if start:
    print(f"resumed from epoch {start}", file=sys.stderr)
  pytree_io.write_atomic(os.path.join(args.out, "report.json"), pytree_io.dumps(report), overwrite=True)
  print(f"wrote {args.out} (checkpoint step {settings.epochs}) and report.json: "
        + ", ".join(f"{k} {v:.4g}" for k, v in report["metrics"].items() if isinstance(v, float)), file=sys.stderr)
  return 0


def _end_to_end(args, p, progress) -> int:
  from tendonsim.learn import checkpoint, nets, supervised
  from tendonsim.learn import end_to_end as e2e
  from tendonsim.learn import setup as ls
  from tendonsim import plots
  from tendonsim import pytree_io
  start = supervised.resumable(args.out)  # a damaged newest checkpoint: the one before it, with a warning
  if start is None:
    raise InputError(f"--end-to-end starts from a supervised compensator: none in '{args.out}' "
                     "(run `tendonsim train compensator` there first)")
  try:
    opts = e2e.Options(steps=args.steps, batch=args.batch, horizon=args.horizon, held_out=args.held_out,
                       lr=3e-3 if args.lr is None else args.lr, validation=args.validation,
                       eval_every=args.eval_every, layers=args.layers, estimate_weight=args.estimate_weight,
                       networks=args.networks, seed=args.seed)
  except ValueError as e:
    raise cliargs.flag_error(e) from None
  pose, _, _ = checkpoint.restore(args.pose_map)
  comp, cfg, extra = checkpoint.restore(args.out, start)
  params, report, before, after = e2e.study(ls.control_setup(p, pose, comp), opts, progress)
  step = start + args.steps
  checkpoint.save(args.out, step, nets.merge(comp, params["comp"], nets.split(comp)[2]), cfg,
                  {**extra, "end_to_end": report["history"]})
  if args.networks == "both":  # the pose map trained with it, beside the compensator (the input map is kept)
    pose_dir = os.path.join(args.out, "end_to_end_pose_map")
    checkpoint.save(pose_dir, args.steps, nets.merge(pose, params["pose"], nets.split(pose)[2]), pose.config,
                    {"end_to_end_from": os.path.abspath(args.pose_map), "plant_hash": pytree_io.content_hash(p)})
  pytree_io.write_atomic(os.path.join(args.out, "end_to_end.json"), pytree_io.dumps(report), overwrite=True)
  plots.end_to_end_curves(os.path.join(args.out, "end_to_end.png"), report, before, after)
  b, a = report["supervised"]["stiffness_rel_rmse"], report["end_to_end"]["stiffness_rel_rmse"]
  fmt = lambda d: "no excited cycles" if d["n"] == 0 else f"{d['mean']:.4f} +- {d['std']:.4f}"
  print(f"held-out relative stiffness RMSE: supervised {fmt(b)}, end-to-end {fmt(a)} (n = {a['n']}, best step "
        f"{report['best_step']} of {args.steps}); wrote {args.out}/end_to_end.json and end_to_end.png", file=sys.stderr)
  return 0
