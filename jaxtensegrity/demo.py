"""A short run of the joint to watch: antagonistic motor motion from a pretension, as in T2 but larger and slower."""

import jax.numpy as jnp

from jaxtensegrity import model, statics
from jaxtensegrity.params import JointParams


def motion(p: JointParams, m, seconds: float = 2.0, amplitude: float = 0.004, freq: float = 1.0,
           pretension: float = 3.0):
  """qpos (n, 7) of the distal frame's free joint, one row per physics step of p.timestep s.

  m: `model.put_model(p)`. From the equilibrium at `pretension` N per actuation tendon, motor 1 pulls and motor 2
  releases by amplitude (m) sinusoidally at freq (Hz), motor 3 holds; the frame bends about the central tendon.
  """
  n = int(round(seconds / p.timestep))
  t = p.timestep * jnp.arange(1, n + 1)
  eq = statics.pretension(p, pretension)
  m = model.apply_params(m, p)
  d0 = model.make_data(p, m, eq.B_o, eq.rotvec, eq.motor_pos)
  wave = amplitude * jnp.sin(2 * jnp.pi * freq * t)
  ctrls = eq.motor_pos + jnp.stack([wave, -wave, jnp.zeros_like(wave)], axis=1)
  _, obs = model.rollout(p, m, d0, ctrls, observe=lambda p, d, ts: d.qpos)
  return obs
