"""Friction along the tendon routes: capstan pins, bushing and bearing pulleys, constant losses.

Each routing element passes tension on as T_out = eta * T_in (thesis §III-B)
with eta from Eq. (14) for a line slipping over a fixed pin and Eq. (15) for a
bushing- or bearing-supported pulley, less a constant (Coulomb-like) loss per
element: Exp. 2's losses are nearly constant in newtons, which a purely
proportional eta cannot give. Paying out (the joint pulling the line back) the
relation runs the other way; a smooth sign blends the two.
"""

import jax
import jax.numpy as jnp

from jaxgripper.params import GripperParams
from tendonsim import smooth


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


def joint2_efficiency(p: GripperParams, q1, velocity=0.0):
  """Efficiency eta_1 of Eq. (5): tension reaching joint 2 over spring tension, proportional part only.

  The constant losses are applied by `along_route`; Eq. (5)-(6) take the
  proportional part, with the smooth sign of the line's velocity choosing
  hauling (eta) or paying out (1/eta).
  """
  eta = jnp.prod(route_etas(p, q1))
  s = smooth.sign(velocity, p.friction_velocity)
  return jnp.exp(s * jnp.log(eta))


def relax(state, tension, p: GripperParams, dt):
  """Viscoelastic relaxation (Exp. 2): the loss state tracks relax_fraction * tension with relax_time.

  Returns (new state, relaxed tension). Exact discretisation of a first-order lag.
  """
  g = 1.0 - jnp.exp(-dt / p.relax_time)
  state = state + g * (p.relax_fraction * tension - state)
  return state, tension - state
