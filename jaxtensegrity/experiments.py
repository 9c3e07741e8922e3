"""The joint paper's closed-loop experiments T3-T5 (§3.2-3.3), computed as the paper computes them.

T3: the arm moves the holder 0-8 mm at 0.25 Hz; the target stiffness steps
through 0.28, 0.30, 0.32, 0.34 N/mm, three cycles (12 s) each, from a 2 N
preload; the achieved stiffness of each cycle is the least-squares slope of
the arm's force over displacement in the cycle's first half, and the RMSE over
the cycles is the figure, for the feedback modes "model" (the paper's mode 1, Eq. 3 only) and
"compensated" (mode 2, with the compensator, Eq. 4).
T4: the largest contact (arm) force over the T3 run; the paper keeps it under 6 N.
T5: an impulsive disturbance (< 0.2 s) from the tissue under a probe held by
the joint at 0.30 N/mm, against the probe rigidly held by an arm in free-drive
(its apparent inertia and damping): the peak contact forces.
Fig. 9: the scan over pork belly raised and lowered at 0.25 Hz by a balloon:
the peak contact force with the probe rigidly held (RC), held by the joint in
open loop at 0.30 N/mm (OL) and in closed loop (CL).
Every contact here is one-sided (`control.coupling_force`) and its peak is
read at the physics rate (`control.Record.force_peak`).
"""

import jax
import jax.numpy as jnp
from flax import struct

from jaxtensegrity import control, model, protocols, statics
from jaxtensegrity.params import JointParams

T3_TARGETS = (280.0, 300.0, 320.0, 340.0)  # N/m, paper §3.2
T3_SEGMENT = 12.0  # s, three 0.25 Hz cycles per target
T3_PRELOAD = 2.0  # N per actuation tendon at the start
T4_LIMIT = 6.0  # N, paper §3.2
T5_TARGET = 300.0  # N/m, paper §3.3
# The tissue under the probe (T5, Fig. 9: pork belly over a balloon, paper §3.3) as a Kelvin-Voigt contact. The
# documents give no tissue property; both values are assumptions: soft tissue indented by a probe face of a few
# cm^2 is of order 1 N/mm, and its damping is taken small (a c/k = 5 ms relaxation time, fast against the
# 0.04 s pulse and the 0.25 Hz breath), so that the contact's spring sets the peaks.
TISSUE_K = 1000.0  # N/m, assumed
TISSUE_C = 5.0  # N s/m, assumed


def stiffness_model(p: JointParams, k_of_t1, t1_tensions, tension0: float = T3_PRELOAD,
                    t_min: float = 1.0, t_max=None) -> control.StiffnessModel:
  """The controller's model from a T1 run (paper §3.1): tension = a + b K, and the preload point.

  t_max defaults to the tension at which the first modulator spring has used half its travel
  (spring_k x spring_travel / 2: 25 N on the calibrated 2001 N/m x 25 mm springs), well short of
  solid, where the joint stiffens several-fold; and never below the highest T1 tension (the
  regression's range, 12 N; the design set's 800 N/m springs reach half travel at 10 N). The
  integral corrects the regression's extrapolation beyond 12 N. A 12 N cap pinned the loop at the
  paper's top target, 0.34 N/mm, only 4 % below T1's 12 N stiffness, wherever the estimate read a
  few per cent low.
  """
  if t_max is None:
    t_max = jnp.maximum(jnp.max(jnp.asarray(t1_tensions)), jnp.min(0.5 * p.spring_k * p.spring_travel))
  A = jnp.stack([k_of_t1, jnp.ones_like(k_of_t1)], axis=1)
  b, a = jnp.linalg.lstsq(A, jnp.asarray(t1_tensions))[0]
  eq = statics.pretension(p, tension0)
  k_mod = p.spring_k * p.cable_k / (p.spring_k + p.cable_k)
  return control.StiffnessModel(a=a, b=b, tension0=jnp.asarray(tension0), slider0=eq.motor_pos,
                                k_modulator=jnp.mean(k_mod), t_min=jnp.asarray(t_min), t_max=jnp.asarray(t_max))


def start_state(p: JointParams, m, tension0=T3_PRELOAD, f_ext=None):
  """The joint at rest under `tension0` N per actuation tendon, sliders at their pretension positions, under
  the external force f_ext (3,) N at the holder if given."""
  eq = statics.pretension(p, tension0, f_ext=f_ext)
  return model.make_data(p, m, eq.B_o, eq.rotvec, eq.motor_pos)


def control_setup(p: JointParams, nets, pose_fn, comp_fn, *, mode: str = "compensated",
                  gains: control.Gains | None = None, cfg: control.LoopConfig = control.LoopConfig(),
                  t1_points: int = 21) -> control.ControlSetup:
  """The closed loop's setup on plant p: the controller's stiffness model from T1 on the same joint (paper
  §3.1), the start state at the T3 preload, the default gains unless given, and the estimator's networks. The
  controller's geometry model is p too (`.replace(ctrl=...)` for another)."""
  m = model.put_model(p)
  t1 = protocols.t1(p, n_points=t1_points)
  return control.ControlSetup(plant=p, ctrl=p, m=m, d0=start_state(p, m), sm=stiffness_model(p, t1.stiffness,
                                                                                           t1.tensions),
                              gains=control.default_gains() if gains is None else gains, nets=nets,
                              compensation=control.compensation(mode), pose_fn=pose_fn, comp_fn=comp_fn, cfg=cfg)


@struct.dataclass
class T3Result:
  cycle_stiffness: jax.Array  # (modes, cycles) N/m, ground truth per cycle
  cycle_target: jax.Array  # (cycles,) N/m
  target_stiffness: jax.Array  # (modes, targets) N/m, mean over each target's cycles
  rmse: jax.Array  # (modes,) N/m
  max_force: jax.Array  # (modes,) N, T4
  diverged: jax.Array  # (modes,) bool
  record: control.Record  # (modes, periods, ...)


def t3_metrics(rec: control.Record, frequency: float, n_targets: int, cycles_per_target: int):
  """Per-cycle ground truth, per-target means, RMSE, largest force, divergence of one run."""
  n_cycles = n_targets * cycles_per_target
  k, kt, _ = control.cycle_stiffness(rec, frequency, n_cycles)
  per_target = jnp.mean(k.reshape(n_targets, cycles_per_target), axis=1)
  rmse = jnp.sqrt(jnp.mean((k - kt) ** 2))
  bad = ~jnp.all(jnp.isfinite(rec.deflection)) | (jnp.max(jnp.abs(rec.deflection)) > 0.05)
  return k, kt, per_target, rmse, jnp.max(jnp.abs(rec.force)), bad


def t3(setup: control.ControlSetup, key, modes=("model", "compensated"), targets=T3_TARGETS,
       segment: float = T3_SEGMENT, amplitude: float = 0.008, frequency: float = 0.25) -> T3Result:
  """T3 and T4 for each feedback mode (`control.MODES`), in one vmap, from rest at the T3 preload (the start
  state recomputed from setup.plant, so that a traced plant carries into it)."""
  setup = setup.replace(d0=start_state(setup.plant, setup.m))
  dist = control.t3_disturbance(amplitude, frequency)
  targets = jnp.asarray(targets)
  n_periods = int(round(segment * targets.shape[0] / setup.cfg.control_period))
  per = int(round(segment * frequency))

  def one(w):
    _, rec = control.closed_loop(setup.replace(compensation=w), dist, targets, key, segment=segment,
                                 n_periods=n_periods, remat=False)
    return rec, t3_metrics(rec, frequency, targets.shape[0], per)

  rec, (k, kt, per_t, rmse, fmax, bad) = jax.vmap(one)(jnp.asarray([control.compensation(m) for m in modes]))
  return T3Result(cycle_stiffness=k, cycle_target=kt[0], target_stiffness=per_t, rmse=rmse, max_force=fmax,
                  diverged=bad, record=rec)


@struct.dataclass
class ImpulseSetup:
  """The balloon test of paper §3.3 (Fig. 9-10); the paper gives only the 200 mL and < 0.2 s."""

  tissue_k: jax.Array  # N/m, pork belly over the balloon (TISSUE_K, assumed)
  tissue_c: jax.Array  # N s/m
  height: jax.Array  # m, surface rise of a 200 mL balloon under the belly
  width: jax.Array  # s, Gaussian width of the rise-and-fall (whole pulse ~4 widths < 0.2 s)
  time: jax.Array  # s, pulse centre
  arm_mass: jax.Array  # kg, apparent inertia of a UR5e at the flange in free-drive
  arm_damping: jax.Array  # N s/m, free-drive's viscous resistance
  duration: float = struct.field(pytree_node=False, default=1.5)  # s


def impulse_setup() -> ImpulseSetup:
  f = lambda x: jnp.asarray(x, dtype=float)
  # The arm is fitted, not argued: a free-drive UR5e's apparent mass at the flange is not in the documents;
  # 2.8 kg without damping is fitted to the paper's T5 ratio (+43.5 %) on the calibrated joint (docs/results.md).
  return ImpulseSetup(tissue_k=f(TISSUE_K), tissue_c=f(TISSUE_C), height=f(0.010), width=f(0.04), time=f(0.5),
                      arm_mass=f(2.8), arm_damping=f(0.0))


def _pulse_disturbance(s: ImpulseSetup) -> control.Disturbance:
  d = control.t3_disturbance(amplitude=0.0)
  return d.replace(bump_time=s.time, bump_height=s.height, bump_width=s.width, coupling_k=s.tissue_k,
                   coupling_c=s.tissue_c, contact=jnp.ones_like(s.tissue_k))


def rigid_peak(s: ImpulseSetup, dt: float = 5e-4):
  """Probe rigidly on a free-drive arm: M x'' = F - c x', F the one-sided tissue contact on y - x; peak F, N.

  dt: the joint's physics step, so that both peaks are read at the same rate."""
  dist = _pulse_disturbance(s)
  n = int(round(s.duration / dt))

  def body(c, i):
    x, v = c
    t = i * dt
    y = control.displacement(dist, t)
    yv = (control.displacement(dist, t + 0.5 * dt) - control.displacement(dist, t - 0.5 * dt)) / dt
    F = control.coupling_force(dist, y - x, yv - v)
    v = v + dt * (F - s.arm_damping * v) / s.arm_mass  # semi-implicit Euler
    return (x + dt * v, v), F
  _, F = jax.lax.scan(body, (jnp.zeros(()), jnp.zeros(())), jnp.arange(n))
  return jnp.max(F)


def t5(setup: control.ControlSetup, key, impulse: ImpulseSetup | None = None):
  """T5: peak contact force with the joint (closed loop at 0.30 N/mm, arm holding still) and with
  the rigid free-drive arm. Returns (joint peak N, rigid peak N, record)."""
  impulse = impulse_setup() if impulse is None else impulse
  dist = _pulse_disturbance(impulse)
  n_periods = int(round(impulse.duration / setup.cfg.control_period))
  sm = setup.sm
  d0 = start_state(setup.plant, setup.m, sm.a + sm.b * T5_TARGET)  # settled at the model's tension for 0.30 N/mm
  sm = sm.replace(tension0=sm.a + sm.b * T5_TARGET, slider0=d0.act)
  _, rec = control.closed_loop(setup.replace(sm=sm, d0=d0), dist, jnp.asarray([T5_TARGET]), key,
                               segment=impulse.duration, n_periods=n_periods, remat=False)
  return jnp.max(rec.force_peak), rigid_peak(impulse, setup.plant.timestep), rec


def t3_summary(r: T3Result, sm: control.StiffnessModel, targets=T3_TARGETS) -> dict:
  """T3's result as plain lists, in N/mm where the paper uses them (the report's and the plot's input)."""
  import numpy as np
  rmse = np.asarray(r.rmse) / 1e3
  rec = jax.tree.map(np.asarray, r.record)
  half = len(rec.t[0]) // 2
  return {"targets": [t / 1e3 for t in targets], "rmse": rmse.tolist(),
          "per_target": (np.asarray(r.target_stiffness) / 1e3).tolist(),
          "cycles": (np.asarray(r.cycle_stiffness) / 1e3).tolist(),
          "cycle_target": (np.asarray(r.cycle_target) / 1e3).tolist(),
          "reduction": float(1.0 - rmse[1] / rmse[0]), "diverged": np.asarray(r.diverged).tolist(),
          "max_force": np.asarray(r.max_force).tolist(),
          "stiffness_model": {"a_N": float(sm.a), "b_N_per_N_per_mm": float(sm.b) * 1e3},
          "tension_limits_N": [float(sm.t_min), float(sm.t_max)],
          "t": rec.t[0].tolist(), "push_mm": (rec.push[0] * 1e3).tolist(),
          "force": rec.force.tolist(), "k_hat": (rec.k_hat / 1e3).tolist(), "trust": rec.trust.tolist(),
          "tension_cmd": rec.tension_cmd.tolist(), "tension": rec.tension[:, :, :3].mean(axis=2).tolist(),
          "pose_error_max_mm": (rec.z_err.max(axis=1) * 1e3).tolist(),
          "k_hat_mean_last_half": [float(np.mean(rec.k_hat[i, half:]) / 1e3) for i in range(rec.k_hat.shape[0])],
          "k_true_mean_last_half": [float(np.mean(rec.k_true[i, half:]) / 1e3) for i in range(rec.k_true.shape[0])]}


def t3_function(t3: dict, margin: float = 0.3) -> dict:
  """Whether T3's loop controls, per mode, from `t3_summary`: the fraction of the second half the tension command
  spends within `margin` N of a limit (of the floor, of the top, of either), the least-squares slope of the achieved stiffness over the targets (1:
  the achieved rises as the target does), and the second half's mean estimate K^ relative to the window's true
  stiffness (Eq. 1 on the arm's force and the true holder position), K^ / K_true - 1."""
  import numpy as np
  lo, hi = t3["tension_limits_N"]
  cmd = np.asarray(t3["tension_cmd"])
  half = cmd[:, cmd.shape[1] // 2:]
  x = np.asarray(t3["targets"]) - np.mean(t3["targets"])
  per = np.asarray(t3["per_target"])
  return {"at_floor": np.mean(half < lo + margin, axis=1).tolist(), "at_top": np.mean(half > hi - margin, axis=1).tolist(),
          "at_limit": np.mean((half < lo + margin) | (half > hi - margin), axis=1).tolist(),
          "rise": (per @ x / (x @ x)).tolist(),
          "k_hat_rel": (np.asarray(t3["k_hat_mean_last_half"]) / np.asarray(t3["k_true_mean_last_half"]) - 1).tolist()}


def t5_summary(joint, rigid, rec: control.Record, impulse: ImpulseSetup) -> dict:
  """T5's result as plain numbers and lists (N, s)."""
  import numpy as np
  return {"joint_peak_N": float(joint), "rigid_peak_N": float(rigid), "t": np.asarray(rec.t).tolist(),
          "force": np.asarray(rec.force).tolist(), "force_peak": np.asarray(rec.force_peak).tolist(),
          "setup": {k: float(getattr(impulse, k)) for k in ("tissue_k", "tissue_c", "height", "width", "time",
                                                           "arm_mass", "arm_damping")}}


def run_t3(setup: control.ControlSetup, seed: int) -> dict:
  """`t3_summary` of T3 in both feedback modes, jitted with the networks' weights traced, noise from seed."""
  r = jax.jit(lambda key, n: t3(setup.replace(nets=n), key))(jax.random.PRNGKey(seed), setup.nets)
  return t3_summary(r, setup.sm)


def run_t5(setup: control.ControlSetup, seed: int, impulse: ImpulseSetup | None = None) -> dict:
  """`t5_summary` of T5 in setup's feedback mode, jitted with the networks' weights traced, noise from seed."""
  impulse = impulse_setup() if impulse is None else impulse
  joint, rigid, rec = jax.jit(lambda key, n: t5(setup.replace(nets=n), key, impulse))(jax.random.PRNGKey(seed),
                                                                                       setup.nets)
  return t5_summary(joint, rigid, rec, impulse)


RC_PEAK = 4.45  # N, paper Fig. 9c: the probe rigidly held
OL_CL_BOUND = 3.20  # N, paper §3.3: the joint's peaks, open and closed loop, stay below


@struct.dataclass
class ScanSetup:
  """The scan of paper Fig. 9: pork belly over a 200 mL balloon, raised and lowered at 0.25 Hz."""

  tissue_k: jax.Array  # N/m, pork belly under the probe (TISSUE_K, assumed)
  tissue_c: jax.Array  # N s/m
  contact_force: jax.Array  # N, static contact force before the balloon moves (the paper gives none)
  rise: jax.Array  # m, peak-to-peak surface motion under the probe
  frequency: jax.Array  # Hz, paper §3.3: 0.25
  duration: float = struct.field(pytree_node=False, default=12.0)  # s, three breaths


def scan_setup(contact_force: float = 1.0) -> ScanSetup:
  """The surface rise is the one number fitted: the rigidly held probe's peak contact_force + k rise is the
  paper's 4.45 N (its damping term vanishes at the top of the rise); the joint's peaks are then predictions."""
  f = lambda x: jnp.asarray(x, dtype=float)
  return ScanSetup(tissue_k=f(TISSUE_K), tissue_c=f(TISSUE_C), contact_force=f(contact_force),
                   rise=f((RC_PEAK - contact_force) / TISSUE_K), frequency=f(0.25))


def _scan_disturbance(s: ScanSetup) -> control.Disturbance:
  d = control.t3_disturbance(amplitude=0.0)
  return d.replace(amplitude=s.rise, frequency=s.frequency, coupling_k=s.tissue_k, coupling_c=s.tissue_c,
                   contact=jnp.ones_like(s.tissue_k), preload=s.contact_force / s.tissue_k)


def rigid_scan_peak(s: ScanSetup, dt: float = 5e-4):
  """RC: the probe held still by the arm; the largest one-sided contact force over the scan, N."""
  dist = _scan_disturbance(s)
  t = dt * jnp.arange(int(round(s.duration / dt)))
  y = control.displacement(dist, t)
  yv = (control.displacement(dist, t + 0.5 * dt) - control.displacement(dist, t - 0.5 * dt)) / dt
  return jnp.max(control.coupling_force(dist, y, yv))


def fig9(setup: control.ControlSetup, key, scan: ScanSetup | None = None):
  """Fig. 9: peak contact force (N) of RC, OL (the stiffness model's tension for 0.30 N/mm, no feedback)
  and CL (the controller of `setup` at 0.30 N/mm), the joint starting at rest under the static contact
  force. Returns (rc, ol, cl, records (2, ...) of OL and CL)."""
  scan = scan_setup() if scan is None else scan
  dist = _scan_disturbance(scan)
  n_periods = int(round(scan.duration / setup.cfg.control_period))
  sm = setup.sm
  tension = sm.a + sm.b * T5_TARGET
  d0 = start_state(setup.plant, setup.m, tension, scan.contact_force * dist.direction / jnp.linalg.norm(dist.direction))
  sm = sm.replace(tension0=tension, slider0=d0.act)

  def one(ki):
    s = setup.replace(sm=sm, d0=d0, gains=setup.gains.replace(ki=ki))
    _, rec = control.closed_loop(s, dist, jnp.asarray([T5_TARGET]), key, segment=scan.duration,
                                 n_periods=n_periods, remat=False)
    return rec
  rec = jax.vmap(one)(jnp.stack([jnp.zeros_like(setup.gains.ki), setup.gains.ki]))
  peaks = jnp.max(rec.force_peak, axis=1)
  return rigid_scan_peak(scan, setup.plant.timestep), peaks[0], peaks[1], rec


def fig9_summary(rc, ol, cl, rec: control.Record, scan: ScanSetup) -> dict:
  """Fig. 9's result as plain numbers and lists (N, s, mm)."""
  import numpy as np
  rec = jax.tree.map(np.asarray, rec)
  return {"rc_peak_N": float(rc), "ol_peak_N": float(ol), "cl_peak_N": float(cl), "t": rec.t[0].tolist(),
          "force_peak": rec.force_peak.tolist(), "push_mm": (rec.push[0] * 1e3).tolist(),
          "tension_cmd": rec.tension_cmd.tolist(), "k_hat": (rec.k_hat / 1e3).tolist(),
          "setup": {"tissue_k": float(scan.tissue_k), "tissue_c": float(scan.tissue_c),
                    "contact_force": float(scan.contact_force), "rise": float(scan.rise),
                    "frequency": float(scan.frequency), "duration": scan.duration}}


def run_fig9(setup: control.ControlSetup, seed: int, scan: ScanSetup | None = None) -> dict:
  """`fig9_summary` of the scan, jitted with the networks' weights traced, noise from seed."""
  scan = scan_setup() if scan is None else scan
  rc, ol, cl, rec = jax.jit(lambda key, n: fig9(setup.replace(nets=n), key, scan))(jax.random.PRNGKey(seed),
                                                                                    setup.nets)
  return fig9_summary(rc, ol, cl, rec, scan)
