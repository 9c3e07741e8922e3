"""The cam-follower contour for the full spring law a x^2 + b x + c, and the checks a printed cam must pass.

Thesis Eq. (23) designs the contour for a x^2 + c; the law of Eq. (7) also
has the linear term b x, which enters Eq. (23) as b x_r / (8 k) beside
a x_r^2 / (8 k) (per roller F/2 = F_s tan(phi), Eq. 21-22, with
x_r = x_c - R sin(phi)). The contour is integrated along x_c (RK4) with the
slope y'_c found at each point by root following; its derivative with
respect to the design is the implicit one: Newton iterations run without
gradient and one differentiable Newton step at the converged root gives
ds = -(dg/dtheta) / (dg/ds).

Eq. (23) is unchanged when a, b, c, k and F_p are scaled together, so spring
3's (2a, 2b, 2c) uses the same contour with linear springs of 2k and
preload 2 F_p.
"""

import jax
import jax.numpy as jnp
from flax import struct

from jaxgripper import springs

NEWTON_ITERATIONS = 8


@struct.dataclass
class CamGeometry:
  """A contour and what the roller does on it, each (n + 1,), SI units."""

  x_c: jax.Array  # m, contact point along the cam
  y_c: jax.Array  # m, contour height above the centre line
  slope: jax.Array  # y'_c = tan(phi), Eq. (21)
  x_r: jax.Array  # m, roller centre (the spring deflection), Eq. (21)
  y_r: jax.Array  # m, roller centre height, Eq. (21)
  force: jax.Array  # N, total force of the two rollers, Eq. (21)-(22)
  spring_force: jax.Array  # N, F_s of both linear springs, Eq. (22)
  curvature_R: jax.Array  # 1, R y''_c / (1 + y'_c^2)^(3/2): above 1 the roller cannot touch the contour there
  residual: jax.Array  # N, Eq. (23) residual times 8k left by the root following


def _eq23(cam: springs.CamDesign, b, s, x_c, y_c):
  """Thesis Eq. (23) with the law's linear term b x_r added, for slope s at (x_c, y_c)."""
  n = 1.0 / jnp.sqrt(1.0 + s**2)
  x_r = x_c - cam.R * s * n  # Eq. (21)
  return (s * (y_c + cam.R * n - cam.x0 / 2 + cam.F_p / (4 * cam.k))
          - (cam.a * x_r**2 + b * x_r + cam.c) / (8 * cam.k))  # Eq. (23) + b x_r / (8k)


def slope(cam: springs.CamDesign, b, x_c, y_c, guess):
  """Root y'_c of the generalised Eq. (23) nearest `guess`; implicit derivative (see module docstring)."""
  g = lambda s: _eq23(cam, b, s, x_c, y_c)
  stop = jax.lax.stop_gradient

  def body(_, s):
    val, ds = jax.value_and_grad(lambda t: _eq23(stop(cam), stop(b), t, stop(x_c), stop(y_c)))(s)
    return s - val / ds
  s = jax.lax.fori_loop(0, NEWTON_ITERATIONS, body, stop(guess))
  val, ds = jax.value_and_grad(g)(s)
  return s - val / stop(ds)


def contour(cam: springs.CamDesign, b, length, n: int = 400) -> CamGeometry:
  """Integrates the generalised Eq. (23) from the start of the gentle branch (thesis branch 1) over x_c in [x_c0, x_c0 + length]."""
  x_c0, y_c0, s_start = springs.cam_start(cam)  # x_r = 0: tan(phi) = c / (2 F_p), the branch-1 root
  x_c, y_c, s = springs.follow_contour(lambda x, y, g: slope(cam, b, x, y, g), x_c0, y_c0, s_start, length, n)
  x_r, force = springs.cam_force(cam, x_c, y_c, s)  # Eq. (21)-(22)
  phi = jnp.arctan(s)
  y_r = y_c + cam.R * jnp.cos(phi)  # Eq. (21)
  F_s = 4 * cam.k * (y_r - cam.x0 / 2) + cam.F_p  # Eq. (22)
  d2 = jnp.gradient(s, x_c)
  curv = cam.R * d2 / (1.0 + s**2) ** 1.5
  res = 8 * cam.k * jax.vmap(lambda si, xi, yi: _eq23(cam, b, si, xi, yi))(s, x_c, y_c)
  return CamGeometry(x_c=x_c, y_c=y_c, slope=s, x_r=x_r, y_r=y_r, force=force, spring_force=F_s,
                     curvature_R=curv, residual=res)


def extent(cam: springs.CamDesign, geo: CamGeometry):
  """Bounding box (x, y) in m of the cam plate with the rollers on it: the roller's path from x_r = 0
  to the end, one roller radius beyond each end, and both sides of the centre line."""
  return geo.x_r[-1] + 2 * cam.R, 2 * (jnp.max(geo.y_r) + cam.R)
