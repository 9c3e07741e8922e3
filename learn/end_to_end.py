"""End-to-end training of the compensator through the closed loop (`jax.grad` through MJX).

The loss is the closed-loop stiffness error itself: for a batch of disturbance
scenarios (`jaxtensegrity.scenarios`), the mean squared relative error between
each excited cycle's ground-truth stiffness (the arm's force over displacement,
as in T3) and its target. The gradient flows through the scanned loop (physics,
sensors, pose map, compensator, controller), with `jax.checkpoint` on each
control period so memory grows with the number of periods, not of steps.
Training starts from the supervised compensator; only its weights move.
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


def train(p, p_ctrl, m, sm, nets, pose_fn, comp_fn, key, *, steps: int, batch: int, horizon: float,
          lr: float = 1e-3, clip: float = 1e3, gains=None, truncate: bool = True, estimate_weight: float = 1.0,
          control_weight: float = 1.0, progress=None):
  """Adam on the compensator's weights; a fresh scenario batch each step (drawn from key; no bumps
  or drift, which belong to the held-out sweep, not to the stiffness loss).

  Returns (comp params, history). progress(step, loss, kept, seconds) after each step.
  """
  def per(cp, s):
    return scenario_loss(cp, p, p_ctrl, m, sm, s, nets, pose_fn, comp_fn, horizon, gains, truncate,
                         estimate_weight, control_weight)
  grad_fn = jax.jit(jax.vmap(jax.value_and_grad(per, has_aux=True), in_axes=(None, 0)))
  tx = optax.adam(lr)
  params = nets["comp"][0]
  opt_state = tx.init(params)
  hist = {"step": [], "loss": [], "kept": [], "seconds": []}
  t0 = time.time()
  for i in range(steps):
    b = training_batch(jax.random.fold_in(key, i), batch, horizon)
    (loss, (_, ok)), g = grad_fn(params, b)
    g, kept = robust_mean(g, ok, clip)
    updates, opt_state = tx.update(g, opt_state, params)
    params = optax.apply_updates(params, updates)
    mean_loss = float(jnp.sum(jnp.where(ok, loss, 0.0)) / max(int(jnp.sum(ok)), 1))
    hist["step"].append(i)
    hist["loss"].append(mean_loss)
    hist["kept"].append(int(kept))
    hist["seconds"].append(time.time() - t0)
    if progress is not None:
      progress(i, mean_loss, int(kept), time.time() - t0)
  return params, hist


def training_batch(key, n: int, horizon: float):
  """Respiratory disturbances of 3-8 mm at 0.15-0.4 Hz with random phase, targets and noise."""
  s = scenarios.draw(key, n, horizon)
  amp = 0.003 + 0.005 * jax.random.uniform(jax.random.fold_in(key, 99), (n,), jnp.float32).astype(s.amplitude.dtype)
  z = jnp.zeros(n)
  return s.replace(amplitude=amp, bump_height=z, drift=z)


def evaluate(p, p_ctrl, m, sm, nets, pose_fn, comp_fn, scen, horizon: float, chunk: int = 64, gains=None):
  """Per-scenario metrics of mode 2 over a held-out batch, in chunks (NumPy arrays)."""
  run = jax.jit(jax.vmap(lambda s: scenarios.run(p, p_ctrl, m, sm, s, nets, pose_fn, comp_fn, horizon, 1.0,
                                                 gains)))
  n = scen.amplitude.shape[0]
  out = []
  for i in range(0, n, chunk):
    part = jax.tree.map(lambda x: x[i:i + chunk], scen)
    got = run(part)
    out.append(jax.tree.map(np.asarray, got))
  return {k: np.concatenate([o[k] for o in out]) for k in out[0]}


def spread(values) -> dict:
  """Mean, standard deviation, median and 90th percentile over the finite values."""
  v = np.asarray(values, dtype=float)
  v = v[np.isfinite(v)]
  if v.size == 0:
    return {"n": 0, "mean": None, "std": None, "median": None, "p90": None}
  return {"n": int(v.size), "mean": float(v.mean()), "std": float(v.std()), "median": float(np.median(v)),
          "p90": float(np.percentile(v, 90))}
