"""Sensors of the joint: tension hinges, IMU, EM tracker and motor encoders.

Each takes the true quantity and a PRNG key and returns the reading. Noise and
quantisation follow the parameters. Quantisation passes gradients straight
through (the rounding's derivative taken as 1: its true derivative is zero
almost everywhere, which would cut every feedback path through a sensor); with
`quantize=False` a reading is the unrounded value.
"""

import jax
import jax.numpy as jnp

from jaxtensegrity import geometry
from jaxtensegrity.params import JointParams
from tendonsim import smooth


def _normal(key, shape, dtype):
  """Standard normal noise drawn in float32 and cast: the same key gives the same noise in float32 and
  float64 runs, so the two precisions can be compared scenario by scenario."""
  return jax.random.normal(key, shape, jnp.float32).astype(dtype)


@jax.custom_jvp
def _round_through(x):
  """jnp.round with the derivative of the identity (straight-through): the rounded value, bit for bit."""
  return jnp.round(x)


@_round_through.defjvp
def _round_through_jvp(primals, tangents):
  return _round_through(primals[0]), tangents[0]


def _quantize(x, step, quantize):
  if not quantize:
    return x
  safe = jnp.where(step > 0, step, 1.0)
  return jnp.where(step > 0, _round_through(x / safe) * safe, x)


def tensions(p: JointParams, tension, tension_rate, key, quantize: bool = True):
  """Tension readings F_t (4,) N through the pressure-hinge levers (paper §2.1, Fig. 2d).

  The load cell sees ratio * T, less the hinge's pivot friction while the
  tension rises (more while it falls); the reading divides by the ratio found
  in the one-off calibration, off by `tension_cal_error`.
  """
  friction = 1.0 - p.hinge_friction * smooth.sign(tension_rate, p.hinge_rate)
  cell = p.lever_ratio * tension * friction
  reading = cell / (p.lever_ratio * (1.0 + p.tension_cal_error))
  reading = reading + p.tension_noise * _normal(key, reading.shape, reading.dtype)
  return _quantize(reading, p.tension_resolution, quantize)


def imu(p: JointParams, B_R_D, key):
  """IMU orientation R as Euler angles (roll, pitch, yaw), rad, with bias and noise (paper §2.2)."""
  e = geometry.matrix_to_euler_zyx(B_R_D)
  return e + p.imu_bias + p.imu_noise * _normal(key, (3,), e.dtype)


def em_tracker(p: JointParams, B_point, key):
  """Position of the EM sensor on the holder (NDI Aurora, paper §2.2), m."""
  return B_point + p.em_noise * _normal(key, (3,), B_point.dtype)


def encoders(p: JointParams, motor_pos, quantize: bool = True):
  """Motor encoder readings of the slider positions, m."""
  return _quantize(motor_pos, p.encoder_resolution, quantize)
