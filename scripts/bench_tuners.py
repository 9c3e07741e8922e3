"""The tuners compared (issue 30, item 4): gradient, random search and CMA-ES, at equal evaluations and at equal wall
time, each seed's gain sets judged by `tendonsim evaluate` on the same held-out scenarios of the uncertain plant.

  python -m tendonsim.scripts.bench_tuners --mechanism gripper|tensegrity --seeds 12 [--seed0 0] --budget 64
      [--batch 8] [--train 64] [--n 64] [--eval-seed 4242] [--plant uncertain] [--params calibrated] --out F.json

Per tuning seed: the mechanism's `tune.compare` (the three tuners from the same start at `--budget` evaluations,
then random search and CMA-ES again with the evaluations that fit the gradient tuner's wall time), its gain sets
written as tune.json files beside F.json (F.d/seedS_{evals,wall}/tune.json), then the mechanism's evaluation on
`--n` held-out scenarios of `--eval-seed` (never a tuning seed), each set named NAME=tune.json#SET, as
`tendonsim evaluate --controller` reads them. F.json gets, per seed, each set's held-out mean metric and the
evaluation's paired differences, and over seeds the median per tuner and the paired differences gradient - CMA-ES
and gradient - random (mean over seeds, s.e. of that mean, n seeds); rewritten after every seed.
"""

import argparse
import json
import os
import sys
import time

import numpy as np

TUNERS = ("gradient", "random", "cmaes")
METRIC = {"gripper": ("contact_force_rmse", "held"), "tensegrity": ("stiffness_rel_rmse", "measurable")}
MODULES = ["scripts/bench_tuners.py", "tendonsim/tuning.py"]


def _over_seeds(per_seed: list, budget: str, metric: str) -> dict:
  """Median per tuner of the seeds' held-out means; paired differences over seeds (mean, s.e. ddof 1, n)."""
  out = {"median": {}, "mean": {}, "paired_over_seeds": {}}
  rows = [s[budget] for s in per_seed if s.get(budget)]
  for t in TUNERS + ("initial",):
    v = np.array([r["held_out_mean"][t][metric] for r in rows], float)
    out["median"][t] = float(np.median(v)) if v.size else None
    out["mean"][t] = float(np.mean(v)) if v.size else None
  for other in ("cmaes", "random", "initial"):
    d = np.array([r["held_out_mean"]["gradient"][metric] - r["held_out_mean"][other][metric] for r in rows], float)
    d = d[np.isfinite(d)]
    out["paired_over_seeds"][f"gradient_vs_{other}"] = {
        "mean": float(d.mean()) if d.size else None,
        "se": float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else None, "n_seeds": int(d.size),
        "seeds_gradient_lower": int(np.sum(d < 0))}
  d = np.array([r["held_out_mean"]["cmaes"][metric] - r["held_out_mean"]["random"][metric] for r in rows], float)
  out["paired_over_seeds"]["cmaes_vs_random"] = {
      "mean": float(d.mean()) if d.size else None, "se": float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else None,
      "n_seeds": int(d.size), "seeds_cmaes_lower": int(np.sum(d < 0))}
  return out


def merge(paths: list, out: str) -> int:
  """The runs' per-seed rows in one file (later files replace earlier seeds), their summary recomputed."""
  docs = [json.load(open(f)) for f in paths]
  keep = ("mechanism", "params", "budget_evaluations", "batch", "train", "held_out_n", "eval_seed", "plant")
  for d in docs[1:]:
    if any(d["config"][k] != docs[0]["config"][k] for k in keep):
      print(f"--merge: the runs differ in their configuration ({', '.join(keep)})", file=sys.stderr)
      return 2
  rows = {}
  for d in docs:
    rows.update({r["seed"]: r for r in d["per_seed"]})
  from tendonsim import provenance
  mech = docs[0]["config"]["mechanism"]
  pkg = "jaxgripper" if mech == "gripper" else "jaxtensegrity"
  rec = provenance.produced_by(
      "python -m tendonsim.scripts.bench_tuners --merge " + " ".join(os.path.basename(f) for f in paths),
      MODULES + [f"{pkg}/{m}.py" for m in ("tune", "evaluation", "uncertainty")],
      {"runs": [{"file": os.path.basename(f), "commit": d["produced_by"]["commit"],
                 "command": d["produced_by"]["command"], "inputs_hash": d["produced_by"]["inputs_hash"]}
                for f, d in zip(paths, docs)]},
      recorded="by the producer's --merge, from the runs listed in inputs (runs_produced_by: their own records)")
  doc = {"produced_by": rec, "runs_produced_by": [d["produced_by"] for d in docs],
         "config": {**docs[0]["config"], "seeds": sorted(rows)},
         "per_seed": [rows[k] for k in sorted(rows)], "wall_s": [d.get("wall_s") for d in docs]}
  metric = doc["config"]["metric"]
  doc["summary"] = {b: _over_seeds(doc["per_seed"], b, metric) for b in ("equal_evaluations", "equal_wall")}
  with open(out, "w") as f:
    json.dump(doc, f, indent=1)
  return 0


def _gripper(args, p):
  from jaxgripper import evaluation, tune
  from tendonsim import tuning

  def tune_seed(seed):
    opts = tuning.TuneOptions(steps=args.budget // args.batch, batch=args.batch, train=args.train, seed=seed,
                              plant=args.plant)
    tune.check(opts)
    return tune.compare(p, opts, wall=not args.no_wall)

  def evaluate(controllers):
    o = evaluation.evaluate(p, plant=args.plant, n=args.n, seed=args.eval_seed, controllers=controllers)
    return o
  return tune_seed, evaluate


def _tensegrity(args, p):
  from jaxtensegrity import evaluation, tune
  from tendonsim import tuning
  from tendonsim import registry
  registry.get("tensegrity")  # the mechanism module's imports, as `tendonsim tune` has them
  from tendonsim.learn import setup as learn_setup
  from tendonsim.evaluation import Options
  eopts = Options(plant=args.plant, n=args.n, seed=args.eval_seed, models=args.models, train_seed=0)
  pose, comp, origin = evaluation.networks(p, eopts)
  setup = learn_setup.control_setup(p, pose, comp, mode="model")
  from jaxtensegrity import control
  tuned_loop = setup.replace(compensation=control.compensation("compensated"))  # as load_controller runs a set

  def tune_seed(seed):
    opts = tuning.TuneOptions(steps=args.budget // args.batch, batch=args.batch, train=args.train, seed=seed,
                              plant=args.plant, horizon=args.horizon)
    tune.check(opts)
    return tune.compare(tuned_loop, opts, wall=not args.no_wall)

  def evaluate(controllers):
    ctrl = {k: evaluation.load_controller(v, setup.nets) for k, v in controllers.items()}
    return evaluation.evaluate(setup, ctrl, plant=args.plant, n=args.n, seed=args.eval_seed)
  return tune_seed, evaluate


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(prog="python -m tendonsim.scripts.bench_tuners", description=__doc__.split("\n")[0])
  ap.add_argument("--mechanism", choices=("gripper", "tensegrity"), default=None, help="required unless --merge")
  ap.add_argument("--seeds", type=int, default=12)
  ap.add_argument("--seed0", type=int, default=0, help="first tuning seed (seeds seed0 .. seed0 + seeds - 1)")
  ap.add_argument("--seed-list", default=None, help="comma-separated tuning seeds instead of --seed0/--seeds")
  ap.add_argument("--merge", nargs="+", default=None,
                  help="F1.json F2.json ...: merge runs of one configuration into --out (a later file's seed "
                       "replaces an earlier one's), the summary recomputed; no simulation")
  ap.add_argument("--budget", type=int, default=64, help="evaluations per tuner (a multiple of --batch)")
  ap.add_argument("--batch", type=int, default=8)
  ap.add_argument("--train", type=int, default=64)
  ap.add_argument("--horizon", type=float, default=None, help="tensegrity: s per tuning scenario (default 8)")
  ap.add_argument("--n", type=int, default=64, help="held-out scenarios of the evaluation")
  ap.add_argument("--eval-seed", type=int, default=4242)
  ap.add_argument("--plant", choices=("uncertain", "nominal"), default="uncertain")
  ap.add_argument("--params", default="calibrated")
  ap.add_argument("--models", default=None, help="tensegrity: networks to restore (default: train them, seed 0)")
  ap.add_argument("--no-wall", action="store_true", help="equal evaluations only")
  ap.add_argument("--out", required=True)
  args = ap.parse_args(argv)
  if args.merge:
    return merge(args.merge, args.out)
  if args.mechanism is None:
    ap.error("--mechanism is required (unless --merge)")
  seeds = ([int(x) for x in args.seed_list.split(",")] if args.seed_list else
           list(range(args.seed0, args.seed0 + args.seeds)))
  if args.eval_seed in seeds:
    print(f"--eval-seed {args.eval_seed} is a tuning seed; the held-out scenarios must be apart", file=sys.stderr)
    return 2
  if args.budget % args.batch or args.budget < 3 * args.batch:
    print(f"--budget: a multiple of --batch {args.batch}, at least 3 of them, got {args.budget}", file=sys.stderr)
    return 2
  from tendonsim.scripts import runtime
  runtime.setup(x64=True)
  import jax
  from tendonsim import provenance, pytree_io
  from tendonsim.scripts import frontend
  p, pname = frontend.load_params(args.params, args.mechanism)
  tune_seed, evaluate = {"gripper": _gripper, "tensegrity": _tensegrity}[args.mechanism](args, p)
  metric, count = METRIC[args.mechanism]
  files = os.path.splitext(os.path.abspath(args.out))[0] + ".d"
  inputs = {k: v for k, v in vars(args).items() if k != "out"} | {"params_hash": pytree_io.content_hash(p)}
  doc = {"produced_by": provenance.produced_by(
             "python -m tendonsim.scripts.bench_tuners " + " ".join(argv if argv is not None else sys.argv[1:]),
             MODULES + [f"{'jaxgripper' if args.mechanism == 'gripper' else 'jaxtensegrity'}/{m}.py"
                        for m in ("tune", "evaluation", "uncertainty")], inputs),
         "config": {"mechanism": args.mechanism, "params": pname, "budget_evaluations": args.budget,
                    "batch": args.batch, "train": args.train, "held_out_n": args.n, "eval_seed": args.eval_seed,
                    "plant": args.plant, "seeds": seeds, "metric": metric, "dtype": "float64",
                    "device": str(jax.devices()[0].device_kind), "cpu_count": os.cpu_count(),
                    "unit": "one evaluation = one closed-loop scenario run (with its gradient for the gradient "
                            "tuner)"},
         "per_seed": []}
  t_all = time.perf_counter()
  for seed in seeds:
    t0 = time.perf_counter()
    res = tune_seed(seed)
    t_tune = time.perf_counter() - t0
    controllers, where = {}, {}
    for budget in ("equal_evaluations", "equal_wall"):
      if res[budget] is None:
        continue
      d = os.path.join(files, f"seed{seed}_{'evals' if budget == 'equal_evaluations' else 'wall'}")
      os.makedirs(d, exist_ok=True)
      path = os.path.join(d, "tune.json")
      with open(path, "w") as f:
        json.dump(res[budget], f, indent=1)
      for t in TUNERS + (("initial",) if budget == "equal_evaluations" else ()):
        name = f"{t}_{'e' if budget == 'equal_evaluations' else 'w'}"
        controllers[name] = f"{path}#{t}"
        where[name] = (budget, t)
    if res["equal_wall"] is not None:
      where["gradient_w"] = ("equal_wall", "gradient")  # the same gains as gradient_e: evaluated once
      del controllers["gradient_w"]
    t0 = time.perf_counter()
    o = evaluate(controllers)
    t_eval = time.perf_counter() - t0
    row = {"seed": seed, "cost": res["cost"], "tune_s": t_tune, "evaluate_s": t_eval}
    for budget in ("equal_evaluations", "equal_wall"):
      if res[budget] is None:
        continue
      names = {t: n for n, (b, t) in where.items() if b == budget}
      names.setdefault("initial", "initial_e")
      names["gradient"] = "gradient_e"
      vals = {t: o.values[n] for t, n in names.items()}
      from tendonsim import evaluation as tev
      row[budget] = {
          "budgets": res[budget]["meta"]["budget_evaluations"],
          "gains": res[budget].get("gains") or {k: v["gains"] for k, v in res[budget]["held_out"].items()},
          "held_out_mean": {t: {metric: float(np.nanmean(v[metric])), count: float(np.nanmean(v[count])),
                                "finite": int(np.isfinite(v[metric]).sum())} for t, v in vals.items()},
          "paired_over_scenarios": {f"gradient_vs_{t}": tev.paired(vals["gradient"][metric], vals[t][metric])
                                    for t in ("cmaes", "random", "initial")}}
    doc["per_seed"].append(row)
    doc["summary"] = {b: _over_seeds(doc["per_seed"], b, metric) for b in ("equal_evaluations", "equal_wall")}
    doc["wall_s"] = time.perf_counter() - t_all
    with open(args.out + ".tmp", "w") as f:
      json.dump(doc, f, indent=1)
    os.replace(args.out + ".tmp", args.out)
    e = row["equal_evaluations"]["held_out_mean"]
    print(f"seed {seed}: tune {t_tune:.0f} s, evaluate {t_eval:.0f} s; {metric} " +
          ", ".join(f"{t} {e[t][metric]:.4g}" for t in e) +
          (f"; wall budget {row['equal_wall']['budgets']['cmaes']}" if "equal_wall" in row else ""), file=sys.stderr)
  return 0


if __name__ == "__main__":
  sys.exit(main())
