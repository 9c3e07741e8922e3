"""Minibatch training of an `MLP` (Adam(W), cosine-decayed learning rate) and its error statistics.

The loss is the mean squared error in normalised output units, so that
outputs of different scale weigh alike. Shuffling is drawn from `seed` and the
epoch index only, so the same seed gives the same weights on the same
machine, and a run resumed from a checkpoint continues bit for bit.
"""

import dataclasses
import functools
import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import nnx

from tendonsim.learn import nets
from tendonsim.errors import InputError

LR_FLOOR = 0.01  # the cosine schedule ends at LR_FLOOR * lr


def optimizer(lr: float, total_steps: int, weight_decay: float = 0.0) -> optax.GradientTransformation:
  """AdamW with a cosine decay from lr to LR_FLOOR * lr over total_steps; decay on kernels only."""
  schedule = optax.cosine_decay_schedule(lr, max(total_steps, 1), alpha=LR_FLOOR)
  return optax.adamw(schedule, weight_decay=weight_decay, mask=_kernels)


def _kernels(params):
  return jax.tree_util.tree_map_with_path(
      lambda path, _: any(getattr(k, "key", None) == "kernel" for k in path), params)


def _loss(graphdef, params, rest, x, yn):
  return jnp.mean((nnx.merge(graphdef, params, rest).normalised(x) - yn) ** 2)


@functools.lru_cache(maxsize=16)
def _programs(graphdef, lr: float, weight_decay: float, total_steps: int, stacked: bool = False):
  """The optimiser and the jitted epoch and loss, shared by fits of the same network and settings. stacked: the
  epoch and loss vmapped over a leading axis of networks (params, opt_state, rest, x, yn), one shuffle for all."""
  tx = optimizer(lr, total_steps, weight_decay)

  def epoch(params, opt_state, rest, x, yn, order):  # order: (steps, batch) int32 rows of x
    def step(carry, rows):
      params, opt_state = carry
      loss, grads = jax.value_and_grad(_loss, argnums=1)(graphdef, params, rest, x[rows], yn[rows])
      updates, opt_state = tx.update(grads, opt_state, params)
      return (optax.apply_updates(params, updates), opt_state), loss
    (params, opt_state), losses = jax.lax.scan(step, (params, opt_state), order)
    return params, opt_state, jnp.mean(losses)

  loss = functools.partial(_loss, graphdef)
  if stacked:
    return tx, jax.jit(jax.vmap(epoch, in_axes=(0, 0, 0, 0, 0, None))), jax.jit(jax.vmap(loss))
  return tx, jax.jit(epoch), jax.jit(loss)


def _check(name: str, value, ok: bool, want: str):
  if not ok:
    raise InputError(f"training '{name}': expected {want}, got {value!r}")


def _like(template, given):
  """`given` (an optimiser state, or its leaves as restored from a checkpoint) in the structure of `template`."""
  want, got = jax.tree.leaves(template), jax.tree.leaves(given)
  if len(want) != len(got) or any(np.shape(a) != np.shape(b) for a, b in zip(want, got)):
    raise InputError("training 'opt_state': does not match this network and optimiser (different size or settings)")
  return jax.tree.unflatten(jax.tree.structure(template),
                            [jnp.asarray(b, dtype=jnp.asarray(a).dtype) for a, b in zip(want, got)])


@dataclasses.dataclass(frozen=True)
class FitOptions:
  """A training run's options (`fit`, `fit_stacked`)."""

  epochs: int
  batch_size: int
  lr: float
  seed: int
  val_fraction: float = 0.1  # samples held out (drawn by seed)
  weight_decay: float = 0.0  # AdamW's


def fit(model: nets.MLP, x, y, options: FitOptions, *, progress: Callable[[int, float, float], Any] | None = None,
        opt_state: Any = None, start_epoch: int = 0, on_epoch: Callable[[int, Any], Any] | None = None) -> dict:
  """Trains `model` in place on x (n, in_dim) -> y (n, out_dim) by `options`; returns the history.

  A fraction val_fraction of the samples (drawn by seed) is held out. Each
  epoch runs n_train // batch_size steps on a fresh shuffle; the remainder of
  that shuffle sits the epoch out. After each epoch `progress(epoch, train_loss,
  val_loss)` and `on_epoch(epoch, opt_state)` are called (epoch 0-based, so
  epoch + 1 epochs are done; val_loss is NaN without a held-out set).
  To resume, pass the saved opt_state (or its leaves) and start_epoch = epochs
  already done, with the same x, y, epochs, batch_size, lr, seed and weight_decay.
  """
  epochs, batch_size, lr, seed = options.epochs, options.batch_size, options.lr, options.seed
  val_fraction, weight_decay = options.val_fraction, options.weight_decay
  cfg = model.config
  x, y = nets.check_data(cfg, x, y)
  _check("epochs", epochs, isinstance(epochs, int) and epochs >= 1, "an integer >= 1")
  _check("batch_size", batch_size, isinstance(batch_size, int) and batch_size >= 1, "an integer >= 1")
  _check("lr", lr, isinstance(lr, (int, float)) and math.isfinite(lr) and lr > 0, "a number > 0")
  _check("seed", seed, isinstance(seed, int) and seed >= 0, "an integer >= 0")
  _check("val_fraction", val_fraction, 0 <= val_fraction < 1, "a number in [0, 1)")
  _check("weight_decay", weight_decay, math.isfinite(weight_decay) and weight_decay >= 0, "a number >= 0")
  _check("start_epoch", start_epoch, isinstance(start_epoch, int) and 0 <= start_epoch <= epochs,
         f"an integer in [0, {epochs}]")

  n = x.shape[0]
  perm = np.random.default_rng([seed, 0]).permutation(n)
  n_val = 0 if val_fraction == 0 else min(max(1, round(val_fraction * n)), n - 1)
  val_idx, train_idx = np.sort(perm[:n_val]), np.sort(perm[n_val:])
  bs = min(batch_size, train_idx.size)
  steps = train_idx.size // bs

  dt = model.x_mean[...].dtype
  y_mean, y_std = np.asarray(model.y_mean[...], np.float64), np.asarray(model.y_std[...], np.float64)
  yn = (y - y_mean) / y_std
  xt, yt = jnp.asarray(x[train_idx], dt), jnp.asarray(yn[train_idx], dt)
  xv, yv = jnp.asarray(x[val_idx], dt), jnp.asarray(yn[val_idx], dt)

  graphdef, params, rest = nnx.split(model, nnx.Param, ...)
  tx, run_epoch, loss = _programs(graphdef, float(lr), float(weight_decay), epochs * steps)
  opt_state = tx.init(params) if opt_state is None else _like(tx.init(params), opt_state)

  history = dict(epoch=[], train_loss=[], val_loss=[], val_indices=val_idx.tolist(),
                 n_train=int(train_idx.size), n_val=int(n_val), batch_size=int(bs),
                 steps_per_epoch=int(steps), lr=float(lr), weight_decay=float(weight_decay), seed=int(seed))
  for epoch in range(start_epoch, epochs):
    order = np.random.default_rng([seed, 1, epoch]).permutation(train_idx.size)[:steps * bs]
    params, opt_state, train_loss = run_epoch(params, opt_state, rest, xt, yt,
                                              jnp.asarray(order.reshape(steps, bs), jnp.int32))
    nnx.update(model, params)
    train_loss = float(train_loss)
    val_loss = float(loss(params, rest, xv, yv)) if n_val else math.nan
    history["epoch"].append(epoch)
    history["train_loss"].append(train_loss)
    history["val_loss"].append(val_loss)
    if progress is not None:
      progress(epoch, train_loss, val_loss)
    if on_epoch is not None:
      on_epoch(epoch, opt_state)
  return history


def evaluate(model: nets.MLP, x, y) -> dict:
  """Errors of model(x) against y in physical units: RMSE overall and per output, max |error|, n."""
  x, y = nets.check_data(model.config, x, y)
  err = np.asarray(model(x), dtype=np.float64) - y
  return dict(rmse=float(np.sqrt(np.mean(err ** 2))),
              rmse_per_dim=[float(v) for v in np.sqrt(np.mean(err ** 2, axis=0))],
              max_abs=float(np.max(np.abs(err))),
              max_abs_per_dim=[float(v) for v in np.max(np.abs(err), axis=0)],
              n=int(x.shape[0]))


def fit_stacked(models: list, x, y, options: FitOptions) -> dict:
  """Trains each of `models` (networks of one config, each normalised on its own data) in place on its own data,
  x (P, n, in_dim) -> y (P, n, out_dim), in one program vmapped over the P networks: per network what `fit` does
  with the same seed (the same held-out rows, shuffles and steps for all), up to the last bits that vmap moves.
  Returns the history: per epoch the (P,) train and held-out losses."""
  if not models:
    raise InputError("training: fit_stacked needs at least one network")
  epochs, batch_size, lr, seed = options.epochs, options.batch_size, options.lr, options.seed
  val_fraction, weight_decay = options.val_fraction, options.weight_decay
  cfg = models[0].config
  x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
  if x.ndim != 3 or y.ndim != 3 or x.shape[0] != len(models) or y.shape[:2] != x.shape[:2]:
    raise InputError(f"training: expected x (P, n, in_dim) and y (P, n, out_dim) for P = {len(models)} networks, "
                     f"got {list(x.shape)} and {list(y.shape)}")
  for m, xi, yi in zip(models, x, y):
    if m.config != cfg:
      raise InputError(f"training: fit_stacked takes networks of one config, got {m.config} and {cfg}")
    nets.check_data(cfg, xi, yi)
  _check("epochs", epochs, isinstance(epochs, int) and epochs >= 1, "an integer >= 1")
  _check("batch_size", batch_size, isinstance(batch_size, int) and batch_size >= 1, "an integer >= 1")
  _check("seed", seed, isinstance(seed, int) and seed >= 0, "an integer >= 0")
  _check("val_fraction", val_fraction, 0 <= val_fraction < 1, "a number in [0, 1)")

  n = x.shape[1]
  perm = np.random.default_rng([seed, 0]).permutation(n)  # as `fit`
  n_val = 0 if val_fraction == 0 else min(max(1, round(val_fraction * n)), n - 1)
  val_idx, train_idx = np.sort(perm[:n_val]), np.sort(perm[n_val:])
  bs = min(batch_size, train_idx.size)
  steps = train_idx.size // bs

  dt = models[0].x_mean[...].dtype
  y_mean = np.stack([np.asarray(m.y_mean[...], np.float64) for m in models])[:, None]
  y_std = np.stack([np.asarray(m.y_std[...], np.float64) for m in models])[:, None]
  yn = (y - y_mean) / y_std
  xt, yt = jnp.asarray(x[:, train_idx], dt), jnp.asarray(yn[:, train_idx], dt)
  xv, yv = jnp.asarray(x[:, val_idx], dt), jnp.asarray(yn[:, val_idx], dt)

  parts = [nnx.split(m, nnx.Param, ...) for m in models]
  graphdef = parts[0][0]
  params = jax.tree.map(lambda *a: jnp.stack(a), *[q[1] for q in parts])
  rest = jax.tree.map(lambda *a: jnp.stack(a), *[q[2] for q in parts])
  tx, run_epoch, loss = _programs(graphdef, float(lr), float(weight_decay), epochs * steps, stacked=True)
  opt_state = jax.vmap(tx.init)(params)
  history = dict(epoch=[], train_loss=[], val_loss=[], val_indices=val_idx.tolist(), n_train=int(train_idx.size),
                 n_val=int(n_val), batch_size=int(bs), steps_per_epoch=int(steps), lr=float(lr),
                 weight_decay=float(weight_decay), seed=int(seed))
  for epoch in range(epochs):
    order = np.random.default_rng([seed, 1, epoch]).permutation(train_idx.size)[:steps * bs]
    params, opt_state, train_loss = run_epoch(params, opt_state, rest, xt, yt,
                                              jnp.asarray(order.reshape(steps, bs), jnp.int32))
    history["epoch"].append(epoch)
    history["train_loss"].append(np.asarray(train_loss, float).tolist())
    history["val_loss"].append(np.asarray(loss(params, rest, xv, yv), float).tolist() if n_val else None)
  for i, m in enumerate(models):
    nnx.update(m, jax.tree.map(lambda a: a[i], params))
  return history
