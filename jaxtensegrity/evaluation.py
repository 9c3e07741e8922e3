"""The joint's controllers on held-out scenarios of the uncertain plant (`tendonsim evaluate --mechanism tensegrity`).

Every controller runs on the same N scenarios (`scenarios`), each on its own plant drawn by `uncertainty.draw`
(or the nominal set), and keeps the nominal model: the geometry of Eq. (3), the T1 stiffness model of the
feed-forward, the gains and the networks all come from the nominal parameters. The protocol is T3's (paper §3.2):
respiratory displacements of the holder by the arm, a step between two stiffness targets half way, the achieved
stiffness measured per loading half cycle from the arm's force over the deflection (`control.cycle_stiffness`).

Controllers: `feedforward` (the T1 model's tension for the target, no stiffness feedback: ki = kp = 0), `mode1`
(paper ①: feedback on K^ from the model-based estimator, Eq. 1 and 3), `mode2` (paper ②: with the compensator,
Eq. 4), each with `control.default_gains`; `oracle` (a diagnosis: the same loop fed the window's true stiffness);
and any gain set of a `tendonsim tune` run (`load_controller`).
"""

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxtensegrity import control, experiments, geometry, model, scenarios, uncertainty
from jaxtensegrity.params import JointParams
from tendonsim import evaluation, progress as progress_, provenance, pytree_io, sweep
from tendonsim.errors import InputError

BUILTIN = ("feedforward", "mode1", "mode2", "oracle")
HORIZON = 16.0  # s: two targets of 8 s, two to three breaths each
AMPLITUDE = (0.003, 0.008)  # m: T3's 8 mm at most; from 3 mm every loading half spans the 1 mm cycle_stiffness needs
TARGETS = (280.0, 340.0)  # N/m, the paper's T3 range (0.28-0.34 N/mm)
TENSION_MARGIN = 1.0  # N: a target's feed-forward tension lies this far inside the commanded limits
METRICS = (
    evaluation.Metric("stiffness_rel_rmse", "1", "lower",
                      "RMS of (K - K*) / K* over the measured loading half cycles, K from the arm's force"),
    evaluation.Metric("measurable", "1", "higher", "1 when at least one loading half cycle was measured"),
    evaluation.Metric("estimate_rel_error", "1", "lower", "RMS of (K^ - K_window) / K* over the trusted periods"),
)
FLAGS = ("diverged", "slack_or_collapse", "no_cycle")


@dataclasses.dataclass(frozen=True)
class Controller:
  """A controller of the comparison: gains, the compensator's weight in Eq. (4), its networks, where it came from."""

  gains: control.Gains
  compensation: float
  nets: object
  origin: str
  oracle: float = 0.0  # 1: feedback on the window's true stiffness (`control.ControlSetup.oracle`), a diagnosis


def builtin(name: str, nets) -> Controller:
  g = control.default_gains()
  if name == "feedforward":
    return Controller(g.replace(ki=0.0 * g.ki, kp=0.0 * g.kp), 0.0, nets, "T1 stiffness model alone (ki = kp = 0)")
  if name == "oracle":
    return Controller(g, 0.0, nets, "diagnosis: the paper's loop fed the window's true stiffness (arm force over "
                      "true deflection) instead of K^: what feedback achieves with a right estimate", oracle=1.0)
  mode = {"mode1": "model", "mode2": "compensated"}[name]
  return Controller(g, control.compensation(mode), nets, f"paper {name}: control.default_gains, {mode} estimate")


def load_controller(path: str, nets) -> Controller:
  """A gain set from a `tendonsim tune` result: PATH (its meta.default_set, the tuner `tendonsim tune` recommends,
  else the gradient-tuned set) or PATH#SET (e.g. #random_search, #cmaes).
  It runs with the compensator (mode 2). InputError names a file of another mechanism or without the set."""
  file, _, key = path.partition("#")
  doc = pytree_io.read_json(file, "--controller")
  mech = (doc.get("meta") or {}).get("mechanism") if isinstance(doc, dict) else None
  if mech != "tensegrity":
    raise InputError(f"--controller {file}: a tune result of mechanism {mech!r}, not 'tensegrity'")
  key = key or (doc.get("meta") or {}).get("default_set") or "gradient"
  sets = doc.get("held_out") or {}
  if key not in sets or "gains" not in sets[key]:
    raise InputError(f"--controller {file}: no gain set {key!r} (it has {', '.join(sets) or 'none'})")
  g = sets[key]["gains"]
  base = control.default_gains()
  try:
    gains = base.replace(**{n: jnp.asarray(float(g[n])) for n in ("ki", "kp", "bandwidth", "excitation")})
  except (KeyError, TypeError, ValueError) as e:
    raise InputError(f"--controller {file}: gain set {key!r}: {e}") from None
  return Controller(gains, control.compensation("compensated"), nets, f"{key} gains of {file}, mode 2")


def reach(sm: control.StiffnessModel) -> tuple[float, float]:
  """N/m: the stiffness range whose feed-forward tension (a + b K) lies TENSION_MARGIN inside [t_min, t_max]."""
  lo = (float(sm.t_min) + TENSION_MARGIN - float(sm.a)) / float(sm.b)
  hi = (float(sm.t_max) - TENSION_MARGIN - float(sm.a)) / float(sm.b)
  return lo, hi


def scenarios_for(key, n: int, sm: control.StiffnessModel, horizon: float = HORIZON) -> scenarios.Scenario:
  """n held-out T3 scenarios: amplitude AMPLITUDE, 0.15-0.4 Hz, any phase, two targets drawn in TARGETS, which the
  nominal model must reach (`reach`: InputError otherwise), no bump or drift; the probe's mass is the plant
  draw's (`uncertainty`)."""
  lo, hi = reach(sm)
  if not (lo <= TARGETS[0] and TARGETS[1] <= hi):
    raise InputError(f"targets {TARGETS} N/m: the nominal joint reaches {lo:.1f}-{hi:.1f} N/m within its tension "
                     "limits; this parameter set cannot run the T3 protocol")
  s = scenarios.held_out_batch(key, n, horizon)
  ft = s.amplitude.dtype
  k1, k2 = jax.random.split(jax.random.fold_in(key, 7))
  amp = AMPLITUDE[0] + (AMPLITUDE[1] - AMPLITUDE[0]) * jax.random.uniform(k1, (n,), jnp.float32).astype(ft)
  tg = TARGETS[0] + (TARGETS[1] - TARGETS[0]) * jax.random.uniform(k2, s.targets.shape, jnp.float32).astype(ft)
  return s.replace(amplitude=amp, targets=tg, probe_mass_scale=jnp.ones(n, ft))  # the mass: the plant's draw


def start_angles(p: JointParams) -> jax.Array:
  """(3,) rad: the IMU's reading, noise-free, at the start pose of the nominal joint p (what a tare expects)."""
  d0 = experiments.start_state(p, model.put_model(p))
  return geometry.matrix_to_euler_zyx(control._holder(p, d0)[2]) + p.imu_bias


def runner(setup: control.ControlSetup, horizon: float, tare: bool = True, nets_axis: int | None = None):
  """run(controller fields, scenario batch, draw batch) -> metrics: one compilation for every controller.
  tare: the loop tares the IMU at the start pose against the nominal joint's angles (`control.ControlSetup`).
  nets_axis: None, one set of networks for every scenario; 0, each scenario's own (leading axis)."""
  zero = start_angles(setup.ctrl) if tare else None

  def one(nets, gains, comp, oracle, s, q, delay, coupling):
    st = setup.replace(plant=scenarios.plant(q, s), nets=nets, gains=gains, compensation=comp, delay=delay,
                       imu_zero=zero, oracle=oracle)
    dist = scenarios.disturbance(s)
    dist = dist.replace(coupling_k=dist.coupling_k * coupling, coupling_c=dist.coupling_c * coupling)
    m = scenarios.run_on(st, s, dist, horizon)
    m["measurable"] = (m["cycles"] > 0).astype(m["stiffness_rel_rmse"].dtype)
    return m
  return jax.jit(jax.vmap(one, in_axes=(nets_axis, None, None, None, 0, 0, 0, 0)))


def check_plants(plants, n: int) -> None:
  """InputError unless plants is None or an integer in 1..n."""
  if plants is not None and (isinstance(plants, bool) or not isinstance(plants, int) or not 1 <= plants <= n):
    raise InputError(f"--plants: expected an integer in 1..{n} (the scenarios), got {plants!r}")


def plant_draws(key, p: JointParams, n: int, u: uncertainty.Uncertainty, plants: int | None = None):
  """(draw of n scenarios, plant index (n,), the distinct plants' draw): each scenario on its own plant (plants
  None), or the n scenarios grouped on `plants` drawn plants, scenario i on plant i % plants (its springs, lines,
  friction, sensors, servos and delay), each scenario with its own arm coupling (the arm or tissue, not the
  joint). InputError for plants outside 1..n."""
  if plants is None:
    d = uncertainty.draw(jax.random.fold_in(key, 2), p, n, u)
    return d, np.arange(n), d
  check_plants(plants, n)
  distinct = uncertainty.draw(jax.random.fold_in(key, 2), p, plants, u)
  idx = np.arange(n) % plants
  coupling = uncertainty.draw(jax.random.fold_in(key, 3), p, n, u).coupling
  d = uncertainty.Draw(plant=jax.tree.map(lambda a: a[idx], distinct.plant), delay=distinct.delay[idx],
                       coupling=coupling)
  return d, idx, distinct


def evaluate(setup: control.ControlSetup, controllers: dict, *, plant: str = "uncertain", n: int = 256,
             seed: int = 0, u: uncertainty.Uncertainty = uncertainty.Uncertainty(), horizon: float = HORIZON,
             chunk: int = 64, tare: bool = True, plants: int | None = None, calibrate=None,
             progress=None) -> evaluation.Outcome:
  """Every controller ({name: Controller}) on the same n scenarios of seed's draws. setup: the nominal joint's
  closed loop (`learn.setup.control_setup`), whose plant, stiffness model and networks are the nominal ones.
  tare: the feedback loops tare the IMU at the start (`runner`). plants: the scenarios grouped on this many drawn
  plants (`plant_draws`; None: one plant each). calibrate: None, every controller runs its own networks; or
  calibrate(plants (P, ...)) -> (networks stacked (P, ...), report), each plant's own networks, which every
  controller then runs on that plant's scenarios (the estimator's geometry, the feed-forward and the gains stay
  nominal); the report goes into the config."""
  n = evaluation.check_n(n)
  evaluation.check_plant(plant)
  key = jax.random.PRNGKey(seed)
  scen = scenarios_for(jax.random.fold_in(key, 1), n, setup.sm, horizon)
  draw, plant_of, distinct = plant_draws(key, setup.plant, n, u if plant == "uncertain" else uncertainty.NOMINAL,
                                         plants)
  per_plant, calibration = None, None
  if calibrate is not None:
    t0 = time.perf_counter()
    stacked, calibration = calibrate(distinct.plant)
    calibration = {**calibration, "seconds": time.perf_counter() - t0}
    per_plant = jax.tree.map(lambda a: a[plant_of], stacked)
  run = runner(setup, horizon, tare, None if per_plant is None else 0)
  chunk = min(chunk, n)
  bar = progress_.bar(progress, total=len(controllers) * -(-n // chunk), desc="evaluate tensegrity", unit="chunk")
  values, flags, seconds = {}, {}, {}
  for name, c in controllers.items():
    t0 = time.perf_counter()
    batch = (per_plant, (scen, draw.plant, draw.delay, draw.coupling))

    def chunk_run(b, c=c):  # the networks: the controller's (broadcast) or each scenario's plant's (in the batch)
      out = run(c.nets if per_plant is None else b[0], c.gains, jnp.asarray(c.compensation), jnp.asarray(c.oracle),
                *b[1])
      bar.update(1)
      return out
    rows = sweep.chunked(chunk_run, batch, chunk, pad=True)
    seconds[f"{name}_s"] = time.perf_counter() - t0
    values[name] = {m.name: np.asarray(rows[m.name], float) for m in METRICS}
    flags[name] = {f: np.asarray(rows[f], bool) for f in FLAGS}
  bar.close()
  cols = {**scenarios.columns(scen), "plant": plant_of, **uncertainty.columns(draw)}
  config = {"mechanism": "tensegrity", "plant": plant, "seed": seed, "horizon_s": horizon,
            "commit": provenance.git_commit(), "dtype": str(jnp.dtype(jnp.result_type(float))),
            "protocol": f"T3: amplitude {AMPLITUDE[0] * 1e3:g}-{AMPLITUDE[1] * 1e3:g} mm, 0.15-0.4 Hz, two targets "
                        f"in {TARGETS[0]:g}-{TARGETS[1]:g} N/m", "nominal_params": pytree_io.content_hash(setup.plant),
            "uncertainty": uncertainty.ranges(u) if plant == "uncertain" else "none",
            "controllers": {k: c.origin for k, c in controllers.items()}, "imu_tare": tare,
            "plants": n if plants is None else plants,
            "networks_per_plant": calibrate is not None, **({"calibration": calibration} if calibration else {}),
            "controller_gains": {k: {g: float(getattr(c.gains, g)) for g in ("ki", "kp", "bandwidth", "excitation")}
                                 for k, c in controllers.items()}}
  return evaluation.Outcome(metrics=METRICS, values=values, flags=flags, scenarios=cols, config=config,
                            seconds=seconds)


def controllers_from(specs: dict, nets) -> dict:
  """{name: Controller} from `tendonsim.evaluation.parse_controllers`'s {name: path or None}."""
  return {k: builtin(k, nets) if v is None else load_controller(v, nets) for k, v in specs.items()}

