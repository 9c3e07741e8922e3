"""Tuning the stiffness controller's gains (ki, kp, bandwidth, excitation) through the closed loop.

Gradient: Adam on the log-gains (all positive) with the exact reverse-mode
gradient (`jax.grad` through the whole MJX loop, `jax.checkpoint` per control
period) of the mean squared relative stiffness error over a minibatch, taken
on a smoothed plant (`smoothed`: the Stribeck excess off, the friction sign
widened). Through the plant itself the exact gradient is unusable: stick-slip
makes the loop chaotic (a perturbation grows by about e per 50 ms period), and
truncating the gradient at each period cuts the feedback path plant -> sensors
-> K_hat. Gains tuned on the smoothed plant are evaluated on the plant.
Baselines: a (1+1) evolution strategy and CMA-ES (pycma) in log space on the
plant itself with the same number of closed-loop scenario evaluations (a
gradient evaluation of one scenario counts as one). With `plant` "uncertain"
every training scenario runs on its own draw of `uncertainty.draw` (the
controller keeps the nominal model, the IMU tared as `jaxtensegrity.evaluation`
tares it). All run on `tendonsim.tuning`'s cores; `study` is the
whole protocol of `tendonsim tune --mechanism tensegrity`. `detuned` starts (a
factor up to 10 per gain) leave the tuners something to find from the default
gains, which sit in a flat landscape (`jaxtensegrity.landscape`; the measured
landscape is in docs/results.md).
"""

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxtensegrity import control, scenarios, uncertainty
from tendonsim import tuning

Gains = control.Gains  # the tuned gains (both mechanisms' tune modules name them Gains, NAMES, to_log, from_log)
NAMES = ("ki", "kp", "bandwidth", "excitation")
FLOOR = {"kp": 1e-3}  # N/(N/m): kp = 0 has no logarithm; tuning starts from this floor


def to_log(g: control.Gains) -> jax.Array:
  return jnp.log(jnp.stack([jnp.maximum(getattr(g, n), FLOOR.get(n, 0.0)) for n in NAMES]))


def from_log(z) -> control.Gains:
  v = jnp.exp(z)
  return control.Gains(**{n: v[i] for i, n in enumerate(NAMES)})


def as_tuned(g: control.Gains) -> control.Gains:
  """g as the tuners start from it: through its log-gains, kp raised to its floor."""
  return from_log(to_log(g))


START_FACTOR = 10.0  # a detuned start draws each gain within this factor either way of the default (as the gripper's)


def detuned(g: control.Gains, seed: int, factor: float = START_FACTOR) -> control.Gains:
  """Gains drawn log-uniformly within `factor` either way of g (kp from its floor), from `seed`."""
  u = np.random.default_rng(seed + 7).uniform(-1.0, 1.0, len(NAMES))
  return from_log(to_log(g) + np.log(factor) * jnp.asarray(u))


def with_values(g: control.Gains, text: str) -> control.Gains:
  """g with the gains of "name=value,..." replaced (names from NAMES, values > 0). ValueError names the bad part."""
  out = {}
  for part in text.split(","):
    name, sep, value = part.partition("=")
    name = name.strip()
    if not sep or name not in NAMES:
      raise ValueError(f"'{part}' is not NAME=VALUE with NAME one of {', '.join(NAMES)}")
    try:
      v = float(value)
    except ValueError:
      raise ValueError(f"{name}: '{value}' is not a number") from None
    if not (np.isfinite(v) and v > 0):
      raise ValueError(f"{name}: must be a finite number > 0, got {value}")
    out[name] = jnp.asarray(v)
  return g.replace(**out)


GRADIENT_FRICTION_VELOCITY = 0.01  # m/s, width of the friction sign in the smoothed plant (the plant's: 1 mm/s)


def smoothed(p, friction_velocity: float = GRADIENT_FRICTION_VELOCITY):
  """The plant the gradient is taken through: no Stribeck excess (static = kinetic friction) and a friction
  sign at least `friction_velocity` wide. Everything else as p."""
  return p.replace(stiction_ratio=jnp.ones_like(p.stiction_ratio),
                   friction_velocity=jnp.maximum(p.friction_velocity, friction_velocity))


def smoothed_setup(setup: control.ControlSetup, friction_velocity: float = GRADIENT_FRICTION_VELOCITY):
  """setup with the plant and the controller's model both `smoothed` (0: setup itself)."""
  if not friction_velocity > 0:
    return setup
  return setup.replace(plant=smoothed(setup.plant, friction_velocity), ctrl=smoothed(setup.ctrl, friction_velocity))


def scenario_loss(z, setup: control.ControlSetup, s, horizon, *, truncate=False, perturb_names=(), remat="period",
                  draw: uncertainty.Draw | None = None):
  """Squared relative stiffness RMSE of one scenario under the log-gains z (0 if unexcited or flagged), and the
  ok flag. perturb_names: the plant parameters the scenario's `perturb` factors scale (the controller keeps its
  model); remat: the closed loop's checkpointing (`control.REMAT`); draw: the scenario's plant (unbatched,
  `uncertainty.draw`: its parameters, actuation delay and coupling factor, as `jaxtensegrity.evaluation` runs
  it; the probe's mass is the draw's), None: setup.plant with the scenario's probe-mass factor."""
  if draw is None:
    met = scenarios.run(setup.replace(gains=from_log(z)), s, horizon, remat=remat, truncate=truncate,
                        perturb_names=perturb_names)
  else:
    s = s.replace(probe_mass_scale=jnp.ones_like(s.probe_mass_scale))
    st = setup.replace(plant=scenarios.plant(draw.plant, s, perturb_names), gains=from_log(z), delay=draw.delay)
    dist = scenarios.disturbance(s)
    dist = dist.replace(coupling_k=dist.coupling_k * draw.coupling, coupling_c=dist.coupling_c * draw.coupling)
    met = scenarios.run_on(st, s, dist, horizon, remat=remat, truncate=truncate)
  ok = jnp.isfinite(met["stiffness_rel_rmse"]) & ~met["diverged"] & ~met["slack_or_collapse"]
  return jnp.where(ok, met["stiffness_rel_rmse"], 0.0) ** 2, ok


def _batch(scen, idx):
  return None if scen is None else jax.tree.map(lambda x: x[idx], scen)


def _mean_ok(loss, ok) -> float:
  return float(jnp.sum(jnp.where(ok, loss, 0.0)) / jnp.maximum(jnp.sum(ok), 1))


GRADIENT_MODES = ("forward", "reverse")


def value_and_grad(f, mode: str = "forward"):
  """(z, s) -> ((loss, aux), d loss / dz) of f(z, s) -> (loss, aux). "forward": `jax.jacfwd`, one tangent per
  log-gain, nothing stored (measured on the 12 s loop at 16 scenarios: 6.4 s against 12.7-18.9 s for reverse mode
  on an H100, 15.0 s against 23.7 s on the 2-core CPU; docs/results.md); "reverse": `jax.value_and_grad` through
  f as it checkpoints itself."""
  if mode == "reverse":
    return jax.value_and_grad(f, has_aux=True)
  if mode != "forward":
    raise ValueError(f"gradient mode: {mode!r} is not one of {GRADIENT_MODES}")

  def vg(z, s):
    g, out = jax.jacfwd(lambda zz: (lambda o: (o[0], o))(f(zz, s)), has_aux=True)(z)
    return out, g
  return vg


def gradient_fn(setup: control.ControlSetup, horizon, *, friction_velocity: float = GRADIENT_FRICTION_VELOCITY,
                perturb_names=(), mode: str = "forward"):
  """Jitted (z, scenarios, draws) -> ((loss, ok), d loss / dz), one row per scenario, through `smoothed_setup(setup,
  friction_velocity)` and each draw's plant smoothed alike (draws None: setup's plant). Build it once per loop: each
  build compiles anew."""
  sg = smoothed_setup(setup, friction_velocity)
  remat = "period" if mode == "reverse" else "none"  # forward mode stores nothing to recompute

  def one(z, s, d):
    if d is not None and friction_velocity > 0:
      d = dataclasses.replace(d, plant=smoothed(d.plant, friction_velocity))
    return scenario_loss(z, sg, s, horizon, perturb_names=perturb_names, remat=remat, draw=d)
  return jax.jit(jax.vmap(value_and_grad(lambda z, sd: one(z, *sd), mode), in_axes=(None, 0)))


def loss_fn(setup: control.ControlSetup, horizon, *, perturb_names=()):
  """Jitted (z, (scenarios, draws)) -> (loss, ok), one row per scenario, on setup's plant itself or the draws'."""
  return jax.jit(jax.vmap(lambda z, sd: scenario_loss(z, setup, sd[0], horizon, perturb_names=perturb_names,
                                                      draw=sd[1]), in_axes=(None, 0)))


HORIZON = 8.0  # s per tuning scenario: two targets of 4 s
LR = 0.1  # Adam's learning rate on the log-gains


@dataclasses.dataclass(frozen=True)
class Problem:
  """What a tuner runs on: the loop, the training scenarios and their horizon, the scenarios' plants (`plant_draws`,
  row i the plant of scenario i; None: setup.plant, the controller keeping setup's model) and the parameters the
  scenarios perturb."""

  setup: control.ControlSetup
  train: scenarios.Scenario
  horizon: float = HORIZON
  draws: uncertainty.Draw | None = None
  perturb_names: tuple = ()

  def rows(self, idx) -> tuple:
    """(scenarios, draws) of the training rows idx, as `gradient_fn` and `loss_fn` take them."""
    return _batch(self.train, idx), _batch(self.draws, idx)


@dataclasses.dataclass(frozen=True)
class GradientRun:
  """The gradient tuner's options (`tune_gradient`)."""

  steps: int  # Adam steps, one minibatch each
  batch: int  # training scenarios per minibatch
  lr: float = LR
  seed: int = 0  # of the minibatches
  clip: float = 1e3  # per-scenario gradients of norm >= clip are dropped (`tendonsim.tuning.robust_mean`)
  friction_velocity: float = GRADIENT_FRICTION_VELOCITY  # m/s, the smoothed plant's friction width (0: the plant's)
  mode: str = "forward"  # `value_and_grad`'s mode


@dataclasses.dataclass(frozen=True)
class RandomRun:
  """The (1+1) evolution strategy's options (`tune_random`)."""

  budget: int  # closed-loop evaluations, spent in whole minibatches
  batch: int
  seed: int = 0
  sigma: float = 0.5  # initial step in log-gain space


@dataclasses.dataclass(frozen=True)
class CmaesRun:
  """CMA-ES's options (`tune_cmaes`)."""

  budget: int  # closed-loop evaluations, whole minibatches, >= 3 candidates
  batch: int
  seed: int = 0
  sigma: float = 0.5
  popsize: int | None = None  # None: pycma's 4 + 3 ln(gains)


def tune_gradient(problem: Problem, gains0, run: GradientRun, progress=None, fn=None):
  """Adam on the log-gains over `run.steps` random minibatches of `run.batch` training scenarios
  (`tendonsim.tuning.descend`, per-scenario gradients of norm >= run.clip dropped), the gradient taken through
  `smoothed_setup(setup, run.friction_velocity)` (0: through the plant itself), by `run.mode` (`value_and_grad`).
  fn: `gradient_fn` of the same arguments, built once for several runs. Returns (gains, history)."""
  per = fn or gradient_fn(problem.setup, problem.horizon, friction_velocity=run.friction_velocity,
                          perturb_names=problem.perturb_names, mode=run.mode)

  def value_and_grads(z, idx):
    (loss, ok), g = per(z, problem.rows(idx))
    return loss, ok, g
  rng = np.random.default_rng(run.seed)
  n = problem.train.amplitude.shape[0]
  batches = [rng.choice(n, run.batch, replace=False) for _ in range(run.steps)]
  tx = optax.chain(tuning.robust_mean(max_norm=run.clip), optax.adam(run.lr))
  z0 = jnp.asarray(np.asarray(to_log(gains0)))  # not weak-typed: every step reuses the first step's compilation
  z, hist = tuning.descend(value_and_grads, z0, batches, tx, progress=progress)
  return from_log(z), hist


def tune_random(problem: Problem, gains0, run: RandomRun, progress=None, fn=None):
  """(1+1) evolution strategy in log-gain space on the plant itself (`tendonsim.tuning.evolve` with generations
  of two): each generation evaluates the incumbent and one candidate on the same fresh random minibatch (2 x
  `batch` evaluations; `budget` is spent in whole minibatches). fn (`loss_fn`): as `tune_gradient`'s.
  Returns (gains, history)."""
  loss = fn or loss_fn(problem.setup, problem.horizon, perturb_names=problem.perturb_names)
  rng = np.random.default_rng(run.seed + 1)  # draws the minibatches and the candidates, in turn
  n = problem.train.amplitude.shape[0]
  sizes = tuning.generations(run.budget - run.budget % run.batch, run.batch, 2)
  batches = (rng.choice(n, run.batch, replace=False) for _ in sizes)  # lazily: each before its candidates
  z, hist = tuning.evolve(lambda z, idx: _mean_ok(*loss(jnp.asarray(z), problem.rows(idx))),
                          to_log(gains0), sizes, batches, rng, sigma=run.sigma, progress=progress)
  return from_log(jnp.asarray(z)), hist


def tune_cmaes(problem: Problem, gains0, run: CmaesRun, progress=None, fn=None):
  """CMA-ES in log-gain space on the plant itself (`tendonsim.tuning.cmaes`, pycma; popsize candidates a
  generation, pycma's 8 for four gains unless given), every candidate of a generation on the same fresh random
  minibatch of `batch` scenarios, its loss the mean over the minibatch's ok rows; `budget` (whole minibatches, >= 3
  candidates) spent exactly. fn (`loss_fn`): as `tune_gradient`'s. Returns (the final mean as gains, history)."""
  loss = fn or loss_fn(problem.setup, problem.horizon, perturb_names=problem.perturb_names)
  popsize = tuning.cma_popsize(len(NAMES)) if run.popsize is None else run.popsize
  sizes = tuning.cma_generations(run.budget - run.budget % run.batch, run.batch, popsize)
  rng = np.random.default_rng(run.seed + 3)
  n = problem.train.amplitude.shape[0]
  batches = (rng.choice(n, run.batch, replace=False) for _ in sizes)
  z, hist = tuning.cmaes(lambda z, idx: _mean_ok(*loss(jnp.asarray(z), problem.rows(idx))),
                         np.asarray(to_log(gains0)), sizes, batches, sigma=run.sigma, seed=run.seed, progress=progress)
  return from_log(jnp.asarray(z)), hist


def start_gains(text: str, default: control.Gains, seed: int) -> control.Gains:
  """The gains both tuners start from: "default", "detuned" (`detuned`, from seed) or "NAME=VALUE,..." over the
  default (`with_values`; ValueError names the bad part). They start from its log-gains (`to_log`, kp raised to its
  floor); `as_tuned` gives that point as gains."""
  if text == "default":
    return default
  if text == "detuned":
    return detuned(default, seed)
  return with_values(default, text)


def held_out_sets(g0, g_grad, g_rand, g_default, g_cma=None) -> list:
  """(name, gains) evaluated on the held-out scenarios. "initial" is where the tuners began, g0 with a kp below its
  floor (the default's 0 included) raised to it (`as_tuned`); the tuners are handed g0 itself."""
  return [("initial", as_tuned(g0)), ("gradient", g_grad), ("random_search", g_rand),
          *([("cmaes", g_cma)] if g_cma is not None else []),
          # the reference no gain set should lose to: no feedback, the tension held at the feed-forward a + b K*
          ("feedforward_only", g0.replace(ki=0.0 * g0.ki, kp=0.0 * g0.kp)),
          ("default", g_default)]  # for a default start too: it differs from the start by kp's floor


DEFAULT_SET = "gradient"  # the tuner whose set `tendonsim evaluate --controller NAME=tune.json` takes (meta.default_set)


def uncertain_loop(setup: control.ControlSetup, plant: str) -> control.ControlSetup:
  """The loop the tuners run on drawn plants as `jaxtensegrity.evaluation` does: the IMU tared at the start pose
  against the nominal joint's angles ("uncertain"); setup itself for "nominal"."""
  if plant == "nominal":
    return setup
  if plant != "uncertain":
    raise ValueError(f"plant: must be 'nominal' or 'uncertain', got {plant!r}")
  from jaxtensegrity import evaluation
  return setup.replace(imu_zero=evaluation.start_angles(setup.ctrl))


def plant_draws(key, setup: control.ControlSetup, n: int, plant: str) -> uncertainty.Draw | None:
  """n plants of the uncertain joint around setup's nominal plant (`uncertainty.draw`), None for "nominal"."""
  return None if plant == "nominal" else uncertainty.draw(key, setup.plant, n)


def _draws_evaluator(setup: control.ControlSetup, horizon, perturb_names=(), chunk: int = 64):
  """evaluate(nets, scen, gains, draws) -> per-scenario metrics (NumPy) of `scenario_loss`'s loop on the draws."""
  def one(nets, g, s, d):
    s = s.replace(probe_mass_scale=jnp.ones_like(s.probe_mass_scale))
    st = setup.replace(plant=scenarios.plant(d.plant, s, perturb_names), nets=nets, gains=g, delay=d.delay)
    dist = scenarios.disturbance(s)
    dist = dist.replace(coupling_k=dist.coupling_k * d.coupling, coupling_c=dist.coupling_c * d.coupling)
    return scenarios.run_on(st, s, dist, horizon)
  run1 = jax.jit(jax.vmap(one, in_axes=(None, None, 0, 0)))
  from tendonsim import sweep
  return lambda nets, scen, gains, draws: sweep.chunked(lambda b: run1(nets, gains, *b), (scen, draws), chunk)


def _bar(progress, total, desc, unit):
  from tendonsim import progress as progress_
  b = progress_.bar(progress, total=total, desc=desc, unit=unit)
  return b, (lambda i, loss: (b.set_postfix(loss=f"{loss:.4g}"), b.update(1)))


def study(setup: control.ControlSetup, opts: tuning.TuneOptions, *, perturb_names=(), perturb_sigma=(),
          progress=None) -> dict:
  """Gradient tuning (`tune_gradient`, through the smoothed plant) against the random search (`tune_random`) and
  CMA-ES (`tune_cmaes`), each with the same budget, from `start_gains(opts.start)`, then every gain set of
  `held_out_sets` on held-out scenarios (the same for all: paired differences). Training and held-out scenarios:
  `scenarios.training_batch`, each on its own plant of the uncertain joint (`plant_draws`, the loop of
  `uncertain_loop`) when opts.plant is "uncertain" (the controller keeps setup's model), and the plant perturbed
  on perturb_names by perturb_sigma when opts.perturbed. Returns the tune.json document less the front end's
  meta (mechanism, parameter set, networks, device)."""
  from tendonsim import stats
  horizon = HORIZON if opts.horizon is None else opts.horizon
  fw = GRADIENT_FRICTION_VELOCITY if opts.friction_width is None else opts.friction_width
  lr = LR if opts.lr is None else opts.lr
  g_default = control.default_gains()
  g0 = start_gains(opts.start, g_default, opts.seed)
  train = scenarios.training_batch(jax.random.PRNGKey(opts.seed), max(opts.train, 4 * opts.batch), horizon)
  held = scenarios.training_batch(jax.random.PRNGKey(50_000 + opts.seed), opts.held_out, horizon)
  names, sig = (), ()
  if opts.perturbed:  # model error: the plant off the controller's model within the fit's intervals
    names, sig = tuple(perturb_names), tuple(perturb_sigma)
    draw = lambda k, s: s.replace(perturb=scenarios.draw(k, s.amplitude.shape[0], horizon, perturb_sigma=sig).perturb)
    train = draw(jax.random.PRNGKey(70_000 + opts.seed), train)
    held = draw(jax.random.PRNGKey(90_000 + opts.seed), held)
  setup = uncertain_loop(setup, opts.plant)
  train_draws = plant_draws(jax.random.PRNGKey(80_000 + opts.seed), setup, train.amplitude.shape[0], opts.plant)
  held_draws = plant_draws(jax.random.PRNGKey(85_000 + opts.seed), setup, opts.held_out, opts.plant)
  t0 = time.perf_counter()
  bar, cb = _bar(progress, opts.steps, "gradient tuning", "step")
  problem = Problem(setup, train, horizon, train_draws, names)
  g_grad, h_grad = tune_gradient(problem, g0, GradientRun(opts.steps, opts.batch, lr, opts.seed, friction_velocity=fw),
                                 cb)
  bar.close()
  t_grad, t0 = time.perf_counter() - t0, time.perf_counter()
  budget = opts.steps * opts.batch
  bar, cb = _bar(progress, budget // (2 * opts.batch), "random search", "candidate")
  fn = loss_fn(setup, horizon, perturb_names=names)
  g_rand, h_rand = tune_random(problem, g0, RandomRun(budget, opts.batch, opts.seed, opts.sigma), cb, fn)
  bar.close()
  t_rand, t0 = time.perf_counter() - t0, time.perf_counter()
  popsize = tuning.cma_popsize(len(NAMES)) if opts.popsize is None else opts.popsize
  bar, cb = _bar(progress, len(tuning.cma_generations(budget, opts.batch, popsize)), "CMA-ES", "generation")
  g_cma, h_cma = tune_cmaes(problem, g0, CmaesRun(budget, opts.batch, opts.seed, opts.sigma, popsize), cb, fn)
  bar.close()
  t_cma = time.perf_counter() - t0
  sets = held_out_sets(g0, g_grad, g_rand, g_default, g_cma)
  if held_draws is None:
    on_plant = scenarios.evaluator(setup, horizon, perturb_names=names)
    evaluate = lambda nets, scen, g: on_plant(nets, scen, g)
  else:
    on_draws = _draws_evaluator(setup, horizon, names)
    evaluate = lambda nets, scen, g: on_draws(nets, scen, g, held_draws)
  results, per = {}, {}
  for key, g in sets:
    met = evaluate(setup.nets, held, g)
    per[key] = met["stiffness_rel_rmse"]
    results[key] = {"gains": {n: float(getattr(g, n)) for n in NAMES},
                    "stiffness_rel_rmse": stats.spread(met["stiffness_rel_rmse"]),
                    "stiffness_rmse_N_per_m": stats.spread(met["stiffness_rmse"]),
                    "max_force_N": stats.spread(met["max_force"]),
                    "slack_or_collapse": int(np.sum(met["slack_or_collapse"])), "diverged": int(np.sum(met["diverged"]))}
  for other in [k for k, _ in sets if k != "gradient"]:  # the same held-out scenarios under both gain sets
    results["gradient"][f"paired_vs_{other}"] = stats.paired(per["gradient"], per[other])
  pg = smoothed(setup.plant, fw)
  meta = {"seed": opts.seed, "horizon_s": horizon, "train_scenarios": int(train.amplitude.shape[0]),
          "held_out": opts.held_out, "start": opts.start, "budget_evaluations": budget, "sigma": opts.sigma,
          "perturbed": dict(zip(names, sig)), "batch": opts.batch, "lr": lr, "plant": opts.plant,
          "default_set": DEFAULT_SET, "cmaes_popsize": popsize,
          "gradient_plant": {"stiction_ratio": float(pg.stiction_ratio),
                             "friction_velocity_m_per_s": float(pg.friction_velocity)} if fw > 0 else "the plant itself",
          "wall_time_s": {"gradient": t_grad, "random": t_rand, "cmaes": t_cma},
          "evaluations_used": {"gradient": h_grad["evaluations"][-1],
                               "random": h_rand["evaluations"][-1] if h_rand["evaluations"] else 0,
                               "cmaes": h_cma["evaluations"][-1]}}
  return {"meta": meta, "held_out": results,
          "history": {"gradient": h_grad, "random_search": h_rand, "cmaes": h_cma}}


def compare(setup: control.ControlSetup, opts: tuning.TuneOptions, *, wall: bool = True, progress=None) -> dict:
  """One seed of the tuner comparison (`scripts/bench_tuners.py`), as `jaxgripper.tune.compare`: the three tuners
  from `start_gains(opts.start)` at steps x batch evaluations on the training scenarios of `study` (their plants
  drawn for opts.plant "uncertain"), and with `wall` random search and CMA-ES again with the evaluations that fit
  the gradient tuner's wall time (its seconds over the seconds per candidate of the equal-budget CMA-ES run, in
  whole minibatches). Compilation is excluded: each function runs once on a minibatch, and each tuner once at its
  least size, before the timed runs. setup: the loop the
  gains will be evaluated in (`jaxtensegrity.evaluation.load_controller` runs a tuned set with the compensator).
  Returns {"equal_evaluations": tune.json-like document, "equal_wall": the same or None, "cost": seconds and
  evaluations of each run}."""
  horizon = HORIZON if opts.horizon is None else opts.horizon
  fw = GRADIENT_FRICTION_VELOCITY if opts.friction_width is None else opts.friction_width
  lr = LR if opts.lr is None else opts.lr
  popsize = tuning.cma_popsize(len(NAMES)) if opts.popsize is None else opts.popsize
  g0 = start_gains(opts.start, control.default_gains(), opts.seed)
  train = scenarios.training_batch(jax.random.PRNGKey(opts.seed), max(opts.train, 4 * opts.batch), horizon)
  setup = uncertain_loop(setup, opts.plant)
  draws = plant_draws(jax.random.PRNGKey(80_000 + opts.seed), setup, train.amplitude.shape[0], opts.plant)
  grad = gradient_fn(setup, horizon, friction_velocity=fw)
  value = loss_fn(setup, horizon)
  first, z0 = np.arange(opts.batch), jnp.asarray(np.asarray(to_log(g0)))  # the tuners' types: float64, not weak
  jax.block_until_ready(grad(z0, (_batch(train, first), _batch(draws, first))))
  jax.block_until_ready(value(z0, (_batch(train, first), _batch(draws, first))))
  budget = opts.steps * opts.batch
  problem, b, seed = Problem(setup, train, horizon, draws), opts.batch, opts.seed
  # a process's first tuner run has one-time costs beyond the batch functions' compilation (docs/results.md):
  # each tuner runs once at its least size, untimed
  tune_gradient(problem, g0, GradientRun(1, b, lr, seed, friction_velocity=fw), fn=grad)
  tune_random(problem, g0, RandomRun(2 * b, b, seed, opts.sigma), fn=value)
  tune_cmaes(problem, g0, CmaesRun(3 * b, b, seed, opts.sigma, 3), fn=value)
  derivative_free = lambda n: {
      "random": lambda: tune_random(problem, g0, RandomRun(n, b, seed, opts.sigma), fn=value),
      "cmaes": lambda: tune_cmaes(problem, g0, CmaesRun(n, b, seed, opts.sigma, popsize), fn=value)}
  gains, _, cost = tuning.run_timed({
      "gradient": lambda: tune_gradient(problem, g0, GradientRun(opts.steps, b, lr, seed, friction_velocity=fw),
                                        fn=grad), **derivative_free(budget)})
  meta = {"mechanism": "tensegrity", "seed": opts.seed, "horizon_s": horizon, "plant": opts.plant,
          "start": opts.start, "train_scenarios": int(train.amplitude.shape[0]), "batch": opts.batch, "lr": lr,
          "steps": opts.steps, "cmaes_popsize": popsize, "sigma": opts.sigma, "friction_width_m_per_s": fw}
  doc = lambda sets, budgets: {"meta": {**meta, "budget_evaluations": budgets},
                               "held_out": {k: {"gains": {n: float(getattr(g, n)) for n in NAMES}}
                                            for k, g in sets.items()}}
  out = {"equal_evaluations": doc({"initial": as_tuned(g0), **gains},
                                  {"gradient": budget, "random": budget, "cmaes": budget}),
         "equal_wall": None, "cost": cost}
  if wall:
    b_wall = tuning.equal_wall_budget(cost, budget, opts.batch)
    walled, _, wall_cost = tuning.run_timed(derivative_free(b_wall))
    cost.update({f"{k}_wall": v for k, v in wall_cost.items()})
    out["equal_wall"] = doc({"initial": as_tuned(g0), "gradient": gains["gradient"], **walled},
                            {"gradient": budget, "random": b_wall, "cmaes": b_wall})
  return out


def check(opts: tuning.TuneOptions) -> None:
  """ValueError "field: why" for options `study` cannot run: a start `start_gains` cannot read, a budget of one
  minibatch (the random search needs the incumbent and a candidate)."""
  if opts.steps < 3:
    raise ValueError(f"steps: CMA-ES needs >= 3 minibatch evaluations (one generation of three), got {opts.steps}")
  if opts.popsize is not None and opts.popsize < 3:
    raise ValueError(f"popsize: CMA-ES ranks >= 3 candidates a generation, got {opts.popsize}")
  if opts.plant not in ("nominal", "uncertain"):
    raise ValueError(f"plant: must be 'nominal' or 'uncertain', got {opts.plant!r}")
  try:
    start_gains(opts.start, control.default_gains(), opts.seed)
  except ValueError as e:
    raise ValueError(f"start: {e}") from None
