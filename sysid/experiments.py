"""What each logged protocol predicts: pure functions (params, inputs) -> measured columns.

These are the simulators behind `tendonsim simulate` (plus noise) and the
residuals of a fit to logs (`log_residual`).
"""

import jax
import jax.numpy as jnp
import numpy as np

from jaxgripper import friction as gfriction
from jaxgripper import kinematics as gkin
from jaxgripper import springs as gsprings
from jaxtensegrity import protocols as tprot

SIMULATED = {
    "tensegrity": ("load_deflection",),
    "gripper": ("spring_force_deflection", "tension_route", "torque_deflection"),
}
DEFAULT_NOISE = {  # std of the measured columns, SI (the bench's reference sensors)
    "load_deflection": {"force": 0.02},  # UR5e wrist F/T after averaging
    "spring_force_deflection": {"force": 0.02},  # ATI Mini-40 (0.01 N resolution), averaged
    "tension_route": {"pos2": 0.05, "pos3": 0.05, "pos4": 0.05},
    "torque_deflection": {"torque": 0.002},
}


def default_inputs(mechanism, protocol):
  """The inputs a bench run of each protocol sets, as in the documents."""
  if protocol == "load_deflection":
    t, d = np.meshgrid(np.asarray(tprot.T1_TENSIONS), np.linspace(0.0, tprot.T1_DEFLECTION, 11), indexing="ij")
    return {"tension_set": t.ravel(), "deflection": d.ravel()}
  if protocol == "spring_force_deflection":
    return {"deflection": np.linspace(0.005, 0.075, 30)}
  if protocol == "tension_route":
    s, q = np.meshgrid(np.linspace(10.0, 100.0, 15), np.array([0.0, 0.4]), indexing="ij")
    return {"spring": s.ravel(), "q1": q.ravel()}
  if protocol == "torque_deflection":
    f, q = np.meshgrid(np.array([10.0, 35.0, 60.0, 85.0, 110.0]), np.linspace(-0.2, 0.2, 9), indexing="ij")
    return {"f_st": f.ravel(), "q2": q.ravel()}
  raise KeyError(protocol)


def predict(p, protocol, inputs):
  """Noise-free measured columns for the given inputs."""
  if protocol == "spring_force_deflection":
    x = jnp.asarray(inputs["deflection"])
    return {"force": jax.vmap(lambda v: gsprings.force(p, jnp.stack([v, v, v]))[0])(x)}
  if protocol == "tension_route":
    out = jax.vmap(lambda t, q: gfriction.along_route(p, t, q))(jnp.asarray(inputs["spring"]), jnp.asarray(inputs["q1"]))
    return {"pos2": out[:, 1], "pos3": out[:, 3], "pos4": out[:, 7]}
  if protocol == "torque_deflection":
    def one(f, q2):
      theta = gkin.theta_for_cocontraction(p, f)
      return -gkin.actuation_torque(p, theta, jnp.stack([0.0 * q2, q2]))[1]
    return {"torque": jax.vmap(one)(jnp.asarray(inputs["f_st"]), jnp.asarray(inputs["q2"]))}
  if protocol == "load_deflection":
    t_in, d_in = np.asarray(inputs["tension_set"]), np.asarray(inputs["deflection"])
    tensions, defl = np.unique(t_in), np.unique(d_in)
    ti, di = np.searchsorted(tensions, t_in), np.searchsorted(defl, d_in)
    d = jnp.array([1.0, 0.0, 0.0])
    force = jax.vmap(lambda t: tprot.t1_push(p, t, d, jnp.asarray(defl))[0])(jnp.asarray(tensions))  # (n_t, n_d)
    return {"force": force[ti, di]}
  raise KeyError(protocol)


def simulate(p, mechanism, protocol, key, inputs=None, noise=None):
  """Inputs and noisy measurements of one protocol run: the columns of a log, and the noise used."""
  inputs = default_inputs(mechanism, protocol) if inputs is None else inputs
  noise = DEFAULT_NOISE[protocol] if noise is None else noise
  clean = predict(p, protocol, inputs)
  cols = {k: np.asarray(v) for k, v in inputs.items()}
  for i, (name, v) in enumerate(clean.items()):
    cols[name] = np.asarray(v) + noise[name] * np.asarray(jax.random.normal(jax.random.fold_in(key, i), np.shape(v)))
  return cols, noise


def log_residual(p, logs, items, apply):
  """theta -> residuals of all logs, each measured column divided by its noise."""
  from sysid import logs as logmod
  prepared = []
  for lg in logs:
    ins = {c: lg.columns[c] for c in logmod.INPUTS[lg.protocol]}
    meas = {c: jnp.asarray(v) for c, v in lg.columns.items() if c not in ins}
    prepared.append((lg.protocol, ins, meas, {c: lg.noise(c) for c in meas}))

  def res(theta):
    q = apply(p, items, theta)
    out = []
    for protocol, ins, meas, noise in prepared:
      pred = predict(q, protocol, ins)
      out += [(pred[c] - meas[c]) / noise[c] for c in meas]
    return jnp.concatenate([jnp.ravel(r) for r in out])
  return res
