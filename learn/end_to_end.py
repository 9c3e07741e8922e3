"""End-to-end training of the pose map and the compensator through the closed loop (`jax.grad` through MJX).

The loss is the closed-loop stiffness error itself: for a batch of disturbance
scenarios (`jaxtensegrity.scenarios`), the squared relative error between each
excited cycle's ground-truth stiffness (the arm's force over displacement, as in
T3) and its target, plus the squared relative error of the loop's estimate K_hat
against the window's true stiffness. The gradient flows through the scanned loop
(physics, sensors, pose map, compensator, controller), truncated at each control
period, with `jax.checkpoint` on each period so memory grows with the number of
periods, not of steps. Training starts from the supervised networks; both move
jointly (Options.networks), by default only their output layers, and a validation
batch picks the step kept.
"""

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxtensegrity import scenarios
from tendonsim import stats, tuning


def with_params(nets, params):
  """setup.nets with the trainable weights params = {"pose": ..., "comp": ...} in place of their own."""
  return {k: (params[k], nets[k][1]) for k in ("pose", "comp")}


def scenario_loss(params, setup, s, horizon, *, truncate: bool = True, estimate_weight: float = 1.0,
                  control_weight: float = 1.0):
  """One scenario's loss with the networks' weights params {"pose", "comp"} (0 when unexcited or flagged), and its
  metrics: the squared relative stiffness RMSE of the control outcome plus estimate_weight times the squared
  relative error of the closed-loop estimate K_hat against the window's true stiffness (the part of the
  outcome's error that the compensator causes, with a gradient even while the tension sits at its limit).
  setup: a `jaxtensegrity.control.ControlSetup` in the "compensated" mode."""
  met = scenarios.run(setup.replace(nets=with_params(setup.nets, params)), s, horizon, remat=True, truncate=truncate)
  ok = jnp.isfinite(met["stiffness_rel_rmse"]) & ~met["diverged"] & ~met["slack_or_collapse"]
  loss = control_weight * met["stiffness_rel_rmse"] ** 2 + estimate_weight * met["estimate_rel_error"] ** 2
  return jnp.where(ok, loss, 0.0), (met, ok)


NETWORKS = {"both": ("pose", "comp"), "compensator": ("comp",)}


def trainable_labels(params, layers: str, networks: str = "both"):
  """optax.multi_transform labels on params {"pose", "comp"}: "train" on the leaves that move, "freeze" on the others.

  layers: "all" (every weight) or "last" (each trained network's output layer only: 3 x (hidden + 1)
  weights, a far lower-variance problem for noisy closed-loop gradients, which
  keeps the supervised features and re-reads them for the dynamic loop).
  networks: "both" (pose map and compensator, jointly) or "compensator".
  """
  if layers not in ("all", "last"):
    raise ValueError(f"layers: expected 'all' or 'last', got {layers!r}")
  if networks not in NETWORKS:
    raise ValueError(f"networks: expected one of {', '.join(NETWORKS)}, got {networks!r}")

  def label(path, _):
    names = [str(getattr(k, "key", getattr(k, "name", k))) for k in path]
    moving = names[0] in NETWORKS[networks] and (layers == "all" or "out" in names)
    return "train" if moving else "freeze"
  return jax.tree_util.tree_map_with_path(label, params)


@dataclasses.dataclass(frozen=True)
class Options:
  """The end-to-end fine-tuning of the networks and its held-out comparison."""

  steps: int = 24  # optimiser steps
  batch: int = 8  # scenarios per step
  horizon: float = 8.0  # s per scenario
  lr: float = 3e-3
  held_out: int = 320  # held-out scenarios (~85 % have a measurable cycle)
  validation: int = 64  # validation scenarios for early stopping (0: keep the last step)
  eval_every: int = 4  # steps between validations
  layers: str = "last"  # "last" (the output layers) or "all" (`trainable_labels`)
  networks: str = "both"  # "both" (pose map and compensator, jointly) or "compensator" (`trainable_labels`)
  estimate_weight: float = 1.0  # weight of the stiffness-estimate error in the loss
  control_weight: float = 1.0  # weight of the control outcome's error in the loss
  clip: float = 1e3  # per-scenario gradients of this norm or more are dropped (`tendonsim.tuning.robust_mean`)
  truncate: bool = True  # gradients truncated at each control period (`control.closed_loop`)
  seed: int = 0

  def __post_init__(self):
    for name, lo in (("steps", 1), ("batch", 1), ("held_out", 1), ("validation", 0), ("eval_every", 1)):
      if getattr(self, name) < lo:
        raise ValueError(f"{name}: must be >= {lo}, got {getattr(self, name)}")
    for name, v, ok, bound in (("horizon", self.horizon, self.horizon > 0, "> 0 s"), ("lr", self.lr, self.lr > 0, "> 0"),
                               ("estimate_weight", self.estimate_weight, self.estimate_weight >= 0, ">= 0")):
      if not ok:
        raise ValueError(f"{name}: must be {bound}, got {v}")


def train(setup, key, opts: Options = Options(), validation=None, progress=None):
  """Adam on the networks' weights of setup (a "compensated" `ControlSetup`, its gains held) for opts.steps
  steps; a fresh scenario batch each step (drawn from key; no bumps or drift, which belong to the held-out sweep,
  not to the stiffness loss).

  validation: a scenario batch (disjoint from training and held-out) evaluated
  before the first step and every eval_every steps; the weights with the lowest
  mean relative stiffness RMSE on it are returned (early stopping), so the
  supervised start is kept when no step improves on it.
  Returns (params {"pose", "comp"}, history). progress(step, loss, kept, seconds) after each step.
  """
  nets, horizon = setup.nets, opts.horizon

  def per(cp, s, ew, cw):
    return scenario_loss(cp, setup, s, horizon, truncate=opts.truncate, estimate_weight=ew, control_weight=cw)
  grad_fn = jax.jit(jax.vmap(jax.value_and_grad(per, has_aux=True), in_axes=(None, 0, None, None)))
  params = {k: nets[k][0] for k in ("pose", "comp")}
  tx = optax.chain(tuning.robust_mean(max_norm=opts.clip),  # per-scenario gradients of norm >= clip dropped
                   optax.multi_transform({"train": optax.adam(opts.lr), "freeze": optax.set_to_zero()},
                                         trainable_labels(params, opts.layers, opts.networks)))
  opt_state = tx.init(params)
  hist = {"step": [], "loss": [], "kept": [], "seconds": [], "val_step": [], "val_rel_rmse": [], "best_step": 0}
  score = None
  if validation is not None:
    run_val = scenarios.evaluator(setup, horizon)

    def score(cp):  # mean over the runs with a measurable cycle; inf when there is none
      v = run_val(with_params(nets, cp), validation)["stiffness_rel_rmse"]
      v = v[np.isfinite(v)]
      return float(v.mean()) if v.size else float("inf")
    best, best_score = params, score(params)
    hist["val_step"].append(0)
    hist["val_rel_rmse"].append(best_score)
  t0 = time.time()
  ew, cw = jnp.asarray(opts.estimate_weight), jnp.asarray(opts.control_weight)
  for i in range(opts.steps):
    b = training_batch(jax.random.fold_in(key, i), opts.batch, horizon)
    (loss, (_, ok)), g = grad_fn(params, b, ew, cw)
    updates, opt_state = tx.update(g, opt_state, params, ok=ok)
    kept = tuning.kept(opt_state)
    params = optax.apply_updates(params, updates)
    mean_loss = float(jnp.sum(jnp.where(ok, loss, 0.0)) / max(int(jnp.sum(ok)), 1))
    hist["step"].append(i)
    hist["loss"].append(mean_loss)
    hist["kept"].append(int(kept))
    hist["seconds"].append(time.time() - t0)
    if score is not None and ((i + 1) % opts.eval_every == 0 or i + 1 == opts.steps):
      v = score(params)
      hist["val_step"].append(i + 1)
      hist["val_rel_rmse"].append(v)
      if v < best_score:
        best, best_score, hist["best_step"] = params, v, i + 1
    if progress is not None:
      progress(i, mean_loss, int(kept), time.time() - t0)
  if score is None:
    hist["best_step"] = opts.steps
    return params, hist
  return best, hist


training_batch, held_out_batch = scenarios.training_batch, scenarios.held_out_batch  # the scenario sets' home
spread, paired = stats.spread, stats.paired


SPREAD = ("stiffness_rel_rmse", "stiffness_rmse", "estimate_rel_error")


def study(setup, opts: Options, progress=None):
  """`train` from setup's (supervised) compensator, then setup's loop with the supervised and the fine-tuned
  weights on the same held-out scenarios (`held_out_batch`; validation from another key). Returns (fine-tuned
  parameters {"pose", "comp"}, report, held-out metrics before, after)."""
  from tendonsim import progress as progress_
  held = held_out_batch(jax.random.PRNGKey(10_000 + opts.seed), opts.held_out, opts.horizon)
  val = (held_out_batch(jax.random.PRNGKey(20_000 + opts.seed), opts.validation, opts.horizon)
         if opts.validation else None)
  bar = progress_.bar(progress, total=opts.steps, desc="end-to-end", unit="step")
  params, hist = train(setup, jax.random.PRNGKey(opts.seed), opts, validation=val,
                       progress=lambda i, l, k, s: (bar.set_postfix(loss=f"{l:.4g}", kept=k), bar.update(1)))
  bar.close()
  evaluate = scenarios.evaluator(setup, opts.horizon)
  tuned = with_params(setup.nets, params)
  before, after = evaluate(setup.nets, held), evaluate(tuned, held)
  report = {"held_out_scenarios": opts.held_out, "validation_scenarios": opts.validation, "horizon_s": opts.horizon,
            "steps": opts.steps, "batch": opts.batch, "lr": opts.lr, "layers": opts.layers, "networks": opts.networks,
            "estimate_weight": opts.estimate_weight, "best_step": hist["best_step"], "history": hist,
            "held_out_distribution": "amplitude 0-8 mm, 0.15-0.4 Hz, any phase, targets 0.26-0.36 N/mm, new noise "
                                     "seeds, no bumps or drift; runs without a measurable cycle (< 1 mm) drop out",
            "supervised": {k: stats.spread(before[k]) for k in SPREAD},
            "end_to_end": {k: stats.spread(after[k]) for k in SPREAD},
            "paired_difference": stats.paired(after["stiffness_rel_rmse"], before["stiffness_rel_rmse"]),
            "grad_norm_clip": opts.clip, "optimizer": "adam"}
  return params, report, before, after
