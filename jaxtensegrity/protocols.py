"""The joint paper's experiments, computed the way the paper computes them.

T1 (paper §3.1, Fig. 6): at tendon tensions 3, 6, 9, 12 N the UR5e pushes the
end effector 5 mm, displacement-controlled, while the force is recorded; the
stiffness K is the least-squares slope of force over deflection, and a linear
regression maps stiffness to tension.

T2 (paper §3.1, Fig. 5): 2 N pretension; two motors pull and release
sinusoidally at 0.1-15 Hz; the tip, extended by 100 mm, is tracked; the
position magnitude against frequency gives the -3 dB bandwidth.

Each function is pure and jit-able; `t1` and `t2` are the entry points the
command line jits.
"""

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from jaxtensegrity import geometry, model, sensors, statics
from jaxtensegrity.params import JointParams

T1_TENSIONS = (3.0, 6.0, 9.0, 12.0)  # N, paper §3.1
T1_DEFLECTION = 0.005  # m, paper §3.1
T1_FIT_FROM = 0.001  # m, the least-squares fit spans 1-5 mm (paper Fig. 6 caption)
T2_FREQS = (0.1, 0.2, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0)  # Hz


@struct.dataclass
class T1Result:
  tensions: jax.Array  # (n,) N, set tendon tensions
  deflection: jax.Array  # (m,) m, pusher displacement
  force: jax.Array  # (n, m) N, pusher force
  stiffness: jax.Array  # (n,) N/m, least-squares slopes
  intercept: jax.Array  # (n,) N
  bend: jax.Array  # (n, m) rad
  min_tension: jax.Array  # (n,) N, smallest actuation tension along the push
  residual: jax.Array  # () N, largest equilibrium residual
  collapsed: jax.Array  # (n,) bool


def t1_push(p: JointParams, tension, direction, deflections):
  """One load-deflection curve at a set tension; quasi-static with friction.

  Friction is mobilised by each tendon's sliding since the push began (Dahl-like,
  `statics.presliding`): a frictionless pass gives the tendon lengths along the
  push, so the curve starts at zero force and is stiffer while friction builds.
  The slope is fitted over 1-5 mm, as the paper's UR5e moved "within 1 to 5 mm".
  """
  eq0 = statics.pretension(p, tension)
  start = statics.holder_position(p, eq0)
  x0 = jnp.concatenate([eq0.B_o, eq0.rotvec])

  def solve(slide):
    def one(delta, s):
      return statics.pushed(p, eq0.motor_pos, direction, delta, start, slide=s, x0=x0)
    return jax.vmap(one)(deflections, slide)

  eq_free, _ = solve(jnp.zeros((deflections.shape[0], 4)))
  lengths = jnp.linalg.norm(eq_free.L, axis=1)  # (m, 4)
  slide = statics.presliding(p, eq0, lengths - lengths[0])
  eq, force = solve(jnp.concatenate([slide, jnp.zeros_like(slide[:, :1])], axis=1))
  fit = (deflections >= T1_FIT_FROM - 1e-12).astype(force.dtype)  # paper Fig. 6: "within 1 to 5 mm"
  A = jnp.stack([deflections, jnp.ones_like(deflections)], axis=1) * fit[:, None]
  slope, icpt = jnp.linalg.lstsq(A, force * fit)[0]
  return force, slope, icpt, eq


def t1(p: JointParams, tensions=T1_TENSIONS, direction=(1.0, 0.0, 0.0), n_points: int = 21) -> T1Result:
  """T1: stiffness at each tension. direction: push direction in the base frame.

  The paper's "upward" is the UR5e's; in the joint it must be transverse: along
  the axis the push meets the nearly inextensible central tendon.
  """
  d = jnp.asarray(direction)
  deflections = jnp.linspace(0.0, T1_DEFLECTION, n_points)
  run = lambda t: t1_push(p, t, d, deflections)
  force, slope, icpt, eq = jax.lax.map(run, jnp.asarray(tensions))
  return T1Result(tensions=jnp.asarray(tensions), deflection=deflections, force=force, stiffness=slope,
                  intercept=icpt, bend=eq.bend, min_tension=jnp.min(eq.tension[..., :3], axis=(1, 2)),
                  residual=jnp.max(eq.residual_norm), collapsed=jnp.any(eq.collapsed, axis=1))


def tension_model(stiffness, tensions):
  """Paper §3.1: linear regressions tension = a + b K (the controller's map) and K = c + d T."""
  A = jnp.stack([stiffness, jnp.ones_like(stiffness)], axis=1)
  b, a = jnp.linalg.lstsq(A, tensions)[0]
  B = jnp.stack([tensions, jnp.ones_like(tensions)], axis=1)
  dd, c = jnp.linalg.lstsq(B, stiffness)[0]
  return {"tension_of_K": (a, b), "K_of_tension": (c, dd)}


@struct.dataclass
class T2Result:
  freqs: jax.Array  # (n,) Hz
  magnitude: jax.Array  # (n,) m, tip displacement amplitude
  magnitude_db: jax.Array  # (n,) dB relative to the lowest frequency
  bandwidth: jax.Array  # () Hz, -3 dB crossing (nan if none in range)
  min_tension: jax.Array  # (n,) N, smallest actuation tension during the run
  diverged: jax.Array  # (n,) bool


def t2_params(p: JointParams, payload_mass: float = 0.015, payload_com: float = 0.070) -> JointParams:
  """The joint as in T2: the probe replaced by the 100 mm tip extension carrying the EM sensor.

  The paper mounts no probe for this test; the extension (a 100 mm carbon rod
  with the sensor, ~15 g) is the payload.
  """
  return p.replace(probe_mass=jnp.asarray(payload_mass), probe_com=jnp.asarray(payload_com),
                   probe_length=jnp.asarray(0.100))


def t2_horizon(freqs, settle: float = 1.0) -> float:
  """Run length (s): `settle` plus at least one whole cycle of the slowest frequency (2 s minimum)."""
  return settle + max(1.0 / min(float(f) for f in freqs), 2.0)


@dataclasses.dataclass(frozen=True)
class T2Drive:
  """How T2 drives the joint: two motors pulling and releasing antagonistically (paper §3.2)."""

  amplitude: float = 0.001  # m of slider motion; the paper gives none: 1 mm keeps the ~0.7 N tension swing inside
  pretension: float = 2.0  # N, the paper's
  extension: float = 0.100  # m, the tip extended 100 mm (paper)
  settle: float = 1.0  # s before the cycles that are fitted


def t2_magnitude(p: JointParams, m, key, freqs, horizon: float, drive: T2Drive = T2Drive()):
  """Tip displacement amplitude (m) at each frequency in `freqs` (traced array).

  horizon (static) sets the run length. Each frequency draws its EM noise from
  fold_in(key, mHz), so splitting `freqs` into chunks changes nothing.
  Returns (magnitude, min actuation tension, diverged), each (n,).
  """
  dt = p.timestep
  n = int(round(horizon / dt))
  t = dt * jnp.arange(1, n + 1)
  amplitude, settle = drive.amplitude, drive.settle
  eq = statics.pretension(p, drive.pretension)
  m = model.apply_params(m, p)
  d0 = model.make_data(p, m, eq.B_o, eq.rotvec, eq.motor_pos)
  D_tip = geometry.D_holder(p, drive.extension)

  def observe(p, d, ts):
    k = model.kinematics(d)
    return {"tip": k.B_o + k.B_R_D @ D_tip, "tension": ts.tension}

  def run(f):
    wave = amplitude * jnp.sin(2 * jnp.pi * f * t)
    ctrls = eq.motor_pos + jnp.stack([wave, -wave, jnp.zeros_like(wave)], axis=1)  # motor 1 pulls, motor 2 releases
    _, obs = model.rollout(p, m, d0, ctrls, observe=observe)
    fkey = jax.random.fold_in(key, jnp.round(1000 * f).astype(jnp.int32))
    tip = jax.vmap(lambda x, k: sensors.em_tracker(p, x, k))(obs["tip"], jax.random.split(fkey, n))
    cycles = jnp.floor((horizon - settle) * f)
    w = (t > horizon - cycles / f).astype(tip.dtype)  # whole cycles after settling
    basis = jnp.stack([jnp.sin(2 * jnp.pi * f * t), jnp.cos(2 * jnp.pi * f * t), jnp.ones_like(t)], axis=1)
    coef = jnp.linalg.lstsq(basis * w[:, None], tip * w[:, None])[0]  # (3, 3): sin, cos, offset per axis
    mag = jnp.sqrt(jnp.sum(coef[:2] ** 2))
    bad = ~jnp.all(jnp.isfinite(obs["tip"])) | (jnp.max(jnp.abs(obs["tip"] - obs["tip"][0])) > 0.1)
    return mag, jnp.min(obs["tension"][:, :3]), bad

  return jax.vmap(run)(jnp.asarray(freqs))


def t2(p: JointParams, m, key, freqs=T2_FREQS, amplitude: float = 0.001, pretension: float = 2.0,
       extension: float = 0.100, settle: float = 1.0) -> T2Result:
  """T2: frequency response of the tip position to antagonistic motor motion.

  m: `model.put_model(p)`, built outside jit (the traced physics is written in
  by `apply_params`). amplitude: slider amplitude (m); the paper gives none,
  1 mm keeps the tension swing (~0.7 N) inside the 2 N pretension. freqs is
  static (it sets the horizon); the lowest is the 0 dB reference.
  """
  mag, tmin, bad = t2_magnitude(p, m, key, jnp.asarray(freqs), t2_horizon(freqs, settle),
                                T2Drive(amplitude, pretension, extension, settle))
  return t2_result(jnp.asarray(freqs), mag, tmin, bad)


def t2_result(freqs, mag, tmin, bad) -> T2Result:
  db = 20.0 * jnp.log10(mag / mag[0])
  return T2Result(freqs=freqs, magnitude=mag, magnitude_db=db, bandwidth=bandwidth_3db(freqs, db),
                  min_tension=tmin, diverged=bad)


def bandwidth_3db(freqs, db):
  """First frequency where the magnitude falls below -3 dB, interpolated on log f; nan if never."""
  below = db < -3.0
  i = jnp.argmax(below)
  lf = jnp.log10(freqs)
  i0 = jnp.maximum(i - 1, 0)
  frac = (-3.0 - db[i0]) / (db[i] - db[i0])
  f3 = 10 ** (lf[i0] + frac * (lf[i] - lf[i0]))
  return jnp.where(jnp.any(below) & (i > 0), f3, jnp.nan)
