"""The uncertain joint: the plant each evaluation scenario runs on, drawn around the nominal parameter set.

The controller never sees a draw: its geometry model, its stiffness model (T1 on the nominal joint), its gains and
its networks come from the nominal set. What a draw changes, with the source of each spread (`SOURCES`):

  - the system-identification fit of spring_k, d_fix and mu_sheath (`sysid/data/paper_fit.json`: a multivariate
    normal from its 95 % intervals and correlations, mu_sheath cut at 0);
  - bench spreads beyond the fit: each spring's rate, each line's stretch, the sheath and hole friction, the
    sensing hinges' friction, the servos' bandwidth, the probe's mass;
  - sensors: each load cell's calibration error, the IMU's mounting bias;
  - actuation delay: the slider command of a control period acts `delay` s after the period starts;
  - the tissue-arm coupling's stiffness and damping.

Multiplicative spreads are normal factors 1 + sigma N(0, 1), cut to [0.5, 1.5]; additive ones normal, then cut to
the parameter's range; the delay is uniform.
"""

import dataclasses
import json
import os

import jax
import jax.numpy as jnp
import numpy as np

from jaxtensegrity.params import JointParams

FIT_FILE = os.path.join(os.path.dirname(__file__), "..", "sysid", "data", "paper_fit.json")


@dataclasses.dataclass(frozen=True)
class Uncertainty:
  """Spreads of the joint's plant around the nominal set (1 sigma unless said; see `SOURCES`)."""

  fit_scale: float = 1.0  # multiplies the fit's covariance (0: the fit's parameters stay nominal)
  spring_k: float = 0.05  # relative, per spring
  cable_k: float = 0.10  # relative, per line
  mu_sheath: float = 0.03  # absolute, per sheath, added to the fit's draw, cut at 0
  mu_hole: float = 0.30  # relative, per hole
  hinge_friction: float = 0.30  # relative, per hinge
  motor_bandwidth: float = 0.15  # relative, common to the three servos
  probe_mass: float = 0.10  # relative
  tension_cal_error: float = 0.02  # absolute (a fraction of the reading), per load cell
  imu_bias: float = 0.0087  # rad (0.5 deg), per axis
  delay_max: float = 0.03  # s, the actuation delay is uniform on [0, delay_max] (at most one control period)
  coupling: float = 0.30  # relative, the coupling's stiffness and damping


NOMINAL = Uncertainty(fit_scale=0.0, **{f.name: 0.0 for f in dataclasses.fields(Uncertainty) if f.name != "fit_scale"})

SOURCES = {
    "fit_scale": "the paper fit's 95 % intervals and correlations, sysid/data/paper_fit.json (spring_k +-3.2 %, "
                 "d_fix +-1.0 mm, mu_sheath 0 +0.029)",
    "spring_k": "compression-spring rate tolerance +-10 % (catalogue springs, 2 sigma); the paper gives none",
    "cable_k": "braided line stretch: +-20 % between spools and with the length through the sheath (2 sigma)",
    "mu_sheath": "PTFE-lined sheath on braided line 0.05-0.15 (params.py); the fit puts it at 0, so the bench's "
                 "sheaths may hold up to ~0.06 more (2 sigma)",
    "mu_hole": "line over a printed hole's edge ~0.15: tens of percent between holes and prints",
    "hinge_friction": "pressure-hinge pivot friction ~2 %: tens of percent between hinges",
    "motor_bandwidth": "small geared DC servos, ~20 Hz: +-30 % between units and loads (2 sigma)",
    "probe_mass": "probe + holder 0.18 kg: cable drag and holder variants, +-20 % (2 sigma)",
    "tension_cal_error": "one-off lever-ratio calibration of each DYHW-108 cell (paper §2.1): 2 % (1 sigma) assumed; "
                         "the paper states no figure",
    "imu_bias": "HFI-A9 attitude after mounting on the printed frame: 0.5 deg (1 sigma) assumed; the paper states "
                "no figure",
    "delay_max": "servo command latency of a serial bus at the 20 Hz control rate: 0-30 ms assumed",
    "coupling": "the arm-holder coupling (or tissue under the probe): tens of percent",
}
UNITS = {"fit_scale": "1", "spring_k": "1 (relative)", "cable_k": "1 (relative)", "mu_sheath": "1 (absolute)",
         "mu_hole": "1 (relative)", "hinge_friction": "1 (relative)", "motor_bandwidth": "1 (relative)",
         "probe_mass": "1 (relative)", "tension_cal_error": "1 (absolute)", "imu_bias": "rad", "delay_max": "s",
         "coupling": "1 (relative)"}


def ranges(u: Uncertainty) -> dict:
  """{field: {"value", "units", "source"}}: what an evaluation records of its plant."""
  return {f: {"value": getattr(u, f), "units": UNITS[f], "source": SOURCES[f]} for f in SOURCES}


def fit_covariance(path: str = FIT_FILE):
  """(names, fitted values, covariance) of the paper fit: sigma = ci95 / 1.96, with its correlations."""
  with open(path) as f:
    fit = json.load(f)["tensegrity"]
  sd = np.asarray(fit["ci95"], float) / 1.96
  return tuple(fit["names"]), np.asarray(fit["fitted"], float), np.asarray(fit["corr"], float) * np.outer(sd, sd)


@jax.tree_util.register_dataclass
@dataclasses.dataclass
class Draw:
  """One batch of plant draws (leading axis: scenarios): the plants, and what the loop and the arm take besides."""

  plant: JointParams  # every leaf (n, ...)
  delay: jax.Array  # (n,) s, actuation delay
  coupling: jax.Array  # (n,) factor on the coupling's stiffness and damping


def draw(key, p: JointParams, n: int, u: Uncertainty = Uncertainty()) -> Draw:
  """n plants around p (`Uncertainty`), in float32 draws cast to p's dtype (the same key gives the same plants in
  both precisions)."""
  ks = iter(jax.random.split(key, 16))
  ft = jnp.asarray(p.spring_k).dtype
  normal = lambda shape: jax.random.normal(next(ks), shape, jnp.float32).astype(ft)
  factor = lambda sigma, shape: jnp.clip(1.0 + sigma * normal(shape), 0.5, 1.5)
  names, mean, cov = fit_covariance()
  chol = np.linalg.cholesky(cov + 1e-30 * np.eye(len(names)))
  fit = jnp.asarray(mean, ft) + (u.fit_scale * normal((n, len(names)))) @ jnp.asarray(chol.T, ft)
  fitted = dict(zip(names, fit.T))
  bcast = lambda x: jnp.broadcast_to(jnp.asarray(x, ft), (n,) + jnp.shape(x))
  q = jax.tree.map(bcast, p)
  spring = fitted["spring_k"][:, None] * factor(u.spring_k, (n, 3)) if "spring_k" in fitted else q.spring_k
  sheath = jnp.maximum(fitted["mu_sheath"][:, None] + u.mu_sheath * normal((n, 3)), 0.0)
  q = q.replace(
      spring_k=spring, d_fix=jnp.clip(fitted["d_fix"], 0.5 * p.d_fix, 1.5 * p.d_fix), mu_sheath=sheath,
      cable_k=q.cable_k * factor(u.cable_k, (n, 3)), mu_hole=q.mu_hole * factor(u.mu_hole, (n, 3)),
      hinge_friction=jnp.clip(q.hinge_friction * factor(u.hinge_friction, (n, 4)), 0.0, 1.0),
      motor_bandwidth=q.motor_bandwidth * factor(u.motor_bandwidth, (n,)),
      probe_mass=q.probe_mass * factor(u.probe_mass, (n,)),
      tension_cal_error=jnp.clip(q.tension_cal_error + u.tension_cal_error * normal((n, 4)), -0.5, 0.5),
      imu_bias=q.imu_bias + u.imu_bias * normal((n, 3)))
  delay = u.delay_max * jax.random.uniform(next(ks), (n,), jnp.float32).astype(ft)
  return Draw(plant=q, delay=delay, coupling=factor(u.coupling, (n,)))


def columns(d: Draw) -> dict:
  """The draws as (N,) table columns (per-tendon values one column each)."""
  out = {"delay": np.asarray(d.delay), "coupling_factor": np.asarray(d.coupling)}
  for name in ("spring_k", "d_fix", "mu_sheath", "cable_k", "mu_hole", "hinge_friction", "motor_bandwidth",
               "probe_mass", "tension_cal_error", "imu_bias"):
    v = np.asarray(getattr(d.plant, name))
    if v.ndim == 1:
      out[name] = v
    else:
      out.update({f"{name}_{j}": v[:, j] for j in range(v.shape[1])})
  return out
