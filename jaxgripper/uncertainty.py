"""The gripper's uncertain plant: how far a bench's gripper differs from the parameter set, and one draw per scenario.

`Uncertainty` holds every range in one place, each with its units and its source. `draw` gives each scenario
its plant: the calibrated parameters spread by the sysid fit's covariance (a multivariate normal of
ci95 / 1.96 and the fit's correlations, `FIT_*`), then bench spreads as multiplicative log-normal factors
(springs, routing and bushing friction, contact friction, the line, the object's stiffness and mass), and the
controller's sensing (`protocols.Sensing`): reading bias per scenario, noise per cycle, an extra delay. The
controller keeps the nominal model: `plant` changes only the plant's parameters, never the controller's.

A draw whose contact friction and object mass leave less friction at the operator's pinch setpoint than the
object's weight (`control.pinch_force`: safety x m g / (2 mu) with the nominal m and mu, so held only if
safety x mu_factor / mass_factor >= 1) is redrawn: every scenario can be held by a controller that reaches its
setpoint, so a lost grasp is the controller's failure, not a bad draw. `Draw.redrawn` counts them.
"""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxgripper import control
from jaxgripper import protocols
from jaxgripper.params import GripperParams

DEG = math.pi / 180.0

# The gripper fit of `tendonsim sysid --target paper` (sysid/data/paper_fit.json, "gripper": names, fitted,
# ci95, corr), copied here so that the mechanism package reads no file of another package; tests/
# test_gripper_evaluation.py checks the copy against the file. bushing_mu sits at its 1e-4 lower bound (no
# interval, ci95 null): its spread is the bench's (`Uncertainty.bushings`).
FIT_NAMES = ("spring_a", "spring_b", "constant_loss[0:2]", "constant_loss[2:4]", "constant_loss[4:8]", "pin_mu")
FIT_CI95 = (10106.091175683921, 263.8597530438585, 0.35103107369244774, 0.49593970216631367,
            0.30404688409728126, 0.04550298997584587)  # N/m^2, N/m, N, N, N, 1
FIT_CORR = ((1.0, -0.6733773286423853, 0.0, 0.0, 0.0, 0.0),
            (-0.6733773286423853, 1.0, 0.0, 0.0, 0.0, 0.0),
            (0.0, 0.0, 1.0, -0.7064028762607599, 0.0, 0.0),
            (0.0, 0.0, -0.7064028762607599, 1.0, -0.407328715170449, 0.0),
            (0.0, 0.0, 0.0, -0.407328715170449, 1.0, -0.579586167648104),
            (0.0, 0.0, 0.0, 0.0, -0.579586167648104, 1.0))
FIT_UNITS = ("N/m^2", "N/m", "N", "N", "N", "1")
NONNEGATIVE = ("spring_a", "spring_b", "constant_loss", "pin_mu")  # a draw below 0 is clipped to 0


def _fit_slot(name: str):
  """'constant_loss[2:4]' -> ('constant_loss', slice(2, 4)); 'spring_a' -> ('spring_a', None)."""
  field, _, rest = name.partition("[")
  if not rest:
    return field, None
  lo, hi = rest.rstrip("]").split(":")
  return field, slice(int(lo), int(hi))


@dataclasses.dataclass(frozen=True)
class Spread:
  """One log-normal factor exp(sd z), z ~ N(0, 1), drawn once per scenario and applied to every field named."""

  fields: tuple  # GripperParams leaves it multiplies
  sd: float  # 1 sigma of log(factor)
  source: str


@dataclasses.dataclass(frozen=True)
class Uncertainty:
  """Every range of the uncertain plant, with its source. sd: one standard deviation."""

  fit_scale: float = 1.0  # x the fit's own covariance (1: the sysid intervals as they are)
  springs: Spread = Spread(("spring_a", "spring_b"), 0.05,
                           "thesis §V, Fig. 11: three fabricated cam springs fit the quadratic with r^2 = 0.9940, "
                           "0.9896, 0.9845 (residuals 8-12 % of the force's spread); 5 % per gripper on the curve")
  routing: Spread = Spread(("constant_loss",), 0.3,
                           "thesis Exp. 2, Fig. 17: the routing losses change with the line's path and winding; "
                           "the sim-vs-prototype tension errors are 10-46 % (§VIII-B); 30 %")
  bushings: Spread = Spread(("joint_mu", "joint_friction", "bushing_mu", "diff_mu"), 0.3,
                            "thesis §VIII-B, Exp. 3 (Fig. 18): the plastic bushings' friction rises with load, "
                            "the joint-2 stiffness misses by 33-92 %; 30 %")
  line: Spread = Spread(("tendon_k", "relax_fraction"), 0.2,
                        "thesis §VIII-A: the PE line stretches and relaxes (Exp. 2), knots tighten; 20 %")
  contact: Spread = Spread(("contact_mu",), 0.2,
                           "silicone on PLA ~0.8 (params.contact_mu) with the food's surface state; 20 %")
  object_stiffness: Spread = Spread(("object_a", "object_b"), 0.3,
                                    "thesis Exp. 5: 'about 120 N/m' ECOFLEX 20; deformable food (§I): 30 %")
  object_mass: Spread = Spread(("object_mass",), 0.1, "the operator's stated mass against the object's: 10 %")
  # Sensing (protocols.Sensing): one bias per scenario, noise per cycle; (sd, source)
  x_bias: float = 1.5e-4  # m per spring: AS5048A data sheet, non-linearity +-0.8 deg at optimum placement, on
  # the 7.5 mm actuator pulley and the line's encoder pulley: sqrt(2) x 0.8 deg x 7.5 mm (thesis §VIII: 'an exact
  # zero-deflection point' matters)
  x_noise: float = 1.1e-5  # m: AS5048A output noise 0.06 deg rms (data sheet), the same two encoders
  q1_bias: float = 0.8 * DEG  # rad: AS5048A non-linearity on joint 1's differential carrier
  q1_noise: float = 0.06 * DEG  # rad: AS5048A output noise
  q2_bias: float = 3.0 * DEG  # rad: thesis Exp. 1, Fig. 15: the remote q2 (Eq. 13) misses by ~3 deg on average,
  # no trend with tension
  q2_noise: float = 0.1 * DEG  # rad: Eq. (13) combines three AS5048A readings: sqrt(3) x 0.06 deg
  delay_max: float = 1.0  # cycles beyond the one-cycle delay, uniform in [0, delay_max]: thesis §VIII-C, the
  # encoders one cycle (32.4 ms) old 'plus the delay in the low-level control loop for motor velocity control'
  safety: float = control.GRASP_SAFETY  # the operator's margin of `control.pinch_force`, for the hold check

  def spreads(self) -> dict:
    return {k: getattr(self, k) for k in ("springs", "routing", "bushings", "line", "contact", "object_stiffness",
                                          "object_mass")}

  def bias_sd(self) -> np.ndarray:
    return np.array([self.x_bias] * 3 + [self.q1_bias, self.q2_bias])

  def noise_sd(self) -> np.ndarray:
    return np.array([self.x_noise] * 3 + [self.q1_noise, self.q2_noise])


def nominal() -> Uncertainty:
  """No spread: every draw is the parameter set itself, read exactly with the one-cycle delay."""
  u = Uncertainty(fit_scale=0.0, x_bias=0.0, x_noise=0.0, q1_bias=0.0, q1_noise=0.0, q2_bias=0.0, q2_noise=0.0,
                  delay_max=0.0)
  return dataclasses.replace(u, **{k: dataclasses.replace(v, sd=0.0) for k, v in u.spreads().items()})


@struct.dataclass
class Draw:
  """Scenario plants (a batch: every leaf with a leading axis N; `jax.vmap` over axis 0)."""

  delta: dict  # {field: (N, *shape)} added to the parameter set (the fit's covariance), in the field's units
  factor: dict  # {field: (N, *shape)} multiplying it after (the bench spreads), 1
  bias: jax.Array  # (N, 5) m, m, m, rad, rad: reading bias (protocols.Sensing)
  noise_sd: jax.Array  # (N, 5) same units: sd of each cycle's reading noise
  delay: jax.Array  # (N,) cycles beyond the one-cycle delay
  key: jax.Array  # (N, 2) uint32: the scenario's noise key
  redrawn: int = struct.field(pytree_node=False, default=0)  # draws replaced because the object could not be held


def _fit_cholesky(scale: float) -> np.ndarray:
  sd = scale * np.asarray(FIT_CI95) / 1.96
  cov = np.asarray(FIT_CORR) * np.outer(sd, sd)
  return np.linalg.cholesky(cov) if scale > 0 else np.zeros_like(cov)


def draw(key: jax.Array, p: GripperParams, n: int, u: Uncertainty) -> Draw:
  """n scenario plants of parameter set p; the same key gives the same numbers (NumPy from the key's bits)."""
  seed = np.asarray(jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key)
  rng = np.random.default_rng(seed.astype(np.uint64).tolist())
  spreads = u.spreads()
  L = _fit_cholesky(u.fit_scale)
  fit = rng.standard_normal((n, len(FIT_NAMES))) @ L.T
  z = rng.standard_normal((n, len(spreads)))
  # redraw the rows whose contact friction and mass leave the setpoint's friction below the weight
  i_mu, i_m = list(spreads).index("contact"), list(spreads).index("object_mass")
  ratio = lambda z: u.safety * np.exp(spreads["contact"].sd * z[:, i_mu] - spreads["object_mass"].sd * z[:, i_m])
  bad, redrawn = ratio(z) < 1.0, 0
  while bad.any():
    redrawn += int(bad.sum())
    z[bad] = rng.standard_normal((int(bad.sum()), len(spreads)))
    bad = ratio(z) < 1.0
  delta = {}
  for j, name in enumerate(FIT_NAMES):
    field, sl = _fit_slot(name)
    base = np.zeros((n,) + np.shape(getattr(p, field)))
    if sl is None:
      base += fit[:, j].reshape((n,) + (1,) * (base.ndim - 1))
    else:
      base[:, sl] += fit[:, j:j + 1]
    delta[field] = delta.get(field, 0.0) + base
  factor = {}
  for j, s in enumerate(spreads.values()):
    for field in s.fields:
      f = np.exp(s.sd * z[:, j]).reshape((n,) + (1,) * np.ndim(getattr(p, field)))
      factor[field] = np.broadcast_to(f, (n,) + np.shape(getattr(p, field))).copy()
  bias = rng.standard_normal((n, 5)) * u.bias_sd()
  delay = u.delay_max * rng.uniform(size=n)
  keys = rng.integers(0, 2**32, size=(n, 2), dtype=np.uint32)
  f = lambda x: jnp.asarray(x, jnp.result_type(float))
  return Draw(delta={k: f(v) for k, v in delta.items()}, factor={k: f(v) for k, v in factor.items()},
              bias=f(bias), noise_sd=f(np.tile(u.noise_sd(), (n, 1))), delay=f(delay), key=jnp.asarray(keys),
              redrawn=redrawn)


def plant(p: GripperParams, d: Draw) -> GripperParams:
  """One scenario's plant (d unbatched): (p + delta) x factor, clipped at 0 where a field must not go below it."""
  out = {}
  for field in set(d.delta) | set(d.factor):
    v = jnp.asarray(getattr(p, field)) + d.delta.get(field, 0.0)
    v = jnp.maximum(v, 0.0) if field in NONNEGATIVE else v
    out[field] = v * d.factor.get(field, 1.0)
  return p.replace(**out)


def sensing(d: Draw, cycles: int, joints=None, feedforward=False) -> protocols.Sensing:
  """One scenario's `protocols.Sensing` over `cycles` controller cycles (d unbatched). joints: (cycles, 2) rad the
  feed-forward controller assumes (None: zeros, unused unless feedforward)."""
  noise = jax.random.normal(d.key, (cycles, 5), d.bias.dtype) * d.noise_sd
  joints = jnp.zeros((cycles, 2), d.bias.dtype) if joints is None else joints
  return protocols.Sensing(bias=d.bias, noise=noise, delay=d.delay, joints=joints,
                           feedforward=jnp.asarray(feedforward))


def take(d: Draw, rows) -> Draw:
  """The rows (an index array or slice) of a batched draw."""
  return jax.tree_util.tree_map(lambda x: x[rows], d)


def slice_sensing(s: protocols.Sensing, sl: slice) -> protocols.Sensing:
  """The cycles sl of one scenario's Sensing (noise and joints are per cycle)."""
  return s.replace(noise=s.noise[sl], joints=s.joints[sl])


def columns(d: Draw) -> dict:
  """(N,) columns of the draw for a scenarios table: each factor and delta (first element of an array field),
  the reading biases and the delay."""
  out = {}
  for k, v in d.factor.items():
    out[f"plant.{k}_factor"] = np.asarray(v).reshape(v.shape[0], -1)[:, 0]
  for k, v in d.delta.items():
    v = np.asarray(v).reshape(v.shape[0], -1)
    for j in sorted(set(np.flatnonzero(np.any(v != 0, axis=0)).tolist() or [0])):
      out[f"plant.{k}_delta" + (f"[{j}]" if v.shape[1] > 1 else "")] = v[:, j]
  for j, name in enumerate(("x1", "x2", "x3", "q1", "q2")):
    out[f"plant.{name}_bias"] = np.asarray(d.bias)[:, j]
  out["plant.delay_cycles"] = np.asarray(d.delay)
  return out


def ranges(u: Uncertainty) -> dict:
  """The ranges as evaluation.json records them: each with its sd, units and source."""
  out = {"fit": {"names": list(FIT_NAMES), "sd": [u.fit_scale * c / 1.96 for c in FIT_CI95],
                 "units": list(FIT_UNITS), "corr": [list(r) for r in FIT_CORR], "kind": "multivariate normal, added",
                 "source": "sysid/data/paper_fit.json ['gripper']: ci95 / 1.96 and corr"
                           + (f", x {u.fit_scale:g}" if u.fit_scale != 1 else "")}}
  for k, s in u.spreads().items():
    out[k] = {"fields": list(s.fields), "sd": s.sd, "units": "1 (sd of the log of a factor)",
              "kind": "log-normal factor", "source": s.source}
  src = {"x": "AS5048A data sheet (non-linearity +-0.8 deg, noise 0.06 deg rms) on the 7.5 mm pulleys",
         "q1": "AS5048A data sheet", "q2": "thesis Exp. 1, Fig. 15 (remote q2, Eq. 13: ~3 deg average error)"}
  for k in ("x_bias", "x_noise", "q1_bias", "q1_noise", "q2_bias", "q2_noise"):
    out[k] = {"sd": getattr(u, k), "units": "m" if k[0] == "x" else "rad", "kind": "normal, added to the reading",
              "source": src[k.split("_")[0]]}
  out["delay"] = {"lo": 0.0, "hi": u.delay_max, "units": "controller cycles beyond the one-cycle delay",
                  "kind": "uniform", "source": "thesis §VIII-C: one cycle plus the motors' velocity loop"}
  out["hold_check"] = {"safety": u.safety, "rule": "redrawn where safety x contact_mu factor / object_mass factor"
                       " < 1 (the setpoint's friction below the weight)"}
  return out
