"""Design optimisation shared by both mechanisms: a constrained problem, its solvers, and evaluation counting.

A mechanism states its design problem as a `Problem`: the design variables
(physical units, with bounds), an objective f(z) and inequality constraints
g(z) <= 0 (each normalised by its limit, so g = 0.1 means 10 % past it),
and a `reached` test for the design target. The optimiser works on
u = (z - lo) / (hi - lo) in [0, 1].

The gradient optimiser is SciPy's SLSQP (sequential quadratic programming,
bounds and inequality constraints native, Lagrange multipliers returned) fed
the JAX gradients of f and the Jacobian of g; `solve` restarts it from the
best point seen where it fails, then falls back to trust-constr, and
`multi_start` runs it from perturbed starts. The derivative-free baseline
is SciPy's COBYLA (linear models of f and g from function values, the same
constraints). Both count distinct design points evaluated: one evaluation is
one call of the mechanism's model at a new point, whether or not it also
returns derivatives (`Run.seconds` states the wall-clock cost beside it).
"""

import dataclasses
import time
from typing import Callable

import jax.numpy as jnp
import numpy as np
import scipy.optimize

from tendonsim import pytree_io
from tendonsim.errors import InputError

ACTIVE_TOL = 1e-4  # a constraint within this (relative) of its limit counts as active
FEASIBLE_TOL = 1e-6  # largest constraint value that still counts as met
# The optimiser keeps each constraint, a target band's included, this far (relative) inside its limit: a design
# margin, so the optimum sits 1 % inside a binding limit and iterates converging onto a limit count as meeting it.
MARGIN = 0.01
TIE = 1e-6  # relative objective difference under which `multi_start` counts two results as one optimum
RESTORE_ITERATIONS = 30  # most L-BFGS-B iterations of a feasibility restoration inside `solve`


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
  # The solvers minimise f * objective_scale: a setting of each problem, measured (SLSQP's quasi-Newton model
  # starts from the identity in u and its ftol is absolute, so the objective's size decides whether it stalls).
  objective_scale: float = 1.0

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
  stages: tuple = ()  # one dict per solver stage: method, message, evaluations, reached


class BudgetSpent(Exception):
  """Raised by `_Counter` when a solver asks for a new point past its budget of evaluations."""


class _Counter:
  """Caches the model's answer per design point and records each distinct point once, up to `budget` points.

  The answer of a design point is kept only when every number in it is
  finite; a non-finite answer is a bug in the problem (its functions must be
  finite on the whole box) and raises."""

  def __init__(self, problem: Problem, with_grad: bool, budget: int | None = None):
    self.problem, self.with_grad, self.budget = problem, with_grad, budget
    self.cache, self.zs, self.fs, self.gmax, self.stage = {}, [], [], [], []
    self.method = ""  # the solver stage asking, recorded with each point

  def __call__(self, u):
    key = np.asarray(u, dtype=np.float64).tobytes()
    if key not in self.cache:
      if self.budget is not None and len(self.zs) >= self.budget:
        raise BudgetSpent()
      z = self.problem.from_unit(u)
      out = self.problem.value_and_grad(z) if self.with_grad else self.problem.value(z)
      out = tuple(np.asarray(o, dtype=np.float64) for o in out)
      if not all(np.all(np.isfinite(o)) for o in out):
        raise FloatingPointError(f"design problem not finite at {dict(zip(self.problem.names, z.tolist()))}")
      self.cache[key] = out
      self.zs.append(z)
      self.fs.append(float(out[0]))
      self.gmax.append(float(np.max(out[1])))
      self.stage.append(self.method)
    return self.cache[key]

  def best(self) -> int:
    """Index of the best point so far: the lowest objective among points meeting every constraint (problem g,
    margin included, <= FEASIBLE_TOL), else the least largest violation."""
    gmax, f = np.asarray(self.gmax), np.asarray(self.fs)
    ok = gmax <= FEASIBLE_TOL
    return int(np.flatnonzero(ok)[np.argmin(f[ok])]) if ok.any() else int(np.argmin(gmax))


def _run(problem, method, counter, res, t0, stages=()):
  z = problem.from_unit(res.x)
  f, g = (np.asarray(o, dtype=np.float64) for o in problem.value(z))
  mult = getattr(res, "multipliers", None)
  return Run(method=method, z=z, f=float(f), g=g, evaluations=len(counter.zs), history_z=np.array(counter.zs),
             history_f=np.array(counter.fs), history_gmax=np.array(counter.gmax),
             multipliers=None if mult is None else np.asarray(mult, dtype=np.float64),
             seconds=time.perf_counter() - t0, message=str(res.message), stages=tuple(stages))


def _slsqp(problem, c, u0, iterations):
  span, w = problem.hi - problem.lo, problem.objective_scale
  return scipy.optimize.minimize(
      lambda u: (w * c(u)[0], w * c(u)[2] * span), u0, jac=True, method="SLSQP",
      bounds=[(0.0, 1.0)] * len(u0),
      constraints=[{"type": "ineq", "fun": lambda u: -c(u)[1], "jac": lambda u: -c(u)[3] * span[None, :]}],
      options={"maxiter": iterations, "ftol": 1e-12})


def _trust_constr(problem, c, u0, iterations):
  span, w = problem.hi - problem.lo, problem.objective_scale
  con = scipy.optimize.NonlinearConstraint(lambda u: c(u)[1], -np.inf, 0.0, jac=lambda u: c(u)[3] * span[None, :],
                                           hess=scipy.optimize.BFGS())
  return scipy.optimize.minimize(
      lambda u: (w * c(u)[0], w * c(u)[2] * span), u0, jac=True, method="trust-constr", hess=scipy.optimize.BFGS(),
      bounds=scipy.optimize.Bounds(np.zeros(len(u0)), np.ones(len(u0))), constraints=[con],
      options={"maxiter": iterations, "gtol": 1e-10, "xtol": 1e-12, "initial_tr_radius": 0.1})


def _restore(problem, c, u0, iterations):
  """Feasibility restoration: L-BFGS-B on the squared violation 1/2 sum max(g, 0)^2 within the bounds, the
  objective ignored (where SQP's linearised constraints are incompatible, it restarts from a point where they
  are not)."""
  span = problem.hi - problem.lo

  def phi(u):
    v = np.maximum(c(u)[1], 0.0)
    return 0.5 * float(v @ v), (c(u)[3] * span[None, :]).T @ v
  res = scipy.optimize.minimize(phi, u0, jac=True, method="L-BFGS-B", bounds=[(0.0, 1.0)] * len(u0),
                                options={"maxiter": min(iterations, RESTORE_ITERATIONS), "gtol": 1e-12, "ftol": 1e-16})
  res.status = 0 if res.fun == 0.0 else 1
  return res


@dataclasses.dataclass(frozen=True)
class _Result:
  """What a solver stage left, in the shape of scipy's OptimizeResult fields that `_run` reads."""

  x: np.ndarray
  message: str
  success: bool
  multipliers: np.ndarray | None = None


def _stage(problem, c, method, u0):
  """One solver from u0 on the shared counter; a spent budget ends it at the best point seen."""
  c.method = method
  try:
    res = {"SLSQP": _slsqp, "restore": _restore, "trust-constr": _trust_constr}[method](problem, c, u0,
                                                                                       max(c.budget, 2))
  except (BudgetSpent, FloatingPointError) as e:
    why = "evaluation budget spent" if isinstance(e, BudgetSpent) else str(e)
    return _Result(x=problem.to_unit(c.zs[c.best()]) if c.zs else u0, message=why, success=False)
  mult = getattr(res, "multipliers", None)
  if method == "trust-constr":  # its multipliers of the inequality rows (sign: >= 0 where binding)
    mult = np.abs(np.asarray(res.v[0])) if getattr(res, "v", None) else None
  mult = None if mult is None else np.asarray(mult, dtype=np.float64) / problem.objective_scale  # per unit of f
  success = res.status in (1, 2) if method == "trust-constr" else res.status == 0  # 1, 2: gtol, xtol met
  return _Result(x=np.clip(res.x, 0.0, 1.0), message=str(res.message), success=bool(success), multipliers=mult)


def solve(problem: Problem, budget: int = 200, start=None, restarts: int = 1) -> Run:
  """SLSQP on JAX gradients, with recovery, at most `budget` evaluations in all.

  SLSQP runs from the start. Where it fails (a singular or incompatible
  subproblem, a positive directional derivative in the line search, the
  iteration limit) or stops at a design that misses the target, a
  feasibility restoration (`_restore`) runs from the best point seen
  (`_Counter.best`: the lowest objective meeting every constraint, else the
  least violation) and SLSQP restarts from where it ends, with a fresh
  quasi-Newton model, up to `restarts` times; then SciPy's trust-constr (an
  interior-point trust-region method, robust where SQP's line search breaks
  down) runs from the best point on what is left of the budget. `Run.stages`
  lists each solver, its message and its evaluations; `Run.method` names the
  one that finished. The result is the last stage's design where it meets
  the target, else the best point seen.
  """
  c = _Counter(problem, with_grad=True, budget=budget)
  t0 = time.perf_counter()
  u = problem.to_unit(problem.start if start is None else start)
  stages, res = [], None
  plan = ["SLSQP"] + ["restore", "SLSQP"] * restarts + ["trust-constr"]
  for method in plan:
    if len(c.zs) >= budget:
      break
    used = len(c.zs)
    res = _stage(problem, c, method, u)
    reached = bool(problem.reached(problem.from_unit(res.x)))
    stages.append({"method": method, "message": res.message, "evaluations": len(c.zs) - used, "reached": reached})
    if method == "restore":
      u = res.x
      continue
    if res.success and reached:
      break
    u = problem.to_unit(c.zs[c.best()]) if c.zs else u
  if not c.zs:
    raise InputError(f"design: no finite model answer at the start {dict(zip(problem.names, problem.from_unit(u).tolist()))}"
                     f" ({res.message if res is not None else 'no evaluation'})")
  last = stages[-1]["method"]
  if not (res is not None and res.success and stages[-1]["reached"]):
    best = c.best()
    last = c.stage[best]  # the stage that evaluated the point returned
    res = _Result(x=problem.to_unit(c.zs[best]), message=f"best point seen (evaluation {best + 1}, by {last}); "
                  + (res.message if res is not None else ""), success=False)
  name = {"SLSQP": "SLSQP (JAX gradients)", "trust-constr": "trust-constr (JAX gradients)",
          "restore": "feasibility restoration (L-BFGS-B)"}.get(last, last)
  return _run(problem, name, c, res, t0, stages)


def solve_slsqp(problem: Problem, budget: int = 200, start=None) -> Run:
  """SLSQP on JAX gradients alone (no recovery), at most `budget` evaluations."""
  c = _Counter(problem, with_grad=True, budget=budget)
  u0 = problem.to_unit(problem.start if start is None else start)
  t0 = time.perf_counter()
  res = _stage(problem, c, "SLSQP", u0)
  stage = {"method": "SLSQP", "message": res.message, "evaluations": len(c.zs),
           "reached": bool(problem.reached(problem.from_unit(res.x)))}
  return _run(problem, "SLSQP (JAX gradients)", c, res, t0, [stage])


def solve_cobyla(problem: Problem, budget: int = 200, start=None, rhobeg: float = 0.1) -> Run:
  """COBYLA (derivative-free) on the same objective and constraints, at most `budget` evaluations."""
  c = _Counter(problem, with_grad=False, budget=budget)
  u0 = problem.to_unit(problem.start if start is None else start)
  t0 = time.perf_counter()
  try:
    res = scipy.optimize.minimize(
        lambda u: problem.objective_scale * c(u)[0], u0, method="COBYLA", bounds=[(0.0, 1.0)] * len(u0),
        constraints=[{"type": "ineq", "fun": lambda u: -c(u)[1]}],
        options={"maxiter": budget, "rhobeg": rhobeg, "tol": 1e-10})
    res = _Result(x=np.clip(res.x, 0.0, 1.0), message=str(res.message), success=bool(res.success))
  except (BudgetSpent, FloatingPointError) as e:
    why = "evaluation budget spent" if isinstance(e, BudgetSpent) else str(e)
    res = _Result(x=problem.to_unit(c.zs[c.best()]) if c.zs else u0, message=why, success=False)
  return _run(problem, "COBYLA (derivative-free)", c, res, t0)


def perturbed_starts(problem: Problem, n: int, seed: int, spread: float = 0.1) -> np.ndarray:
  """(n, dims) designs around the problem's start, each variable moved uniformly by up to `spread` of its range
  (clipped to the bounds)."""
  u0 = problem.to_unit(problem.start)
  u = np.clip(u0 + np.random.default_rng(seed).uniform(-spread, spread, (n, len(u0))), 0.0, 1.0)
  return np.array([problem.from_unit(x) for x in u]).reshape(n, len(u0))


def multi_start(problem: Problem, budget: int, starts: int = 0, seed: int = 0, spread: float = 0.1):
  """`solve` from the problem's start and from `starts` perturbed starts (`perturbed_starts`).

  Returns (best run, rows): the best run meets the target where any does,
  with the lowest objective among those (within TIE, the earliest start),
  else has the least largest constraint value; rows: one dict per start (start
  designs by name, reached, objective, largest constraint value, evaluations,
  the solver that finished, its stages)."""
  zs = [problem.start] + list(perturbed_starts(problem, starts, seed, spread)) if starts else [problem.start]
  runs, rows = [], []
  for i, z0 in enumerate(zs):
    run = solve(problem, budget, z0)
    reached = bool(problem.reached(run.z))
    violation = 0.0 if reached else max(float(np.max(run.g)), 0.0)
    runs.append((not reached, violation, run.f, i, run))
    rows.append({"start": "default" if i == 0 else f"perturbed {i}", "z0": dict(zip(problem.names, np.asarray(z0).tolist())),
                 "reached": reached, "objective": run.f, "max_constraint": float(np.max(run.g)),
                 "evaluations": run.evaluations, "method": run.method, "stages": list(run.stages)})
  # objectives within TIE (relative) of the best are one optimum reached along other rounding: the earliest start
  # (the default first) wins, so that the answer does not hang on the last bits
  top = min(runs, key=lambda r: r[:3])
  tied = [r for r in runs if r[:2] == top[:2] and r[2] <= top[2] + TIE * abs(top[2])]
  chosen = min(tied, key=lambda r: r[3])
  for i, row in enumerate(rows):
    row["chosen"] = i == chosen[3]
  return chosen[4], rows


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
  raw = pytree_io.read_json(path, "target file")  # regular files only, size-limited, one-line errors
  if not isinstance(raw, dict):
    raise InputError(f"target file '{path}': a JSON object of target fields expected, not {type(raw).__name__}")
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


def stationarity(problem: Problem, z, active_tol: float = 1e-3) -> dict:
  """First-order optimality (KKT) of design z, in the optimiser's scaled variables u in [0, 1].

  The constraints within `active_tol` of their (margined) limit and the
  bounds within `active_tol` of a face form the active set; non-negative
  multipliers lambda minimise |grad f + sum lambda_i grad g_i| (NNLS). Returns
  the residual relative to |grad f| ('residual': 0 at a KKT point), the
  multipliers by name, and the largest constraint value ('max_g')."""
  span = problem.hi - problem.lo
  f, g, df, dg = (np.asarray(o, dtype=np.float64) for o in problem.value_and_grad(np.asarray(z, dtype=np.float64)))
  grad_f, grad_g = df * span, dg * span[None, :]
  u = problem.to_unit(z)
  rows, names = [], []
  for i, name in enumerate(problem.constraint_names):
    if g[i] > -active_tol:
      rows.append(grad_g[i]), names.append(name)
  eye = np.eye(len(u))
  for j, name in enumerate(problem.names):
    if u[j] < active_tol:
      rows.append(-eye[j]), names.append(f"bound {name} lower")
    elif u[j] > 1 - active_tol:
      rows.append(eye[j]), names.append(f"bound {name} upper")
  if rows:
    lam, res = scipy.optimize.nnls(np.array(rows).T, -grad_f)
  else:
    lam, res = np.zeros(0), float(np.linalg.norm(grad_f))
  return {"residual": float(res / max(np.linalg.norm(grad_f), 1e-300)), "multipliers": dict(zip(names, lam.tolist())),
          "max_g": float(np.max(g))}
