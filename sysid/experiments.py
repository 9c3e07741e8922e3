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
from jaxtensegrity import geometry as tgeom
from jaxtensegrity import protocols as tprot
from jaxtensegrity import sensors as tsens
from jaxtensegrity import statics as tstat
from tendonsim.errors import InputError

SIMULATED = {
    "tensegrity": ("load_deflection", "static_loads"),
    "gripper": ("spring_force_deflection", "tension_route", "torque_deflection"),
}
STATIC_PRETENSION = 3.0  # N, the tendon tension the static-load runs are held at

DEFAULT_NOISE = {  # std of the measured columns, SI (the bench's reference sensors)
    "load_deflection": {"force": 0.02},  # UR5e wrist F/T after averaging
    "static_loads": {"t1": 0.01, "t2": 0.01, "t3": 0.01, "t4": 0.01,  # load cells, averaged over the static hold
                     "roll": 3e-4, "pitch": 3e-4, "yaw": 3e-4},  # IMU, averaged
    "spring_force_deflection": {"force": 0.02},  # ATI Mini-40 (0.01 N resolution), averaged
    "tension_route": {"pos2": 0.05, "pos3": 0.05, "pos4": 0.05},
    "torque_deflection": {"torque": 0.002},
}


def default_inputs(mechanism, protocol):
  """The inputs a bench run of each protocol sets, as in the documents."""
  if protocol == "load_deflection":
    t, d = np.meshgrid(np.asarray(tprot.T1_TENSIONS), np.linspace(0.0, tprot.T1_DEFLECTION, 11), indexing="ij")
    return {"tension_set": t.ravel(), "deflection": d.ravel()}
  if protocol == "static_loads":  # paper §2.3: 0.5-5 N in 8 directions in the plane of the frame
    ang = np.repeat(np.arange(8) * np.pi / 4, 3)
    mag = np.tile(np.array([0.5, 2.5, 5.0]), 8)
    return {"fx": mag * np.cos(ang), "fy": mag * np.sin(ang), "fz": np.zeros_like(mag)}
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
  if protocol in EQUILIBRIA:
    out = predict_many(p, [(protocol, inputs)])[0]
    return {k: v for k, v in out.items() if not k.startswith("_")}
  raise KeyError(protocol)


EQUILIBRIA = ("load_deflection", "static_loads")  # protocols whose predictions solve the joint's statics


def predict_many(p, requests, root=tstat.newton_root_fwd):
  """`predict` of each (protocol, inputs) of requests (protocols in EQUILIBRIA), in order, solved together.

  Every pretension (the load-deflection tensions, the static-load runs' `STATIC_PRETENSION`) is one vmapped
  `statics.pretension`, and every push and every loaded pose one vmapped `statics.held`, run twice in a
  `lax.scan`: the frictionless pass gives the tendon lengths along each push, the second mobilises friction by
  the sliding since the push began (as `protocols.t1_push`; the loaded poses, which do not slide, solve the same
  problem twice). So however many logs and rows, the residual traces two Newton solves. root: the root finder
  (`statics.newton_root_fwd`, whose forward-mode Jacobian adds one jvp of each solve's residual, or one of
  its signature; equal to `statics.newton_root` to solver tolerance). Static-load predictions also carry "_collapsed" and "_residual"
  (see `validity`).
  """
  plan = _Plan(root)
  for protocol, inputs in requests:
    plan.add(protocol, inputs)
  return plan.solve(p)


class _Plan:
  """The equilibria of a set of requests: pretension targets, and the held cases (`statics.Hold`) that start
  from them. Built from the inputs' values (NumPy), solved for traced parameters."""

  FIELDS = ("base", "f_ext", "direction", "delta", "push", "ref")  # ref: the case sliding is counted from

  def __init__(self, root):
    self.root = root  # the root finder of every solve
    self.targets, self.outputs = [], []
    self.cases = {k: [] for k in self.FIELDS}

  def _case(self, *values):
    for k, v in zip(self.FIELDS, values):
      self.cases[k].append(v)

  def add(self, protocol, inputs):
    base, first = len(self.targets), len(self.cases["base"])
    if protocol == "load_deflection":  # paper §3.1: a curve per set tension, pushed along +x
      t_in, d_in = np.asarray(inputs["tension_set"]), np.asarray(inputs["deflection"])
      tensions, defl = np.unique(t_in), np.unique(d_in)
      self.targets += [float(t) for t in tensions]
      for i in range(tensions.size):
        for d in defl:
          self._case(base + i, np.zeros(3), np.array([1.0, 0.0, 0.0]), d, True, first + i * defl.size)
      self.outputs.append((protocol, first, (tensions.size, defl.size),
                           (np.searchsorted(tensions, t_in), np.searchsorted(defl, d_in))))
    elif protocol == "static_loads":
      loads = np.stack([np.asarray(inputs[c], dtype=np.float64) for c in ("fx", "fy", "fz")], axis=1)
      self.targets.append(STATIC_PRETENSION)
      for k, f in enumerate(loads):
        self._case(base, f, np.zeros(3), 0.0, False, first + k)
      self.outputs.append((protocol, first, (loads.shape[0],), base))
    else:
      raise KeyError(protocol)

  def solve(self, p):
    if not self.outputs:
      return []
    eq0 = jax.vmap(lambda t: tstat.pretension(p, t, root=self.root))(jnp.asarray(self.targets, dtype=float))
    c = {k: np.asarray(v) for k, v in self.cases.items()}
    base, ref, push = c["base"], c["ref"], c["push"]
    at = jax.tree_util.tree_map(lambda a: a[base], eq0)  # each case's pretensioned start
    start = jax.vmap(lambda e: tstat.holder_position(p, e))(at)
    h = tstat.Hold(motor_pos=at.motor_pos, f_ext=jnp.asarray(c["f_ext"]), direction=jnp.asarray(c["direction"]),
                   delta=jnp.asarray(c["delta"]), B_start=start,
                   D_point=jnp.broadcast_to(tgeom.D_holder(p), start.shape), slide=jnp.zeros((base.size, 4)),
                   x0=jnp.concatenate([at.B_o, at.rotvec], axis=1), push=jnp.asarray(push, float))

    def one_pass(slide, _):
      eq, force = jax.vmap(lambda hh: tstat.held(p, hh, root=self.root))(h.replace(slide=slide))
      lengths = jnp.linalg.norm(eq.L, axis=1)  # (n, 4)
      s = jax.vmap(lambda e, dl: tstat.presliding(p, e, dl))(at, lengths - lengths[ref])
      return jnp.where(push[:, None], jnp.concatenate([s, jnp.zeros_like(s[:, :1])], axis=1), 0.0), (eq, force)
    _, (eq, force) = jax.lax.scan(one_pass, h.slide, None, length=2)
    eq, force = jax.tree_util.tree_map(lambda a: a[-1], (eq, force))
    clean = p.replace(tension_noise=jnp.zeros_like(jnp.asarray(p.tension_noise)))  # `simulate` adds the log's noise
    out = []
    for protocol, first, shape, extra in self.outputs:
      rows = slice(first, first + int(np.prod(shape)))
      if protocol == "load_deflection":
        ti, di = extra
        out.append({"force": force[rows].reshape(shape)[ti, di]})
        continue
      e_rows = jax.tree_util.tree_map(lambda a: a[rows], eq)
      t = jax.vmap(lambda tj: tsens.tensions(clean, tj, jnp.zeros(4), jax.random.PRNGKey(0), quantize=False))(
          e_rows.tension)
      e = jax.vmap(tgeom.matrix_to_euler_zyx)(e_rows.B_R_D) + p.imu_bias
      out.append({"t1": t[:, 0], "t2": t[:, 1], "t3": t[:, 2], "t4": t[:, 3], "roll": e[:, 0], "pitch": e[:, 1],
                  "yaw": e[:, 2], "_collapsed": e_rows.collapsed | eq0.collapsed[extra],
                  "_residual": e_rows.residual_norm})
    return out


def validity(p, protocol, inputs):
  """Per row: (valid, solve residual in N) for protocols that solve an equilibrium, else None.

  A static-load row is invalid when its equilibrium collapsed (a tendon below
  `statics.SLACK_TENSION`, a bend past `max_bend`) or its solve did not
  converge (merit above `statics.RESIDUAL_TOL`): the model predicts no
  measurable pose there, so a fit must not use it.
  """
  if protocol != "static_loads":
    return None
  out = predict_many(p, [(protocol, inputs)])[0]
  return ~np.asarray(out["_collapsed"]), np.asarray(out["_residual"])


def simulate(p, mechanism, protocol, key, inputs=None, noise=None):
  """Inputs and noisy measurements of one protocol run: the columns of a log, and the noise used.

  Protocols that solve equilibria add the columns `valid` (1/0, see
  `validity`) and `solve_residual` (N).
  """
  inputs = default_inputs(mechanism, protocol) if inputs is None else inputs
  noise = DEFAULT_NOISE[protocol] if noise is None else noise
  clean = predict(p, protocol, inputs)
  cols = {k: np.asarray(v) for k, v in inputs.items()}
  for i, (name, v) in enumerate(clean.items()):
    cols[name] = np.asarray(v) + noise[name] * np.asarray(jax.random.normal(jax.random.fold_in(key, i), np.shape(v)))
  valid = validity(p, protocol, inputs)
  if valid is not None:
    cols["valid"], cols["solve_residual"] = valid[0].astype(np.float64), valid[1]
  return cols, noise


def measured_columns(log) -> list[str]:
  """The log's measured columns, in the order `log_residual` stacks them."""
  from tendonsim.sysid import logs as logmod
  return [c for c in log.columns if c not in logmod.INPUTS[log.protocol] and c not in logmod.VALIDITY]


def split_residual(logs, r) -> list[dict]:
  """The inverse of `log_residual`'s stacking: per log, column -> its residuals (in noise units)."""
  r = np.asarray(r)
  out, k = [], 0
  for lg in logs:
    cols = {}
    for c in measured_columns(lg):
      n = np.size(lg.columns[c])
      cols[c] = r[k:k + n]
      k += n
    out.append(cols)
  if k != r.size:
    raise ValueError(f"{r.size} residuals for logs with {k} measured values")
  return out


def log_residual(p, logs, items, apply):
  """theta -> residuals of all logs, each measured column divided by its noise (the equilibria of all logs
  solved together, `predict_many`)."""
  from tendonsim.sysid import logs as logmod
  prepared = []
  for lg in logs:
    ins = {c: lg.columns[c] for c in logmod.INPUTS[lg.protocol]}
    meas = {c: jnp.asarray(lg.columns[c]) for c in measured_columns(lg)}
    prepared.append((lg.protocol, ins, meas, {c: lg.noise(c) for c in meas}))

  def res(theta):
    q = apply(p, items, theta)
    solved = iter(predict_many(q, [(pr, ins) for pr, ins, _, _ in prepared if pr in EQUILIBRIA]))
    out = []
    for protocol, ins, meas, noise in prepared:
      pred = next(solved) if protocol in EQUILIBRIA else predict(q, protocol, ins)
      out += [(pred[c] - meas[c]) / noise[c] for c in meas]
    return jnp.concatenate([jnp.ravel(r) for r in out])
  return res


def check_dof(p, logs, names) -> None:
  """A fit of `names` to `logs` has more measured values than fitted ones (dof > 0), else a one-line InputError.
  Rows marked invalid do not count."""
  from tendonsim.sysid import fit
  n = int(np.size(fit.values(p, fit.parse(type(p), list(names)))))
  m = sum(int(np.size(lg.columns[c])) for lg in logs for c in measured_columns(lg))
  if m <= n:
    rows = sum(lg.n_rows for lg in logs)
    raise InputError(f"fit {','.join(names)}: {n} value(s) to fit from {m} measured value(s) ({rows} row(s) in "
                     f"{len(logs)} log(s)); a fit needs more measured values than fitted ones (dof {m - n})")


def fit_logs(p, logs, names, *, iterations: int = 60, on_step=None):
  """Levenberg-Marquardt fit of the parameters `names` (e.g. "spring_a", "constant_loss[0:2]") of p to bench logs,
  from p moved inside the bounds. on_step(step, parameters, cost) after each accepted step (e.g. to keep the last
  good parameters). Returns (fitted parameters, summary: fit, initial, fitted, ci95, corr, cost history, the
  chi^2 test of `fit.assess`, the rows masked as invalid; statistics of `fit.statistics`, its "r" the
  noise-weighted residuals at the fit)."""
  import numpy as np

  from tendonsim.sysid import fit
  check_dof(p, logs, names)
  items = fit.parse(type(p), list(names))
  theta0 = fit.start_inside(items, fit.values(p, items))
  res = log_residual(p, logs, items, fit.apply)
  cb = None if on_step is None else (lambda k, z, cost: on_step(k, fit.apply(p, items, fit.decode(items, z)), cost))
  z, hist = fit.levenberg_marquardt(lambda z: res(fit.decode(items, z)), fit.encode(items, jnp.asarray(theta0)),
                                    iterations=iterations, callback=cb)
  theta = fit.decode(items, z)
  st = fit.statistics(res, theta)  # a non-finite residual is an InputError here, not a "fit"
  test = fit.assess(p, items, st, lambda its: log_residual(p, logs, its, fit.apply))  # chi^2 test, misfit warnings
  summary = {"fit": [it.name for it in items], "initial": fit.values(p, items).tolist(),
             "fitted": [float(v) for v in theta], "ci95": np.asarray(st["ci95"]).tolist(),
             "corr": np.asarray(st["corr"]).tolist(), "cost": hist, "test": test,
             "masked_rows": {lg.path: lg.masked for lg in logs if lg.masked}}
  return fit.apply(p, items, theta), summary, st
