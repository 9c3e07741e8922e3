"""Summary JSON, Markdown report and before/after plot of `tendonsim design` (both mechanisms)."""

import dataclasses

import numpy as np


def summary(args, params_name, target, res, seconds) -> dict:
  pr, run = res["problem"], res["run"]
  return {
      "mechanism": args.mechanism, "params": params_name, "target": dataclasses.asdict(target),
      "robust_draws": args.robust, "seed": args.seed, "budget": args.budget, "optimiser": run.method,
      "message": run.message, "evaluations": run.evaluations, "stages": list(run.stages), "reached": res["reached"],
      "stationarity": res["stationarity"], "starts": res["starts"], "stiffness_floor": res.get("stiffness_floor"),
      "reached_at_evaluation": res["reached_at"], "seconds": seconds,
      "variables": {n: {"units": u, "params": float(v), "before": float(a), "after": float(b), "lo": float(lo),
                        "hi": float(hi)}
                    for n, u, v, a, b, lo, hi in zip(pr.names, pr.units, res["set_vector"], pr.start, run.z, pr.lo,
                                                     pr.hi)},
      "before_is": "the optimiser's default start: the parameter set's values ('params'), moved where the problem says "
                   "(the gripper's b to at least B_START)",
      "metrics_before": res["before"], "metrics_after": res["after"],
      "constraints_after": res["constraints_after"], "active_set": res["active"],
      "objective_before": float(pr.value(pr.start)[0]), "objective_after": run.f,
      "chosen_start": next((r["start"] for r in res["starts"] if r.get("chosen")), "default"),
      "cam_round_trip_max_rel_err": {k: v["round_trip_max_rel_err"] for k, v in res.get("cams", {}).items()},
  }


def _fmt(v):
  if isinstance(v, list):
    return "[" + ", ".join(_fmt(x) for x in v) + "]"
  return f"{v:.4g}" if isinstance(v, float) else str(v)


def markdown(s: dict) -> str:
  lines = [f"# Design optimisation: {s['mechanism']}", "",
           f"Start: `{s['params']}`; optimiser {s['optimiser']}, {s['evaluations']} evaluations in {s['seconds']:.1f} s "
           f"({s['message']}). Target {'reached' if s['reached'] else 'NOT reached'}"
           + (f" first at evaluation {s['reached_at_evaluation']}." if s["reached_at_evaluation"] else "."),
           f"Objective {s['objective_before']:.4g} -> {s['objective_after']:.4g}. Robust draws: {s['robust_draws']}. "
           f"Stationarity (KKT residual relative to the objective's gradient, 0 at a local optimum): "
           f"{s['stationarity']['residual']:.2g}.", "",
           "## Starts", "", "| start | reached | objective | largest g | evaluations | finished by |", "|---|---|---|---|---|---|"]
  lines += [f"| {r['start']} | {'yes' if r['reached'] else 'no'} | {r['objective']:.4g} | {r['max_constraint']:.2g} | "
            f"{r['evaluations']} | {r['method']} |" for r in s["starts"]]
  if s.get("stiffness_floor") and not s["stiffness_floor"]["reachable"]:
    fl = s["stiffness_floor"]
    lines += ["", f"**Target unreachable** where the floor lies above its soft end: the lowest stiffness at the low "
              f"tension that any design in the bounds reaches with every constraint met is {fl['floor']:.1f} N/m "
              f"(KKT residual {fl['kkt_residual']:.1g}; binding: "
              + ", ".join(f"{k} ({v:.3g})" for k, v in fl["binding"].items()) + ")."]
  lines += ["",
           "## Target", "", "```", str(s["target"]), "```", "",
           "## Design variables", "", f"The result comes from the {s['chosen_start']} start.", "",
           "| variable | units | parameter set | start | after | bounds |", "|---|---|---|---|---|---|"]
  lines += [f"| {n} | {v['units']} | {v['params']:.5g} | {v['before']:.5g} | {v['after']:.5g} | "
            f"{v['lo']:.3g} - {v['hi']:.3g} |" for n, v in s["variables"].items()]
  lines += ["", "## Metrics", "", "| metric | before | after |", "|---|---|---|"]
  lines += [f"| {k} | {_fmt(s['metrics_before'][k])} | {_fmt(v)} |" for k, v in s["metrics_after"].items()]
  lines += ["", "## Constraints at the optimum (g <= 0 met, relative to the limit)", "", "| constraint | g |", "|---|---|"]
  lines += [f"| {k} | {v:.4g} |" for k, v in s["constraints_after"].items()]
  lines += ["", "## Active set", "", "Multiplier: the objective's decrease per unit relaxation of g (SLSQP's Lagrange "
            "multiplier); bounds are listed without one.", "", "| binding | g | multiplier |", "|---|---|---|"]
  mult = lambda r: "-" if r["multiplier"] is None else f"{r['multiplier']:.3g}"
  lines += [f"| {r['constraint']} | {r['g']:.2g} | {mult(r)} |" for r in s["active_set"]]
  if s["cam_round_trip_max_rel_err"]:
    lines += ["", "## Cam contour", "", "cam_contour.csv (x, y in mm) read back through the independent force route "
              "(roller envelope and virtual work, `springs.cam_force_geometric`): largest relative force error "
              + ", ".join(f"{k} {100 * v:.2f} %" for k, v in s["cam_round_trip_max_rel_err"].items()) + "."]
  return "\n".join(lines) + "\n"


def plot(path, mechanism, target, res) -> None:
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  curves = res["curves"]
  fig, axes = plt.subplots(1, len(curves), figsize=(4.5 * len(curves), 3.6))
  for ax, c in zip(np.atleast_1d(axes), curves):
    for name, (x, y) in c["series"].items():
      ax.plot(x, y, "o-" if len(x) < 30 else "-", ms=3, label=name)
    if c["target"] is not None:
      tx, ty = c["target"]
      ax.plot(tx, ty, "k*", ms=10, label="target")
    ax.set_title(c["title"]); ax.set_xlabel(c["xlabel"]); ax.set_ylabel(c["ylabel"]); ax.legend(fontsize=8)
  fig.suptitle(f"tendonsim design --mechanism {mechanism}: before / after")
  fig.tight_layout()
  fig.savefig(path, dpi=110)
  plt.close(fig)
