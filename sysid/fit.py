"""Gradient-based parameter identification: bounded reparameterisation, Levenberg-Marquardt
on the JAX Jacobian, and the Gauss-Newton statistics of the fit.

A fit names the parameters to identify, `field` (the whole field set to one
value) or `field[i]` / `field[i:j]` (entries of an array field); all others
stay fixed. Positive quantities are fitted as log(value), bounded ones through
a logistic squashing map, so every step stays inside the bounds.
"""

import dataclasses
import math
import re
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from tendonsim import pytree_io
from tendonsim.errors import InputError

_NAME = re.compile(r"^([a-zA-Z_][a-zA-Z0-9_]*)(?:\[(\d+)(?::(\d+))?\])?$")


@dataclasses.dataclass(frozen=True)
class Item:
  field: str
  index: tuple[int, int] | None  # slice [i, j) of an array field, or None for the whole field
  lo: float | None
  hi: float | None

  @property
  def name(self) -> str:
    if self.index is None:
      return self.field
    i, j = self.index
    return f"{self.field}[{i}]" if j == i + 1 else f"{self.field}[{i}:{j}]"


def parse(cls, names: list[str], bounds: dict[str, tuple[float, float]] | None = None) -> list[Item]:
  """Fit items from names, with the field's own bounds unless `bounds` overrides them."""
  fields = {f.name: f for f in pytree_io.array_fields(cls)}
  if not names:
    raise InputError("fit: no parameter named (expected NAME[,NAME...])")
  items = []
  for raw in names:
    m = _NAME.match(raw.strip())
    if not m or m.group(1) not in fields:
      raise InputError(f"fit: unknown parameter '{raw}'")
    meta = fields[m.group(1)].metadata
    shape = tuple(meta.get("shape", ()))
    index = None
    if m.group(2) is not None:
      i = int(m.group(2))
      j = int(m.group(3)) if m.group(3) is not None else i + 1
      if not shape or not (0 <= i < j <= shape[0]):
        raise InputError(f"fit: index of '{raw}' out of range for shape {list(shape)}")
      index = (i, j)
    lo, hi = (bounds or {}).get(raw, (meta.get("lo"), meta.get("hi")))
    item = Item(m.group(1), index, lo, hi)
    for prev in items:
      if _overlap(prev, item, shape):
        raise InputError(f"fit: '{item.name}' overlaps '{prev.name}' (each value may be fitted once)")
    items.append(item)
  return items


def _overlap(a: Item, b: Item, shape) -> bool:
  if a.field != b.field:
    return False
  span = lambda it: set(range(*it.index)) if it.index else set(range(shape[0] if shape else 1))
  return bool(span(a) & span(b))


def _to_z(item: Item, v):
  if item.lo is not None and item.hi is not None:
    u = (v - item.lo) / (item.hi - item.lo)
    return jnp.log(u) - jnp.log1p(-u)
  if item.lo is not None:
    return jnp.log(v - item.lo)
  return v


def _from_z(item: Item, z):
  if item.lo is not None and item.hi is not None:
    return item.lo + (item.hi - item.lo) * jax.nn.sigmoid(z)
  if item.lo is not None:
    return item.lo + jnp.exp(z)
  return z


def values(params, items: list[Item]) -> np.ndarray:
  """Current values of the fitted items (the mean of a slice or field)."""
  out = []
  for it in items:
    v = np.asarray(getattr(params, it.field), dtype=np.float64)
    out.append(float(np.mean(v if it.index is None else v[it.index[0]:it.index[1]])))
  return np.array(out)


def apply(params, items: list[Item], theta):
  """params with the fitted items set to theta (physical units); differentiable in theta."""
  updates = {}
  for k, it in enumerate(items):
    cur = updates.get(it.field, jnp.asarray(getattr(params, it.field)))
    if it.index is None:
      cur = jnp.broadcast_to(theta[k], jnp.shape(cur)).astype(theta.dtype)
    else:
      cur = jnp.asarray(cur, theta.dtype).at[it.index[0]:it.index[1]].set(theta[k])
    updates[it.field] = cur
  return params.replace(**updates)


def encode(items, theta):
  return jnp.stack([_to_z(it, theta[k]) for k, it in enumerate(items)])


def decode(items, z):
  return jnp.stack([_from_z(it, z[k]) for k, it in enumerate(items)])


def check_inside(items, theta):
  for it, v in zip(items, np.asarray(theta)):
    lo_ok = it.lo is None or v > it.lo
    hi_ok = it.hi is None or v < it.hi
    if not (lo_ok and hi_ok and math.isfinite(v)):
      raise InputError(f"initial value of '{it.name}' = {v} lies on or outside its bounds ({it.lo}, {it.hi}); "
                       "a bounded fit must start inside")


def value_and_jacobian(residual: Callable, mode: str = "auto") -> Callable:
  """z -> (residual(z), d residual / dz), the residual evaluated once.

  mode: "fwd" (one tangent per parameter), "rev" (one cotangent per residual)
  or "auto" (fwd when there are no more parameters than residuals, as in every
  fit here; through the implicit equilibrium solves a tangent then costs one
  small linear solve per equilibrium). The plain
  `(residual(z), jax.jacfwd(residual)(z))` runs the primal twice: XLA does not
  merge the two copies of its solver loops, so that pair costs about two
  residual evaluations and twice the compilation.
  """
  if mode not in ("auto", "fwd", "rev"):
    raise ValueError(f"mode must be 'auto', 'fwd' or 'rev', got {mode!r}")
  res = jax.jit(residual)  # traced once: the shape check below reuses the trace

  def both(z):
    r = res(z)
    return r, r

  def rj(z):
    fwd = mode == "fwd"
    if mode == "auto":
      fwd = jnp.size(z) <= jax.eval_shape(res, z).size
    J, r = (jax.jacfwd if fwd else jax.jacrev)(both, has_aux=True)(z)
    return r, J
  return rj


class LMState(NamedTuple):
  z: jax.Array  # (n,) the current iterate
  r: jax.Array  # (m,) residual at z
  J: jax.Array  # (m, n) its Jacobian
  cost: jax.Array  # () |r|^2; inf before the first evaluation
  lam: jax.Array  # () Marquardt damping
  accepted: jax.Array  # () bool: the last step was taken
  done: jax.Array  # () bool: converged (relative decrease < tol) or damping exhausted


class LMTrace(NamedTuple):
  z: jax.Array  # (iterations + 1, n) the start, then the iterate after each step (unchanged by a rejected one)
  cost: jax.Array  # (iterations + 1,) its cost
  accepted: jax.Array  # (iterations + 1,) bool (True for the start)
  steps: jax.Array  # () int, entries set (the start and the steps taken)


def lm_init(rj: Callable, z0, lam: float = 1e-3) -> LMState:
  """The state before any evaluation (shapes only): the first `lm_step` evaluates z0 and takes it.

  So a fit has one call site of rj, compiled once, whether it runs as one
  loop or step by step.
  """
  r, J = jax.eval_shape(rj, z0)
  return LMState(z=z0, r=jnp.zeros(r.shape, r.dtype), J=jnp.zeros(J.shape, J.dtype),
                 cost=jnp.asarray(jnp.inf, r.dtype), lam=jnp.asarray(lam, r.dtype), accepted=jnp.asarray(False),
                 done=jnp.asarray(False))


def lm_step(rj: Callable, s: LMState, tol: float = 1e-12) -> LMState:
  """One damped Gauss-Newton step with Marquardt's diagonal scaling, taken if it lowers the cost.

  The residual and Jacobian are evaluated once, at the trial point, and kept
  if the step is taken (a rejected step costs one evaluation, as in MINPACK).
  From `lm_init` the trial point is z0 itself.
  """
  fresh = jnp.isinf(s.cost)
  A = s.J.T @ s.J
  g = s.J.T @ s.r
  step = jnp.linalg.solve(A + s.lam * jnp.diag(jnp.diag(A) + 1e-12), -g)
  z_new = jnp.where(fresh, s.z, s.z + step)
  r_new, J_new = rj(z_new)
  new_cost = r_new @ r_new
  ok = jnp.isfinite(new_cost) & (fresh | (new_cost < s.cost))  # a wild trial step may overflow: it is then rejected
  rel = (s.cost - new_cost) / jnp.maximum(s.cost, 1e-300)
  keep = lambda new, old: jnp.where(ok, new, old)
  lam = jnp.where(ok, jnp.maximum(s.lam / 3.0, 1e-12), jnp.minimum(s.lam * 10.0, 1e12))
  return LMState(z=keep(z_new, s.z), r=keep(r_new, s.r), J=keep(J_new, s.J), cost=keep(new_cost, s.cost),
                 lam=jnp.where(fresh, s.lam, lam), accepted=ok,
                 done=jnp.where(fresh, ~ok, jnp.where(ok, rel < tol, lam >= 1e12)))  # or a start that is not finite


def lm_solve(rj: Callable, z0, iterations: int = 30, lam: float = 1e-3, tol: float = 1e-12,
             limit=None) -> tuple[LMState, LMTrace]:
  """The whole fit as one traced loop (`lax.while_loop` over `lm_step`): no host round trip per step.

  rj: z -> (r, dr/dz), e.g. `value_and_jacobian(residual)`. iterations
  (static) caps the steps and sizes the trace; limit (traced int, at most
  iterations) stops earlier without recompiling. The caller jits.
  """
  rj = jax.jit(rj)  # one trace, shared by lm_init's shape query and the loop body
  s0 = lm_init(rj, z0, lam)
  n = jnp.size(z0)
  trace = LMTrace(z=jnp.zeros((iterations + 1, n), s0.z.dtype), cost=jnp.zeros(iterations + 1, s0.cost.dtype),
                  accepted=jnp.zeros(iterations + 1, bool), steps=jnp.asarray(0))
  limit = iterations if limit is None else jnp.minimum(limit, iterations)

  def cond(carry):
    s, tr = carry
    return (tr.steps <= limit) & ~s.done

  def body(carry):
    s, tr = carry
    s = lm_step(rj, s, tol)
    k = tr.steps
    return s, tr._replace(z=tr.z.at[k].set(s.z), cost=tr.cost.at[k].set(s.cost),
                          accepted=tr.accepted.at[k].set(s.accepted), steps=k + 1)
  return jax.lax.while_loop(cond, body, (s0, trace))


def levenberg_marquardt(residual: Callable, z0, iterations: int = 30, lam: float = 1e-3, tol: float = 1e-12,
                        callback: Callable | None = None, residual_and_jacobian: Callable | None = None):
  """Minimises |residual(z)|^2 by Levenberg-Marquardt with the forward-mode Jacobian.

  residual must be jit-able. Without a callback the whole fit is one compiled
  loop (`lm_solve`). callback(k, z, cost) is called after each accepted or
  rejected step (progress, checkpoints); it may raise KeyboardInterrupt to
  stop; the fit then runs one compiled `lm_step` per step, with the same
  arithmetic. residual_and_jacobian: z -> (r, dr/dz) to use instead of
  `value_and_jacobian(residual)`. Returns (z, cost history: the start and
  each accepted step).
  """
  rj = jax.jit(residual_and_jacobian or value_and_jacobian(residual))
  z0 = jnp.asarray(z0)
  if callback is None:
    s, tr = jax.jit(lambda z: lm_solve(rj, z, iterations, lam, tol))(z0)
    tr = jax.device_get(tr)
    return s.z, [float(tr.cost[0])] + [float(c) for c, a in zip(tr.cost[1:tr.steps], tr.accepted[1:tr.steps]) if a]
  step = jax.jit(lambda s: lm_step(rj, s, tol))
  s = step(lm_init(rj, z0, lam))  # evaluates the start
  history = [float(s.cost)]
  for k in range(0 if bool(s.done) else iterations):  # done already: a start that is not finite
    s = step(s)
    cost, accepted, done = jax.device_get((s.cost, s.accepted, s.done))
    if accepted:
      history.append(float(cost))
    callback(k, s.z, float(cost))
    if done:
      break
  return s.z, history


IDENTIFIABLE_RCOND = 1e-10  # eigenvalue of the scaled Hessian, relative to the largest, below which a direction is null
IDENTIFIABLE_ABS = 1e-6  # and absolute: a relative standard deviation above 1000 (1e5 %) is no determination
ALPHA = 0.01  # the chi^2 test's level: p below it rejects the model


def statistics(residual_theta: Callable, theta, n_dof_override: int | None = None):
  """Gauss-Newton statistics at theta (physical units).

  residual_theta: residuals already divided by their noise (so a good fit has
  cost ~ m - n). Returns covariance, 95 % half-widths, correlation, the
  eigen-directions of the scaled Hessian (d r / d log theta) with their
  eigenvalues, the residuals at theta, and the chi^2 test of the fit:
  chi2 = |r|^2 on dof = m - (identifiable directions) degrees of freedom, its reduced value and
  p-value P(chi^2_dof > chi2) (the regularised upper incomplete gamma).

  The covariance is inverted on the identifiable directions only (eigenvalue
  above IDENTIFIABLE_RCOND of the largest and IDENTIFIABLE_ABS); a parameter
  with a component above 0.1 along a null direction is `identifiable` False
  and its half-width NaN, never the 0 a pseudo-inverse gives. The covariance
  is scaled by max(reduced chi^2, 1) (a misfit widens, never narrows, it).
  """
  theta = jnp.asarray(theta)
  r, J = jax.jit(value_and_jacobian(residual_theta))(theta)
  r, J = np.asarray(r, dtype=np.float64), np.asarray(J, dtype=np.float64)
  if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
    bad = int(np.argmax(~np.isfinite(r))) if not np.all(np.isfinite(r)) else -1
    where = f"residual {bad} is {r[bad]}" if bad >= 0 else "its Jacobian is not finite"
    raise InputError(f"fit: the model cannot be evaluated at the fitted values ({where})")
  m, n = J.shape
  scale = np.where(np.abs(np.asarray(theta)) > 0, np.abs(np.asarray(theta)), 1.0)
  Js = J * scale
  w, V = np.linalg.eigh(Js.T @ Js)
  good = w > max(IDENTIFIABLE_RCOND * max(float(w[-1]), 0.0), IDENTIFIABLE_ABS)
  dof = n_dof_override if n_dof_override is not None else max(m - int(np.sum(good)), 1)  # null directions fit nothing
  chi2 = float(r @ r)
  s2 = chi2 / dof
  null = V[:, ~good]
  identifiable = np.sum(null**2, axis=1) <= 0.01
  inv = np.where(good, 1.0 / np.where(good, w, 1.0), 0.0)
  cov = (V * inv) @ V.T * np.outer(scale, scale) * (max(s2, 1.0) if m > n else 1.0)
  sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
  sd = np.where(identifiable, sd, np.nan)
  safe = np.where(sd > 0, sd, 1.0)
  corr = np.where(np.outer(identifiable, identifiable), cov / np.outer(safe, safe), np.nan)
  p_value = float(jax.scipy.special.gammaincc(0.5 * dof, 0.5 * chi2)) if m > n else float("nan")
  return {"cov": cov, "ci95": 1.959964 * sd, "corr": corr, "eig": w, "directions": V, "s2": s2, "m": m, "n": n,
          "r": r, "J": J, "chi2": chi2, "dof": dof, "reduced_chi2": s2, "p_value": p_value, "identifiable": identifiable}


def check_intervals(names: list[str], theta, st: dict) -> None:
  """A fit's result is usable: every fitted value finite and no 95 % half-width infinite (a NaN one, a
  parameter the data leave unidentified, is `verdict`'s warning). Else a one-line InputError naming it."""
  ci = np.asarray(st["ci95"], dtype=np.float64)
  for name, v, h in zip(names, np.asarray(theta, dtype=np.float64), ci):
    if not np.isfinite(v) or np.isinf(h):
      raise InputError(f"fit {name}: fitted {v:.6g} +- {h:.3g}: the logs do not bound it (an infinite 95 % "
                       "interval); check the logs' values and noise")


def verdict(names: list[str], st: dict, suggest: list[str] = (), alpha: float = ALPHA) -> dict:
  """The chi^2 test's reading of a fit, for the terminal and `.fit.json`.

  rejected: the p-value is below alpha (the model, with these parameters
  free, does not explain the logs within their noise); warnings: one line
  each, the misfit (naming `suggest`, the most sensitive parameters left out)
  and every parameter that is not identifiable.
  """
  rejected = bool(st["p_value"] < alpha)
  warnings = []
  if rejected:
    hint = f"; consider fitting {', '.join(suggest)}" if suggest else ""
    warnings.append(f"the model does not explain these logs (chi^2/dof {st['reduced_chi2']:.3g}, "
                    f"p = {st['p_value']:.2g} < {alpha}); intervals are not trustworthy{hint}")
  lost = [nm for nm, ok in zip(names, st["identifiable"]) if not ok]
  if lost:
    warnings.append(f"{', '.join(lost)}: not identifiable from these logs (the residuals do not determine "
                    f"{'it' if len(lost) == 1 else 'them'}); fix {'it' if len(lost) == 1 else 'them'} or add a log "
                    "that depends on it")
  return {"chi2": st["chi2"], "dof": st["dof"], "reduced_chi2": st["reduced_chi2"], "p_value": st["p_value"],
          "alpha": alpha, "rejected": rejected, "identifiable": [bool(v) for v in st["identifiable"]],
          "suggest": list(suggest), "warnings": warnings}


def assess(params, items: list[Item], st: dict, residual_builder: Callable, alpha: float = ALPHA) -> dict:
  """`verdict` of a fit, with the most sensitive parameters left out named when the model is rejected.

  residual_builder(items) -> theta -> residuals, as for `sensitivities`
  (evaluated only on rejection: a correct fit pays nothing).
  """
  suggest = []
  if st["p_value"] < alpha:
    suggest = sensitivities(residual_builder, params, items, st)
  return verdict([it.name for it in items], st, suggest, alpha)


def interval_lines(names, theta, st) -> list[str]:
  """`name = value +- half-width (95 %)`, or `not identifiable from these logs`, one line per parameter."""
  out = []
  for nm, v, c, ok in zip(names, np.asarray(theta), st["ci95"], st["identifiable"]):
    out.append(f"{nm} = {v:.6g} +- {c:.3g} (95 %)" if ok else f"{nm} = {v:.6g}: not identifiable from these logs")
  return out


def entries(cls, exclude: list[Item]) -> list[Item]:
  """Every entry of every array field (field[i] for vectors) not covered by `exclude`, unbounded."""
  taken = {}
  for it in exclude:
    taken.setdefault(it.field, set()).update(range(*it.index) if it.index else {"all"})
  out = []
  for f in pytree_io.array_fields(cls):
    shape = tuple(f.metadata.get("shape", ()))
    if "all" in taken.get(f.name, set()):
      continue
    if not shape:
      out.append(Item(f.name, None, None, None))
    else:
      out += [Item(f.name, (i, i + 1), None, None) for i in range(shape[0]) if i not in taken.get(f.name, set())]
  return out


def sensitivities(residual_builder: Callable, params, fitted: list[Item], st: dict, top: int = 3) -> list[str]:
  """The `top` parameters left out of a fit that would explain most of its remaining residual.

  residual_builder(items) -> theta -> residuals (e.g. `experiments.log_residual`
  with the logs bound); st: the fit's `statistics`. Each candidate (every
  entry of every array field left out, and each vector field as a whole) is
  scored by the linearised drop of chi^2 its freeing would give: its Jacobian
  column, with the fitted columns projected out, against the residual,
  (j . r)^2 / |j|^2. The score is independent of units and of the value, and
  a candidate confounded with the fitted ones scores nothing.
  """
  items = entries(type(params), fitted)
  theta = jnp.asarray(values(params, items))
  Jo = np.asarray(jax.jit(jax.jacfwd(residual_builder(items)))(theta))
  fields = {}
  for k, it in enumerate(items):
    fields.setdefault(it.field, []).append(k)
  cols, names = [Jo[:, k] for k in range(len(items))], [it.name for it in items]
  for f, ks in fields.items():
    if len(ks) > 1 or items[ks[0]].index is not None:
      cols.append(Jo[:, ks].sum(axis=1))
      names.append(f)
  C = np.stack(cols, axis=1)
  C = np.where(np.isfinite(C), C, 0.0)
  Q, _ = np.linalg.qr(st["J"]) if st["J"].size else (np.zeros((C.shape[0], 0)), None)
  Cp = C - Q @ (Q.T @ C)
  norm2 = np.sum(Cp**2, axis=0)
  ok = norm2 > 1e-12 * np.maximum(np.sum(C**2, axis=0), 1e-300)
  score = np.where(ok, (Cp.T @ st["r"])**2 / np.where(ok, norm2, 1.0), 0.0)
  best = {}
  for nm, sc in zip(names, score):
    f = nm.split("[")[0]
    if sc > best.get(f, (0.0, ""))[0]:
      best[f] = (float(sc), nm)
  ranked = sorted(best.values(), key=lambda v: -v[0])
  return [nm for sc, nm in ranked[:top] if sc > 0]


def start_inside(items: list[Item], theta, margin: float = 0.01) -> np.ndarray:
  """Moves initial values that sit on a bound (where the squashing map is flat) `margin` of the range inside."""
  out = np.array(theta, dtype=np.float64)
  for k, it in enumerate(items):
    if it.lo is not None and it.hi is not None:
      span = it.hi - it.lo
      out[k] = np.clip(out[k], it.lo + margin * span, it.hi - margin * span)
    elif it.lo is not None and out[k] <= it.lo:
      out[k] = it.lo + max(abs(it.lo) * margin, 1e-6)
  return out
