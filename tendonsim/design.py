"""Design optimisation shared by both mechanisms: a constrained problem, its solvers, and evaluation counting.

A mechanism states its design problem as a `Problem`: the design variables
(physical units, with bounds), an objective f(z) and inequality constraints
g(z) <= 0 (each normalised by its limit, so g = 0.1 means 10 % past it),
and a `reached` test for the design target. The optimiser works on
u = (z - lo) / (hi - lo) in [0, 1].

The gradient optimiser is SciPy's SLSQP (sequential quadratic programming,
bounds and inequality constraints native, Lagrange multipliers returned) fed
the JAX gradients of f and the Jacobian of g. The derivative-free baseline
is SciPy's COBYLA (linear models of f and g from function values, the same
constraints). Both count distinct design points evaluated: one evaluation is
one call of the mechanism's model at a new point, whether or not it also
returns derivatives (`Run.seconds` states the wall-clock cost beside it).
"""

import dataclasses
import json
import time
from typing import Callable

import jax.numpy as jnp
import numpy as np
import scipy.optimize

from tendonsim.errors import InputError

ACTIVE_TOL = 1e-4  # a constraint within this (relative) of its limit counts as active
FEASIBLE_TOL = 1e-6  # largest constraint value that still counts as met
# The optimiser keeps each constraint, a target band's included, this far (relative) inside its limit: a design
# margin, so the optimum sits 1 % inside a binding limit and iterates converging onto a limit count as meeting it.
MARGIN = 0.01


def target_band(value, want, tolerance):
  """g (2 n,) <= 0 where each value lies within `tolerance` (relative) of want: the rows above, then below.

  A target given to SQP as constraints is stepped onto along their
  linearisation, instead of descended as a misfit whose curvature the
  optimiser must first learn."""
  rel = (value - want) / want
  return jnp.concatenate([rel / tolerance - 1.0, -rel / tolerance - 1.0])


@dataclasses.dataclass(frozen=True)
class Problem:
  """A constrained design problem over named variables z (physical units)."""

  names: tuple  # design variables
  units: tuple
  start: np.ndarray  # (n,) the starting design
  lo: np.ndarray  # (n,) bounds
  hi: np.ndarray
  constraint_names: tuple  # (m,) names of g
  value: Callable  # z -> (f, g (m,)), jitted
  value_and_grad: Callable  # z -> (f, g, df/dz (n,), dg/dz (m, n)), jitted
  reached: Callable  # z -> bool: target met and every constraint met

  def to_unit(self, z):
    return (np.asarray(z) - self.lo) / (self.hi - self.lo)

  def from_unit(self, u):
    return self.lo + np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0) * (self.hi - self.lo)


@dataclasses.dataclass(frozen=True)
class Run:
  """One optimiser run: the result and every distinct point it evaluated, in order."""

  method: str
  z: np.ndarray  # (n,) final design
  f: float
  g: np.ndarray  # (m,) constraints at z
  evaluations: int
  history_z: np.ndarray  # (evaluations, n)
  history_f: np.ndarray  # (evaluations,)
  history_gmax: np.ndarray  # (evaluations,) largest constraint value
  multipliers: np.ndarray | None  # (m,) Lagrange multipliers of g at z (SLSQP), per unit of g
  seconds: float
  message: str


class _Counter:
  """Caches the model's answer per design point and records each distinct point once."""

  def __init__(self, problem: Problem, with_grad: bool):
    self.problem, self.with_grad = problem, with_grad
    self.cache, self.zs, self.fs, self.gmax = {}, [], [], []

  def __call__(self, u):
    key = np.asarray(u, dtype=np.float64).tobytes()
    if key not in self.cache:
      z = self.problem.from_unit(u)
      out = self.problem.value_and_grad(z) if self.with_grad else self.problem.value(z)
      out = tuple(np.asarray(o, dtype=np.float64) for o in out)
      self.cache[key] = out
      self.zs.append(z)
      self.fs.append(float(out[0]))
      self.gmax.append(float(np.max(out[1])))
    return self.cache[key]


def _run(problem, method, counter, res, t0):
  z = problem.from_unit(res.x)
  f, g = (np.asarray(o, dtype=np.float64) for o in problem.value(z))
  mult = getattr(res, "multipliers", None)
  return Run(method=method, z=z, f=float(f), g=g, evaluations=len(counter.zs), history_z=np.array(counter.zs),
             history_f=np.array(counter.fs), history_gmax=np.array(counter.gmax),
             multipliers=None if mult is None else np.asarray(mult, dtype=np.float64),
             seconds=time.perf_counter() - t0, message=str(res.message))


def solve_slsqp(problem: Problem, budget: int = 200, start=None) -> Run:
  """SLSQP on JAX gradients, at most `budget` evaluations (iterations are capped so that it cannot exceed it)."""
  c = _Counter(problem, with_grad=True)
  span = problem.hi - problem.lo
  u0 = problem.to_unit(problem.start if start is None else start)
  t0 = time.perf_counter()
  res = scipy.optimize.minimize(
      lambda u: (c(u)[0], c(u)[2] * span), u0, jac=True, method="SLSQP",
      bounds=[(0.0, 1.0)] * len(u0),
      constraints=[{"type": "ineq", "fun": lambda u: -c(u)[1], "jac": lambda u: -c(u)[3] * span[None, :]}],
      options={"maxiter": budget, "ftol": 1e-12})
  return _run(problem, "SLSQP (JAX gradients)", c, res, t0)


def solve_cobyla(problem: Problem, budget: int = 200, start=None, rhobeg: float = 0.1) -> Run:
  """COBYLA (derivative-free) on the same objective and constraints, at most `budget` evaluations."""
  c = _Counter(problem, with_grad=False)
  u0 = problem.to_unit(problem.start if start is None else start)
  t0 = time.perf_counter()
  res = scipy.optimize.minimize(
      lambda u: c(u)[0], u0, method="COBYLA", bounds=[(0.0, 1.0)] * len(u0),
      constraints=[{"type": "ineq", "fun": lambda u: -c(u)[1]}],
      options={"maxiter": budget, "rhobeg": rhobeg, "tol": 1e-10})
  return _run(problem, "COBYLA (derivative-free)", c, res, t0)


def first_reached(problem: Problem, run: Run):
  """Index (1-based evaluation count) of the first evaluated point that meets the target, or None."""
  for i, z in enumerate(run.history_z):
    if bool(problem.reached(z)):
      return i + 1
  return None


def active_set(problem: Problem, run: Run, margin: float = 0.0):
  """Constraints and bounds that bind at the optimum, with their multipliers where the solver gives them.

  A multiplier lambda_i is the objective's decrease per unit relaxation of
  g_i (g is relative to its limit: relaxing the limit by 1 % buys about
  0.01 lambda_i). margin: what the problem added to g (`MARGIN`); the rows
  report g against the limit itself.
  """
  rows = []
  for i, name in enumerate(problem.constraint_names):
    if run.g[i] > -ACTIVE_TOL:
      lam = None if run.multipliers is None else float(run.multipliers[i])
      rows.append({"constraint": name, "g": float(run.g[i]) - margin, "multiplier": lam})
  u = problem.to_unit(run.z)
  for j, name in enumerate(problem.names):
    if u[j] < ACTIVE_TOL or u[j] > 1 - ACTIVE_TOL:
      rows.append({"constraint": f"bound {name} {'lower' if u[j] < 0.5 else 'upper'}", "g": 0.0, "multiplier": None})
  return rows


def random_starts(problem: Problem, n: int, seed: int, margin: float = 0.1) -> np.ndarray:
  """(n, dims) designs drawn uniformly inside the bounds, `margin` (fraction of each range) away from them."""
  u = np.random.default_rng(seed).uniform(margin, 1 - margin, (n, len(problem.names)))
  return np.array([problem.from_unit(x) for x in u]).reshape(n, len(problem.names))


def benchmark(problem: Problem, starts, budget: int, rhobegs=(0.05, 0.1, 0.2, 0.3)) -> list:
  """SLSQP and COBYLA (each trust-region start radius in `rhobegs`) from each start at the same budget.

  Returns one row per (start, method): evaluations to the first point that
  meets the target (None: not within the budget), evaluations used, seconds.
  """
  rows = []
  for i, z0 in enumerate(starts):
    runs = [solve_slsqp(problem, budget, z0)] + [solve_cobyla(problem, budget, z0, rho) for rho in rhobegs]
    for r, label in zip(runs, ["SLSQP"] + [f"COBYLA rhobeg={rho:g}" for rho in rhobegs]):
      rows.append({"start": i, "method": label, "to_target": first_reached(problem, r), "evaluations": r.evaluations,
                   "seconds": r.seconds, "final_objective": r.f, "final_gmax": float(np.max(r.g))})
  return rows


def read_target(path: str, base, ranges: tuple = (), positive: tuple = ()):
  """A target dataclass read from a JSON file: `base` with the file's keys replaced (lists become tuples).

  Unknown keys, an unreadable file, a field of `ranges` that is not two positive increasing numbers and a field
  of `positive` that is not a positive number are one-line InputErrors naming the field.
  """
  try:
    with open(path) as fh:
      raw = json.load(fh)
  except (OSError, json.JSONDecodeError) as e:
    raise InputError(f"target file '{path}': {e}") from None
  fields = {f.name for f in dataclasses.fields(base)}
  for k in raw:
    if k not in fields:
      raise InputError(f"target field '{k}': unknown (known: {', '.join(sorted(fields))})")
  t = dataclasses.replace(base, **{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()})
  for k in ranges:
    v = getattr(t, k)
    if len(v) != 2 or not all(isinstance(x, (int, float)) and x > 0 for x in v) or v[0] >= v[1]:
      raise InputError(f"target field '{k}': {list(v)} must be two positive increasing numbers")
  for k in positive:
    if not isinstance(getattr(t, k), (int, float)) or getattr(t, k) <= 0:
      raise InputError(f"target field '{k}': {getattr(t, k)!r} must be a positive number")
  return t
