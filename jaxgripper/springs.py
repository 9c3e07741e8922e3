"""The gripper's non-linear springs: the quadratic law and the cam-follower that realises it.

Springs 1 and 2 follow F(x) = a (x - x0)^2 + b (x - x0) + c (thesis Eq. 7);
spring 3 has (2a, 2b, 2c). The cam-follower (thesis §V, Fig. 9) realises the
law with two linear springs pressing rollers onto a contour y_c(x_c) that
solves Eq. (23); `cam_contour` integrates that ODE and `cam_force` recovers the
force-deflection curve from a contour through Eq. (21)-(22).
"""

import jax
import jax.numpy as jnp
from flax import struct

from jaxgripper.params import GripperParams
from tendonsim import smooth

SPRING_SCALE = jnp.array([1.0, 1.0, 2.0])  # spring 3 has (2a, 2b, 2c), thesis §III-B


def force(p: GripperParams, x: jax.Array) -> jax.Array:
  """Spring forces (3,) N at deflections x (3,) m: Eq. (7), slack (zero) below the offset.

  The cam has no contour below zero deflection, so the follower leaves it:
  the law is applied to a smooth ramp of (x - x0), width `contact_width`.
  """
  d = smooth.ramp(x - p.spring_x0, p.contact_width)
  on = smooth.gate(x - p.spring_x0, p.contact_width)
  return SPRING_SCALE * (p.spring_a * d**2 + p.spring_b * d + p.spring_c * on)  # thesis Eq. (7)


def stiffness(p: GripperParams, x: jax.Array) -> jax.Array:
  """dF/dx (3,) N/m of Eq. (7), on the working range x > x0."""
  return SPRING_SCALE * (2.0 * p.spring_a * (x - p.spring_x0) + p.spring_b)


def deflection_for(p: GripperParams, f: jax.Array) -> jax.Array:
  """Inverse of Eq. (7) on its rising branch: the deflections (3,) m giving forces f (3,) N."""
  a, b, c = p.spring_a * SPRING_SCALE, p.spring_b * SPRING_SCALE, p.spring_c * SPRING_SCALE
  disc = b**2 + 4 * a * (f - c)
  pos = disc > 0
  root = jnp.where(pos, jnp.sqrt(jnp.where(pos, disc, 1.0)), 0.0)  # finite gradient at the vertex
  linear = (f - c) / jnp.where(b > 0, b, 1.0)
  quad = (-b + root) / (2 * jnp.where(a > 0, a, 1.0))
  return p.spring_x0 + jnp.maximum(jnp.where(a > 0, quad, linear), 0.0)


@struct.dataclass
class CamDesign:
  """Cam-follower design parameters (thesis §V), SI units."""

  k: float  # N/m, each linear spring: 11.8 N/cm
  x0: float  # m, 4.9 cm
  F_p: float  # N, spring preload, 22.6 N
  R: float  # m, roller radius, 0.79 cm
  a: float  # N/m^2, desired quadratic coefficient (2 or 4 N/cm^2)
  c: float  # N, desired offset, 1 N


def thesis_cam(a_n_per_cm2: float = 2.0) -> CamDesign:
  return CamDesign(k=1180.0, x0=0.049, F_p=22.6, R=0.0079, a=a_n_per_cm2 * 1e4, c=1.0)


def _eq23(cam: CamDesign, slope, x_c, y_c):
  """Left-hand side of thesis Eq. (23) for contour slope y'_c at (x_c, y_c)."""
  s = 1.0 / jnp.sqrt(1.0 + slope**2)
  return (slope * (y_c + cam.R * s - cam.x0 / 2 + cam.F_p / (4 * cam.k))
          - cam.a / (8 * cam.k) * (x_c - cam.R * slope * s) ** 2 - cam.c / (8 * cam.k))


def _slope(cam, x_c, y_c, guess):
  """Root of Eq. (23) in y'_c nearest `guess`, by Newton steps (root following)."""
  def body(_, s):
    g, dg = jax.value_and_grad(_eq23, argnums=1)(cam, s, x_c, y_c)
    return s - g / dg
  return jax.lax.fori_loop(0, 30, body, guess)


def cam_start(cam: CamDesign):
  """Start of the contour: follower at x_r = 0 with the springs at x0/2 (preload F_p) and force c/2 per roller."""
  phi = jnp.arctan(cam.c / (2 * cam.F_p))  # Eq. (21): tan(phi) = F / F_s
  return cam.R * jnp.sin(phi), cam.x0 / 2 - cam.R * jnp.cos(phi), jnp.tan(phi)


def cam_contour(cam: CamDesign, slope0, length: float = 0.09, n: int = 1800):
  """Integrates Eq. (23) (RK4 in x_c, the slope found by root following) from the start point.

  slope0 picks the branch: Eq. (23) has several roots y'_c at the start; the
  physical, gentle one (branch 1) and a steep one (branch 2) both give the
  designed force (thesis §4.1). Returns x_c, y_c, y'_c, each (n + 1,).
  """
  x_c0, y_c0, _ = cam_start(cam)
  return follow_contour(lambda x, y, s: _slope(cam, x, y, s), x_c0, y_c0, slope0, length, n)


def follow_contour(slope, x0, y0, guess, length: float, n: int):
  """RK4 in x over [x0, x0 + length] in n steps of dy/dx = slope(x, y, guess), a root of the contour's
  equation followed from the last one found (guess). Returns x, y, dy/dx, each (n + 1,)."""
  h = length / n

  def f(x, y, s):
    s = slope(x, y, s)
    return s, s

  def step(carry, _):
    x, y, s = carry
    k1, s = f(x, y, s)
    k2, s2 = f(x + h / 2, y + h / 2 * k1, s)
    k3, s3 = f(x + h / 2, y + h / 2 * k2, s2)
    k4, s4 = f(x + h, y + h * k3, s3)
    y1 = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    s1 = slope(x + h, y1, s4)
    return (x + h, y1, s1), (x + h, y1, s1)

  s0 = slope(x0, y0, guess)
  _, (xs, ys, ss) = jax.lax.scan(step, (x0, y0, s0), None, length=n)
  return (jnp.concatenate([x0[None], xs]), jnp.concatenate([y0[None], ys]), jnp.concatenate([s0[None], ss]))


def cam_force(cam: CamDesign, x_c, y_c, slope):
  """Force-deflection recovered from a contour through Eq. (21)-(22): (x_r, total force)."""
  phi = jnp.arctan(slope)
  x_r = x_c - cam.R * jnp.sin(phi)  # Eq. (21)
  y_r = y_c + cam.R * jnp.cos(phi)  # Eq. (21)
  F_s = 4 * cam.k * (y_r - cam.x0 / 2) + cam.F_p  # Eq. (22)
  return x_r, 2.0 * F_s * jnp.tan(phi)  # Eq. (21): F = F_s tan(phi) per roller, two rollers


def cam_branches(cam: CamDesign):
  """Start slopes of the real branches of Eq. (23) with positive slope (force pushes outwards)."""
  x_c0, y_c0, _ = cam_start(cam)
  grid = jnp.linspace(0.0, 50.0, 50001)
  g = jax.vmap(lambda s: _eq23(cam, s, x_c0, y_c0))(grid)
  crossings = jnp.nonzero(jnp.sign(g[:-1]) != jnp.sign(g[1:]), size=4, fill_value=-1)[0]
  return [float(grid[i]) for i in crossings if int(i) >= 0]


def cam_force_geometric(cam: CamDesign, x_c, y_c, x_r):
  """Force-deflection of a contour by an independent route: roller geometry and virtual work.

  The roller of radius R rests on the contour: its centre height is the upper
  envelope y_r(x_r) = max_j [y_c,j + sqrt(R^2 - (x_c,j - x_r)^2)]; virtual work
  on the two rollers gives F = 2 F_s(y_r) dy_r/dx_r. Returns total force at x_r.
  """
  dx = x_c[None, :] - x_r[:, None]
  cap = jnp.sqrt(jnp.maximum(cam.R**2 - dx**2, 0.0))
  y_r = jnp.max(jnp.where(jnp.abs(dx) <= cam.R, y_c[None, :] + cap, -jnp.inf), axis=1)
  F_s = 4 * cam.k * (y_r - cam.x0 / 2) + cam.F_p  # Eq. (22)
  return 2.0 * F_s * jnp.gradient(y_r, x_r)


def require_travel(p: GripperParams, forces, what: str) -> None:
  """Raises InputError if spring forces (3,) N would drive a spring past `spring_travel` (a set-up check)."""
  import numpy as np

  from tendonsim.errors import InputError
  x = np.asarray(deflection_for(p, jnp.asarray(forces)))
  worst = int(np.argmax(x))
  if x[worst] > float(p.spring_travel):
    raise InputError(f"parameter 'spring_travel': {what} drives spring {worst + 1} to {1e3 * x[worst]:.1f} mm, "
                     f"past its {1e3 * float(p.spring_travel):.1f} mm travel")
