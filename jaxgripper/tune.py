"""Tuning the pinch controller's gains (Kp1, Kp2, co-contraction ramp rate) through the closed loop.

The tuned quantities are the inner-loop gain K1 = Kp1 on the spring
deflections, the outer-loop gain K2 = Kp2 on q2 (`control.velocity_command`)
and the slope of the co-contraction ramp after the grasp. The sweep's ramp
(`sweep.setpoints`) spans the whole hold phase whatever its end value, so it
has no rate of its own; here the scenario's `f_st_end` is the stiffening
*requirement* and the controller ramps to it at `ramp_rate` N/s, then holds it.
Everything else runs as in `sweep.simulate`: by default the set-up lets the
object go after the grasp (`release=True`, Exp. 5), so the gains are tuned
and judged on a free object; `release=False` keeps the fixture (Exp. 4, the
sweep's `--supported` mode).

Loss of one scenario (float64), means over the hold-phase
controller cycles:
  ((mean finger contact force - setpoint) / setpoint)^2        force tracking
  + W_Q2 v^2 / (1 + v^2 / Q2_CAP), v = (q2 - q2 at release) / Q2_SCALE, both fingers   joint-2 drift
  + W_ST (co-contraction shortfall / F_ST_SCALE)^2              stiffening not reached
  + W_LOST ramp(CONTACT_HOLD - contact force) / CONTACT_HOLD     letting go (smooth)
  + W_SLIP u^2 / (1 + u^2), u = ramp(y at release - y) / DISPLACEMENT_MAX   the object sliding out
The slide term saturates at 1 and the drift term at Q2_CAP, so an object that
falls (and keeps falling, the fingers closing on nothing) weighs like a lost
grasp, not by the metres it falls or the radians the fingers close. The setpoint is the one the controller was given (`sweep.pinch_setpoint`: the
drawn force raised to the mass rule).
The shortfall is n . (F*(q) - F) / (n . n), n = (1, 1, 2): how far the spring
forces F lie below the actuator setpoint F*(q) of Eq. (20) with the full
`f_st_end`, along the co-contraction direction (the row-space part carries
the contact force and is left to the first term). Without it the tuner would
simply never stiffen; with it a faster ramp, and a faster inner loop, pay.

Continuous in the gains; smooth in Kp1 and Kp2, piecewise smooth in the ramp
rate (its derivative steps where a cycle's ramp value reaches f_st_end).

Gradient: `jax.jacfwd` (forward mode) through the MJX loop: with three
parameters forward mode is cheaper than reverse mode and stores no trajectory.
Gradient-free baselines: a (1+lambda) evolution strategy and CMA-ES (pycma) in
log-gain space with the same number of closed-loop scenario evaluations (one
scenario's loss and gradient count as one evaluation, as for the tensegrity's
tuner). With a draw (`training_draws`: the uncertain plant, the default of
`study`) each scenario runs on its own plant, read through its sensing, while
the controller keeps the nominal model, as `jaxgripper.evaluation` runs it. All
run on `tendonsim.tuning`'s cores; `study` is the protocol of `tendonsim tune
--mechanism gripper`.

Limits: each scenario's pinch settles into one of two equilibria, which one
switching at gain values of its own, so the loss has two basins in Kp2 and a
local gradient from the design point can lead into the worse one; the gradient
tuner can therefore screen `starts` Latin-hypercube points before its descent.
A stiff inner loop lets grasps go (a minibatch rarely shows it), so both tuners
keep Kp1 <= `kp1_max`. The measurements behind these limits are in
docs/results.md.
"""


import dataclasses
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from jaxgripper import control, kinematics, model, protocols, uncertainty
from jaxgripper import scenarios as gripper_scenarios
from jaxgripper.params import GripperParams
from tendonsim import smooth, tuning
from tendonsim.starts import latin_hypercube
from tendonsim.sweep import chunked, flag_bad

Q2_SCALE = 0.1  # rad: a joint-2 drift of ~6 deg during the hold weighs like a 100 % force error
Q2_CAP = 4.0  # the drift term's ceiling per cycle (reached past ~2 Q2_SCALE: fingers closing on a lost object)
F_ST_SCALE = 25.0  # N of co-contraction: the largest f_st_end the sweep draws
W_Q2 = 0.5
W_ST = 1.0
W_LOST = 1.0
W_SLIP = 1.0
SLIP_WIDTH = 1e-3  # m, smoothing width of the slide penalty's onset
CONTACT_HOLD = 1.0  # N, contact force below which letting go is penalised
CONTACT_WIDTH = 0.1  # N, smoothing width of that penalty
RAMP_DESIGN = 25.0 / (protocols.G4_STOP - protocols.G4_START)  # N/s, Exp. 4: 0 -> 25 N over 10 s


NAMES = ("kp1", "kp2", "ramp_rate")  # the log-gain vector's order


@struct.dataclass
class Gains:
  """The tuned controller settings (all positive; tuned in log space)."""

  kp1: jax.Array  # rad/(m s), inner loop on the spring deflections (K1)
  kp2: jax.Array  # 1/s, outer loop on q2 (K2)
  ramp_rate: jax.Array  # N/s, slope of the co-contraction ramp after release, up to the scenario's f_st_end


def design_gains(p: GripperParams) -> Gains:
  """The parameter set's gains and Exp. 4's ramp rate (2.5 N/s)."""
  return Gains(kp1=jnp.asarray(p.kp1), kp2=jnp.asarray(p.kp2), ramp_rate=jnp.asarray(RAMP_DESIGN))


def to_log(g: Gains) -> jax.Array:
  """(3,) log-gains in the order kp1, kp2, ramp_rate."""
  return jnp.log(jnp.stack([g.kp1, g.kp2, g.ramp_rate]))


def from_log(z: jax.Array) -> Gains:
  v = jnp.exp(z)
  return Gains(kp1=v[0], kp2=v[1], ramp_rate=v[2])


def kp1_max(p: GripperParams) -> float:
  """rad/(m s): the highest Kp1 the tuners may use. With the fingers blocked by the object every motor radian goes
  into the springs (dx = r_a dtheta, thesis Eq. 8) and the command acts one cycle late, so the inner loop is
  x_k+1 = x_k - g x_k-1 with g = Kp1 r_a T: real roots (no overshoot) for g <= 1/4, unstable past g = 1. The
  bound is g = 1/4 (1029 rad/(m s) for the design's 7.5 mm pulley and 32.4 ms cycle; the design's Kp1 is g = 0.16).
  Past it the tuners lose held-out grasps."""
  return 0.25 / (float(p.r_a) * p.control_period)


def project(z, p: GripperParams):
  """Log-gains z (3,) with log Kp1 clipped at log `kp1_max` (NumPy in, NumPy out; JAX in, JAX out)."""
  cap = np.log(kp1_max(p))
  if isinstance(z, np.ndarray):
    return np.concatenate([np.minimum(z[:1], cap), z[1:]])
  return z.at[0].min(cap)


def as_dict(g: Gains) -> dict:
  return {"kp1": float(g.kp1), "kp2": float(g.kp2), "ramp_rate": float(g.ramp_rate)}


def apply(p: GripperParams, s: gripper_scenarios.Scenario, gains: Gains, horizon_s: float):
  """(parameters with the gains, the scenario's setpoints with the ramp at gains.ramp_rate)."""
  p = p.replace(kp1=gains.kp1, kp2=gains.kp2)
  sp = gripper_scenarios.setpoints(p, s, horizon_s)
  n, n1 = gripper_scenarios.cycles(p, horizon_s)
  tau = p.control_period * (jnp.arange(n) - n1)  # time since release at the start of each cycle
  return p, sp.replace(f_st=jnp.clip(gains.ramp_rate * tau, 0.0, s.f_st_end))


def run_setpoints(p: GripperParams, m, s: gripper_scenarios.Scenario, sp: control.Setpoint, horizon_s: float,
                  release: bool = True, draw: uncertainty.Draw | None = None):
  """`sweep.simulate`'s two phases with the given setpoints: (Trace, n1).

  p: the scenario's parameters (`sweep.scenario_params`) with the gains; release: the set-up lets the object go
  after the grasp (else it keeps holding it); draw: the scenario's plant (unbatched, `uncertainty.draw`), which the
  loop runs on while the controller keeps p, read through the draw's sensing (None: the plant is p, read exactly).
  """
  n, n1 = gripper_scenarios.cycles(p, horizon_s)
  plant, sense = p, None
  if draw is not None:
    plant, sense = uncertainty.plant(p, draw), uncertainty.sensing(draw, n)
  part = lambda sl: ({} if sense is None else {"ctrl": p, "sensing": uncertainty.slice_sensing(sense, sl)})
  c0 = jnp.stack([s.offset, jnp.asarray(protocols.g4_object_y(p), s.offset.dtype)])
  d0 = model.make_data(plant, m, gripper_scenarios.start_pose(p), None, c0,
                       kinematics.theta_for_cocontraction(p, gripper_scenarios.START_COCONTRACTION))
  fo = gripper_scenarios.pulse(p, s, horizon_s)
  head = lambda x: x[:n1]
  tail = lambda x: x[n1:]
  d1, tr1 = protocols.closed_loop(plant, m, d0, jax.tree_util.tree_map(head, sp), anchor=c0, f_object=fo[:n1],
                                  **part(slice(0, n1)))
  _, tr2 = protocols.closed_loop(plant, m, d1, jax.tree_util.tree_map(tail, sp), anchor=None if release else c0,
                                 f_object=fo[n1:], **part(slice(n1, n)))
  tr2 = tr2.replace(t=tr2.t + p.control_period * n1)
  return jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), tr1, tr2), n1


def simulate(p_base: GripperParams, m, s: gripper_scenarios.Scenario, gains: Gains, horizon_s: float, release: bool = True):
  """One scenario with the tuned gains and ramp: (Trace, n1)."""
  p, sp = apply(gripper_scenarios.scenario_params(p_base, s), s, gains, horizon_s)
  return run_setpoints(p, m, s, sp, horizon_s, release)


def loss_terms(p: GripperParams, s: gripper_scenarios.Scenario, tr: protocols.Trace, n1: int) -> dict:
  """The loss's four terms (see the module docstring), each a mean over the hold-phase cycles.

  p: the scenario's parameters with the gains (the setpoint F* of the shortfall uses them).
  """
  c = tr.contact[n1:]  # (nh, 2) N
  f_set = gripper_scenarios.pinch_setpoint(p, s)
  force = jnp.mean((jnp.mean(c, axis=1) - f_set) ** 2) / f_set**2
  q2 = jnp.stack([tr.qA[:, 1], tr.qB[:, 1]], axis=1)
  v2 = ((q2[n1:] - q2[n1 - 1]) / Q2_SCALE) ** 2
  drift = jnp.mean(v2 / (1.0 + v2 / Q2_CAP))
  target = control.Setpoint(contact_force=jnp.stack([0.0 * f_set, f_set]), f_st=s.f_st_end, q2=jnp.nan * f_set)
  q_mean = 0.5 * (tr.qA[n1:] + tr.qB[n1:])
  f_star = jax.vmap(lambda q: control.actuator_setpoint(p, q, target))(q_mean)  # (nh, 3)
  n = control.COCONTRACTION
  shortfall = (f_star - tr.F[n1:]) @ n / (n @ n)
  stiffen = jnp.mean((shortfall / F_ST_SCALE) ** 2)
  lost = jnp.mean(jnp.sum(smooth.ramp(CONTACT_HOLD - c, CONTACT_WIDTH), axis=1)) / CONTACT_HOLD
  u2 = (smooth.ramp(tr.obj[n1 - 1, 1] - tr.obj[n1:, 1], SLIP_WIDTH) / gripper_scenarios.DISPLACEMENT_MAX) ** 2
  return {"force": force, "q2": drift, "stiffen": stiffen, "lost": lost, "slip": jnp.mean(u2 / (1.0 + u2))}


def total(terms: dict) -> jax.Array:
  return (terms["force"] + W_Q2 * terms["q2"] + W_ST * terms["stiffen"] + W_LOST * terms["lost"]
          + W_SLIP * terms["slip"])


def scenario_loss(z: jax.Array, p_base: GripperParams, m, s: gripper_scenarios.Scenario, horizon_s: float,
                  release: bool = True, draw: uncertainty.Draw | None = None) -> jax.Array:
  """The loss of one scenario at log-gains z (3,); draw: its plant (`run_setpoints`)."""
  gains = from_log(z)
  p, sp = apply(gripper_scenarios.scenario_params(p_base, s), s, gains, horizon_s)
  tr, n1 = run_setpoints(p, m, s, sp, horizon_s, release, draw)
  return total(loss_terms(p, s, tr, n1))


def scenario_rows(z: jax.Array, p_base: GripperParams, m, s: gripper_scenarios.Scenario, horizon_s: float,
                  release: bool = True, draw: uncertainty.Draw | None = None) -> dict:
  """One scenario at log-gains z: the loss, its terms and the sweep's metrics (`sweep.metrics`, `diverged`);
  draw: its plant (`run_setpoints`)."""
  p, sp = apply(gripper_scenarios.scenario_params(p_base, s), s, from_log(z), horizon_s)
  tr, n1 = run_setpoints(p, m, s, sp, horizon_s, release, draw)
  terms = loss_terms(p, s, tr, n1)
  out = {"loss": total(terms), **{"loss_" + k: v for k, v in terms.items()},
         **gripper_scenarios.metrics(s, tr, n1, gripper_scenarios.pinch_setpoint(p, s))}
  out = flag_bad(out, (tr.qA, tr.qB, tr.obj, tr.F, tr.contact), bound=gripper_scenarios.STATE_BOUND)
  out["cause"] = jnp.where(out["diverged"], 4, out["cause"])
  return out


def _value_and_grad(z, p_base, m, s, horizon_s, release=True, draw=None):
  """Loss and its gradient (3,) by forward mode: one jvp per log-gain, vmapped."""
  f = lambda z: scenario_loss(z, p_base, m, s, horizon_s, release, draw)
  g, v = jax.jacfwd(lambda z: (lambda v: (v, v))(f(z)), has_aux=True)(z)
  return v, g


def _over_scenarios(f):
  """f(z, p_base, m, s, horizon_s, release, draw) vmapped over the scenarios s and their plant draws (None: the
  nominal plant for all)."""
  return lambda z, p_base, m, s, horizon_s, release=True, draws=None: jax.vmap(
      lambda ss, dd: f(z, p_base, m, ss, horizon_s, release, dd))(s, draws)


# Entry points: jitted once per process, so that the tuners and `evaluate` share compiled code for equal
# batch sizes (p_base and m are traced arguments, the horizon and release fix the scan lengths and the fixture).
# (z, p_base, m, scenarios, horizon_s, release, draws=None): draws a batched `uncertainty.Draw` or None.
batch_rows = jax.jit(_over_scenarios(scenario_rows), static_argnums=(4, 5))
batch_value_and_grad = jax.jit(_over_scenarios(_value_and_grad), static_argnums=(4, 5))


def training_draws(key, p_base: GripperParams, n: int, plant: str) -> uncertainty.Draw | None:
  """The training scenarios' plants: n draws of the uncertain plant (`uncertainty.draw` with its defaults) for
  plant "uncertain", None (the parameter set itself) for "nominal"."""
  if plant == "nominal":
    return None
  if plant != "uncertain":
    raise ValueError(f"plant: must be 'nominal' or 'uncertain', got {plant!r}")
  return uncertainty.draw(key, p_base, n, uncertainty.Uncertainty()).replace(redrawn=0)  # static: one compilation


minibatches = tuning.minibatches


def _take(scen: gripper_scenarios.Scenario, idx) -> gripper_scenarios.Scenario:
  return jax.tree_util.tree_map(lambda x: x[idx], scen)


LR = 0.25  # Adam's learning rate on the log-gains
POPULATION = 4  # the random search's incumbent + candidates per generation
STARTS = 4  # `study`'s screened starts of the gradient tuner


@dataclasses.dataclass(frozen=True)
class Problem:
  """What a tuner runs on: the base set and its MJX model, the training scenarios, their horizon, whether the
  object is let go, and the scenarios' plants (`training_draws`, row i the plant of scenario i; None: the
  parameter set), the controller keeping p_base."""

  p_base: GripperParams
  m: Any
  train: gripper_scenarios.Scenario
  horizon_s: float
  release: bool = True
  draws: uncertainty.Draw | None = None

  def rows(self, z, idx) -> dict:
    """`batch_rows` at log-gains z on the training rows idx."""
    return batch_rows(z, self.p_base, self.m, _take(self.train, idx), self.horizon_s, self.release,
                      _take(self.draws, idx))


@dataclasses.dataclass(frozen=True)
class GradientRun:
  """The gradient tuner's options (`tune_gradient`)."""

  steps: int  # minibatch evaluations in all, the screened starts' included
  batch: int  # training scenarios per minibatch
  lr: float = LR
  seed: int = 0  # of the minibatches and the starts
  outlier: float = 10.0  # `tendonsim.tuning.robust_mean`'s median factor
  starts: int = 0  # Latin-hypercube starts screened on the first minibatch (`screen`)


@dataclasses.dataclass(frozen=True)
class RandomRun:
  """The random search's options (`tune_random`)."""

  budget: int  # closed-loop evaluations, a multiple of batch
  batch: int
  seed: int = 0
  population: int = POPULATION
  sigma: float = 0.5  # initial step in log-gain space


@dataclasses.dataclass(frozen=True)
class CmaesRun:
  """CMA-ES's options (`tune_cmaes`)."""

  budget: int  # closed-loop evaluations, a multiple of batch, >= 3 candidates
  batch: int
  seed: int = 0
  popsize: int | None = None  # None: pycma's 4 + 3 ln(gains)
  sigma: float = 0.5


START_BOX = float(np.log(10.0))  # half-width of the starts' box in log-gain space: each gain / 10 ... x 10


def screen(problem: Problem, idx, z0: jax.Array, starts: int, seed: int, half_width: float = START_BOX
           ) -> tuple[jax.Array, dict]:
  """The start of the descent: z0 and `starts` Latin-hypercube points around it (`tendonsim.starts`), each
  evaluated on the minibatch of training rows idx; the lowest mean loss wins. Costs (starts + 1) x batch evaluations.
  Returns (log-gains, {"log_gains": candidates, "loss": their minibatch losses, "evaluations": cumulative
  evaluations after each, "best": index})."""
  cands = np.concatenate([np.asarray(z0)[None], latin_hypercube(np.random.default_rng(seed + 2), starts,
                                                                np.asarray(z0), half_width)])
  cands = np.stack([project(c, problem.p_base) for c in cands])
  losses = [_batch_loss(problem.rows(jnp.asarray(c), idx)) for c in cands]
  best = int(np.argmin(losses))
  evals = [(i + 1) * len(idx) for i in range(len(cands))]
  return jnp.asarray(cands[best]), {"log_gains": cands.tolist(), "loss": losses, "evaluations": evals, "best": best}


def tune_gradient(problem: Problem, gains0: Gains, run: GradientRun, progress=None):
  """Adam on the log-gains, minibatches of `run.batch` training scenarios: (gains, history).

  `run.steps` minibatch evaluations in all: with starts > 0 the first (starts + 1)
  of them screen the initial gains and `starts` Latin-hypercube points (a
  factor 10 either way per gain, `screen`) on one minibatch and the descent
  begins at the best; the remaining steps are Adam steps. Each Adam step costs
  `batch` closed-loop evaluations (value and gradient of one scenario count
  as one; by forward mode they take ~6x the time of a value alone). The loss
  is smooth, but each scenario's pinch settles into one of two equilibria
  (contact force at release e.g. 5.3 or 6.7 N for a 5 N setpoint) and which
  one switches at gain values of its own; the gradient sees the smooth part
  and steep slopes near a switch, which `tendonsim.tuning.robust_mean` drops. The gains
  returned are the last iterate. history: cumulative evaluations, the
  minibatch loss at the gains before each step, rows used, seconds,
  log-gains, and the screening ("screen") when starts > 0.
  """
  starts, steps, pb = run.starts, run.steps, problem.p_base
  if starts < 0 or (starts > 0 and steps < starts + 2):
    raise ValueError(f"starts: {starts} screened starts need steps >= starts + 2 (one Adam step), got {steps}")
  n = problem.train.force.shape[0]
  batches = minibatches(n, run.batch, steps - starts if starts else steps, run.seed)
  z, spent, screened = jnp.asarray(np.asarray(project(to_log(gains0), pb))), 0, None  # not weak-typed: the
  # steps after the first (strong) reuse the first step's compilation
  if starts:
    z, screened = screen(problem, batches[0], z, starts, run.seed)
    batches, spent = batches[1:], (starts + 1) * run.batch

  def value_and_grads(z, idx):
    v, g = batch_value_and_grad(z, pb, problem.m, _take(problem.train, idx), problem.horizon_s, problem.release,
                                _take(problem.draws, idx))
    return v, jnp.isfinite(v), g
  tx = optax.chain(tuning.robust_mean(median_factor=run.outlier), optax.adam(run.lr))
  z, hist = tuning.descend(value_and_grads, z, batches, tx, project=lambda z: project(z, pb), spent=spent,
                           progress=progress)
  if screened is not None:
    hist["screen"] = screened
  return from_log(z), hist


def _batch_loss(rows: dict) -> float:
  """Mean loss of a minibatch; a diverged or non-finite row makes it infinite (that candidate loses)."""
  v = np.asarray(rows["loss"])
  bad = np.asarray(rows["diverged"]) | ~np.isfinite(v)
  return float("inf") if bad.any() else float(v.mean())


generations = tuning.generations


def tune_random(problem: Problem, gains0: Gains, run: RandomRun, progress=None):
  """Derivative-free baseline: a (1+lambda) evolution strategy on the log-gains: (gains, history).

  Each generation draws a fresh minibatch of `batch` training scenarios and
  evaluates on it the incumbent and population - 1 candidates, incumbent x
  exp(sigma N(0, I)) per gain (the last generation may be smaller); the best
  becomes the incumbent. sigma grows by 1.5 after a generation that a
  candidate won and shrinks by 0.7 otherwise (a 1/5-success-style rule).
  Every candidate costs `batch` evaluations; `budget` (a multiple of `batch`)
  is spent exactly. history: cumulative evaluations and the loss of each
  candidate, and the incumbent after each generation.
  """
  sizes = generations(run.budget, run.batch, run.population)
  rng = np.random.default_rng(run.seed + 1)
  batches = minibatches(problem.train.force.shape[0], run.batch, len(sizes), run.seed)
  loss = lambda c, idx: _batch_loss(problem.rows(jnp.asarray(c), idx))
  z, hist = tuning.evolve(loss, to_log(gains0), sizes, batches, rng, sigma=run.sigma,
                          project=lambda z: project(z, problem.p_base), progress=progress)
  return from_log(jnp.asarray(z)), hist


def tune_cmaes(problem: Problem, gains0: Gains, run: CmaesRun, progress=None):
  """CMA-ES on the log-gains (`tendonsim.tuning.cmaes`, pycma): (gains, history).

  Each generation draws a fresh minibatch of `batch` training scenarios and evaluates on it popsize candidates
  (pycma's 7 for three gains unless given; the last generation takes the rest of the budget); log Kp1 is bounded
  at log `kp1_max` by pycma's boundary handling. `budget` (a multiple of `batch`, >= 3 candidates) is spent
  exactly. The gains returned are the distribution's final mean.
  """
  popsize = tuning.cma_popsize(len(NAMES)) if run.popsize is None else run.popsize
  sizes = tuning.cma_generations(run.budget, run.batch, popsize)
  batches = minibatches(problem.train.force.shape[0], run.batch, len(sizes), run.seed + 3)
  loss = lambda c, idx: _batch_loss(problem.rows(jnp.asarray(c), idx))
  upper = [float(np.log(kp1_max(problem.p_base))), np.inf, np.inf]
  z0 = np.asarray(project(to_log(gains0), problem.p_base))
  z0 = np.minimum(z0, np.asarray(upper) - 1e-9)  # pycma asks for a start inside its bounds
  z, hist = tuning.cmaes(loss, z0, sizes, batches, sigma=run.sigma, seed=run.seed, bounds=([-np.inf] * 3, upper),
                         progress=progress)
  return from_log(jnp.asarray(project(np.asarray(z), problem.p_base))), hist


def evaluate_rows(p_base: GripperParams, m, scen: gripper_scenarios.Scenario, gains: Gains, horizon_s: float,
                  chunk: int, release: bool = True, draws: uncertainty.Draw | None = None) -> dict:
  """Per-scenario rows (NumPy) of `scenario_rows` under the gains, in chunks of `chunk` (the last one padded);
  draws: the scenarios' plants (None: the parameter set)."""
  z = to_log(gains)
  if draws is None:
    return chunked(lambda b: batch_rows(z, p_base, m, b, horizon_s, release), scen, chunk, pad=True)
  return chunked(lambda b: batch_rows(z, p_base, m, b[0], horizon_s, release, b[1]), (scen, draws), chunk, pad=True)


SPREAD = ("loss", "loss_force", "loss_q2", "loss_stiffen", "loss_lost", "loss_slip", "final_force_error",
          "q2_deviation", "max_contact_force", "max_displacement")


def spread(rows: dict) -> dict:
  """Mean, std, median (over the healthy rows) of the loss, its terms and the sweep metrics; counts."""
  ok = ~np.asarray(rows["diverged"], bool)
  out = {"n": int(ok.size), "diverged": int((~ok).sum()), "grasp_lost": int(np.asarray(rows["grasp_lost"])[ok].sum())}
  cause = np.asarray(rows["cause"])
  out["causes"] = {name: int((cause == code).sum()) for code, name in gripper_scenarios.CAUSES.items() if code}
  for k in SPREAD:
    v = np.asarray(rows[k], float)[ok]
    out[k] = {"mean": float(v.mean()), "std": float(v.std()), "median": float(np.median(v))} if v.size else None
  v = np.abs(np.asarray(rows["final_force_error"], float)[ok])
  out["abs_final_force_error"] = {"mean": float(v.mean()), "std": float(v.std()), "median": float(np.median(v))} \
      if v.size else None
  return out


def evaluate(p_base: GripperParams, m, held_out: gripper_scenarios.Scenario, gains: Gains, horizon_s: float,
             chunk: int = 8, release: bool = True, draws: uncertainty.Draw | None = None) -> dict:
  """Held-out spreads (`spread`) under the gains; chunk: scenarios per compiled call (use the tuners' batch
  to reuse their compilation); draws: the held-out scenarios' plants (None: the parameter set)."""
  return spread(evaluate_rows(p_base, m, held_out, gains, horizon_s, chunk, release, draws))


HORIZON_S = 2.5  # s: 1.25 s grasp, 1.25 s hold
GAIN_SETS = ("initial", "gradient", "random", "cmaes")
DEFAULT_SET = "random"  # the set `tendonsim evaluate --controller NAME=tune.json` takes (meta.default_set): the
# (1+lambda) search, at least as good as the gradient tuner on held-out uncertain plants at less than half its cost
# (docs/results.md, tuning against strong baselines)


def _bar(progress, total, desc):
  from tendonsim import progress as progress_
  b = progress_.bar(progress, total=total, desc=desc, unit="step")
  return b, (lambda i, loss: (b.set_postfix(loss=f"{loss:.4g}"), b.update(1)))


def study(p: GripperParams, opts: tuning.TuneOptions, progress=None) -> dict:
  """Gradient tuning (`tune_gradient`, `opts.starts` screened starts) against the (1+lambda) search
  (`tune_random`) and CMA-ES (`tune_cmaes`), each with the same budget, from the design gains, then the three and
  the initial set on held-out scenarios (another draw of the sweep's generator), the object let go after the grasp
  (`opts.supported`: held by the set-up throughout). opts.plant "uncertain": every training and held-out scenario
  runs on its own plant draw (`training_draws`), the controller keeping the nominal model. Returns the tune.json
  document less the front end's meta (parameter set, version, device)."""
  horizon = HORIZON_S if opts.horizon is None else opts.horizon
  lr, starts = (LR if opts.lr is None else opts.lr), (STARTS if opts.starts is None else opts.starts)
  population = POPULATION if opts.population is None else opts.population
  release = not opts.supported
  base = gripper_scenarios.base_params(p)
  gripper_scenarios.cycles(base, horizon)  # a bad horizon is an error before any work
  key = jax.random.PRNGKey(opts.seed)
  train = gripper_scenarios.scenarios(jax.random.fold_in(key, 0), opts.train, base, horizon)
  held = gripper_scenarios.scenarios(jax.random.fold_in(key, 1), opts.held_out, base, horizon)
  train_draws = training_draws(jax.random.fold_in(key, 2), base, opts.train, opts.plant)
  held_draws = training_draws(jax.random.fold_in(key, 3), base, opts.held_out, opts.plant)
  m = model.put_model(base)
  g0 = design_gains(base)
  budget = opts.steps * opts.batch
  wall, t0 = {}, time.perf_counter()
  bar, cb = _bar(progress, opts.steps - (starts + 1 if starts else 0), "gradient tuning")
  problem = Problem(base, m, train, horizon, release, train_draws)
  g_grad, h_grad = tune_gradient(problem, g0, GradientRun(opts.steps, opts.batch, lr, opts.seed, starts=starts), cb)
  bar.close()
  wall["gradient_s"], t0 = time.perf_counter() - t0, time.perf_counter()
  bar, cb = _bar(progress, len(generations(budget, opts.batch, population)), "random search")
  g_rand, h_rand = tune_random(problem, g0, RandomRun(budget, opts.batch, opts.seed, population, opts.sigma), cb)
  bar.close()
  wall["random_s"], t0 = time.perf_counter() - t0, time.perf_counter()
  popsize = tuning.cma_popsize(len(NAMES)) if opts.popsize is None else opts.popsize
  bar, cb = _bar(progress, len(tuning.cma_generations(budget, opts.batch, popsize)), "CMA-ES")
  g_cma, h_cma = tune_cmaes(problem, g0, CmaesRun(budget, opts.batch, opts.seed, popsize, opts.sigma), cb)
  bar.close()
  wall["cmaes_s"], t0 = time.perf_counter() - t0, time.perf_counter()
  gains = {"initial": g0, "gradient": g_grad, "random": g_rand, "cmaes": g_cma}
  held_out = {n: evaluate(base, m, held, gains[n], horizon, chunk=opts.batch, release=release, draws=held_draws)
              for n in GAIN_SETS}
  wall["held_out_s"] = time.perf_counter() - t0
  steady = lambda s: float(np.mean(np.diff(s))) if len(s) > 1 else None  # the first step includes compilation
  wall["gradient_step_s_steady"] = steady(h_grad["seconds"])
  wall["random_generation_s_steady"] = steady(h_rand["seconds"])
  wall["cmaes_generation_s_steady"] = steady(h_cma["seconds"])
  meta = {"seed": opts.seed, "horizon_s": horizon, "grasp_s": gripper_scenarios.grasp_time(horizon), "release": release,
          "train": opts.train, "held_out": opts.held_out, "steps": opts.steps, "batch": opts.batch, "lr": lr,
          "starts": starts, "population": population, "sigma0": opts.sigma, "cmaes_popsize": popsize,
          "default_set": DEFAULT_SET, "plant": opts.plant, "wall_time_s": wall,
          "loss": {"Q2_SCALE_rad": Q2_SCALE, "Q2_CAP": Q2_CAP, "F_ST_SCALE_N": F_ST_SCALE, "W_Q2": W_Q2, "W_ST": W_ST,
                   "W_LOST": W_LOST, "CONTACT_HOLD_N": CONTACT_HOLD, "W_SLIP": W_SLIP,
                   "DISPLACEMENT_MAX_m": gripper_scenarios.DISPLACEMENT_MAX}}
  evals = {"gradient": h_grad["evaluations"][-1], "random": h_rand["evaluations"][-1],
           "cmaes": h_cma["evaluations"][-1], "budget": budget,
           "held_out_per_gain_set": opts.held_out}
  return {"meta": meta, "evaluations": evals, "gains": {n: as_dict(g) for n, g in gains.items()},
          "gain_units": {"kp1": "rad/(m s)", "kp2": "1/s", "ramp_rate": "N/s"}, "held_out": held_out,
          "history": {"gradient": h_grad, "random": h_rand, "cmaes": h_cma}}


def compare(p: GripperParams, opts: tuning.TuneOptions, *, wall: bool = True, progress=None) -> dict:
  """One seed of the tuner comparison (`scripts/bench_tuners.py`): the three tuners of `study` from the design
  gains at the same budget (steps x batch evaluations), and, with `wall`, random search and CMA-ES again with the
  evaluations that fit the gradient tuner's wall time (the budget in whole minibatches: the gradient tuner's
  seconds over the seconds per candidate of the equal-budget CMA-ES run). Compilation is excluded from every
  time: each batch function runs once on a minibatch before the tuners start. No held-out evaluation: that is
  `jaxgripper.evaluation`'s. Returns {"equal_evaluations": tune.json-like document, "equal_wall": the same or
  None, "cost": seconds and evaluations of each run}."""
  horizon = HORIZON_S if opts.horizon is None else opts.horizon
  lr, starts = (LR if opts.lr is None else opts.lr), (STARTS if opts.starts is None else opts.starts)
  population = POPULATION if opts.population is None else opts.population
  popsize = tuning.cma_popsize(len(NAMES)) if opts.popsize is None else opts.popsize
  release = not opts.supported
  base = gripper_scenarios.base_params(p)
  key = jax.random.PRNGKey(opts.seed)
  train = gripper_scenarios.scenarios(jax.random.fold_in(key, 0), opts.train, base, horizon)
  draws = training_draws(jax.random.fold_in(key, 2), base, opts.train, opts.plant)
  m = model.put_model(base)
  g0 = design_gains(base)
  budget = opts.steps * opts.batch
  first, z0 = np.arange(opts.batch), jnp.asarray(np.asarray(to_log(g0)))  # the tuners' types: float64, not weak
  jax.block_until_ready(batch_rows(z0, base, m, _take(train, first), horizon, release, _take(draws, first)))
  jax.block_until_ready(batch_value_and_grad(z0, base, m, _take(train, first), horizon, release,
                                             _take(draws, first)))
  problem, b, seed = Problem(base, m, train, horizon, release, draws), opts.batch, opts.seed
  # a process's first tuner run has one-time costs beyond the batch functions' compilation (docs/results.md):
  # each tuner runs once at its least size, untimed
  tune_gradient(problem, g0, GradientRun(starts + 2 if starts else 1, b, lr, seed, starts=starts))
  tune_random(problem, g0, RandomRun(2 * b, b, seed, 2, opts.sigma))
  tune_cmaes(problem, g0, CmaesRun(3 * b, b, seed, 3, opts.sigma))
  derivative_free = lambda n: {
      "random": lambda: tune_random(problem, g0, RandomRun(n, b, seed, population, opts.sigma)),
      "cmaes": lambda: tune_cmaes(problem, g0, CmaesRun(n, b, seed, popsize, opts.sigma))}
  gains, _, cost = tuning.run_timed({
      "gradient": lambda: tune_gradient(problem, g0, GradientRun(opts.steps, b, lr, seed, starts=starts)),
      **derivative_free(budget)})
  meta = {"mechanism": "gripper", "seed": opts.seed, "horizon_s": horizon, "release": release, "plant": opts.plant,
          "train": opts.train, "batch": opts.batch, "steps": opts.steps, "lr": lr, "starts": starts,
          "population": population, "cmaes_popsize": popsize, "sigma0": opts.sigma}
  doc = lambda sets, budgets: {"meta": {**meta, "budget_evaluations": budgets},
                               "gains": {n: as_dict(g) for n, g in sets.items()}}
  out = {"equal_evaluations": doc({"initial": g0, **gains},
                                  {"gradient": budget, "random": budget, "cmaes": budget}),
         "equal_wall": None, "cost": cost}
  if wall:
    b_wall = tuning.equal_wall_budget(cost, budget, opts.batch)
    walled, _, wall_cost = tuning.run_timed(derivative_free(b_wall))
    cost.update({f"{k}_wall": v for k, v in wall_cost.items()})
    out["equal_wall"] = doc({"initial": g0, "gradient": gains["gradient"], **walled},
                            {"gradient": budget, "random": b_wall, "cmaes": b_wall})
  return out


def check(opts: tuning.TuneOptions) -> None:
  """ValueError "field: why" for options `study` cannot run (its minibatches are slices of permutations of the
  training set; the random search needs two minibatches; the descent one step after the screening)."""
  starts = STARTS if opts.starts is None else opts.starts
  if opts.batch > opts.train:
    raise ValueError(f"batch: {opts.batch} is more than the {opts.train} training scenarios (train)")
  if opts.steps < 2:
    raise ValueError(f"steps: the random search needs >= 2 minibatch evaluations, got {opts.steps}")
  if opts.population is not None and opts.population < 2:
    raise ValueError(f"population: must be >= 2, got {opts.population}")
  if opts.popsize is not None and opts.popsize < 3:
    raise ValueError(f"popsize: CMA-ES ranks >= 3 candidates a generation, got {opts.popsize}")
  if opts.steps < 3:
    raise ValueError(f"steps: CMA-ES needs >= 3 minibatch evaluations (one generation of three), got {opts.steps}")
  if opts.plant not in ("nominal", "uncertain"):
    raise ValueError(f"plant: must be 'nominal' or 'uncertain', got {opts.plant!r}")
  if starts < 0 or (starts and opts.steps < starts + 2):
    raise ValueError(f"starts: {starts} starts need steps >= {starts + 2} (one Adam step after the screening), "
                     f"got {opts.steps}")
