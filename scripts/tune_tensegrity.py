"""`tendonsim tune --mechanism tensegrity`: gradient vs random-search tuning of the stiffness controller's gains."""

import os
import sys
import time

import numpy as np

from tendonsim.errors import InputError


def start_gains(text: str, default, seed: int):
  """The gains both tuners start from, from --start (default | detuned | NAME=VALUE,...). They start from its
  log-gains (`tune.to_log`, kp raised to its floor); `tune.as_tuned` gives that point as gains."""
  from jaxtensegrity import tune
  if text == "default":
    return default
  if text == "detuned":
    return tune.detuned(default, seed)
  try:
    return tune.with_values(default, text)
  except ValueError as e:
    raise InputError(f"--start: {e}") from None


def held_out_sets(g0, g_grad, g_rand, g_default) -> list:
  """(name, gains) evaluated on the held-out scenarios. "initial" is where both tuners began, g0 with a kp below its
  floor (the default's 0 included) raised to it (`tune.as_tuned`); the tuners are handed g0 itself, so runs from
  before this row changed reproduce bit for bit."""
  from jaxtensegrity import tune
  return [("initial", tune.as_tuned(g0)), ("gradient", g_grad), ("random_search", g_rand),
          # the reference no gain set should lose to: no feedback, the tension held at the feed-forward a + b K*
          ("feedforward_only", g0.replace(ki=0.0 * g0.ki, kp=0.0 * g0.kp)),
          ("default", g_default)]  # for --start default too: it differs from the start by kp's floor


def run(args) -> int:
  from scripts import runtime
  for name in ("steps", "batch", "train", "held_out"):
    if getattr(args, name) < 1:
      raise InputError(f"--{name.replace('_', '-')}: must be >= 1, got {getattr(args, name)}")
  if args.starts:
    raise InputError(f"--starts {args.starts}: screened starts are implemented for --mechanism gripper only")
  if args.population is not None:
    raise InputError(f"--population {args.population}: the tensegrity's random search is a (1+1) strategy; "
                     "--population is for --mechanism gripper")
  horizon = 8.0 if args.horizon is None else args.horizon
  fw = 0.01 if args.friction_width is None else args.friction_width
  if not fw >= 0:
    raise InputError(f"--friction-width: must be >= 0 m/s, got {args.friction_width}")
  if args.lr is not None and not args.lr > 0:
    raise InputError(f"--lr: must be > 0, got {args.lr}")
  if not args.sigma > 0:
    raise InputError(f"--sigma: must be > 0, got {args.sigma}")
  out = os.path.abspath(args.out)
  if os.path.exists(out) and not args.force:
    raise InputError(f"output directory '{args.out}' exists; pass --force to replace it")
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    import jax

    from jaxtensegrity import control, model, protocols, scenarios
    from jaxtensegrity import stiffness_tests as st
    from jaxtensegrity import tune
    from learn import end_to_end as e2e
    from learn import tensegrity as lt
    from scripts import cli, plots, sweep_cmd
    from tendonsim import pytree_io
  g_default = control.default_gains()
  g0 = start_gains(args.start, g_default, args.seed)
  p, name = cli.load_params(args.params or "calibrated", "tensegrity")  # the set asked for
  progress = cli._progress(args.no_progress)
  pose, comp, origin = sweep_cmd.tensegrity_estimators(args, p, progress, float32=False)
  nets, pose_fn, comp_fn = lt.estimator_fns(pose, comp)
  m = model.put_model(p)
  t1 = protocols.t1(p, n_points=11)
  sm = st.stiffness_model(p, t1.stiffness, t1.tensions)
  train = e2e.training_batch(jax.random.PRNGKey(args.seed), max(args.train, 4 * args.batch), horizon)
  held = e2e.training_batch(jax.random.PRNGKey(50_000 + args.seed), args.held_out, horizon)
  names, sig = (), ()
  if args.perturbed:  # model error: the plant off the controller's model within the fit's intervals
    names, sig = sweep_cmd.PERTURBED, sweep_cmd.perturbation_sigmas()
    draw = lambda k, s: s.replace(perturb=scenarios.draw(k, s.amplitude.shape[0], horizon, perturb_sigma=sig).perturb)
    train = draw(jax.random.PRNGKey(70_000 + args.seed), train)
    held = draw(jax.random.PRNGKey(90_000 + args.seed), held)
  lr = 0.1 if args.lr is None else args.lr
  t0 = time.perf_counter()
  bar = progress(total=args.steps, desc="gradient tuning", unit="step")
  g_grad, h_grad = tune.tune_gradient(p, m, sm, nets, pose_fn, comp_fn, train, g0, steps=args.steps,
                                      batch=args.batch, lr=lr, seed=args.seed, horizon=horizon, friction_velocity=fw,
                                      perturb_names=names,
                                      progress=lambda i, l: (bar.set_postfix(loss=f"{l:.4g}"), bar.update(1)))
  bar.close()
  t_grad = time.perf_counter() - t0
  pg = tune.smoothed(p, fw)
  budget = args.steps * args.batch
  t0 = time.perf_counter()
  bar = progress(total=budget // (2 * args.batch), desc="random search", unit="candidate")
  g_rand, h_rand = tune.tune_random(p, m, sm, nets, pose_fn, comp_fn, train, g0, budget=budget, batch=args.batch,
                                    seed=args.seed, horizon=horizon, sigma=args.sigma, perturb_names=names,
                                    progress=lambda i, l: (bar.set_postfix(loss=f"{l:.4g}"), bar.update(1)))
  bar.close()
  t_rand = time.perf_counter() - t0
  sets = held_out_sets(g0, g_grad, g_rand, g_default)
  bar = progress(total=len(sets), desc="held-out evaluation", unit="gain set")
  results, per = {}, {}
  evaluate = scenarios.evaluator(p, p, m, sm, pose_fn, comp_fn, horizon, perturb_names=names)
  for key, g in sets:
    met = evaluate(nets, held, g)
    per[key] = met["stiffness_rel_rmse"]
    results[key] = {"gains": {n: float(getattr(g, n)) for n in tune.NAMES},
                    "stiffness_rel_rmse": e2e.spread(met["stiffness_rel_rmse"]),
                    "stiffness_rmse_N_per_m": e2e.spread(met["stiffness_rmse"]),
                    "max_force_N": e2e.spread(met["max_force"]),
                    "slack_or_collapse": int(np.sum(met["slack_or_collapse"])),
                    "diverged": int(np.sum(met["diverged"]))}
    bar.update(1)
  bar.close()
  for other in [k for k, _ in sets if k != "gradient"]:  # the same held-out scenarios under both gain sets
    results["gradient"][f"paired_vs_{other}"] = e2e.paired(per["gradient"], per[other])
  doc = {"meta": {"mechanism": "tensegrity", "params": name, "seed": args.seed, "horizon_s": horizon,
                  "train_scenarios": int(train.amplitude.shape[0]), "held_out": args.held_out,
                  "start": args.start, "budget_evaluations": budget, "sigma": args.sigma,
                  "perturbed": dict(zip(names, sig)), "batch": args.batch, "lr": lr,
                  "gradient_plant": {"stiction_ratio": float(pg.stiction_ratio),
                                     "friction_velocity_m_per_s": float(pg.friction_velocity)}
                  if fw > 0 else "the plant itself", "estimators": origin,
                  "device": str(jax.devices()[0].device_kind), "wall_time_s": {"gradient": t_grad, "random": t_rand},
                  "evaluations_used": {"gradient": h_grad["evaluations"][-1],
                                       "random": h_rand["evaluations"][-1] if h_rand["evaluations"] else 0}},
         "held_out": results, "history": {"gradient": h_grad, "random_search": h_rand}}
  os.makedirs(out, exist_ok=True)
  pytree_io.write_atomic(os.path.join(out, "tune.json"), pytree_io.dumps(doc), overwrite=True)
  plots.tune_curves(os.path.join(out, "tune.png"), doc)
  fmt = lambda d: "no measurable scenario" if d["mean"] is None else f"{d['mean']:.4f}"
  line = ", ".join(f"{k} {fmt(v['stiffness_rel_rmse'])}" for k, v in results.items())
  print(f"held-out relative stiffness RMSE (mean over {args.held_out}): {line}; wrote {out}/tune.json, tune.png",
        file=sys.stderr)
  return 0
