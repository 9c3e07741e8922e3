"""Hybrid closed-loop stiffness control of the joint (paper §2.3, Fig. 4), run in MJX.

Every control period the controller reads the tension sensors (averaged over
the period: a boxcar anti-alias filter) and samples the IMU,
estimates the applied force (Eq. 3, plus the compensator in the "compensated" mode, Eq. 4) and
the holder position (pose map), and updates the stiffness estimate K_hat (Eq. 1)
over a sliding window. The data-driven stiffness model (T1's regression,
tension = a + b K) gives the feed-forward tension for the target; an integral
(and optional proportional) term on K* - K_hat corrects it while the window is
excited and holds only samples taken since the target last changed (Eq. 1 over
a window that straddles a target step mixes two operating points: the slope of
neither, see `LoopConfig.hold_after_step`). The tension command becomes a
common slider offset through the modulator rate, low-passed at the control bandwidth (paper §3.1: 2 Hz), and the
sliders follow through the servo model of `model.py`.

The disturbance is the UR5e of paper §3.2 moving the holder along a direction
by a displacement profile, through a stiff bilateral coupling (the robot is
position-controlled; its force sensor reads the coupling force).
"""

from typing import Any, Callable

import jax
import jax.numpy as jnp
from flax import struct
from mujoco import mjx

from jaxtensegrity import estimator, geometry, model, sensors
from jaxtensegrity.params import JointParams
from tendonsim import smooth


@struct.dataclass
class Gains:
  """Stiffness-controller gains (what `tendonsim tune` adjusts)."""

  ki: jax.Array  # N/(N/m)/s, integral gain: tension per stiffness error and second
  kp: jax.Array  # N/(N/m), proportional gain
  bandwidth: jax.Array  # Hz, low-pass of the slider command (paper §3.1: 2 Hz)
  excitation: jax.Array  # m, RMS displacement over the window from which K_hat is trusted


def default_gains() -> Gains:
  # ki: a 0.03 N/mm stiffness error moves the tension 0.6 N/s. The loop's time constant is b / ki, b the
  # stiffness model's slope (tension = a + b K, from T1): on the calibrated set b = 0.136 N/(N/m) from reproduce's
  # 21-point T1 (7.4 N/m per N; 0.116, 8.6 N/m per N, from 6 points), so ~6-7 s, ~80 % settled within a 12 s
  # target; on the design set b = 0.049 (20 N/m per N), ~2.5 s. Either is slow against the 2 s lag of the
  # one-breath K_hat window, so the integral does not chase the breath
  return Gains(ki=jnp.asarray(0.02), kp=jnp.asarray(0.0), bandwidth=jnp.asarray(2.0),
               excitation=jnp.asarray(1e-3))


@struct.dataclass
class StiffnessModel:
  """The controller's data-driven stiffness model and the modulators' operating point."""

  a: jax.Array  # N, paper §3.1 regression tension = a + b K
  b: jax.Array  # N/(N/m)
  tension0: jax.Array  # N, preload at the start (paper §3.2: 2 N)
  slider0: jax.Array  # (3,) m, slider positions at the preload
  k_modulator: jax.Array  # N/m, nominal slider-to-tension rate (spring and line in series)
  t_min: jax.Array  # N, lowest tension commanded (springs must stay compressed, paper §2.1)
  t_max: jax.Array  # N, highest tension commanded


@struct.dataclass
class Disturbance:
  """Displacement of the holder by the robot arm along `direction`, m (paper §3.2)."""

  amplitude: jax.Array  # m, peak-to-peak of the respiratory motion (paper: 0-8 mm)
  frequency: jax.Array  # Hz (paper: 0.25)
  phase: jax.Array  # rad; 0 starts at zero displacement
  drift: jax.Array  # m/s, slow baseline drift
  bump_time: jax.Array  # s, centre of an impulsive bump
  bump_height: jax.Array  # m
  bump_width: jax.Array  # s, Gaussian width of the bump
  ramp: jax.Array  # s, smooth fade-in of the motion (0: none)
  direction: jax.Array  # (3,) base frame; T1's push direction, transverse to the joint
  coupling_k: jax.Array  # N/m, stiffness of the arm + coupling (a position-controlled UR5e)
  coupling_c: jax.Array  # N s/m
  contact: jax.Array  # 0: the arm's bilateral coupling; 1: a one-sided contact (tissue under the probe): it cannot pull
  preload: jax.Array  # m, the coupling's compression at t = 0 (a contact's static indentation)
  contact_width: jax.Array  # N, smoothing width of the contact's onset (`smooth.ramp` of the force)


def t3_disturbance(amplitude: float = 0.008, frequency: float = 0.25) -> Disturbance:
  f = lambda x: jnp.asarray(x, dtype=float)
  return Disturbance(amplitude=f(amplitude), frequency=f(frequency), phase=f(0.0), drift=f(0.0),
                     bump_time=f(0.0), bump_height=f(0.0), bump_width=f(0.1), ramp=f(0.0),
                     direction=f([1.0, 0.0, 0.0]), coupling_k=f(2e4), coupling_c=f(40.0), contact=f(0.0),
                     preload=f(0.0), contact_width=f(0.01))


def coupling_force(dist: Disturbance, gap, gap_rate):
  """Force (N, along the direction) of the coupling compressed by `gap` m at `gap_rate` m/s: a spring-damper,
  bilateral for the arm, one-sided for a contact (the Kelvin-Voigt force clipped smoothly at zero, so that it
  never pulls, also while the surfaces part)."""
  f = dist.coupling_k * (dist.preload + gap) + dist.coupling_c * gap_rate
  return (1.0 - dist.contact) * f + dist.contact * smooth.ramp(f, dist.contact_width)


def displacement(dist: Disturbance, t):
  """Commanded displacement along the direction at time t, m."""
  breath = 0.5 * dist.amplitude * (1.0 - jnp.cos(2.0 * jnp.pi * dist.frequency * t + dist.phase))
  breath = breath - 0.5 * dist.amplitude * (1.0 - jnp.cos(dist.phase))  # starts from rest at zero
  fade = jnp.where(dist.ramp > 0, jnp.clip(t / jnp.where(dist.ramp > 0, dist.ramp, 1.0), 0.0, 1.0), 1.0)
  fade = fade * fade * (3.0 - 2.0 * fade)
  bump = dist.bump_height * jnp.exp(-0.5 * ((t - dist.bump_time) / dist.bump_width) ** 2)
  return fade * breath + dist.drift * t + bump


@struct.dataclass
class LoopConfig:
  """Static shape of the loop (changing it recompiles)."""

  control_period: float = struct.field(pytree_node=False, default=0.05)  # s, 20 Hz sensing (the servo rate)
  # samples of the K_hat window: 80 = 4 s, one 0.25 Hz breath. A half-breath window alternates between the
  # loading and the unloading half, whose slopes differ by the friction hysteresis, and the command chases it
  window: int = struct.field(pytree_node=False, default=80)
  quantize: bool = struct.field(pytree_node=False, default=True)  # ADC steps on the tension readings
  # tension readings averaged over the control period (the load cells' ADC runs at the physics rate; a boxcar
  # anti-alias filter): False samples the last step, which aliases the capstan friction's stick-slip chatter
  average_tensions: bool = struct.field(pytree_node=False, default=True)
  # physics steps per iteration of the compiled loop within a period (`jax.lax.scan`'s unroll): the same
  # arithmetic, fewer loop iterations
  unroll: int = struct.field(pytree_node=False, default=1)
  # hold the feedback (integral and proportional) for one window after each change of the target: until the
  # window is refilled it holds samples from before the step, when the tension, and with it the force offset
  # and the slope, were another operating point's; their least-squares slope is neither stiffness, and the
  # integral would wind up on it. The feed-forward (the stiffness model) carries the step meanwhile. The
  # start is not held: the window's initial samples are the rest state at the preload. The hold never exceeds
  # half a target's segment (`hold_periods`), so that the feedback acts on every target of a short scenario.
  hold_after_step: bool = struct.field(pytree_node=False, default=True)


@struct.dataclass
class Record:
  """What the loop keeps per control period (leading axis: periods)."""

  t: jax.Array
  push: jax.Array  # m, commanded displacement
  deflection: jax.Array  # m, true holder displacement along the direction
  force: jax.Array  # N, coupling force along the direction (the arm's force sensor)
  force_peak: jax.Array  # N, largest coupling force over the period's physics steps
  k_hat: jax.Array  # N/m
  k_true: jax.Array  # N/m, Eq. (1) over the same window from the arm's force and the true holder position
  trust: jax.Array  # weight of K_hat in the update (excitation gate)
  k_target: jax.Array  # N/m
  tension_cmd: jax.Array  # N
  tension: jax.Array  # (4,) N, true joint-side tensions
  F_e: jax.Array  # (3,) N, estimated applied force
  z_hat: jax.Array  # (3,) m, the pose map's holder position (the K_hat window's samples are F_e and z_hat)
  z_err: jax.Array  # () m, pose-map error |z_hat - z_true| at the sensing instant
  bend: jax.Array  # rad


SATURATION_WIDTH = 0.25  # N, smoothing of the tension limits (keeps a gradient at the limit)


def soft_clip(x, lo, hi, width):
  """Smooth clip of x to [lo, hi] (within ~0.7 width of the hard clip)."""
  return lo + smooth.ramp(x - lo, width) - smooth.ramp(x - hi, width)


def targets_at(targets, segment: float, t):
  i = jnp.clip(jnp.floor(t / segment).astype(jnp.int32), 0, targets.shape[0] - 1)
  return targets[i]


def _holder(p, d):
  k = model.kinematics(d)
  arm = k.B_R_D @ geometry.D_holder(p)
  return k.B_o + arm, k.B_v + jnp.cross(k.B_w, arm), k.B_R_D


MODES = {"model": 0.0, "compensated": 1.0}  # feedback mode -> weight of the compensator's F_tilde in Eq. (4)


def compensation(mode: str) -> float:
  """The weight of F_tilde in the force estimate for a feedback mode: "model" (paper's mode 1, Eq. 3 alone) or
  "compensated" (mode 2, Eq. 4). ValueError names the bad mode."""
  if mode not in MODES:
    raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
  return MODES[mode]


@struct.dataclass
class ControlSetup:
  """Everything the closed loop needs besides the scenario, built once (`jaxtensegrity.experiments.control_setup`).

  compensation is the traced weight of the compensator in Eq. (4) (`compensation(mode)`: 0 for "model",
  1 for "compensated"), so both feedback modes share one compiled loop and a vmap can run them side by side.
  """

  plant: JointParams  # the simulated joint
  ctrl: JointParams  # the controller's geometry model (may differ from the plant)
  m: mjx.Model  # `model.put_model(plant)`; the traced physics is written in per run
  d0: mjx.Data  # start state: at rest, sliders at sm.slider0
  sm: StiffnessModel
  gains: Gains
  nets: Any  # {"pose": ..., "comp": ...} network parameters
  compensation: Any  # () weight of F_tilde in Eq. (4), see `compensation`
  pose_fn: Callable = struct.field(pytree_node=False)  # pose_fn(nets["pose"], euler, F_t) -> z (3,)
  comp_fn: Callable = struct.field(pytree_node=False)  # comp_fn(nets["comp"], features (19,)) -> F_tilde (3,)
  cfg: LoopConfig = struct.field(pytree_node=False, default=LoopConfig())
  delay: Any = 0.0  # s, actuation delay: a period's slider command acts this long after the period starts (< period)
  # (3,) rad, the IMU angles the controller's model expects at the start pose, or None. Given, the loop tares the
  # IMU at the start: the offset of its first reading from these angles is subtracted from every later reading
  # (a mounting bias, and the start pose's own difference from the model's). None: no tare (the paper's loop)
  imu_zero: Any = None
  # > 0: feed back the window's true stiffness (Eq. 1 from the arm's force and the true holder position) instead of
  # K^: an oracle estimator, for diagnosis only (what the loop achieves when its estimate is right)
  oracle: Any = 0.0

  def with_mode(self, mode: str) -> "ControlSetup":
    return self.replace(compensation=compensation(mode))


@struct.dataclass
class LoopState:
  """The scan carry of `closed_loop`, one control period to the next."""

  d: mjx.Data  # physics state
  ts: Any  # tendon state the sensors read (period-averaged tensions when cfg.average_tensions)
  T_prev: jax.Array  # (4,) N, the tensions the sensors read one period earlier (their rate drives the hinge friction)
  F_buf: jax.Array  # (window, 3) N, estimated forces of the K_hat window
  z_buf: jax.Array  # (window, 3) m, estimated holder positions
  Fa_buf: jax.Array  # (window, 3) N, the arm's force (ground truth window)
  za_buf: jax.Array  # (window, 3) m, true holder positions
  integ: jax.Array  # () N, integral term
  s_f: jax.Array  # () m, low-passed common slider offset
  key: jax.Array  # PRNG key of the sensor noise
  since: jax.Array  # () int, control periods since the target last changed (cfg.window at the start)
  k_prev: jax.Array  # () N/m, the target of the previous period


def hold_periods(cfg: LoopConfig, segment: float) -> int:
  """Control periods the feedback waits after a target step (`LoopConfig.hold_after_step`): one window, at most
  half of a `segment` s target (a tuning scenario's 4 s targets under a 4 s window would otherwise run their
  second target on the feed-forward alone); 0 when the hold is off. A traced segment (a single-target run of a
  traced length, T5's or Fig. 9's, which never steps) gets the whole window."""
  if not cfg.hold_after_step:
    return 0
  try:
    n = int(round(float(segment) / cfg.control_period))
  except jax.errors.ConcretizationTypeError:
    return cfg.window
  return min(cfg.window, n // 2)


REMAT = ("none", "period", "step", "period+step", "period-dots")  # `closed_loop`'s checkpointing policies


def closed_loop(setup: ControlSetup, dist: Disturbance, targets, key, *, segment: float, n_periods: int,
                remat: bool | str = True, truncate: bool = False):
  """Runs the stiffness controller of `setup` against the disturbance for n_periods control periods.

  targets (n,) N/m switch every `segment` s; key seeds the sensor noise.
  remat: what reverse mode stores (one of REMAT; True is "period", False
  "none"): "period" checkpoints each control period (memory ~ periods, each
  period's steps recomputed on the way back); "step" each physics step;
  "period+step" both (a period's recomputation keeps only step inputs);
  "period-dots" a period, saving its matrix products
  (`jax.checkpoint_policies.dots_with_no_batch_dims_saveable`); "none" keeps
  every intermediate.
  truncate: stop gradients through the plant's state at each period boundary
  (truncated backpropagation: the controller's states keep theirs). The exact
  gradient through many periods of the stiff, frictional plant grows without
  bound; the truncated one keeps the quasi-static path command -> tension ->
  force within each period.
  Returns (final data, Record).
  """
  policy = {True: "period", False: "none"}.get(remat, remat)
  if policy not in REMAT:
    raise ValueError(f"remat: {remat!r} is not one of {REMAT}")
  p, p_ctrl, sm, gains, cfg, nets, d0 = setup.plant, setup.ctrl, setup.sm, setup.gains, setup.cfg, setup.nets, setup.d0
  m = model.apply_params(setup.m, p)
  dt = p.timestep
  sub = int(round(cfg.control_period / dt))
  Tc = sub * dt
  D_h = geometry.D_holder(p)
  dirn = dist.direction / jnp.linalg.norm(dist.direction)
  h0, _, _ = _holder(p, d0)
  alpha = 1.0 - jnp.exp(-2.0 * jnp.pi * gains.bandwidth * Tc)  # first-order low-pass at the bandwidth
  pose_map = lambda e, f: setup.pose_fn(nets["pose"], e, f)
  comp = lambda x: setup.comp_fn(nets["comp"], x)
  hold = hold_periods(cfg, segment)

  def sense(d, ts, T_prev, k, tare):
    k1, k2 = jax.random.split(k)
    _, _, R = _holder(p, d)
    rate = (ts.tension - T_prev) / Tc  # N/s, the tension's rate over the last period: the hinge's friction direction
    F_t = sensors.tensions(p, ts.tension, rate, k1, quantize=cfg.quantize)
    euler = sensors.imu(p, R, k2) - tare
    return estimator.estimate(p_ctrl, euler, F_t, pose_map, comp, setup.compensation)

  def push_force(d, t):
    h, hv, _ = _holder(p, d)
    gap = displacement(dist, t) - jnp.dot(dirn, h - h0)
    rate = (displacement(dist, t + 0.5 * dt) - displacement(dist, t - 0.5 * dt)) / dt - jnp.dot(dirn, hv)
    return coupling_force(dist, gap, rate) * dirn

  def physics(carry, j):
    d, _, i, u_prev, u_new = carry
    t = (i * sub + j) * dt
    f = push_force(d, t)
    u = jnp.where(j * dt < setup.delay, u_prev, u_new)  # the command acts `delay` s into the period
    d, ts = model.step(p, m, d, u, f, D_h)
    return (d, ts, i, u_prev, u_new), (ts.tension, ts.rate, jnp.dot(dirn, f))

  step_fn = jax.checkpoint(physics) if policy in ("step", "period+step") else physics

  def period(c: LoopState, i):
    d, ts, F_buf, z_buf, Fa_buf, za_buf, integ, s_f, key = (c.d, c.ts, c.F_buf, c.z_buf, c.Fa_buf, c.za_buf,
                                                           c.integ, c.s_f, c.key)
    T_prev = c.T_prev
    if truncate:
      d, ts, T_prev = jax.lax.stop_gradient((d, ts, T_prev))
    key, k = jax.random.split(key)
    est = sense(d, ts, T_prev, k, tare)
    T_sensed = ts.tension
    F_buf = jnp.concatenate([F_buf[1:], est.F_e[None]])
    z_buf = jnp.concatenate([z_buf[1:], est.z[None]])
    k_hat, rms = estimator.window_stiffness(F_buf, z_buf)  # paper Eq. (1)
    h_now, _, _ = _holder(p, d)
    Fa_buf = jnp.concatenate([Fa_buf[1:], push_force(d, i * Tc)[None]])
    za_buf = jnp.concatenate([za_buf[1:], h_now[None]])
    k_true, _ = estimator.window_stiffness(Fa_buf, za_buf)
    trust = jax.nn.sigmoid((rms - gains.excitation) / (0.25 * gains.excitation))
    t = i * Tc
    k_star = targets_at(targets, segment, t)
    since = jnp.where(k_star != c.k_prev, 0, c.since + 1)
    w = trust * (since >= hold).astype(trust.dtype) if hold > 0 else trust
    # the stiffness fed back: K^, or for a diagnosis (`ControlSetup.oracle`) the window's true slope
    k_fb = jnp.where(setup.oracle > 0, k_true, k_hat)
    err = k_star - k_fb
    span = sm.t_max - sm.t_min
    integ = soft_clip(integ + gains.ki * w * err * Tc, -span, span, SATURATION_WIDTH)
    t_cmd = soft_clip(sm.a + sm.b * k_star + integ + gains.kp * w * err, sm.t_min, sm.t_max, SATURATION_WIDTH)
    s_f = s_f + alpha * ((t_cmd - sm.tension0) / sm.k_modulator - s_f)
    u_prev = d.ctrl
    d = d.replace(ctrl=(sm.slider0 + s_f).astype(d.ctrl.dtype))
    (d, ts, _, _, _), per_step = jax.lax.scan(step_fn, (d, ts, i, u_prev, d.ctrl), jnp.arange(sub),
                                              unroll=cfg.unroll)
    t_end = ts.tension  # the last step's, for the record
    if cfg.average_tensions:  # what the next period's sensing reads (ts is used for nothing else)
      ts = ts.replace(tension=jnp.mean(per_step[0], axis=0), rate=jnp.mean(per_step[1], axis=0))
    h, _, R = _holder(p, d)
    f = push_force(d, (i + 1) * Tc)
    rec = Record(t=(i + 1) * Tc, push=displacement(dist, (i + 1) * Tc), deflection=jnp.dot(dirn, h - h0),
                 force=jnp.dot(dirn, f), force_peak=jnp.max(per_step[2]), k_hat=k_hat, k_true=k_true, trust=trust, k_target=k_star, tension_cmd=t_cmd,
                 tension=t_end, F_e=est.F_e, z_hat=est.z, z_err=jnp.linalg.norm(est.z - h_now),
                 bend=jnp.arccos(jnp.clip(R[2, 2], -1.0, 1.0)))
    return LoopState(d=d, ts=ts, T_prev=T_sensed, F_buf=F_buf, z_buf=z_buf, Fa_buf=Fa_buf, za_buf=za_buf,
                     integ=integ, s_f=s_f, key=key, since=since, k_prev=k_star), rec

  body = period if policy in ("none", "step") else jax.checkpoint(
      period, policy=jax.checkpoint_policies.dots_with_no_batch_dims_saveable if policy == "period-dots" else None)
  zero = jnp.zeros(3, d0.qpos.dtype)
  d_init, ts0 = model.step(p, m, d0, d0.ctrl, zero, D_h)  # one step to have a tendon state to sense
  zero3 = jnp.zeros(3, d0.qpos.dtype)
  tare = zero3
  if setup.imu_zero is not None:  # the first reading's offset from the expected start angles
    _, _, R0 = _holder(p, d_init)
    tare = sensors.imu(p, R0, jax.random.fold_in(key, (1 << 20) + 1)) - setup.imu_zero
  est0 = sense(d_init, ts0, ts0.tension, jax.random.fold_in(key, 1 << 20), tare)
  zf = jnp.zeros((), d0.qpos.dtype)
  h_init, _, _ = _holder(p, d_init)
  carry = LoopState(d=d_init, ts=ts0, T_prev=ts0.tension, F_buf=jnp.broadcast_to(est0.F_e, (cfg.window, 3)),
                    z_buf=jnp.broadcast_to(est0.z, (cfg.window, 3)), Fa_buf=jnp.zeros((cfg.window, 3), d0.qpos.dtype),
                    za_buf=jnp.broadcast_to(h_init, (cfg.window, 3)), integ=zf, s_f=zf, key=key,
                    since=jnp.asarray(cfg.window, jnp.int32), k_prev=jnp.asarray(targets)[0])
  last, rec = jax.lax.scan(body, carry, jnp.arange(n_periods))
  return last.d, rec


def cycle_stiffness(rec: Record, frequency, n_cycles: int, t0=0.0, min_range: float = 1e-3):
  """Ground-truth stiffness of each cycle: the least-squares slope of the arm's force over the
  deflection during the cycle's first (loading) half (paper §3.2), N/m.

  Cycle k starts at t0 + k / frequency (frequency and t0 may be traced;
  n_cycles is static). Returns (stiffness, target at mid-cycle, valid), each
  (n_cycles,): valid when the half cycle ends inside the run and the deflection
  spans at least min_range (otherwise the slope is noise). Invalid slopes stay
  finite, so that masking them in a loss keeps its gradient finite.
  """
  period = 1.0 / frequency
  starts = t0 + period * jnp.arange(n_cycles)
  t = rec.t - 0.5 * (rec.t[1] - rec.t[0])  # sample mid-times avoid edge ties
  mask = ((t[None] >= starts[:, None]) & (t[None] < starts[:, None] + 0.5 * period)).astype(rec.force.dtype)

  def slope(w):
    x, y = rec.deflection, rec.force
    n = jnp.maximum(jnp.sum(w), 1.0)
    xm, ym = jnp.sum(w * x) / n, jnp.sum(w * y) / n
    sxx = jnp.sum(w * (x - xm) ** 2)
    span = jnp.max(jnp.where(w > 0, x, -jnp.inf)) - jnp.min(jnp.where(w > 0, x, jnp.inf))
    return jnp.sum(w * (x - xm) * (y - ym)) / jnp.where(sxx > 0, sxx, 1.0), span

  k, span = jax.vmap(slope)(mask)
  valid = (starts + 0.5 * period <= rec.t[-1] + 1e-9) & (span >= min_range)
  mid = jnp.clip(jnp.searchsorted(rec.t, starts + 0.5 * period), 0, rec.t.shape[0] - 1)
  return k, rec.k_target[mid], valid
