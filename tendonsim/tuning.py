"""The tuner core both mechanisms use: a robust mean of per-scenario gradients (an optax transform), descent on
log-gains over minibatches, a (1+lambda) evolution strategy and CMA-ES (pycma, `cmaes`) spending the same
closed-loop evaluations (one evaluation: one scenario's closed-loop run, with or without its gradient).

A mechanism supplies the closed loop: `value_and_grads(z, idx) -> (loss (b,), ok (b,), grads (b, k))` for the
descent and `loss(z, idx) -> float` for the evolution strategies, z the log-gains and idx the minibatch's scenario
indices. No core knows the mechanism.
"""

import dataclasses
import time
from typing import Callable, Iterable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax


class RobustMeanState(NamedTuple):
  kept: jax.Array  # () int32, rows kept at the last update


def keep_rows(norms, ok, max_norm: float | None = None, median_factor: float | None = None):
  """(batch,) bool: rows that are ok, with a finite gradient norm below max_norm and at most median_factor times
  the median norm of the other kept rows."""
  keep = ok & jnp.isfinite(norms)
  if max_norm is not None:
    keep = keep & (norms < max_norm)
  if median_factor is not None:
    med = jnp.nanmedian(jnp.where(keep, norms, jnp.nan))
    keep = keep & (norms <= median_factor * jnp.maximum(med, 1e-12))
  return keep


def robust_mean(max_norm: float | None = None, median_factor: float | None = None):
  """Reduces per-scenario gradients (every leaf with a leading batch axis) to their mean over the kept rows
  (`keep_rows`; the extra argument `ok` (batch,) bool marks the rows whose loss counts).

  Through stick-slip or near a switch between two grasp equilibria a scenario's gradient can be orders of
  magnitude above the rest; such a gradient says nothing about the mean and is dropped, not rescaled. With no
  row kept the mean is zero. The state's `kept` counts the rows kept. Chain it before the optimiser:
  `optax.chain(robust_mean(max_norm=1e3), optax.adam(lr))`.
  """
  def init_fn(params):
    del params
    return RobustMeanState(kept=jnp.zeros((), jnp.int32))

  def update_fn(updates, state, params=None, *, ok, **extra):
    del state, params, extra
    sq = sum(jnp.sum(g.reshape(g.shape[0], -1) ** 2, axis=1) for g in jax.tree.leaves(updates))
    keep = keep_rows(jnp.sqrt(sq), jnp.asarray(ok, bool), max_norm, median_factor)
    w = keep / jnp.maximum(jnp.sum(keep), 1)
    mean = jax.tree.map(lambda g: jnp.tensordot(w, jnp.where(keep.reshape((-1,) + (1,) * (g.ndim - 1)), g, 0.0),
                                                axes=1), updates)
    return mean, RobustMeanState(kept=jnp.sum(keep).astype(jnp.int32))

  return optax.GradientTransformationExtraArgs(init_fn, update_fn)


def kept(opt_state) -> int:
  """Rows kept by the `robust_mean` stage of a chained optimiser state at its last update."""
  return int(next(s for s in opt_state if isinstance(s, RobustMeanState)).kept)


def minibatches(n: int, batch: int, count: int, seed: int) -> list[np.ndarray]:
  """`count` index sets of `batch` distinct scenarios of n: successive slices of seeded permutations."""
  if not 1 <= batch <= n:
    raise ValueError(f"batch: must be in [1, {n}] (the training scenarios), got {batch}")
  rng = np.random.default_rng(seed)
  out, perm = [], np.empty(0, int)
  while len(out) < count:
    if perm.size < batch:
      perm = rng.permutation(n)
    out.append(perm[:batch])
    perm = perm[batch:]
  return out


def descend(value_and_grads: Callable, z0, batches: Iterable, tx, *, project: Callable | None = None,
            spent: int = 0, progress=None):
  """Descent on the log-gains z with the optax transform tx (`robust_mean` chained before the optimiser), one
  step per minibatch of `batches`; project(z) after each step (a projected gradient step). spent: evaluations
  already used (screening). Returns (z, history: cumulative evaluations, the minibatch's mean loss over its ok
  rows at the z before the step, rows used, seconds, log-gains from z0 on). progress(step, loss) after each."""
  project = (lambda z: z) if project is None else project
  z = jnp.asarray(z0)
  state = tx.init(z)
  hist = {"evaluations": [], "loss": [], "used": [], "seconds": [], "log_gains": [np.asarray(z).tolist()]}
  t0 = time.perf_counter()
  for i, idx in enumerate(batches):
    loss, ok, g = value_and_grads(z, idx)
    ok = jnp.asarray(ok, bool)
    upd, state = tx.update(g, state, z, ok=ok)
    z = project(optax.apply_updates(z, upd))
    spent += len(idx)
    hist["evaluations"].append(spent)
    hist["loss"].append(float(jnp.sum(jnp.where(ok, loss, 0.0)) / jnp.maximum(jnp.sum(ok), 1)))
    hist["used"].append(kept(state))
    hist["seconds"].append(time.perf_counter() - t0)
    hist["log_gains"].append(np.asarray(z).tolist())
    if progress is not None:
      progress(i, hist["loss"][-1])
  return z, hist


def generations(budget: int, batch: int, population: int) -> list[int]:
  """Candidates per generation of `evolve` (incumbent included): `budget` evaluations of minibatches of `batch`
  in generations of `population`; a last generation of one (the incumbent alone) joins the one before."""
  if budget < batch or budget % batch:
    raise ValueError(f"budget: must be a positive multiple of batch = {batch}, got {budget}")
  if population < 2:
    raise ValueError(f"population: must be >= 2 (the incumbent and a candidate), got {population}")
  runs = budget // batch
  if runs < 2:
    raise ValueError(f"budget: {budget} evaluations are one minibatch, the incumbent alone; need >= {2 * batch}")
  q, r = divmod(runs, population)
  gens = [population] * q + ([r] if r else [])
  if gens[-1] == 1:
    gens[-2] += 1
    gens.pop()
  return gens


def evolve(loss: Callable, z0, sizes: list[int], batches: Iterable, rng: np.random.Generator, *, sigma: float,
           project: Callable | None = None, progress=None):
  """(1+lambda) evolution strategy on the log-gains: each generation takes the next minibatch of `batches` (drawn
  lazily, before its candidates), evaluates on it the incumbent and sizes[k] - 1 candidates incumbent +
  sigma N(0, I) (projected), and keeps the best (the incumbent on ties). sigma grows by 1.5 after a generation a
  candidate won and shrinks by 0.7 otherwise. Returns (z, history: cumulative evaluations and loss of each
  candidate, the incumbent's loss and evaluations after each generation, seconds, sigma, log-gains)."""
  project = (lambda z: z) if project is None else project
  z = project(np.asarray(z0))
  hist = {"evaluations": [], "loss": [], "incumbent_loss": [], "incumbent_evaluations": [], "seconds": [],
          "sigma": [], "log_gains": [np.asarray(z).tolist()]}
  used, t0 = 0, time.perf_counter()
  for k, (size, idx) in enumerate(zip(sizes, batches)):
    cands = [z] + [project(z + sigma * rng.standard_normal(z.shape[0])) for _ in range(size - 1)]
    losses = []
    for c in cands:
      losses.append(loss(c, idx))
      used += len(idx)
      hist["evaluations"].append(used)
      hist["loss"].append(losses[-1])
    best = int(np.argmin(losses))
    sigma = sigma * (1.5 if best > 0 else 0.7)
    z = cands[best]
    hist["incumbent_loss"].append(losses[best])
    hist["incumbent_evaluations"].append(used)
    hist["seconds"].append(time.perf_counter() - t0)
    hist["sigma"].append(sigma)
    hist["log_gains"].append(np.asarray(z).tolist())
    if progress is not None:
      progress(k, losses[best])
  return z, hist


def cma_popsize(k: int) -> int:
  """pycma's default population for k parameters: 4 + floor(3 ln k)."""
  return 4 + int(3 * np.log(k))


def cma_generations(budget: int, batch: int, popsize: int) -> list[int]:
  """Candidates per generation of `cmaes`: budget // batch candidates of `batch` evaluations each, in generations
  of `popsize`, the last one smaller where popsize does not divide them (a rest of one or two joins the one
  before: pycma ranks at least three)."""
  if budget < batch or budget % batch:
    raise ValueError(f"budget: must be a positive multiple of batch = {batch}, got {budget}")
  if popsize < 3:
    raise ValueError(f"popsize: must be >= 3 (pycma ranks at least three candidates), got {popsize}")
  if budget // batch < 3:
    raise ValueError(f"budget: {budget} evaluations are {budget // batch} candidates; need >= {3 * batch}")
  q, r = divmod(budget // batch, popsize)
  gens = [popsize] * q + ([r] if r else [])
  if len(gens) > 1 and gens[-1] < 3:
    rest = gens.pop()
    gens[-1] += rest
  return gens


def cmaes(loss: Callable, z0, sizes: list[int], batches: Iterable, *, sigma: float, seed: int,
          bounds: tuple | None = None, progress=None):
  """CMA-ES on the log-gains (`cma.CMAEvolutionStrategy`, pycma: cumulative step-size adaptation, rank-mu and
  rank-one covariance updates), generation k asking sizes[k] candidates and evaluating all of them on the next
  minibatch of `batches` (common random numbers within a generation: the ranking compares gains, not scenarios).
  sigma: initial step in log-gain space; bounds: (lower, upper) per log-gain (None or +-inf: unbounded), pycma's
  own boundary handling. A non-finite loss ranks last. No stopping rule but the budget: every candidate of sizes
  is evaluated. Returns (z: the distribution's final mean (within the bounds), history: cumulative evaluations and loss of each
  candidate, per generation the mean's log-gains, sigma and seconds)."""
  import cma  # pycma, the reference implementation (N. Hansen)

  z0 = np.asarray(z0, float)
  opts = {"seed": int(seed) + 1, "verbose": -9, "verb_log": 0, "verb_disp": 0, "popsize": max(sizes), "CMA_mirrors": 0,
          # the budget ends the run, never a tolerance: no stopping on small steps, flat or stagnant fitness
          "tolx": 0.0, "tolfun": 0.0, "tolfunhist": 0.0, "tolstagnation": 10**9, "tolflatfitness": 10**9}
  if bounds is not None:
    opts["bounds"] = [list(bounds[0]), list(bounds[1])]
  es = cma.CMAEvolutionStrategy(z0.tolist(), float(sigma), opts)
  hist = {"evaluations": [], "loss": [], "mean_evaluations": [], "seconds": [], "sigma": [],
          "log_gains": [z0.tolist()]}
  used, t0 = 0, time.perf_counter()
  for k, (size, idx) in enumerate(zip(sizes, batches)):
    cands = es.ask(size)
    losses = []
    for c in cands:
      losses.append(float(loss(np.asarray(c), idx)))
      used += len(idx)
      hist["evaluations"].append(used)
      hist["loss"].append(losses[-1])
    finite = [v for v in losses if np.isfinite(v)]
    worst = (max(finite) + 1.0) * 10.0 if finite else 1.0
    es.tell(cands, [v if np.isfinite(v) else worst for v in losses])
    hist["mean_evaluations"].append(used)
    hist["seconds"].append(time.perf_counter() - t0)
    hist["sigma"].append(float(es.sigma))
    hist["log_gains"].append(np.asarray(es.result.xfavorite).tolist())
    if progress is not None:
      progress(k, min(losses))
  return np.asarray(es.result.xfavorite, float), hist


@dataclasses.dataclass(frozen=True)
class TuneOptions:
  """A tuning study's options common to both mechanisms, and those only one reads (marked); None takes the
  mechanism's default."""

  steps: int = 15  # minibatch evaluations of the gradient tuner; the random search gets steps x batch too
  batch: int = 8  # training scenarios per step or candidate
  train: int = 64  # training scenarios
  held_out: int = 64  # held-out scenarios
  horizon: float | None = None  # s per scenario
  lr: float | None = None  # Adam's learning rate on the log-gains
  sigma: float = 0.5  # random search and CMA-ES: initial step in log-gain space
  popsize: int | None = None  # CMA-ES candidates per generation (None: pycma's 4 + 3 ln(gains))
  plant: str = "uncertain"  # training scenarios' plants: "uncertain" (each its own draw) or "nominal"
  seed: int = 0  # scenarios, minibatches, candidates
  population: int | None = None  # gripper: incumbent + candidates per generation
  starts: int | None = None  # gripper: Latin-hypercube starts screened before the descent
  start: str = "default"  # tensegrity: default | detuned | NAME=VALUE,... (`jaxtensegrity.tune.start_gains`)
  friction_width: float | None = None  # tensegrity: friction-sign width of the smoothed plant, m/s (0: the plant)
  perturbed: bool = False  # tensegrity: each scenario's plant drawn within the sysid intervals
  supported: bool = False  # gripper: the set-up keeps holding the object after the grasp (default: let go)


def timed(run: Callable[[], tuple]) -> tuple:
  """run() -> (gains, history) of one tuner; returns (gains, history, its cost: wall seconds and evaluations)."""
  t0 = time.perf_counter()
  gains, history = run()
  return gains, history, {"seconds": time.perf_counter() - t0, "evaluations": history["evaluations"][-1]}


def run_timed(runs: dict) -> tuple[dict, dict, dict]:
  """Each tuner of {name: run} once, timed (`timed`), in order -> ({name: gains}, {name: history}, {name: cost})."""
  gains, histories, cost = {}, {}, {}
  for name, run in runs.items():
    gains[name], histories[name], cost[name] = timed(run)
  return gains, histories, cost


def equal_wall_budget(cost: dict, budget: int, batch: int) -> int:
  """The evaluations a derivative-free tuner affords in the gradient tuner's wall time: CMA-ES's seconds per
  minibatch of `cost` scale the gradient's seconds; at least 3 minibatches."""
  per_candidate = cost["cmaes"]["seconds"] / (budget // batch)
  return batch * max(3, int(round(cost["gradient"]["seconds"] / per_candidate)))
