"""Tendon force laws of the joint, as smooth functions of the current state.

Everything MuJoCo's constraint solver would otherwise do (one-sided tendons,
spring travel stops, friction) is a smooth custom force here, so that the
differentiable model has no constraint rows. The wrench is computed from the
pose and velocity of this very step (no one-step lag).

Tendon i (actuation, i = 1..3): the motor pulls the slider in by s_i; the
modulator's take-up is e_i = preload_i + s_i + (|L_i| - |L_i|_ref). The spring
(k_s) and the line through the sheath (k_c) are in series until the spring goes
solid; the clamping-plate lock bypasses the spring. Tension leaves the
modulator as T_m and reaches the joint as T_j after the capstan friction of the
sheath and the proximal hole.
"""

import jax
import jax.numpy as jnp
from flax import struct

from jaxtensegrity import geometry
from jaxtensegrity.params import JointParams
from tendonsim import smooth


@struct.dataclass
class TendonState:
  """Per-tendon quantities at one instant (actuation tendons first, then central)."""

  L: jax.Array  # (3, 4) m, tendon vectors, distal end -> proximal end (paper Eq. 3)
  length: jax.Array  # (4,) m
  rate: jax.Array  # (4,) m/s, lengthening rate
  take_up: jax.Array  # (3,) m, modulator take-up e_i
  motor_tension: jax.Array  # (3,) N, tension leaving the modulator (T_m)
  tension: jax.Array  # (4,) N, tension in the joint: what acts on the distal frame
  wrap_hole: jax.Array  # (3,) rad, bend of each tendon at its proximal hole


def reference_lengths(p: JointParams) -> jax.Array:
  """|L_i| at the reference (straight) pose, (4,)."""
  L = geometry.tendon_vectors(p, geometry.reference_origin(p), jnp.eye(3))
  return jnp.linalg.norm(L, axis=0)


def modulator_tension(p: JointParams, take_up: jax.Array) -> jax.Array:
  """Tension leaving a stiffness modulator for a given take-up, (3,) N.

  Spring and line in series, k = k_s k_c / (k_s + k_c), until the spring is
  solid at compression `spring_travel`, beyond which only the line stretches;
  slack below zero take-up. With the lock the spring is bypassed (paper Fig. 2c).
  """
  ks, kc, w = p.spring_k, p.cable_k, p.slack_width
  k_series = ks * kc / (ks + kc)
  e_solid = ks * p.spring_travel / k_series  # take-up at which the spring force reaches k_s * travel
  free = k_series * smooth.ramp(take_up, w) + (kc - k_series) * smooth.ramp(take_up - e_solid, w)
  locked = kc * smooth.ramp(take_up - p.lock_compression, w)  # spring compression frozen, only the line stretches
  return (1.0 - p.locked) * free + p.locked * locked


def friction_mu_psi(p: JointParams, wrap_hole: jax.Array) -> jax.Array:
  """Capstan exponent magnitude mu*psi of sheath plus proximal hole (Euler-Eytelwein), (3,)."""
  return p.mu_sheath * p.wrap_sheath + p.mu_hole * wrap_hole


def friction_activation(p: JointParams, rate: jax.Array) -> jax.Array:
  """Smooth sign of the sliding rate with a Stribeck stiction excess at low speed, (3,)."""
  stiction = 1.0 + (p.stiction_ratio - 1.0) * jnp.exp(-(rate / p.stribeck_velocity) ** 2)
  return stiction * smooth.sign(rate, p.friction_velocity)


def capstan_exponent(p: JointParams, rate: jax.Array, wrap_hole: jax.Array) -> jax.Array:
  """Signed capstan exponent: T_joint = T_motor * exp(exponent).

  Paying out (rate > 0, the joint pulls the line) the joint side carries more;
  reeling in, less.
  """
  return friction_mu_psi(p, wrap_hole) * friction_activation(p, rate)


def tendon_state(p: JointParams, B_o, B_R_D, B_v, B_w, motor_pos) -> TendonState:
  """Lengths, rates and tensions of all four tendons at a pose and twist.

  B_v: velocity of the distal origin; B_w: angular velocity, both in the base frame.
  motor_pos: (3,) m, slider positions (pull-in positive).
  """
  L = geometry.tendon_vectors(p, B_o, B_R_D)
  length = smooth.safe_norm(L, axis=0)
  u = L / length
  D_pts = jnp.concatenate([geometry.D_fixations(p), geometry.D_q(p)[None]], axis=0)
  B_arm = D_pts @ B_R_D.T  # (4, 3) distal ends relative to the distal origin
  B_vel = B_v + jnp.cross(B_w, B_arm)
  rate = -jnp.sum(u.T * B_vel, axis=1)  # d|L|/dt; the proximal ends are fixed
  ref = reference_lengths(p)
  take_up = p.spring_preload + motor_pos + (length[:3] - ref[:3])
  gate = smooth.gate(take_up, p.slack_width)
  t_motor = modulator_tension(p, take_up) + p.tendon_damping * rate[:3] * gate
  # bend at the hole: the line arrives along +z (the sheath axis) and leaves towards the fixation
  leave = -u[:, :3]
  ez = jnp.array([0.0, 0.0, 1.0], dtype=leave.dtype)
  wrap_hole = 2.0 * jnp.arctan2(smooth.safe_norm(leave.T - ez, axis=1), smooth.safe_norm(leave.T + ez, axis=1))
  t_joint = t_motor * jnp.exp(capstan_exponent(p, rate[:3], wrap_hole))
  stretch_c = length[3] - p.central_length
  t_central = (p.central_k * smooth.ramp(stretch_c, p.central_slack_width)
               + p.central_damping * rate[3] * smooth.gate(stretch_c, p.central_slack_width))
  tension = jnp.concatenate([t_joint, t_central[None]])
  return TendonState(L=L, length=length, rate=rate, take_up=take_up, motor_tension=t_motor,
                     tension=tension, wrap_hole=wrap_hole)


def central_bending(p: JointParams, B_R_D, L_central):
  """Non-axial load of the central tendon (paper §3.2: it behaves "like a rigid rod").

  The short rope is clamped in the distal frame along its axis at Q and swings
  about P. Bent by the angle between the distal axis a and the rope direction u,
  it exerts a moment M = k_b (a x u) on the distal frame and, to balance that
  over its length l, a transverse force (M x L4) / l^2 at Q. With k_b = 0 it is
  the ideal axial tendon.
  Returns (force at Q, moment), both in the base frame.
  """
  l2 = jnp.dot(L_central, L_central)
  u = L_central / jnp.sqrt(l2)
  a = B_R_D[:, 2]
  moment = p.central_bend * jnp.cross(a, u)
  force = jnp.cross(moment, L_central) / l2
  return force, moment


def wrench_from_tendons(p: JointParams, ts: TendonState, B_R_D, B_w, B_f_ext, D_ext_point):
  """Force (N) and moment about the distal origin (N m) of the tendons in state ts, the central
  tendon's bending, the external force at D_ext_point and the angular damping; base frame, no gravity."""
  u = ts.L / ts.length
  forces = (u * ts.tension).T  # (4, 3), paper Eq. (2)-(3): tendons pull along their axes
  D_pts = jnp.concatenate([geometry.D_fixations(p), geometry.D_q(p)[None]], axis=0)
  B_arm = D_pts @ B_R_D.T
  f_bend, m_bend = central_bending(p, B_R_D, ts.L[:, 3])
  force = jnp.sum(forces, axis=0) + f_bend + B_f_ext
  moment = (jnp.sum(jnp.cross(B_arm, forces), axis=0) + jnp.cross(B_arm[3], f_bend) + m_bend
            + jnp.cross(B_R_D @ D_ext_point, B_f_ext) - p.angular_damping * B_w)
  return force, moment


def distal_wrench(p: JointParams, B_o, B_R_D, B_v, B_w, motor_pos, B_f_ext, D_ext_point):
  """Net tendon + external force (N) and moment about the distal origin (N m), base frame.

  Gravity is not included (MuJoCo applies it in the dynamics; the statics add it).
  B_f_ext: external force on the distal frame, applied at D_ext_point (distal frame).
  """
  ts = tendon_state(p, B_o, B_R_D, B_v, B_w, motor_pos)
  force, moment = wrench_from_tendons(p, ts, B_R_D, B_w, B_f_ext, D_ext_point)
  return force, moment, ts
