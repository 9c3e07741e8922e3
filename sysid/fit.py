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
from typing import Callable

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
  items = []
  for raw in names:
    m = _NAME.match(raw.strip())
    if not m or m.group(1) not in fields:
      raise InputError(f"--fit: unknown parameter '{raw}'")
    meta = fields[m.group(1)].metadata
    shape = tuple(meta.get("shape", ()))
    index = None
    if m.group(2) is not None:
      i = int(m.group(2))
      j = int(m.group(3)) if m.group(3) is not None else i + 1
      if not shape or not (0 <= i < j <= shape[0]):
        raise InputError(f"--fit: index of '{raw}' out of range for shape {list(shape)}")
      index = (i, j)
    lo, hi = (bounds or {}).get(raw, (meta.get("lo"), meta.get("hi")))
    items.append(Item(m.group(1), index, lo, hi))
  return items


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


def levenberg_marquardt(residual: Callable, z0, iterations: int = 30, lam: float = 1e-3, tol: float = 1e-12,
                        callback: Callable | None = None, residual_and_jacobian: Callable | None = None):
  """Minimises |residual(z)|^2 by Levenberg-Marquardt with the forward-mode Jacobian.

  residual must be jit-able. callback(k, z, cost) is called after each
  accepted or rejected step (progress, checkpoints); it may raise
  KeyboardInterrupt to stop. residual_and_jacobian: an already jitted
  z -> (r, dr/dz), to reuse a compilation. Returns (z, cost history).
  """
  rj_jax = residual_and_jacobian or jax.jit(lambda z: (residual(z), jax.jacfwd(residual)(z)))
  dtype = jnp.asarray(z0).dtype

  def rj(z):  # the step's small linear algebra runs in NumPy: no eager JAX dispatch per operation
    r, J = rj_jax(jnp.asarray(z, dtype))
    return np.asarray(r), np.asarray(J)

  z = np.asarray(z0, dtype=np.float64)
  r, J = rj(z)
  cost = float(r @ r)
  history = [cost]
  for k in range(iterations):
    A = J.T @ J
    g = J.T @ r
    step = np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-12), -g)
    z_new = z + step
    r_new, J_new = rj(z_new)
    with np.errstate(over="ignore", invalid="ignore"):  # a wild trial step may overflow: it is then rejected
      new_cost = float(r_new @ r_new)
    if math.isfinite(new_cost) and new_cost < cost:
      rel = (cost - new_cost) / max(cost, 1e-300)
      z, r, J, cost = z_new, r_new, J_new, new_cost
      lam = max(lam / 3.0, 1e-12)
      history.append(cost)
      if callback:
        callback(k, jnp.asarray(z, dtype), cost)
      if rel < tol:
        break
    else:
      lam = min(lam * 10.0, 1e12)
      if callback:
        callback(k, jnp.asarray(z, dtype), cost)
      if lam >= 1e12:
        break
  z = jnp.asarray(z, dtype)
  return z, history


def statistics(residual_theta: Callable, theta, n_dof_override: int | None = None):
  """Gauss-Newton statistics at theta (physical units).

  residual_theta: residuals already divided by their noise (so a good fit has
  cost ~ m - n). Returns covariance, 95 % half-widths, correlation, and the
  eigen-directions of the scaled Hessian with their eigenvalues (small ones
  are unidentifiable combinations).
  """
  r = residual_theta(theta)
  J = jax.jacfwd(residual_theta)(theta)
  m, n = J.shape
  dof = n_dof_override if n_dof_override is not None else max(m - n, 1)
  s2 = float(jnp.sum(r**2)) / dof
  H = J.T @ J
  scale = jnp.where(jnp.abs(theta) > 0, jnp.abs(theta), 1.0)
  Hs = H * jnp.outer(scale, scale)
  w, V = jnp.linalg.eigh(Hs)
  cov = jnp.linalg.pinv(H) * max(s2, 1.0) if m > n else jnp.linalg.pinv(H)
  sd = jnp.sqrt(jnp.clip(jnp.diag(cov), 0.0))
  corr = cov / jnp.outer(jnp.where(sd > 0, sd, 1.0), jnp.where(sd > 0, sd, 1.0))
  return {"cov": np.asarray(cov), "ci95": 1.959964 * np.asarray(sd), "corr": np.asarray(corr),
          "eig": np.asarray(w), "directions": np.asarray(V), "s2": s2, "m": m, "n": n}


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
