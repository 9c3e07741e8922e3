"""Tuning the pinch controller's gains (Kp1, Kp2, co-contraction ramp rate) through the closed loop.

The tuned quantities are the inner-loop gain K1 = Kp1 on the spring
deflections, the outer-loop gain K2 = Kp2 on q2 (`control.velocity_command`)
and the slope of the co-contraction ramp after the grasp. The sweep's ramp
(`sweep.setpoints`) spans the whole hold phase whatever its end value, so it
has no rate of its own; here the scenario's `f_st_end` is the stiffening
*requirement* and the controller ramps to it at `ramp_rate` N/s, then holds it.
Everything else runs as in `sweep.simulate` with `release=False` (the object
held by the set-up, the sweep's `--supported` mode): released, this model
loses every grasp within 0.03-0.13 s whatever the gains (8 scenarios of 2.5 s
under three gain sets, among them both tuned ones), so no gain could change
the released metrics.

Loss of one scenario (float64), means over the hold-phase
controller cycles:
  ((mean finger contact force - setpoint) / setpoint)^2        force tracking
  + W_Q2 ((q2 - q2 at release) / Q2_SCALE)^2, both fingers      joint-2 drift
  + W_ST (co-contraction shortfall / F_ST_SCALE)^2              stiffening not reached
  + W_LOST ramp(CONTACT_HOLD - contact force) / CONTACT_HOLD     letting go (smooth)
The shortfall is n . (F*(q) - F) / (n . n), n = (1, 1, 2): how far the spring
forces F lie below the actuator setpoint F*(q) of Eq. (20) with the full
`f_st_end`, along the co-contraction direction (the row-space part carries
the contact force and is left to the first term). Without it the tuner would
simply never stiffen; with it a faster ramp, and a faster inner loop, pay.

Continuous in the gains; smooth in Kp1 and Kp2, piecewise smooth in the ramp
rate (its derivative steps where a cycle's ramp value reaches f_st_end).

Gradient: `jax.jacfwd` (forward mode) through the MJX loop. Three parameters
make forward mode cheaper than reverse mode here (measured, 8 scenarios of
2.5 s on CPU: 2.6 s against 4.2 s, and 77 s against 103 s to compile), and it
stores no trajectory. Gradient-free baseline: a (1+lambda) evolution strategy
in log-gain space with the same number of closed-loop scenario evaluations
(one scenario's loss and gradient counts as one evaluation, as for the
tensegrity's tuner, though it takes ~6x the time of a loss alone).

Limits, measured with the defaults of `tendonsim tune` (2.5 s, batches of 8,
120 evaluations): each scenario's pinch settles into one of two equilibria
(contact force at release e.g. 5.3 or 6.7 N for a 5 N setpoint; which one
switches at gain values of its own), and the loss has two basins in Kp2: one
near 1 1/s (training loss ~0.35 at Kp1 250, ramp 22 N/s) and one above
~10 1/s (~0.15-0.2 with Kp1 700-1000 and a ramp >= 22 N/s), with a rise
between 2 and 6 1/s where the local gradient from the design point (Kp2 = 2)
points to the basin near 1 1/s. Past Kp1 ~1500 rad/(m s) a stiff inner loop lets
some grasps go (loss ~100 each), which 8-scenario minibatches rarely show.
Both tuners therefore keep Kp1 <= `kp1_max` (the blocked-finger inner loop's
overshoot-free limit), and the gradient tuner can screen `starts`
Latin-hypercube points before its descent (`tendonsim tune` uses 4). Over
seeds 0-11 (0-5 chose that configuration, 6-11 confirm it) the screened
gradient beats the (1+lambda) search on the held-out mean loss on 9 and the
initial gains on 11; two of its three losses are seeds whose screening
minibatch favoured the basin near 1 1/s. The README has the table.
"""

import time

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from jaxgripper import control, kinematics, model, protocols
from jaxgripper import sweep as gsweep
from jaxgripper.params import GripperParams
from tendonsim import smooth
from tendonsim.starts import latin_hypercube
from tendonsim.sweep import flag_bad

Q2_SCALE = 0.1  # rad: a joint-2 drift of ~6 deg during the hold weighs like a 100 % force error
F_ST_SCALE = 25.0  # N of co-contraction: the largest f_st_end the sweep draws
W_Q2 = 0.5
W_ST = 1.0
W_LOST = 1.0
CONTACT_HOLD = 1.0  # N, contact force below which letting go is penalised
CONTACT_WIDTH = 0.1  # N, smoothing width of that penalty
RAMP_DESIGN = 25.0 / (protocols.G4_STOP - protocols.G4_START)  # N/s, Exp. 4: 0 -> 25 N over 10 s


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
  Unbounded, both tuners went past it and lost held-out grasps (Kp1 2400-10600: g 0.6-2.6)."""
  return 0.25 / (float(p.r_a) * p.control_period)


def project(z, p: GripperParams):
  """Log-gains z (3,) with log Kp1 clipped at log `kp1_max` (NumPy in, NumPy out; JAX in, JAX out)."""
  cap = np.log(kp1_max(p))
  if isinstance(z, np.ndarray):
    return np.concatenate([np.minimum(z[:1], cap), z[1:]])
  return z.at[0].min(cap)


def as_dict(g: Gains) -> dict:
  return {"kp1": float(g.kp1), "kp2": float(g.kp2), "ramp_rate": float(g.ramp_rate)}


def apply(p: GripperParams, s: gsweep.Scenario, gains: Gains, horizon_s: float):
  """(parameters with the gains, the scenario's setpoints with the ramp at gains.ramp_rate)."""
  p = p.replace(kp1=gains.kp1, kp2=gains.kp2)
  sp = gsweep.setpoints(p, s, horizon_s)
  n, n1 = gsweep.cycles(p, horizon_s)
  tau = p.control_period * (jnp.arange(n) - n1)  # time since release at the start of each cycle
  return p, sp.replace(f_st=jnp.clip(gains.ramp_rate * tau, 0.0, s.f_st_end))


def run_setpoints(p: GripperParams, m, s: gsweep.Scenario, sp: control.Setpoint, horizon_s: float):
  """`sweep.simulate`'s two phases with release=False and the given setpoints: (Trace, n1).

  p: the scenario's parameters (`sweep.scenario_params`) with the gains.
  """
  _, n1 = gsweep.cycles(p, horizon_s)
  c0 = jnp.stack([s.offset, jnp.asarray(protocols.g4_object_y(p), s.offset.dtype)])
  d0 = model.make_data(p, m, gsweep.start_pose(p), None, c0,
                       kinematics.theta_for_cocontraction(p, gsweep.START_COCONTRACTION))
  fo = gsweep.pulse(p, s, horizon_s)
  head = lambda x: x[:n1]
  tail = lambda x: x[n1:]
  d1, tr1 = protocols.closed_loop(p, m, d0, jax.tree_util.tree_map(head, sp), anchor=c0, f_object=fo[:n1])
  _, tr2 = protocols.closed_loop(p, m, d1, jax.tree_util.tree_map(tail, sp), anchor=c0, f_object=fo[n1:])
  tr2 = tr2.replace(t=tr2.t + p.control_period * n1)
  return jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), tr1, tr2), n1


def simulate(p_base: GripperParams, m, s: gsweep.Scenario, gains: Gains, horizon_s: float):
  """One scenario with the tuned gains and ramp, the object held by the set-up: (Trace, n1)."""
  p, sp = apply(gsweep.scenario_params(p_base, s), s, gains, horizon_s)
  return run_setpoints(p, m, s, sp, horizon_s)


def loss_terms(p: GripperParams, s: gsweep.Scenario, tr: protocols.Trace, n1: int) -> dict:
  """The loss's four terms (see the module docstring), each a mean over the hold-phase cycles.

  p: the scenario's parameters with the gains (the setpoint F* of the shortfall uses them).
  """
  c = tr.contact[n1:]  # (nh, 2) N
  force = jnp.mean((jnp.mean(c, axis=1) - s.force) ** 2) / s.force**2
  q2 = jnp.stack([tr.qA[:, 1], tr.qB[:, 1]], axis=1)
  drift = jnp.mean(((q2[n1:] - q2[n1 - 1]) / Q2_SCALE) ** 2)
  target = control.Setpoint(contact_force=jnp.stack([0.0 * s.force, s.force]), f_st=s.f_st_end, q2=jnp.nan * s.force)
  q_mean = 0.5 * (tr.qA[n1:] + tr.qB[n1:])
  f_star = jax.vmap(lambda q: control.actuator_setpoint(p, q, target))(q_mean)  # (nh, 3)
  n = control.COCONTRACTION
  shortfall = (f_star - tr.F[n1:]) @ n / (n @ n)
  stiffen = jnp.mean((shortfall / F_ST_SCALE) ** 2)
  lost = jnp.mean(jnp.sum(smooth.ramp(CONTACT_HOLD - c, CONTACT_WIDTH), axis=1)) / CONTACT_HOLD
  return {"force": force, "q2": drift, "stiffen": stiffen, "lost": lost}


def total(terms: dict) -> jax.Array:
  return terms["force"] + W_Q2 * terms["q2"] + W_ST * terms["stiffen"] + W_LOST * terms["lost"]


def scenario_loss(z: jax.Array, p_base: GripperParams, m, s: gsweep.Scenario, horizon_s: float) -> jax.Array:
  """The loss of one scenario at log-gains z (3,)."""
  gains = from_log(z)
  p, sp = apply(gsweep.scenario_params(p_base, s), s, gains, horizon_s)
  tr, n1 = run_setpoints(p, m, s, sp, horizon_s)
  return total(loss_terms(p, s, tr, n1))


def scenario_rows(z: jax.Array, p_base: GripperParams, m, s: gsweep.Scenario, horizon_s: float) -> dict:
  """One scenario at log-gains z: the loss, its terms and the sweep's metrics (`sweep.metrics`, `diverged`)."""
  p, sp = apply(gsweep.scenario_params(p_base, s), s, from_log(z), horizon_s)
  tr, n1 = run_setpoints(p, m, s, sp, horizon_s)
  terms = loss_terms(p, s, tr, n1)
  out = {"loss": total(terms), **{"loss_" + k: v for k, v in terms.items()}, **gsweep.metrics(s, tr, n1)}
  return flag_bad(out, (tr.qA, tr.qB, tr.obj, tr.F, tr.contact), bound=gsweep.STATE_BOUND)


def _value_and_grad(z, p_base, m, s, horizon_s):
  """Loss and its gradient (3,) by forward mode: one jvp per log-gain, vmapped."""
  f = lambda z: scenario_loss(z, p_base, m, s, horizon_s)
  g, v = jax.jacfwd(lambda z: (lambda v: (v, v))(f(z)), has_aux=True)(z)
  return v, g


# Entry points: jitted once per process, so that the tuners and `evaluate` share compiled code for equal
# batch sizes (p_base and m are traced arguments, the horizon fixes the scan lengths).
batch_rows = jax.jit(jax.vmap(scenario_rows, in_axes=(None, None, None, 0, None)), static_argnums=4)
batch_value_and_grad = jax.jit(jax.vmap(_value_and_grad, in_axes=(None, None, None, 0, None)), static_argnums=4)


def minibatches(n: int, batch: int, count: int, seed: int) -> list[np.ndarray]:
  """`count` index sets of `batch` distinct scenarios of n: successive slices of seeded permutations."""
  if not 1 <= batch <= n:
    raise ValueError(f"batch: must be in [1, {n}] (the training scenarios), got {batch}")
  rng = np.random.default_rng(seed)
  out, perm = [], np.empty(0, int)
  while len(out) < count:
    if perm.size < batch:
      perm = rng.permutation(n)
    out.append(perm[:batch])
    perm = perm[batch:]
  return out


def _take(scen: gsweep.Scenario, idx) -> gsweep.Scenario:
  return jax.tree_util.tree_map(lambda x: x[idx], scen)


def robust_mean(g: np.ndarray, ok: np.ndarray, factor: float) -> tuple[np.ndarray, int]:
  """Mean of the per-scenario gradients (batch, 3) over the usable rows: finite, not diverged, norm at most
  `factor` times the median norm. A scenario near a switch between two grasp equilibria (see `tune_gradient`)
  has a gradient orders of magnitude above the rest that says nothing about its neighbourhood.
  Returns (mean, rows used)."""
  norm = np.linalg.norm(g, axis=1)
  ok = ok & np.all(np.isfinite(g), axis=1)
  if ok.any():
    ok &= norm <= factor * max(np.median(norm[ok]), 1e-12)
  if not ok.any():
    return np.zeros(g.shape[1]), 0
  return g[ok].mean(axis=0), int(ok.sum())


START_BOX = float(np.log(10.0))  # half-width of the starts' box in log-gain space: each gain / 10 ... x 10


def screen(p_base: GripperParams, m, b: gsweep.Scenario, z0: jax.Array, starts: int, seed: int,
           horizon_s: float, half_width: float = START_BOX) -> tuple[jax.Array, dict]:
  """The start of the descent: z0 and `starts` Latin-hypercube points around it (`tendonsim.starts`), each
  evaluated on the minibatch b; the lowest mean loss wins. Costs (starts + 1) x batch evaluations.
  Returns (log-gains, {"log_gains": candidates, "loss": their minibatch losses, "evaluations": cumulative
  evaluations after each, "best": index})."""
  cands = np.concatenate([np.asarray(z0)[None], latin_hypercube(np.random.default_rng(seed + 2), starts,
                                                                np.asarray(z0), half_width)])
  cands = np.stack([project(c, p_base) for c in cands])
  losses = [_batch_loss(batch_rows(jnp.asarray(c), p_base, m, b, horizon_s)) for c in cands]
  best = int(np.argmin(losses))
  evals = [(i + 1) * b.force.shape[0] for i in range(len(cands))]
  return jnp.asarray(cands[best]), {"log_gains": cands.tolist(), "loss": losses, "evaluations": evals, "best": best}


def tune_gradient(p_base: GripperParams, m, train: gsweep.Scenario, gains0: Gains, *, steps: int, batch: int,
                  lr: float, seed: int, horizon_s: float, outlier: float = 10.0, starts: int = 0, progress=None):
  """Adam on the log-gains, minibatches of `batch` training scenarios: (gains, history).

  `steps` minibatch evaluations in all: with starts > 0 the first (starts + 1)
  of them screen the initial gains and `starts` Latin-hypercube points (a
  factor 10 either way per gain, `screen`) on one minibatch and the descent
  begins at the best; the remaining steps are Adam steps. Each Adam step costs
  `batch` closed-loop evaluations (value and gradient of one scenario count
  as one; by forward mode they take ~6x the time of a value alone). The loss
  is smooth, but each scenario's pinch settles into one of two equilibria
  (contact force at release e.g. 5.3 or 6.7 N for a 5 N setpoint) and which
  one switches at gain values of its own; the gradient sees the smooth part
  and steep slopes near a switch, which `robust_mean` drops. The gains
  returned are the last iterate. history: cumulative evaluations, the
  minibatch loss at the gains before each step, rows used, seconds,
  log-gains, and the screening ("screen") when starts > 0.
  """
  if starts < 0 or (starts > 0 and steps < starts + 2):
    raise ValueError(f"starts: {starts} screened starts need steps >= starts + 2 (one Adam step), got {steps}")
  tx = optax.adam(lr)
  n = train.force.shape[0]
  batches = minibatches(n, batch, steps - starts if starts else steps, seed)
  hist = {"evaluations": [], "loss": [], "used": [], "seconds": [], "log_gains": []}
  t0 = time.perf_counter()
  z, spent = project(to_log(gains0), p_base), 0
  if starts:
    z, hist["screen"] = screen(p_base, m, _take(train, batches[0]), z, starts, seed, horizon_s)
    batches, spent = batches[1:], (starts + 1) * batch
  state = tx.init(z)
  hist["log_gains"].append(np.asarray(z).tolist())
  for i, idx in enumerate(batches):
    v, g = batch_value_and_grad(z, p_base, m, _take(train, idx), horizon_s)
    v, g = np.asarray(v), np.asarray(g)
    ok = np.isfinite(v)
    gm, used = robust_mean(g, ok, outlier)
    upd, state = tx.update(jnp.asarray(gm), state, z)
    z = project(optax.apply_updates(z, upd), p_base)  # projected gradient step: Kp1 stays at or below kp1_max
    hist["evaluations"].append(spent + (i + 1) * batch)
    hist["loss"].append(float(v[ok].mean()) if ok.any() else float("nan"))
    hist["used"].append(used)
    hist["seconds"].append(time.perf_counter() - t0)
    hist["log_gains"].append(np.asarray(z).tolist())
    if progress is not None:
      progress(i, hist["loss"][-1])
  return from_log(z), hist


def _batch_loss(rows: dict) -> float:
  """Mean loss of a minibatch; a diverged or non-finite row makes it infinite (that candidate loses)."""
  v = np.asarray(rows["loss"])
  bad = np.asarray(rows["diverged"]) | ~np.isfinite(v)
  return float("inf") if bad.any() else float(v.mean())


def generations(budget: int, batch: int, population: int) -> list[int]:
  """Candidates per generation of `tune_random` (incumbent included): `budget` evaluations of minibatches of
  `batch` in generations of `population`; a last generation of one (the incumbent alone) joins the one before."""
  if budget < batch or budget % batch:
    raise ValueError(f"budget: must be a positive multiple of batch = {batch}, got {budget}")
  if population < 2:
    raise ValueError(f"population: must be >= 2 (the incumbent and a candidate), got {population}")
  runs = budget // batch
  if runs < 2:
    raise ValueError(f"budget: {budget} evaluations are one minibatch, the incumbent alone; need >= {2 * batch}")
  q, r = divmod(runs, population)
  gens = [population] * q + ([r] if r else [])
  if gens[-1] == 1:
    gens[-2] += 1
    gens.pop()
  return gens


def tune_random(p_base: GripperParams, m, train: gsweep.Scenario, gains0: Gains, *, budget: int, batch: int,
                seed: int, horizon_s: float, population: int = 4, sigma: float = 0.5, progress=None):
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
  gens = generations(budget, batch, population)
  rng = np.random.default_rng(seed + 1)
  z = project(np.asarray(to_log(gains0)), p_base)
  n = train.force.shape[0]
  hist = {"evaluations": [], "loss": [], "incumbent_loss": [], "incumbent_evaluations": [], "seconds": [],
          "sigma": [], "log_gains": [z.tolist()]}
  used, t0 = 0, time.perf_counter()
  for k, (size, idx) in enumerate(zip(gens, minibatches(n, batch, len(gens), seed))):
    b = _take(train, idx)
    cands = [z] + [project(z + sigma * rng.standard_normal(z.shape[0]), p_base) for _ in range(size - 1)]
    losses = []
    for c in cands:
      losses.append(_batch_loss(batch_rows(jnp.asarray(c), p_base, m, b, horizon_s)))
      used += batch
      hist["evaluations"].append(used)
      hist["loss"].append(losses[-1])
    best = int(np.argmin(losses))
    sigma = sigma * (1.5 if best > 0 else 0.7)
    z = cands[best]
    hist["incumbent_loss"].append(losses[best])
    hist["incumbent_evaluations"].append(used)
    hist["seconds"].append(time.perf_counter() - t0)
    hist["sigma"].append(sigma)
    hist["log_gains"].append(z.tolist())
    if progress is not None:
      progress(k, losses[best])
  assert used == budget, (used, budget)
  return from_log(jnp.asarray(z)), hist


def evaluate_rows(p_base: GripperParams, m, scen: gsweep.Scenario, gains: Gains, horizon_s: float,
                  chunk: int) -> dict:
  """Per-scenario rows (NumPy) of `scenario_rows` under the gains, in chunks of `chunk` (the last one padded)."""
  n = scen.force.shape[0]
  z = to_log(gains)
  parts = []
  for i in range(0, n, chunk):
    idx = np.minimum(np.arange(i, i + chunk), n - 1)  # pad by repeating the last row: one compiled shape
    rows = batch_rows(z, p_base, m, _take(scen, idx), horizon_s)
    parts.append({k: np.asarray(v)[: min(chunk, n - i)] for k, v in rows.items()})
  return {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}


SPREAD = ("loss", "loss_force", "loss_q2", "loss_stiffen", "loss_lost", "final_force_error", "q2_deviation",
          "max_contact_force")


def spread(rows: dict) -> dict:
  """Mean, std, median (over the healthy rows) of the loss, its terms and the sweep metrics; counts."""
  ok = ~np.asarray(rows["diverged"], bool)
  out = {"n": int(ok.size), "diverged": int((~ok).sum()), "grasp_lost": int(np.asarray(rows["grasp_lost"])[ok].sum())}
  for k in SPREAD:
    v = np.asarray(rows[k], float)[ok]
    out[k] = {"mean": float(v.mean()), "std": float(v.std()), "median": float(np.median(v))} if v.size else None
  v = np.abs(np.asarray(rows["final_force_error"], float)[ok])
  out["abs_final_force_error"] = {"mean": float(v.mean()), "std": float(v.std()), "median": float(np.median(v))} \
      if v.size else None
  return out


def evaluate(p_base: GripperParams, m, held_out: gsweep.Scenario, gains: Gains, horizon_s: float,
             chunk: int = 8) -> dict:
  """Held-out spreads (`spread`) under the gains; chunk: scenarios per compiled call (use the tuners' batch
  to reuse their compilation)."""
  return spread(evaluate_rows(p_base, m, held_out, gains, horizon_s, chunk))
