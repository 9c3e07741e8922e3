"""End-to-end training of the compensator through the closed loop (`jax.grad` through MJX).

The loss is the closed-loop stiffness error itself: for a batch of disturbance
scenarios (`jaxtensegrity.scenarios`), the squared relative error between each
excited cycle's ground-truth stiffness (the arm's force over displacement, as in
T3) and its target, plus the squared relative error of the loop's estimate K_hat
against the window's true stiffness. The gradient flows through the scanned loop
(physics, sensors, pose map, compensator, controller), truncated at each control
period, with `jax.checkpoint` on each period so memory grows with the number of
periods, not of steps. Training starts from the supervised compensator; by
default only its output layer moves, and a validation batch picks the step kept.
"""

import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxtensegrity import scenarios


def scenario_loss(comp_params, p, p_ctrl, m, sm, s, nets, pose_fn, comp_fn, horizon, gains=None,
                  truncate: bool = True, estimate_weight: float = 1.0, control_weight: float = 1.0):
  """One scenario's loss in mode 2 (0 when unexcited or flagged), and its metrics: the squared relative
  stiffness RMSE of the control outcome plus estimate_weight times the squared relative error of the
  closed-loop estimate K_hat against the window's true stiffness (the part of the outcome's error that
  the compensator causes, with a gradient even while the tension sits at its limit)."""
  nets = {"pose": nets["pose"], "comp": (comp_params, nets["comp"][1])}
  met = scenarios.run(p, p_ctrl, m, sm, s, nets, pose_fn, comp_fn, horizon, 1.0, gains, remat=True,
                      truncate=truncate)
  ok = jnp.isfinite(met["stiffness_rel_rmse"]) & ~met["diverged"] & ~met["slack_or_collapse"]
  loss = control_weight * met["stiffness_rel_rmse"] ** 2 + estimate_weight * met["estimate_rel_error"] ** 2
  return jnp.where(ok, loss, 0.0), (met, ok)


def robust_mean(grads, ok, clip: float):
  """Mean of the per-scenario gradients whose norm is finite and below `clip`.

  Through stick-slip (the Stribeck excess is a negative damping) a scenario's
  gradient can grow by many orders of magnitude within one control period;
  such a gradient says nothing about the mean and is dropped, not rescaled.
  Returns (mean gradient, number kept).
  """
  sq = sum(jnp.sum(g.reshape(g.shape[0], -1) ** 2, axis=1) for g in jax.tree.leaves(grads))
  norm = jnp.sqrt(sq)
  keep = ok & jnp.isfinite(norm) & (norm < clip)
  w = keep / jnp.maximum(jnp.sum(keep), 1)
  mean = jax.tree.map(lambda g: jnp.tensordot(w, jnp.where(keep.reshape((-1,) + (1,) * (g.ndim - 1)), g, 0.0),
                                              axes=1), grads)
  return mean, jnp.sum(keep)


def trainable_labels(params, layers: str):
  """optax.multi_transform labels: "train" on the leaves that move, "freeze" on the others.

  layers: "all" (every weight) or "last" (the output layer only: 3 x (hidden + 1)
  weights, a far lower-variance problem for noisy closed-loop gradients, which
  keeps the supervised features and re-reads them for the dynamic loop).
  """
  if layers not in ("all", "last"):
    raise ValueError(f"layers: expected 'all' or 'last', got {layers!r}")

  def label(path, _):
    names = [str(getattr(k, "key", getattr(k, "name", k))) for k in path]
    return "train" if layers == "all" or "out" in names else "freeze"
  return jax.tree_util.tree_map_with_path(label, params)


def train(p, p_ctrl, m, sm, nets, pose_fn, comp_fn, key, *, steps: int, batch: int, horizon: float,
          lr: float = 1e-3, clip: float = 1e3, gains=None, truncate: bool = True, estimate_weight: float = 1.0,
          control_weight: float = 1.0, layers: str = "last", validation=None, eval_every: int = 10,
          progress=None):
  """Adam on the compensator's weights; a fresh scenario batch each step (drawn from key; no bumps
  or drift, which belong to the held-out sweep, not to the stiffness loss).

  validation: a scenario batch (disjoint from training and held-out) evaluated
  before the first step and every eval_every steps; the weights with the lowest
  mean relative stiffness RMSE on it are returned (early stopping), so the
  supervised start is kept when no step improves on it.
  Returns (comp params, history). progress(step, loss, kept, seconds) after each step.
  """
  def per(cp, s, ew, cw):
    return scenario_loss(cp, p, p_ctrl, m, sm, s, nets, pose_fn, comp_fn, horizon, gains, truncate, ew, cw)
  grad_fn = jax.jit(jax.vmap(jax.value_and_grad(per, has_aux=True), in_axes=(None, 0, None, None)))
  params = nets["comp"][0]
  tx = optax.multi_transform({"train": optax.adam(lr), "freeze": optax.set_to_zero()},
                             trainable_labels(params, layers))
  opt_state = tx.init(params)
  hist = {"step": [], "loss": [], "kept": [], "seconds": [], "val_step": [], "val_rel_rmse": [], "best_step": 0}
  score = None
  if validation is not None:
    run_val = scenarios.evaluator(p, p_ctrl, m, sm, pose_fn, comp_fn, horizon)

    def score(cp):  # mean over the runs with a measurable cycle; inf when there is none
      v = run_val({"pose": nets["pose"], "comp": (cp, nets["comp"][1])}, validation, gains)["stiffness_rel_rmse"]
      v = v[np.isfinite(v)]
      return float(v.mean()) if v.size else float("inf")
    best, best_score = params, score(params)
    hist["val_step"].append(0)
    hist["val_rel_rmse"].append(best_score)
  t0 = time.time()
  ew, cw = jnp.asarray(estimate_weight), jnp.asarray(control_weight)
  for i in range(steps):
    b = training_batch(jax.random.fold_in(key, i), batch, horizon)
    (loss, (_, ok)), g = grad_fn(params, b, ew, cw)
    g, kept = robust_mean(g, ok, clip)
    updates, opt_state = tx.update(g, opt_state, params)
    params = optax.apply_updates(params, updates)
    mean_loss = float(jnp.sum(jnp.where(ok, loss, 0.0)) / max(int(jnp.sum(ok)), 1))
    hist["step"].append(i)
    hist["loss"].append(mean_loss)
    hist["kept"].append(int(kept))
    hist["seconds"].append(time.time() - t0)
    if score is not None and ((i + 1) % eval_every == 0 or i + 1 == steps):
      v = score(params)
      hist["val_step"].append(i + 1)
      hist["val_rel_rmse"].append(v)
      if v < best_score:
        best, best_score, hist["best_step"] = params, v, i + 1
    if progress is not None:
      progress(i, mean_loss, int(kept), time.time() - t0)
  if score is None:
    hist["best_step"] = steps
    return params, hist
  return best, hist


def training_batch(key, n: int, horizon: float):
  """Respiratory disturbances of 3-8 mm at 0.15-0.4 Hz with random phase, targets and noise."""
  s = scenarios.draw(key, n, horizon)
  amp = 0.003 + 0.005 * jax.random.uniform(jax.random.fold_in(key, 99), (n,), jnp.float32).astype(s.amplitude.dtype)
  z = jnp.zeros(n)
  return s.replace(amplitude=amp, bump_height=z, drift=z)


def held_out_batch(key, n: int, horizon: float):
  """The comparison's disturbances: amplitudes over the whole 0-8 mm, 0.15-0.4 Hz, any phase, new targets
  and noise seeds, no bumps or drift. Runs below ~1 mm have no cycle wide enough to measure
  (`control.cycle_stiffness`) and drop out of the statistics (the report gives n)."""
  s = scenarios.draw(key, n, horizon)
  z = jnp.zeros(n)
  return s.replace(bump_height=z, drift=z)


def spread(values) -> dict:
  """Mean, standard deviation, median and 90th percentile over the finite values."""
  v = np.asarray(values, dtype=float)
  v = v[np.isfinite(v)]
  if v.size == 0:
    return {"n": 0, "mean": None, "std": None, "median": None, "p90": None}
  return {"n": int(v.size), "mean": float(v.mean()), "std": float(v.std()), "median": float(np.median(v)),
          "p90": float(np.percentile(v, 90))}


def paired(new, old) -> dict:
  """`spread` of new - old over the scenarios where both are finite, and the fraction where new is lower (improved)."""
  d = np.asarray(new, dtype=float) - np.asarray(old, dtype=float)
  ok = np.isfinite(d)
  return {**spread(d), "fraction_improved": float(np.mean(d[ok] < 0)) if ok.any() else None}
