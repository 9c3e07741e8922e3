"""Static equilibrium of the joint, the paper's force estimate and stiffness.

The solver finds the distal pose at which tendon, bending, gravity and external
loads balance, by damped Newton steps on the 6-D wrench. Gradients of the
solution come from the implicit function theorem (`jax.lax.custom_root`), not
from differentiating the iterations. Jit-compiled by the caller; vmappable.

Variables: x = (B_o, r), the distal origin and the rotation vector of B_R_D;
problems that also seek motor positions or a pusher force append them to x.
"""

from typing import Callable

import jax
import jax.numpy as jnp
from flax import struct
from jax.custom_derivatives import SymbolicZero

from jaxtensegrity import forces, geometry
from jaxtensegrity.params import JointParams

MOMENT_SCALE = 0.03  # m; a moment divided by it weighs like a force in the merit function
SLACK_TENSION = 0.05  # N; below this a tendon counts as slack
PUSH_SCALE = 1e3  # N/m; weighs the pusher's position constraint like a force
RESIDUAL_TOL = 1e-6  # merit norm (N) above which a solve counts as failed


@struct.dataclass
class Equilibrium:
  """A solved static pose and everything the protocols read off it."""

  B_o: jax.Array  # (3,) m, distal origin
  rotvec: jax.Array  # (3,) rad, rotation vector of B_R_D
  B_R_D: jax.Array  # (3, 3)
  L: jax.Array  # (3, 4) m, tendon vectors (paper Eq. 3)
  tension: jax.Array  # (4,) N, true tensions in the joint (actuation 1-3, central)
  motor_tension: jax.Array  # (3,) N, tensions at the modulators
  take_up: jax.Array  # (3,) m
  motor_pos: jax.Array  # (3,) m
  ext_force: jax.Array  # (3,) N, external force applied
  wrench_residual: jax.Array  # (6,) N and N m, net force and moment left over
  residual_norm: jax.Array  # () N, merit norm of the residual
  bend: jax.Array  # () rad, angle between the distal and base axes
  slack: jax.Array  # (4,) bool, tension below SLACK_TENSION
  collapsed: jax.Array  # () bool, no equilibrium: unsolved, a tendon slack, or bent past range


def pose(x: jax.Array):
  return x[:3], geometry.rotvec_to_matrix(x[3:6])


def net_wrench(p: JointParams, x, motor_pos, B_f_ext, D_point, slide):
  """Net wrench on the distal frame at pose x (gravity included), and tendon state.

  slide: (4,) in [-1, 1], how far each actuation tendon's friction is mobilised
  and in which direction (+1: fully sliding, paying out); the 4th entry is unused.
  """
  B_o, B_R_D = pose(x)
  zero = jnp.zeros(3)
  ts = _with_slide(p, forces.tendon_state(p, B_o, B_R_D, zero, zero, motor_pos), slide)
  force, moment = forces.wrench_from_tendons(p, ts, B_R_D, zero, B_f_ext, D_point)
  m, D_c, _ = geometry.mass_properties(p)
  weight = m * jnp.asarray(p.gravity)
  force = force + weight  # paper Eq. (2), gravity folded in
  moment = moment + jnp.cross(B_R_D @ D_c, weight)
  return jnp.concatenate([force, moment]), ts


def _with_slide(p, ts, slide):
  """Applies quasi-static friction, mobilised by `slide`, to the actuation tendons."""
  t_joint = ts.motor_tension * jnp.exp(forces.friction_mu_psi(p, ts.wrap_hole) * slide[:3])
  return ts.replace(tension=jnp.concatenate([t_joint, ts.tension[3:]]))


def presliding(p: JointParams, eq: "Equilibrium", sliding: jax.Array) -> jax.Array:
  """Friction mobilisation after each tendon has slid by `sliding` (m) from rest at eq, (3,).

  Dahl-like: tanh(s / s0). Capstan friction along an elastic line is fully
  mobilised once the line has slipped by its stretch difference over the
  route, s0 = mu psi T / (EA / l) = mu psi T / cable_k (plus the slack width).
  """
  ts = forces.tendon_state(p, eq.B_o, eq.B_R_D, jnp.zeros(3), jnp.zeros(3), eq.motor_pos)
  s0 = forces.friction_mu_psi(p, ts.wrap_hole) * ts.motor_tension / p.cable_k + p.slack_width
  return jnp.tanh(sliding[..., :3] / s0)


def _merit(r):
  scale = jnp.concatenate([jnp.ones(3), jnp.full(3, 1.0 / MOMENT_SCALE), jnp.ones(r.shape[0] - 6)])
  return jnp.sqrt(jnp.sum((r * scale) ** 2))


def _newton_step(f, x, r, J):
  """`newton_root`'s step from x (residual r, Jacobian J): the Newton step with its best-of line search, or x
  itself where no trial lowers the merit. (`newton_root` keeps its own copy of these lines, so that its
  compiled programs, and the closed loop's figures, stay bit for bit as they were.)"""
  alphas = jnp.array([1.0, 0.5, 0.25, 0.1, 0.03, 0.01])
  dx = jnp.linalg.solve(J, -r)
  dx = jnp.where(jnp.all(jnp.isfinite(dx)), dx, jnp.zeros_like(dx))
  trial = x[None] + alphas[:, None] * dx[None]
  merits = jax.vmap(lambda y: _merit(f(y)))(trial)
  merits = jnp.where(jnp.isfinite(merits), merits, jnp.inf)
  best = jnp.argmin(merits)
  return jnp.where(merits[best] < _merit(r), trial[best], x)


def newton_root(f: Callable, x0: jax.Array, iterations: int = 40) -> jax.Array:
  """Root of f by Newton steps with a best-of line search; implicit gradients."""
  alphas = jnp.array([1.0, 0.5, 0.25, 0.1, 0.03, 0.01])

  def solve(f, x0):
    def body(_, x):
      r = f(x)
      J = jax.jacfwd(f)(x)
      dx = jnp.linalg.solve(J, -r)
      dx = jnp.where(jnp.all(jnp.isfinite(dx)), dx, jnp.zeros_like(dx))
      trial = x[None] + alphas[:, None] * dx[None]
      merits = jax.vmap(lambda y: _merit(f(y)))(trial)
      merits = jnp.where(jnp.isfinite(merits), merits, jnp.inf)
      best = jnp.argmin(merits)
      return jnp.where(merits[best] < _merit(r), trial[best], x)
    return jax.lax.fori_loop(0, iterations, body, x0)

  def tangent_solve(g, y):
    return jnp.linalg.solve(jax.jacfwd(g)(y), y)

  return jax.lax.custom_root(f, x0, solve, tangent_solve)


def newton_root_fwd(f: Callable, x0: jax.Array, iterations: int = 40):
  """`newton_root`'s iteration for programs that differentiate many solves in forward mode (a fit's Jacobian),
  with what the caller reads off the root carried along: f(x) -> (residual, aux); returns (root, aux at it).

  Each evaluation takes the residual, aux and their Jacobians in x from one `jax.jacfwd(has_aux=True)` pass
  (the values as the jvp's primal, which may round apart from f(x) in the last bit): at x0, then after each of
  the `iterations` steps (the same steps as `newton_root`). The tangents of root and aux come from the implicit
  function theorem at the root, dx = -J^-1 (df/dc . dc) and d aux = (d aux/dc . dc) + (d aux/dx) dx, with J and
  d aux/dx those of the last evaluation, and the jvp only through the inputs whose tangents are not zero: so a
  differentiated solve adds one jvp of f to its program, where
  `newton_root` followed by a call of f at the root adds three. Converged roots equal `newton_root`'s to solver
  tolerance. Linear in the tangents, so reverse mode works too.
  """
  fc, consts = jax.closure_convert(f, x0)

  def loop(x0, consts):
    g = lambda x: fc(x, *consts)

    def both(x):
      out = g(x)
      return out, out

    def evaluate(x):
      (J, J_aux), (r, aux) = jax.jacfwd(both, has_aux=True)(x)
      return r, J, aux, J_aux

    def body(k, carry):
      x, r, J, _, _ = carry
      x = jnp.where(k == 0, x, _newton_step(lambda y: g(y)[0], x, r, J))  # the first pass only evaluates x0
      return (x, *evaluate(x))
    shapes = jax.eval_shape(evaluate, x0)
    zeros = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), shapes)
    return jax.lax.fori_loop(0, iterations + 1, body, (x0, *zeros))

  @jax.custom_jvp
  def solve(x0, *consts):
    x, _, _, aux, _ = loop(x0, consts)
    return x, aux

  def solve_jvp(primals, tangents):
    x0, *cs = primals
    _, *dcs = tangents
    x, _, J, aux, J_aux = loop(x0, cs)
    moved = [k for k, t in enumerate(dcs) if not isinstance(t, SymbolicZero)]  # the rest stay constants

    def f_moved(*c_moved):
      c = list(cs)
      for k, v in zip(moved, c_moved):
        c[k] = v
      return fc(x, *c)
    if not moved:
      zero = lambda a: jnp.zeros(a.shape, a.dtype)
      return (x, aux), (zero(x), jax.tree_util.tree_map(zero, aux))
    _, (rhs, daux) = jax.jvp(f_moved, tuple(cs[k] for k in moved), tuple(dcs[k] for k in moved))
    dx = -jnp.linalg.solve(J, rhs)
    return (x, aux), (dx, jax.tree_util.tree_map(lambda d, Jx: d + Jx @ dx, daux, J_aux))
  solve.defjvp(solve_jvp, symbolic_zeros=True)  # a constant's zero tangent adds no jvp code

  return solve(x0, *consts)


def initial_guess(p: JointParams) -> jax.Array:
  return jnp.concatenate([geometry.reference_origin(p), jnp.zeros(3)])


def _package(p, x, motor_pos, f_ext, D_point, slide) -> Equilibrium:
  r, ts = net_wrench(p, x[:6], motor_pos, f_ext, D_point, slide)
  return _package_state(p, x, r, ts, motor_pos, f_ext)


def _package_state(p, x, r, ts, motor_pos, f_ext) -> Equilibrium:
  """The Equilibrium at pose x from its net wrench r and tendon state ts (`net_wrench`'s outputs there)."""
  B_o, R = pose(x)
  bend = jnp.arccos(jnp.clip(R[2, 2], -1.0, 1.0))
  res = _merit(r)
  slack = ts.tension < SLACK_TENSION
  collapsed = (res > RESIDUAL_TOL) | jnp.any(slack) | (bend > p.max_bend) | ~jnp.all(jnp.isfinite(x))
  return Equilibrium(B_o=B_o, rotvec=x[3:6], B_R_D=R, L=ts.L, tension=ts.tension,
                     motor_tension=ts.motor_tension, take_up=ts.take_up, motor_pos=motor_pos,
                     ext_force=f_ext, wrench_residual=r, residual_norm=res, bend=bend, slack=slack,
                     collapsed=collapsed)


def _defaults(p, f_ext, D_point, slide):
  f_ext = jnp.zeros(3) if f_ext is None else jnp.asarray(f_ext)
  D_point = geometry.D_holder(p) if D_point is None else jnp.asarray(D_point)
  slide = jnp.zeros(4) if slide is None else jnp.asarray(slide)
  return f_ext, D_point, slide


def equilibrium(p: JointParams, motor_pos, f_ext=None, D_point=None, slide=None, x0=None,
                iterations: int = 40) -> Equilibrium:
  """Distal pose and all tensions for given motor positions and an external force.

  slide: (4,) in [-1, 1], mobilised friction of each tendon (see `net_wrench`;
  zero: the frictionless equilibrium, the rest state after settling).
  """
  f_ext, D_point, slide = _defaults(p, f_ext, D_point, slide)
  x0 = initial_guess(p) if x0 is None else x0
  f = lambda x: net_wrench(p, x, motor_pos, f_ext, D_point, slide)[0]
  x = newton_root(f, x0, iterations)
  return _package(p, x, motor_pos, f_ext, D_point, slide)


def pretension(p: JointParams, target, f_ext=None, D_point=None, iterations: int = 40,
               root: Callable | None = None) -> Equilibrium:
  """Equilibrium with the motor positions that give joint-side tensions `target` (3,) N.

  root: None (`newton_root`), or `newton_root_fwd` where a fit differentiates the solve in forward mode."""
  f_ext, D_point, slide = _defaults(p, f_ext, D_point, None)
  target = jnp.broadcast_to(jnp.asarray(target), (3,))

  def f(y):
    r, ts = net_wrench(p, y[:6], y[6:9], f_ext, D_point, slide)
    return jnp.concatenate([r, ts.tension[:3] - target])
  y0 = jnp.concatenate([initial_guess(p), jnp.zeros(3)])
  if root is not None:
    def f_state(y):
      r, ts = net_wrench(p, y[:6], y[6:9], f_ext, D_point, slide)
      return jnp.concatenate([r, ts.tension[:3] - target]), (r, ts)
    y, (r, ts) = root(f_state, y0, iterations)
    return _package_state(p, y[:6], r, ts, y[6:9], f_ext)
  y = newton_root(f, y0, iterations)
  return _package(p, y[:6], y[6:9], f_ext, D_point, slide)


def pushed(p: JointParams, motor_pos, direction, delta, B_start, D_point=None, slide=None,
           x0=None, iterations: int = 40):
  """Displacement-controlled push: the point D_point is moved by `delta` (m) along
  `direction` from B_start by a frictionless pusher (the UR5e of paper §3.1).

  Returns (Equilibrium, pusher force magnitude along `direction` in N).
  """
  _, D_point, slide = _defaults(p, None, D_point, slide)
  d = jnp.asarray(direction) / jnp.linalg.norm(jnp.asarray(direction))

  def f(y):
    r, _ = net_wrench(p, y[:6], motor_pos, y[6] * d, D_point, slide)
    B_o, R = pose(y)
    gap = jnp.dot(d, B_o + R @ D_point - B_start) - delta
    return jnp.concatenate([r, (PUSH_SCALE * gap)[None]])
  y0 = jnp.concatenate([initial_guess(p) if x0 is None else x0, jnp.zeros(1)])
  y = newton_root(f, y0, iterations)
  return _package(p, y[:6], motor_pos, y[6] * d, D_point, slide), y[6]


@struct.dataclass
class Hold:
  """A static problem of the joint held at fixed motor positions: an external force and, with `push`, a
  frictionless pusher moving D_point by `delta` along `direction` from B_start (`pushed`); without it the
  loaded equilibrium (`equilibrium`). One solver serves both, so a batch of either or both (leaves with a
  leading axis) is one vmapped `held`."""

  motor_pos: jax.Array  # (3,) m
  f_ext: jax.Array  # (3,) N, base frame, applied at D_point
  direction: jax.Array  # (3,) unit push direction, base frame; zero without a pusher
  delta: jax.Array  # () m, the pusher's displacement along direction
  B_start: jax.Array  # (3,) m, where the pushed point starts
  D_point: jax.Array  # (3,) m, distal frame: where f_ext and the pusher act
  slide: jax.Array  # (4,) in [-1, 1], mobilised friction (see `net_wrench`)
  x0: jax.Array  # (6,) initial pose (B_o, rotation vector)
  push: jax.Array  # () 1.0 with the pusher, 0.0 without (a float: `newton_root_fwd` hoists float closures only)


def held(p: JointParams, h: Hold, iterations: int = 40, root: Callable = newton_root_fwd):
  """The joint at rest under h: (Equilibrium, pusher force along h.direction in N, 0 without a pusher).

  Unknowns: the pose and the pusher force. Without the pusher its row is the force itself (zero from the
  start), so the Jacobian is block-diagonal and the Newton steps on the pose are those of `equilibrium`; with
  it they are those of `pushed` (the same residual rows, equal to rounding). root: `newton_root_fwd`, or any
  root finder of its signature (f(y) -> (residual, aux); returns (y, aux)).
  """
  def f(y):
    f_ext = h.f_ext + y[6] * h.direction
    r, ts = net_wrench(p, y[:6], h.motor_pos, f_ext, h.D_point, h.slide)
    B_o, R = pose(y)
    gap = jnp.dot(h.direction, B_o + R @ h.D_point - h.B_start) - h.delta
    return jnp.concatenate([r, jnp.where(h.push > 0.5, PUSH_SCALE * gap, y[6])[None]]), (r, ts)
  y, (r, ts) = root(f, jnp.concatenate([h.x0, jnp.zeros(1, h.x0.dtype)]), iterations)
  return _package_state(p, y[:6], r, ts, h.motor_pos, h.f_ext + y[6] * h.direction), y[6]


def estimate_force(L: jax.Array, F_t: jax.Array) -> jax.Array:
  """Paper Eq. (3): F_hat_e = -[L1/|L1|, ..., L4/|L4|] F_t, (3,) N."""
  return -(L / jnp.linalg.norm(L, axis=0)) @ F_t


def stiffness(delta_force: jax.Array, delta_z: jax.Array) -> jax.Array:
  """Paper Eq. (1): K_hat = |dF_e| / |dz|, N/m."""
  return jnp.linalg.norm(delta_force, axis=-1) / jnp.linalg.norm(delta_z, axis=-1)


def holder_position(p: JointParams, eq: Equilibrium, extension=0.0) -> jax.Array:
  return eq.B_o + eq.B_R_D @ geometry.D_holder(p, extension)


def lock_at(p: JointParams, eq: Equilibrium) -> JointParams:
  """Clamps all three modulators at the state of eq (paper Fig. 2c): tensions carry on unchanged,
  but from here only the line stretches (the spring is bypassed)."""
  # locked law T = k_c * ramp(e - lock_compression): continuous at e = take_up when lock_compression = e - T/k_c
  lock = eq.take_up - eq.motor_tension / p.cable_k
  return p.replace(locked=jnp.ones(3), lock_compression=lock)
