"""Tuning the stiffness controller's gains (ki, kp, bandwidth, excitation) through the closed loop.

Gradient: Adam on the log-gains (all positive), the exact reverse-mode
gradient (`jax.grad` through the whole MJX loop, `jax.checkpoint` per control
period) of the mean squared relative stiffness error over a minibatch, taken
on a smoothed plant (`smoothed`): the Stribeck excess off and the friction
sign widened. Measured on 8 scenarios of 8 s (calibrated set): through the
plant itself the exact gradient is ~1e73 (stick-slip makes the loop chaotic,
each 50 ms period multiplying a perturbation by ~e), and the gradient truncated
at each period cuts the feedback path plant -> sensors -> K_hat, so it points
the wrong way (d loss / d log ki +36 and d / d log excitation -84 against
central differences of -0.02 and +0.03); through the smoothed plant it matches
central differences of that plant (h = 0.02 in log-gain) within 4 % on the two
dominant gains. Gains tuned on the smoothed plant are evaluated on the plant.
Baseline: a (1+1) evolution strategy in log space on the plant itself, with
the same number of closed-loop scenario evaluations (a gradient evaluation of
one scenario counts as one).

What tuning can reach here (README): with the period-averaged tension readings
and the loaded pose map g(R, F_t) the feedback beats feed-forward alone
(held-out relative RMSE 0.093 at the default gains against 0.110, seed 0), and
the default gains sit at the bottom of a flat landscape: on 256 held-out
scenarios halving or doubling ki, the bandwidth or the excitation gate scores
0.002-0.008 worse, raising kp to 0.03 at most 0.004 better (1.4 paired s.e.),
and the smoothed plant's gradient there is zero within 1.5 standard errors.
`detuned` starts (a factor up to 10 per gain) leave the tuners something to
find.
"""

import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxtensegrity import control, scenarios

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


def scenario_loss(z, p, m, sm, s, nets, pose_fn, comp_fn, horizon, mode=1.0, truncate=False, perturb_names=()):
  """Squared relative stiffness RMSE of one scenario (0 if unexcited or flagged), and the ok flag.
  perturb_names: the plant parameters the scenario's `perturb` factors scale (the controller keeps p)."""
  met = scenarios.run(p, p, m, sm, s, nets, pose_fn, comp_fn, horizon, mode, from_log(z), remat=True,
                      truncate=truncate, perturb_names=perturb_names)
  ok = jnp.isfinite(met["stiffness_rel_rmse"]) & ~met["diverged"] & ~met["slack_or_collapse"]
  return jnp.where(ok, met["stiffness_rel_rmse"], 0.0) ** 2, ok


def _batch(scen, idx):
  return jax.tree.map(lambda x: x[idx], scen)


def tune_gradient(p, m, sm, nets, pose_fn, comp_fn, train, gains0, *, steps, batch, lr, seed, horizon,
                  clip: float = 1e3, friction_velocity: float = GRADIENT_FRICTION_VELOCITY, perturb_names=(),
                  progress=None):
  """Returns (gains, history with cumulative evaluations and the minibatch loss of the smoothed plant).

  friction_velocity: the smoothed plant's friction-sign width (`smoothed`); 0 takes the gradient through
  the plant itself."""
  pg = smoothed(p, friction_velocity) if friction_velocity > 0 else p
  per = jax.vmap(jax.value_and_grad(lambda z, s: scenario_loss(z, pg, m, sm, s, nets, pose_fn, comp_fn, horizon,
                                                               perturb_names=perturb_names),
                                    has_aux=True), in_axes=(None, 0))
  per = jax.jit(per)
  tx = optax.adam(lr)
  z = to_log(gains0)
  state = tx.init(z)
  rng = np.random.default_rng(seed)
  n = train.amplitude.shape[0]
  hist = {"evaluations": [], "loss": [], "seconds": [], "log_gains": [np.asarray(z).tolist()]}
  t0 = time.time()
  for i in range(steps):
    (loss, ok), g = per(z, _batch(train, rng.choice(n, batch, replace=False)))
    good = ok & jnp.all(jnp.isfinite(g), axis=1) & (jnp.linalg.norm(g, axis=1) < clip)
    gm = jnp.sum(jnp.where(good[:, None], g, 0.0), axis=0) / jnp.maximum(jnp.sum(good), 1)
    upd, state = tx.update(gm, state, z)
    z = optax.apply_updates(z, upd)
    hist["log_gains"].append(np.asarray(z).tolist())
    hist["evaluations"].append((i + 1) * batch)
    hist["loss"].append(float(jnp.sum(jnp.where(ok, loss, 0.0)) / jnp.maximum(jnp.sum(ok), 1)))
    hist["seconds"].append(time.time() - t0)
    if progress is not None:
      progress(i, hist["loss"][-1])
  return from_log(z), hist


def tune_random(p, m, sm, nets, pose_fn, comp_fn, train, gains0, *, budget, batch, seed, horizon,
                sigma: float = 0.5, perturb_names=(), progress=None):
  """(1+1) evolution strategy in log-gain space: each round evaluates the incumbent and one candidate,
  incumbent + sigma N(0, I), on the same fresh minibatch (2 x `batch` evaluations); the candidate replaces the
  incumbent when its loss there is lower. sigma grows by 1.5 after a success and shrinks by 0.7 otherwise (the
  gripper's rule, `jaxgripper.tune.tune_random`)."""
  run = jax.jit(jax.vmap(lambda z, s: scenario_loss(z, p, m, sm, s, nets, pose_fn, comp_fn, horizon,
                                                    perturb_names=perturb_names),
                         in_axes=(None, 0)))
  rng = np.random.default_rng(seed + 1)
  n = train.amplitude.shape[0]
  z = to_log(gains0)
  mean = lambda l, ok: float(jnp.sum(jnp.where(ok, l, 0.0)) / jnp.maximum(jnp.sum(ok), 1))
  hist = {"evaluations": [], "loss": [], "seconds": [], "sigma": [], "log_gains": [np.asarray(z).tolist()]}
  used, t0, i = 0, time.time(), 0
  while used + 2 * batch <= budget:
    b = _batch(train, rng.choice(n, batch, replace=False))
    cand = z + sigma * jnp.asarray(rng.standard_normal(z.shape[0]))
    l0, l1 = mean(*run(z, b)), mean(*run(cand, b))
    used += 2 * batch
    if l1 < l0:
      z = cand
    sigma *= 1.5 if l1 < l0 else 0.7
    hist["evaluations"].append(used)
    hist["loss"].append(min(l0, l1))
    hist["seconds"].append(time.time() - t0)
    hist["sigma"].append(sigma)
    hist["log_gains"].append(np.asarray(z).tolist())
    if progress is not None:
      progress(i, hist["loss"][-1])
    i += 1
  return from_log(z), hist
