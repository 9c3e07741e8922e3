"""`tendonsim tune`: gradient tuning of a controller's gains through the closed loop against random search and CMA-ES.

  tendonsim tune --mechanism gripper|tensegrity [--steps 15] [--batch 8] [--lr ...] [--horizon ...] [--train 64]
                 [--held-out 64] [--seed 0] [--plant uncertain|nominal] [--popsize N]
                 [--params design|calibrated|PATH] [--out DIR] [--force] [--no-progress]

The study is the mechanism's (`jaxgripper.tune.study`: Kp1, Kp2 and the co-contraction ramp rate, the object let
go after the grasp, or held by the set-up with --supported; `jaxtensegrity.tune.study`: ki, kp, bandwidth and excitation gate through the smoothed plant): Adam
on the loss gradient over minibatches of training scenarios, an evolution strategy and CMA-ES (pycma) with the same
number of closed-loop scenario evaluations, then the gain sets on held-out scenarios; with --plant uncertain (the
default) every training and held-out scenario runs on its own draw of the uncertain plant while the controller
keeps the nominal model. Each set is `tendonsim evaluate --controller NAME=DIR/tune.json#SET` (SET: gradient,
cmaes, random (gripper) or random_search (tensegrity), initial). DIR gets tune.json (gains, held-out
spreads, evaluation counts, histories, wall times, device) and tune.png.
"""

import dataclasses
import os
import sys

from tendonsim import cliargs, registry
from tendonsim.scripts import frontend
from tendonsim.errors import InputError

HORIZON_S = 2.5  # s: the gripper's default, jaxgripper.tune.HORIZON_S (importing it pulls JAX into --help)
def add_arguments(parser) -> None:
  """The tune subcommand's options (the command line's `tune` parser)."""
  parser.add_argument("--mechanism", choices=registry.names(), required=True)
  parser.add_argument("--steps", type=int, default=15,
                      help="minibatch evaluations of the gradient tuner (its screened starts, then Adam steps); the "
                           "random search gets steps x batch evaluations too (default: 15)")
  parser.add_argument("--batch", type=int, default=8, help="training scenarios per step or candidate (default: 8)")
  parser.add_argument("--lr", type=float, default=None,
                      help="Adam learning rate on the log-gains (default: gripper 0.25, tensegrity 0.1)")
  parser.add_argument("--horizon", type=float, default=None,
                      help=f"simulated seconds per scenario (default: gripper {HORIZON_S}, half grasp, half hold; "
                           "tensegrity 8)")
  parser.add_argument("--train", type=int, default=64,
                      help="training scenarios (default: 64; the tensegrity takes at least 4 x --batch)")
  parser.add_argument("--held-out", type=int, default=64, help="held-out scenarios (default: 64)")
  parser.add_argument("--population", type=int, default=None,
                      help="gripper random search: incumbent + candidates per generation (default: 4; the "
                           "tensegrity's is a (1+1) strategy)")
  parser.add_argument("--sigma", type=float, default=0.5,
                      help="random search and CMA-ES: initial step in log-gain space (default: 0.5)")
  parser.add_argument("--popsize", type=int, default=None,
                      help="CMA-ES: candidates per generation, >= 3 (default: pycma's 4 + 3 ln(gains): gripper 7, "
                           "tensegrity 8)")
  parser.add_argument("--plant", choices=("uncertain", "nominal"), default="uncertain",
                      help="the plant the training and held-out scenarios run on: uncertain (each scenario its own "
                           "draw of the mechanism's uncertainty.Uncertainty; the controller keeps the nominal "
                           "model) or nominal (the parameter set) (default: uncertain)")
  parser.add_argument("--starts", type=int, default=None,
                      help="gripper: Latin-hypercube starts (a factor 10 either way per gain) screened with the "
                           "initial gains on one minibatch before the descent, one minibatch evaluation each, out of "
                           "--steps (default: gripper 4; 0 starts at the initial gains)")
  parser.add_argument("--supported", action="store_true",
                      help="gripper: the set-up keeps holding the object after the grasp (Exp. 4's fixture) while "
                           "the gains are tuned and judged (default: it lets go, Exp. 5: a free object)")
  parser.add_argument("--seed", type=int, default=0, help="seed of scenarios, minibatches and candidates (default: 0)")
  parser.add_argument("--params", default=frontend.DEFAULT_PARAMS, help=frontend.PARAMS_HELP)
  parser.add_argument("--out", default="tune-out", help="output directory (default: tune-out)")
  parser.add_argument("--force", action="store_true", help="overwrite tune.json and tune.png in --out")
  parser.add_argument("--models", default=None,
                      help="tensegrity: directory with pose_map/ and compensator/ checkpoints, or an .npz of them "
                           "(python -m tendonsim.scripts.bench_sweep --export) (default: train them)")
  parser.add_argument("--pose-inputs", choices=("imu", "imu+tension"), default="imu",
                      help="tensegrity, networks trained here (no --models): the pose map's inputs, the IMU alone "
                           "(default: the paper's z = g(R)) or with the tension readings (beyond the paper)")
  parser.add_argument("--friction-width", type=float, default=None,
                      help="tensegrity: friction-sign width (m/s) of the smoothed plant the gradient is taken "
                           "through, its Stribeck excess off (default 0.01; 0: the plant itself)")
  parser.add_argument("--start", default="default",
                      help="tensegrity: the gains both tuners start from: default (control.default_gains), detuned "
                           "(each gain drawn log-uniformly within a factor 10 either way of the default, from --seed) "
                           "or NAME=VALUE,... over the default, names ki, kp, bandwidth, excitation in SI units; "
                           "kp is raised to its 1e-3 floor, the tuners' start (default: default)")
  parser.add_argument("--perturbed", action="store_true",
                      help="tensegrity: each training and held-out scenario's plant drawn within the sysid 95 %% "
                           "intervals (spring_k, d_fix, mu_sheath, as `sweep` draws them); the controller keeps the "
                           "nominal model")
  parser.add_argument("--no-progress", action="store_true", help="no progress bars")
  for action in parser._actions:
    readers = registry.reading("tune", action.dest)
    if readers:  # an option some mechanisms read: refused for the others
      cliargs.only(action, mechanism=readers, **({"models": (None,)} if action.dest == "pose_inputs" else {}))


def _check(args) -> None:
  """Bad options as one-line errors, before any work (the mechanism's own checks follow in `run`)."""
  cliargs.refuse_inapplicable(args)
  for name in ("steps", "batch", "train", "held_out"):
    if getattr(args, name) < 1:
      raise InputError(f"--{name.replace('_', '-')}: must be >= 1, got {getattr(args, name)}")
  if args.lr is not None and not args.lr > 0:
    raise InputError(f"--lr: must be > 0, got {args.lr}")
  if not args.sigma > 0:
    raise InputError(f"--sigma: must be > 0, got {args.sigma}")
  if args.friction_width is not None and not args.friction_width >= 0:
    raise InputError(f"--friction-width: must be >= 0 m/s, got {args.friction_width}")


def _check_out(args) -> None:
  out = os.path.abspath(args.out)
  if os.path.exists(out) and not os.path.isdir(out):
    raise InputError(f"output '{args.out}' exists and is not a directory")
  from tendonsim import outputs
  outputs.check_inputs({"--params": frontend.params_path(args.params), "--models": args.models}, dirs=[args.out])
  partial = "" if os.path.exists(os.path.join(out, "tune.json")) else ", from an incomplete run (no tune.json)"
  for f in ("tune.json", "tune.png"):
    if os.path.exists(os.path.join(out, f)) and not args.force:
      raise InputError(f"output '{os.path.join(args.out, f)}' exists{partial}; pass --force to overwrite it")


def run(args) -> int:
  from tendonsim.scripts import runtime
  _check(args)
  _check_out(args)
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    import jax

    from tendonsim.scripts import frontend
    from tendonsim import __version__, mechanism, pytree_io, registry, tuning
  mech = registry.get(args.mechanism)
  opts = tuning.TuneOptions(**{f.name: getattr(args, f.name) for f in dataclasses.fields(tuning.TuneOptions)})
  try:
    mech.check_tune(opts)
  except ValueError as e:
    raise cliargs.flag_error(e) from None
  p, name = frontend.load_params(args.params, args.mechanism)
  inputs = mechanism.TuneInputs(models=args.models, pose_inputs=args.pose_inputs)
  doc = mech.tune(p, opts, inputs, frontend.progress(args.no_progress))
  doc["meta"] = {"mechanism": args.mechanism, "version": __version__, "git_commit": frontend.git_commit(),
                 "params": name, "params_hash": pytree_io.content_hash(p), **doc["meta"], "dtype": "float64",
                 "device": str(jax.devices()[0].device_kind), "platform": jax.devices()[0].platform,
                 "jax": jax.__version__}
  out = os.path.abspath(args.out)
  os.makedirs(out, exist_ok=True)
  line = mech.tune_plot(os.path.join(out, "tune.png"), doc)
  pytree_io.write_atomic(os.path.join(out, "tune.json"), pytree_io.dumps(doc), overwrite=True)  # last: the set is whole
  print(f"wrote {out}/tune.json and tune.png: {line}", file=sys.stderr)
  return 0
