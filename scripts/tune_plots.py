"""The plots of `tendonsim tune`: the tuners' training curves and the held-out results, one function per mechanism
(PLOTS), each returning the command's summary line."""

import numpy as np

from tendonsim.scripts.plots import _save, tune_curves  # sets the headless backend

NAMES = ("initial", "gradient", "random", "cmaes")  # the gripper's gain sets, jaxgripper.tune.GAIN_SETS


def gripper_curves(path, hist_grad, hist_rand, held, title, hist_cma=None) -> None:
  """Minibatch loss over closed-loop evaluations for the tuners; held-out loss terms per gain set."""
  import matplotlib.pyplot as plt

  from jaxgripper import tune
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
  if hist_cma is not None:
    cl = np.asarray(hist_cma["loss"], float)
    a.plot(hist_cma["evaluations"], np.where(np.isfinite(cl), cl, np.nan), "+", color="C2", ms=5,
           label="CMA-ES: each candidate")
  a.set_xlabel("closed-loop scenario evaluations")
  a.set_ylabel("training loss (minibatch mean)")
  a.grid(alpha=0.3)
  a.legend(fontsize=7)
  terms = (("loss_force", 1.0, "force"), ("loss_q2", tune.W_Q2, "q2 drift"), ("loss_stiffen", tune.W_ST, "stiffening"),
           ("loss_lost", tune.W_LOST, "letting go"), ("loss_slip", tune.W_SLIP, "sliding out"))
  names = [n for n in NAMES if n in held]
  x = np.arange(len(names))
  bottom = np.zeros(len(names))
  for k, w, label in terms:
    v = np.array([w * held[n][k]["mean"] for n in names])
    b.bar(x, v, bottom=bottom, label=label)
    bottom += v
  b.errorbar(x, [held[n]["loss"]["mean"] for n in names],
             yerr=[held[n]["loss"]["std"] / np.sqrt(held[n]["n"] - held[n]["diverged"]) for n in names],
             fmt="none", color="k", capsize=4, label="mean +- s.e.")
  b.set_xticks(x, names)
  b.set_ylabel("held-out loss (mean, by term)")
  b.legend(fontsize=7)
  b.grid(alpha=0.3, axis="y")
  fig.suptitle(title, fontsize=9)
  fig.tight_layout()
  _save(fig, path)



def gripper(path, doc) -> str:
  m, held = doc["meta"], doc["held_out"]
  budget = doc["evaluations"]["budget"]
  gripper_curves(path, doc["history"]["gradient"], doc["history"]["random"], held,
                 f"gripper gain tuning: {budget} training evaluations each, {m['held_out']} held-out scenarios, "
                 f"{m['horizon_s']:g} s, object " + ("let go after the grasp" if m.get("release") else
                                                     "held by the set-up"), doc["history"].get("cmaes"))
  L = {n: held[n]["loss"]["mean"] for n in NAMES if n in held}
  w = m["wall_time_s"]
  return (f"held-out loss (mean over {m['held_out']}) initial {L['initial']:.4g}, gradient {L['gradient']:.4g}, "
          f"random search {L['random']:.4g}" + (f", CMA-ES {L['cmaes']:.4g}" if "cmaes" in L else "") +
          f"; {budget} evaluations each; {w['gradient_s']:.0f} s gradient, {w['random_s']:.0f} s random search, "
          + (f"{w['cmaes_s']:.0f} s CMA-ES, " if "cmaes_s" in w else "") + f"{w['held_out_s']:.0f} s held-out")


def tensegrity(path, doc) -> str:
  tune_curves(path, doc)
  fmt = lambda d: "no measurable scenario" if d["mean"] is None else f"{d['mean']:.4f}"
  line = ", ".join(f"{k} {fmt(v['stiffness_rel_rmse'])}" for k, v in doc["held_out"].items())
  return f"held-out relative stiffness RMSE (mean over {doc['meta']['held_out']}): {line}"


PLOTS = {"gripper": gripper, "tensegrity": tensegrity}
