"""`tendonsim tune --mechanism gripper`: gradient tuning of the pinch controller's gains against random search.

  tendonsim tune --mechanism gripper [--steps 15] [--batch 8] [--lr 0.25] [--horizon 2.5] [--train 64]
                 [--held-out 64] [--starts 4] [--seed 0] [--params design|calibrated|PATH] [--out DIR] [--force]
                 [--no-progress]

Tunes Kp1, Kp2 and the co-contraction ramp rate (jaxgripper/tune.py) by Adam
on the closed-loop loss gradient over minibatches of training scenarios, and
by a (1+lambda) evolution strategy with the same number of closed-loop
scenario evaluations; then evaluates the initial and both tuned sets on
held-out scenarios (another draw of the sweep's generator). The object is held
by the set-up throughout (the sweep's --supported mode). DIR gets tune.json
(gains, held-out spreads, evaluation counts, histories, wall times, device) and
tune.png. The defaults take a few minutes on a 2-core CPU, most of it compilation.
"""

import os
import sys
import time

import numpy as np

from tendonsim.errors import InputError

HORIZON_S = 2.5  # s: 1.25 s grasp, 1.25 s hold
NAMES = ("initial", "gradient", "random")


def add_arguments(parser) -> None:
  """The tune subcommand's options (the command line's `tune` parser)."""
  parser.add_argument("--mechanism", choices=("tensegrity", "gripper"), required=True)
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
                      help="random search: initial step in log-gain space (default: 0.5)")
  parser.add_argument("--starts", type=int, default=None,
                      help="gripper: Latin-hypercube starts (a factor 10 either way per gain) screened with the "
                           "initial gains on one minibatch before the descent, one minibatch evaluation each, out of "
                           "--steps (default: gripper 4; 0 starts at the initial gains)")
  parser.add_argument("--seed", type=int, default=0, help="seed of scenarios, minibatches and candidates (default: 0)")
  parser.add_argument("--params", default=None, help="design | calibrated | PATH (default: design for the gripper, "
                                                     "calibrated for the tensegrity, whose closed loop is tuned on it)")
  parser.add_argument("--out", default="tune-out", help="output directory (default: tune-out)")
  parser.add_argument("--force", action="store_true", help="overwrite tune.json and tune.png in --out")
  parser.add_argument("--models", default=None,
                      help="tensegrity: directory with pose_map/ and compensator/ checkpoints, or an .npz of them "
                           "(python -m scripts.bench_sweep --export) (default: train them)")
  parser.add_argument("--pose-inputs", choices=("imu", "imu+tension"), default="imu+tension",
                      help="tensegrity, networks trained here (no --models): the pose map's inputs, the IMU alone "
                           "(the paper's z = g(R)) or with the tension readings (default; holds under load)")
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


def _check(args) -> None:
  if args.mechanism != "gripper":
    raise InputError(f"--mechanism {args.mechanism}: run_gripper tunes the gripper only")
  if args.start != "default":
    raise InputError(f"--start {args.start}: implemented for --mechanism tensegrity only (the gripper screens "
                     "--starts)")
  for name in ("steps", "batch", "train", "held_out"):
    if getattr(args, name) < 1:
      raise InputError(f"--{name.replace('_', '-')}: must be >= 1, got {getattr(args, name)}")
  if args.batch > args.train:
    raise InputError(f"--batch: {args.batch} is more than the {args.train} training scenarios (--train)")
  if args.steps < 2:
    raise InputError(f"--steps: the random search needs >= 2 minibatch evaluations, got {args.steps}")
  if args.population < 2:
    raise InputError(f"--population: must be >= 2, got {args.population}")
  if args.perturbed:
    raise InputError("--perturbed: plant perturbations are implemented for --mechanism tensegrity only")
  if args.starts < 0 or (args.starts and args.steps < args.starts + 2):
    raise InputError(f"--starts: {args.starts} starts need --steps >= {args.starts + 2} (one Adam step after the "
                     f"screening), got {args.steps}")
  if not args.lr > 0 or not args.sigma > 0:
    raise InputError(f"--lr and --sigma: must be > 0, got {args.lr} and {args.sigma}")
  out = os.path.abspath(args.out)
  if os.path.exists(out) and not os.path.isdir(out):
    raise InputError(f"output '{args.out}' exists and is not a directory")
  for f in ("tune.json", "tune.png"):
    if os.path.exists(os.path.join(out, f)) and not args.force:
      raise InputError(f"output '{os.path.join(args.out, f)}' exists; pass --force to overwrite it")


def plot(path, hist_grad, hist_rand, held, title) -> None:
  """Minibatch loss over closed-loop evaluations for both tuners; held-out loss terms per gain set."""
  import matplotlib.pyplot as plt

  from jaxgripper import tune
  from scripts.plots import _save  # sets the headless backend
  fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [1.4, 1]})
  sc = hist_grad.get("screen")
  if sc:  # the screened starts, one minibatch each, before the first Adam step
    a.plot(sc["evaluations"], sc["loss"], "s", color="C0", mfc="none", ms=5,
           label="gradient: screened starts (the best starts the descent)")
  a.plot(hist_grad["evaluations"], hist_grad["loss"], "o-", ms=3, label="gradient (Adam): minibatch loss at the step")
  rl = np.asarray(hist_rand["loss"], float)
  a.plot(hist_rand["evaluations"], np.where(np.isfinite(rl), rl, np.nan), "x", color="C1", ms=4,
         label="random search: each candidate")
  a.step(hist_rand["incumbent_evaluations"], hist_rand["incumbent_loss"], where="post", color="C1",
         label="random search: incumbent")
  a.set_xlabel("closed-loop scenario evaluations")
  a.set_ylabel("training loss (minibatch mean)")
  a.grid(alpha=0.3)
  a.legend(fontsize=7)
  terms = (("loss_force", 1.0, "force"), ("loss_q2", tune.W_Q2, "q2 drift"), ("loss_stiffen", tune.W_ST, "stiffening"),
           ("loss_lost", tune.W_LOST, "letting go"))
  x = np.arange(len(NAMES))
  bottom = np.zeros(len(NAMES))
  for k, w, label in terms:
    v = np.array([w * held[n][k]["mean"] for n in NAMES])
    b.bar(x, v, bottom=bottom, label=label)
    bottom += v
  b.errorbar(x, [held[n]["loss"]["mean"] for n in NAMES],
             yerr=[held[n]["loss"]["std"] / np.sqrt(held[n]["n"] - held[n]["diverged"]) for n in NAMES],
             fmt="none", color="k", capsize=4, label="mean +- s.e.")
  b.set_xticks(x, NAMES)
  b.set_ylabel("held-out loss (mean, by term)")
  b.legend(fontsize=7)
  b.grid(alpha=0.3, axis="y")
  fig.suptitle(title, fontsize=9)
  fig.tight_layout()
  _save(fig, path)


def run_gripper(args) -> int:
  from scripts import runtime
  args.horizon = HORIZON_S if args.horizon is None else args.horizon
  args.lr = 0.25 if args.lr is None else args.lr
  args.starts = 4 if args.starts is None else args.starts
  args.population = 4 if args.population is None else args.population
  _check(args)  # before any JAX work
  out = os.path.abspath(args.out)
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    import jax
    from tqdm import tqdm

    from jaxgripper import model, tune
    from jaxgripper import sweep as gsweep
    from scripts import cli
    from tendonsim import __version__, pytree_io
  p, name = cli.load_params(args.params or "design", "gripper")
  base = gsweep.base_params(p)
  gsweep.cycles(base, args.horizon)  # a bad horizon is an error before any work
  key = jax.random.PRNGKey(args.seed)
  train = gsweep.scenarios(jax.random.fold_in(key, 0), args.train, base, args.horizon)
  held = gsweep.scenarios(jax.random.fold_in(key, 1), args.held_out, base, args.horizon)
  m = model.put_model(base)
  g0 = tune.design_gains(base)
  budget = args.steps * args.batch
  bar = lambda total, desc: tqdm(total=total, desc=desc, unit="step", disable=args.no_progress, file=sys.stderr,
                                 dynamic_ncols=True)

  def progress(b):
    def f(i, loss):
      b.set_postfix(loss=f"{loss:.4g}")
      b.update(1)
    return f

  wall = {}
  t0 = time.perf_counter()
  b = bar(args.steps - (args.starts + 1 if args.starts else 0), "gradient tuning")
  g_grad, h_grad = tune.tune_gradient(base, m, train, g0, steps=args.steps, batch=args.batch, lr=args.lr,
                                      seed=args.seed, horizon_s=args.horizon, starts=args.starts,
                                      progress=progress(b))
  b.close()
  wall["gradient_s"] = time.perf_counter() - t0
  t0 = time.perf_counter()
  b = bar(len(tune.generations(budget, args.batch, args.population)), "random search")
  g_rand, h_rand = tune.tune_random(base, m, train, g0, budget=budget, batch=args.batch, seed=args.seed,
                                    horizon_s=args.horizon, population=args.population, sigma=args.sigma,
                                    progress=progress(b))
  b.close()
  wall["random_s"] = time.perf_counter() - t0
  gains = {"initial": g0, "gradient": g_grad, "random": g_rand}
  held_out = {}
  t0 = time.perf_counter()
  b = bar(len(NAMES), "held-out evaluation")
  for n in NAMES:
    held_out[n] = tune.evaluate(base, m, held, gains[n], args.horizon, chunk=args.batch)
    b.update(1)
  b.close()
  wall["held_out_s"] = time.perf_counter() - t0
  # steady per-step times (the first step of each includes compilation)
  steady = lambda s: float(np.mean(np.diff(s))) if len(s) > 1 else None
  wall["gradient_step_s_steady"] = steady(h_grad["seconds"])
  wall["random_generation_s_steady"] = steady(h_rand["seconds"])

  meta = {"mechanism": "gripper", "version": __version__, "git_commit": cli._git_commit(), "params": name,
          "params_hash": pytree_io.content_hash(p), "seed": args.seed, "horizon_s": args.horizon,
          "grasp_s": gsweep.grasp_time(args.horizon), "release": False, "train": args.train,
          "held_out": args.held_out, "steps": args.steps, "batch": args.batch, "lr": args.lr, "starts": args.starts,
          "population": args.population, "sigma0": args.sigma, "dtype": "float64",
          "device": str(jax.devices()[0].device_kind), "platform": jax.devices()[0].platform, "jax": jax.__version__,
          "wall_time_s": wall,
          "loss": {"Q2_SCALE_rad": tune.Q2_SCALE, "F_ST_SCALE_N": tune.F_ST_SCALE, "W_Q2": tune.W_Q2,
                   "W_ST": tune.W_ST, "W_LOST": tune.W_LOST, "CONTACT_HOLD_N": tune.CONTACT_HOLD}}
  evals = {"gradient": h_grad["evaluations"][-1], "random": h_rand["evaluations"][-1], "budget": budget,
           "held_out_per_gain_set": args.held_out}
  doc = {"meta": meta, "evaluations": evals, "gains": {n: tune.as_dict(g) for n, g in gains.items()},
         "gain_units": {"kp1": "rad/(m s)", "kp2": "1/s", "ramp_rate": "N/s"}, "held_out": held_out,
         "history": {"gradient": h_grad, "random": h_rand}}
  os.makedirs(out, exist_ok=True)
  pytree_io.write_atomic(os.path.join(out, "tune.json"), pytree_io.dumps(doc), overwrite=args.force)
  plot(os.path.join(out, "tune.png"), h_grad, h_rand, held_out,
       f"gripper gain tuning: {budget} training evaluations each, {args.held_out} held-out scenarios, "
       f"{args.horizon:g} s, object held by the set-up")
  L = {n: held_out[n]["loss"]["mean"] for n in NAMES}
  print(f"wrote {out}/tune.json and tune.png: held-out loss (mean over {args.held_out}) initial {L['initial']:.4g}, "
        f"gradient {L['gradient']:.4g}, random search {L['random']:.4g}; {budget} evaluations each; "
        f"{wall['gradient_s']:.0f} s gradient, {wall['random_s']:.0f} s random search, "
        f"{wall['held_out_s']:.0f} s held-out", file=sys.stderr)
  return 0
