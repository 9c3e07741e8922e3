"""Disturbance scenarios for the stiffness-controlled joint, batched: a pytree with a leading axis N.

A `Scenario` batch has a leading axis on every leaf; `in_axes()` says so for
`jax.vmap`. One scenario: a respiratory displacement (amplitude 0-8 mm,
0.15-0.4 Hz, phase), a baseline drift, an impulsive bump, the probe mass, a
sequence of stiffness targets, a sensor-noise seed, and multiplicative
perturbations of named plant parameters (drawn from the system-identification
confidence intervals where a fit exists). `run` computes the per-scenario
metrics of one closed-loop run; divergent or collapsing runs are flagged in
their own row.
"""

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxtensegrity import control, experiments
from jaxtensegrity.params import JointParams
from tendonsim import sweep

RANGES = {  # uniform draws, SI units
    "amplitude": (0.0, 0.008),  # m, paper §3.2: 0-8 mm
    "frequency": (0.15, 0.4),  # Hz, adult respiration around 0.25 Hz
    "phase": (0.0, 2.0 * jnp.pi),
    "drift": (-1e-4, 1e-4),  # m/s: up to 1.2 mm over 12 s
    "bump_height": (-0.003, 0.003),  # m
    "bump_width": (0.02, 0.06),  # s (whole bump ~4 widths < 0.25 s)
    "probe_mass_scale": (0.8, 1.2),  # probe + holder mass, relative
    "target": (260.0, 360.0),  # N/m, around the paper's 0.28-0.34 N/mm
}
RANGE_UNITS = {"amplitude": "m", "frequency": "Hz", "phase": "rad", "drift": "m/s", "bump_height": "m",
               "bump_width": "s", "probe_mass_scale": "1 (factor on probe_mass)", "target": "N/m"}
SLACK = 0.2  # N, an actuation tension below this counts as slack
DIVERGED = 0.05  # m, a deflection beyond this (or non-finite) counts as diverged


@struct.dataclass
class Scenario:
  amplitude: jax.Array  # m
  frequency: jax.Array  # Hz
  phase: jax.Array  # rad
  drift: jax.Array  # m/s
  bump_time: jax.Array  # s
  bump_height: jax.Array  # m
  bump_width: jax.Array  # s
  probe_mass_scale: jax.Array  # 1
  targets: jax.Array  # (n_targets,) N/m
  noise_key: jax.Array  # (2,) uint32 PRNG key of the sensor noise
  perturb: jax.Array  # (n_perturb,) multiplicative factors of the perturbed parameters


def in_axes(s: Scenario) -> Scenario:
  return jax.tree.map(lambda _: 0, s)


def draw(key, n: int, horizon: float, n_targets: int = 2, perturb_sigma=()) -> Scenario:
  """n scenarios of `horizon` s. perturb_sigma: relative 1-sigma of each perturbed parameter
  (factors 1 + sigma * N(0, 1), clipped to [0.5, 1.5])."""
  ks = jax.random.split(key, 12)
  ft = jnp.result_type(float)  # draws in float32, cast: the same key gives the same scenarios in both precisions
  unif = lambda k, shape, lo, hi: (lo + (hi - lo) * jax.random.uniform(k, shape, jnp.float32)).astype(ft)
  u = lambda k, name: unif(k, (n,), RANGES[name][0], RANGES[name][1])
  sig = jnp.asarray(perturb_sigma, dtype=ft).reshape(-1)
  factors = jnp.clip(1.0 + sig * jax.random.normal(ks[10], (n, sig.shape[0]), jnp.float32).astype(ft), 0.5, 1.5)
  lo, hi = RANGES["target"]
  return Scenario(
      amplitude=u(ks[0], "amplitude"), frequency=u(ks[1], "frequency"), phase=u(ks[2], "phase"),
      drift=u(ks[3], "drift"), bump_time=unif(ks[4], (n,), 0.0, horizon),
      bump_height=u(ks[5], "bump_height"), bump_width=u(ks[6], "bump_width"),
      probe_mass_scale=u(ks[7], "probe_mass_scale"),
      targets=unif(ks[8], (n, n_targets), lo, hi),
      noise_key=jax.random.split(ks[9], n), perturb=factors)


def plant(p: JointParams, s: Scenario, perturb_names=()) -> JointParams:
  """The plant of one scenario: probe mass and the perturbed parameters scaled."""
  q = p.replace(probe_mass=p.probe_mass * s.probe_mass_scale)
  for i, name in enumerate(perturb_names):
    q = q.replace(**{name: getattr(q, name) * s.perturb[i]})
  return q


def disturbance(s: Scenario) -> control.Disturbance:
  d = control.t3_disturbance(float(RANGES["amplitude"][1]))
  return d.replace(amplitude=s.amplitude, frequency=s.frequency, phase=s.phase, drift=s.drift,
                   bump_time=s.bump_time, bump_height=s.bump_height, bump_width=s.bump_width)


def run(setup: control.ControlSetup, s: Scenario, horizon: float, *, perturb_names=(), max_cycles: int = 8,
        remat: bool | str = False, truncate: bool = False):
  """One scenario's closed loop and its metrics (scalars). The plant is setup.plant with the scenario's
  probe mass and perturbations (`plant`), started at rest at the T3 preload; the controller keeps its own
  model. The stiffness error uses every excited loading half cycle (`control.cycle_stiffness`); targets
  switch every horizon / n_targets s."""
  q = plant(setup.plant, s, perturb_names)
  return run_on(setup.replace(plant=q), s, disturbance(s), horizon, max_cycles=max_cycles, remat=remat,
                truncate=truncate)


def run_on(setup: control.ControlSetup, s: Scenario, dist: control.Disturbance, horizon: float, *,
           max_cycles: int = 8, remat: bool | str = False, truncate: bool = False):
  """`run` on setup.plant as it is (the scenario's plant already in it) against the disturbance dist."""
  q = setup.plant
  d0 = experiments.start_state(q, setup.m)
  n_periods = int(round(horizon / setup.cfg.control_period))
  segment = horizon / s.targets.shape[0]
  _, rec = control.closed_loop(setup.replace(d0=d0), dist, s.targets, s.noise_key,
                               segment=segment, n_periods=n_periods, remat=remat, truncate=truncate)
  return metrics(rec, s, q, max_cycles)


def metrics(rec: control.Record, s: Scenario, q: JointParams, max_cycles: int = 8) -> dict:
  """The per-scenario metrics of one run's record on plant q (see `run`)."""
  t0 = jnp.mod(-s.phase / (2.0 * jnp.pi), 1.0) / s.frequency  # displacement minima: loading halves start there
  k, kt, valid = control.cycle_stiffness(rec, s.frequency, max_cycles, t0)
  # a loading half that straddles a target step measures two operating points and is graded against neither
  segment = rec.t[-1] / s.targets.shape[0]
  starts = t0 + jnp.arange(max_cycles) / s.frequency
  valid = valid & (jnp.floor(starts / segment) == jnp.floor((starts + 0.5 / s.frequency - 1e-9) / segment))
  n_valid = jnp.sum(valid)
  sq = jnp.where(valid, ((k - kt) / kt) ** 2, 0.0)
  rel_rmse = jnp.sqrt(jnp.sum(sq) / jnp.maximum(n_valid, 1))
  rmse = jnp.sqrt(jnp.sum(jnp.where(valid, (k - kt) ** 2, 0.0)) / jnp.maximum(n_valid, 1))
  finite = jnp.all(jnp.isfinite(rec.deflection)) & jnp.all(jnp.isfinite(rec.tension))
  diverged = ~finite | (jnp.max(jnp.abs(jnp.where(finite, rec.deflection, 0.0))) > DIVERGED)
  min_t = jnp.min(rec.tension[:, :3])
  k_star = rec.k_target
  w = rec.trust
  est_err = jnp.sqrt(jnp.sum(w * ((rec.k_hat - rec.k_true) / k_star) ** 2) / jnp.maximum(jnp.sum(w), 1e-9))
  collapsed = (min_t < SLACK) | (jnp.max(rec.bend) > q.max_bend)
  nan = jnp.asarray(jnp.nan, rmse.dtype)
  return {
      "stiffness_rmse": jnp.where(n_valid > 0, rmse, nan),  # N/m
      "stiffness_rel_rmse": jnp.where(n_valid > 0, rel_rmse, nan),
      "cycles": n_valid,
      "max_force": jnp.max(jnp.abs(rec.force)),  # N, largest contact force (T4)
      "max_bend": jnp.max(rec.bend),  # rad, largest joint deviation
      "min_tension": min_t,  # N
      "slack_or_collapse": collapsed,
      "diverged": diverged,
      "no_cycle": (n_valid == 0) & ~diverged,  # no stiffness cycle measured (horizon too short): RMSEs undefined
      "max_pose_error": jnp.max(rec.z_err),  # m, pose-map error
      "estimate_rel_error": est_err,  # RMS of (K_hat - K_true) / K* over the trusted periods
  }


def training_batch(key, n: int, horizon: float):
  """Respiratory disturbances of 3-8 mm at 0.15-0.4 Hz with random phase, targets and noise."""
  s = draw(key, n, horizon)
  amp = 0.003 + 0.005 * jax.random.uniform(jax.random.fold_in(key, 99), (n,), jnp.float32).astype(s.amplitude.dtype)
  z = jnp.zeros(n)
  return s.replace(amplitude=amp, bump_height=z, drift=z)


def held_out_batch(key, n: int, horizon: float):
  """The comparison's disturbances: amplitudes over the whole 0-8 mm, 0.15-0.4 Hz, any phase, new targets
  and noise seeds, no bumps or drift. Runs below ~1 mm have no cycle wide enough to measure
  (`control.cycle_stiffness`) and drop out of the statistics (the report gives n)."""
  s = draw(key, n, horizon)
  z = jnp.zeros(n)
  return s.replace(bump_height=z, drift=z)


def evaluator(setup: control.ControlSetup, horizon: float, chunk: int = 64, perturb_names=()):
  """evaluate(nets, scen, gains) -> per-scenario metrics of `run` (NumPy), over a batch in chunks.

  The networks' weights and the gains are traced arguments: one compilation serves every weight and gain
  set (and every full chunk); gains None takes setup.gains. perturb_names: the plant parameters the
  scenarios' `perturb` factors scale."""
  run1 = jax.jit(jax.vmap(lambda nets, s, g: run(setup.replace(nets=nets, gains=g), s, horizon,
                                                 perturb_names=perturb_names),
                          in_axes=(None, 0, None)))

  def evaluate(nets, scen, gains=None):
    gains = setup.gains if gains is None else gains
    return sweep.chunked(lambda b: run1(nets, b, gains), scen, chunk)
  return evaluate


HISTOGRAMS = ("stiffness_rmse", "stiffness_rel_rmse", "max_force", "max_bend", "min_tension", "max_pose_error")
UNITS = {"stiffness_rmse": "N/m", "stiffness_rel_rmse": "1", "max_force": "N", "max_bend": "rad",
         "min_tension": "N", "max_pose_error": "m", "amplitude": "m", "frequency": "Hz", "phase": "rad",
         "drift": "m/s", "bump_time": "s", "bump_height": "m", "bump_width": "s",
         "probe_mass_scale": "1", "target_1": "N/m", "target_2": "N/m"}
FLAGS = ("diverged", "slack_or_collapse", "no_cycle")


def columns(s: Scenario, perturb_names=()) -> dict:
  """A scenario batch as (N,) NumPy table columns: the disturbance, each target, each perturbation factor."""
  out = {k: np.asarray(getattr(s, k)) for k in ("amplitude", "frequency", "phase", "drift", "bump_time",
                                                 "bump_height", "bump_width", "probe_mass_scale")}
  tg = np.asarray(s.targets)
  for j in range(tg.shape[1]):
    out[f"target_{j + 1}"] = tg[:, j]
  pert = np.asarray(s.perturb)
  for j, name in enumerate(perturb_names):
    out[f"{name}_factor"] = pert[:, j]
  return out


def worst_row(rows) -> int | None:
  """The healthy row with the largest relative stiffness RMSE; None if none has one."""
  ok = ~np.asarray(rows["diverged"], bool)
  rel = np.where(ok, np.asarray(rows["stiffness_rel_rmse"], float), np.nan)
  return int(np.nanargmax(rel)) if np.isfinite(rel).any() else None


def sweep_study(setup: control.ControlSetup, n: int, seed: int, horizon: float, *, perturb_names=(),
                perturb_sigma=(), config: dict | None = None):
  """The robustness sweep of n scenarios of `horizon` s drawn from seed (`draw`, the plant perturbed by
  perturb_sigma on perturb_names) through setup's closed loop (`run`), as a `tendonsim.sweep.SweepStudy`.
  config: what else identifies the run (the networks' origin and weights) for the resume check."""
  from tendonsim import __version__, pytree_io
  scen = draw(jax.random.PRNGKey(seed), n, horizon, perturb_sigma=perturb_sigma)
  p = setup.plant
  mode = 2 if float(setup.compensation) == control.MODES["compensated"] else 1
  dtype = str(jnp.dtype(jnp.result_type(float)))
  base = {"mechanism": "tensegrity", "params": pytree_io.content_hash(p), "horizon_s": horizon, "seed": seed,
          "mode": mode, "dtype": dtype, "version": __version__}

  def trace(worst):
    s = jax.tree_util.tree_map(lambda x: x[worst], scen)
    q = plant(p, s, perturb_names)
    sq = setup.replace(plant=q, d0=experiments.start_state(q, setup.m))
    rec = jax.jit(lambda s: control.closed_loop(sq, disturbance(s), s.targets, s.noise_key,
                                                segment=horizon / s.targets.shape[0],
                                                n_periods=int(round(horizon / setup.cfg.control_period)))[1])(s)
    return "stiffness", dict(rec=jax.tree.map(np.asarray, rec),
                             title=f"worst case: scenario {worst} (A = {1e3 * float(s.amplitude):.1f} mm, "
                                   f"f = {float(s.frequency):.2f} Hz)")

  steps = int(round(horizon / p.timestep))
  return sweep.SweepStudy(
      fn=lambda s: run(setup, s, horizon, perturb_names=perturb_names), scenarios=scen, in_axes=0, config={**base, **(config or {})}, columns=columns(scen, perturb_names),
      units=UNITS, histograms=HISTOGRAMS,
      scatter=dict(file="map_rmse_amplitude_frequency.png", x=("amplitude", 1e3, "disturbance amplitude (mm)"),
                   y=("frequency", 1.0, "frequency (Hz)"), c=("stiffness_rel_rmse", 1.0, "relative stiffness RMSE"),
                   title="relative stiffness error over the disturbance (x: slack or collapse)",
                   mark="slack_or_collapse"),
      flag=("slack_or_collapse", "slack/collapse"), bool_rows=FLAGS,
      title=f"tensegrity sweep: {n} scenarios, {horizon:g} s, mode {mode}",
      meta={"horizon_s": horizon, "feedback_mode": mode, "perturbed": dict(zip(perturb_names, perturb_sigma)),
            "steps_per_scenario": steps, "world_steps": n * steps,
            "ranges": sweep.labelled_ranges(RANGES, RANGE_UNITS)},
      worst=worst_row, trace=trace)
