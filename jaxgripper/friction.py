"""Friction along the tendon routes: capstan pins, bushing and bearing pulleys, constant losses.

Each routing element passes tension on as T_out = eta * T_in (thesis §III-B)
with eta from Eq. (14) for a line slipping over a fixed pin and Eq. (15) for a
bushing- or bearing-supported pulley, less a constant (Coulomb-like) loss per
element: Exp. 2's losses are nearly constant in newtons, which a purely
proportional eta cannot give. Paying out (the joint pulling the line back) the
relation runs the other way. Which way is set by a bristle state of the line
(`bristle`): the line must move `route_slip` before its routing friction
reverses, so the friction is a hysteresis in position, not a steep function of
velocity (a velocity-regularised sign with a narrow width is an explicit
damping far beyond what the 10-12 g phalanges can integrate at the 0.6 ms step).

`bristle` is the one friction law of the gripper's stick-slip contacts: an
elasto-plastic (Dahl-type) bristle of stiffness k whose deflection z is
carried from step to step and smoothly clipped at the capacity F_c / k, so the
force k z holds any load below F_c without creep and saturates at F_c when
sliding.
"""

import jax
import jax.numpy as jnp

from jaxgripper.params import GripperParams


def capstan_eta(mu, wrap):
  """Thesis Eq. (14): eta = exp(-mu psi) for a line slipping over a fixed pin, wrap psi (rad)."""
  return jnp.exp(-mu * wrap)


def pulley_eta(alpha, included):
  """Thesis Eq. (15): efficiency of a supported pulley.

  alpha = r_p / (mu r_j) for a journal (bushing), r_p / (f_d d) for a rolling
  bearing. `included` is the angle between the incoming and outgoing line
  (pi: straight through, no load, eta = 1; 0: the line doubles back). Extra
  full turns of winding do not change it (thesis Exp. 2).
  """
  cz = jnp.cos(included)
  return (alpha**2 + cz - jnp.sqrt((1.0 + cz) * (2.0 * alpha**2 + cz - 1.0))) / (alpha**2 - 1.0)


def included_angle(wrap):
  """Angle between the line's two straight runs for a wrap angle (rad): pi - (wrap mod 2 pi)."""
  return jnp.pi - jnp.mod(wrap, 2 * jnp.pi)


def bearing_alpha(p: GripperParams):
  return p.pulley_r / (p.bearing_fd * p.bearing_d)


def bushing_alpha(p: GripperParams, radius):
  return radius / (p.bushing_mu * p.bushing_rj)


def pass_on(tension, eta, loss, direction):
  """Tension after one element. direction in [-1, 1]: +1 hauling in (losses reduce it), -1 paying out."""
  haul = jnp.maximum(eta * tension - loss, 0.0)
  pay = tension / eta + loss
  w = 0.5 * (1.0 + direction)
  return w * haul + (1.0 - w) * pay


def route_etas(p: GripperParams, q1):
  """Efficiencies of the elements of tendon 1's route from its spring to joint 2, in order, (8,).

  Four wrist bearing pulleys (wraps `wrist_wrap`), the differential's carrier
  pulley (line doubles back), a routing pin in the base, the bushing pulley of
  joint 1 (wrap pin_wrap + q1: the line wraps further as the joint closes) and
  a routing pin in the proximal phalanx.
  """
  a_b = bearing_alpha(p)
  wrist = pulley_eta(a_b, included_angle(p.wrist_wrap))
  diff = pulley_eta(a_b, jnp.zeros(()))[None]
  pin = capstan_eta(p.pin_mu, p.pin_wrap)[None]
  joint1 = pulley_eta(bushing_alpha(p, p.r1), included_angle(p.pin_wrap + q1))[None]
  return jnp.concatenate([wrist, diff, pin, joint1, pin])


ROUTE_POSITIONS = {2: 2, 3: 4, 4: 8}  # thesis Exp. 2: position -> elements passed (after spring = position 1)


def along_route(p: GripperParams, tension, q1, direction=1.0):
  """Tension after each element of the route (8,), hauling in by default."""
  etas = route_etas(p, q1)

  def body(t, el):
    eta, loss = el
    t1 = pass_on(t, eta, loss, direction)
    return t1, t1
  _, out = jax.lax.scan(body, tension, (etas, jnp.broadcast_to(p.constant_loss, etas.shape)))
  return out


def joint2_efficiency(p: GripperParams, q1, direction=1.0):
  """Efficiency eta_1 of Eq. (5): tension reaching joint 2 over spring tension, proportional part only.

  The constant losses are applied by `along_route`; Eq. (5)-(6) take the
  proportional part. direction in [-1, 1] (the line's bristle state over
  `route_slip`): +1 hauling in (eta), -1 paying out (1/eta), blended between.
  """
  eta = jnp.prod(route_etas(p, q1))
  return jnp.exp(direction * jnp.log(eta))


def smooth_clip(u, width):
  """Clip of u to [-1, 1] with its corners rounded by a quadratic over [1 - width, 1 + width] (C1).

  Exactly u for |u| <= 1 - width and exactly +-1 beyond 1 + width: a bristle
  loaded below (1 - width) of its capacity keeps its deflection bit for bit,
  however many steps it is updated (no creep), and one pushed beyond slides at
  the capacity. The derivative falls linearly from 1 to 0 across the corner.
  """
  def corner(x):  # x - x^2 / (4 width) on [0, 2 width]; 0 below, width above
    xc = jnp.clip(x, 0.0, 2.0 * width)
    return xc - xc * xc / (4.0 * width)
  inner = 1.0 - width
  return jnp.clip(u, -inner, inner) + corner(u - inner) - corner(-u - inner)


def bristle(z, dx, capacity, stiffness, width):
  """Elasto-plastic (Dahl-type) bristle update: the new deflection z (m or rad) after a slip dx.

  The force is stiffness * z; its magnitude is capped at capacity (>= 0) by
  clipping z to capacity / stiffness, smoothly over `width` (a fraction of
  the capacity, `smooth_clip`). A load below (1 - width) x the capacity is
  held by an elastic deflection that does not creep at all; beyond it the
  contact slides at the capacity.
  """
  zmax = (capacity + 1e-9) / stiffness
  return zmax * smooth_clip((z + dx) / zmax, width)


def bristle_rate(z, v, capacity, stiffness, width, dt):
  """Rate of the bristle deflection (LuGre's dz/dt) at slip speed v over one step dt: v while
  sticking, ~0 while sliding at the capacity. Its product with a damping is the LuGre sigma_1 term."""
  return (bristle(z, v * dt, capacity, stiffness, width) - z) / dt


def relax(state, tension, p: GripperParams, dt):
  """Viscoelastic relaxation (Exp. 2): the loss state tracks relax_fraction * tension with relax_time.

  Returns (new state, relaxed tension). Exact discretisation of a first-order lag.
  """
  g = 1.0 - jnp.exp(-dt / p.relax_time)
  state = state + g * (p.relax_fraction * tension - state)
  return state, tension - state
