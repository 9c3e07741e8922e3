"""Gradient identification (LM on the JAX Jacobian) against finite-difference least squares on the same problems:
the recovery cases of the tests, fitted from the same start through the same jitted residual
(`scripts/bench_sysid.py` prints the table; its docstring describes the methods and the measures)."""

import os
import time

ITERATIONS = 60  # the command line's cap


def problems():
  """name -> (base params, mechanism, protocols, fitted names, truth factors, bounds, start overrides, noise seed).

  The fit starts at the base set (with the overrides: the sensor errors are zero
  in the design set, and a relative error needs a non-zero truth); the logs are
  simulated at start x factors.
  """
  import numpy as np

  from jaxgripper import params as gparams
  from jaxtensegrity import params as tparams
  base_g = gparams.load(os.path.join(os.path.dirname(gparams.__file__), "data", "calibrated.json"))
  base_g = base_g.replace(pin_mu=np.float64(0.15), bushing_mu=np.float64(0.15))
  t_bounds = {"spring_k": (100.0, 5000.0), "mu_sheath": (0.0, 0.3), "central_bend": (0.0, 0.2), "d_fix": (0.02, 0.045)}
  t_bounds.update({f"tension_cal_error[{i}]": (-0.5, 0.5) for i in range(4)})
  t_bounds.update({f"imu_bias[{i}]": (None, None) for i in range(3)})
  t_logs = ("load_deflection", "static_loads")
  gains = [f"tension_cal_error[{i}]" for i in range(4)]
  biases = [f"imu_bias[{i}]" for i in range(3)]
  return {
      # tests/test_sysid_logs.py: mechanics, one load-cell gain and one IMU bias
      "tensegrity": (tparams.design(), "tensegrity", t_logs,
                     ("spring_k", "mu_sheath", "central_bend", gains[0], "d_fix", biases[0]),
                     (0.7, 1.3, 1.4, 1.5, 0.8, 1.3), t_bounds, {3: 0.02, 5: 0.01}, 20),
      # the same mechanics with every load-cell gain and IMU bias the static-load log can see
      "tensegrity-11": (tparams.design(), "tensegrity", t_logs,
                        ("spring_k", "mu_sheath", "central_bend", "d_fix", *gains, *biases),
                        (0.7, 1.3, 1.4, 0.8, 1.5, 1.3, 1.2, 1.25, 1.3, 0.8, 1.2), t_bounds,
                        {4: 0.05, 5: -0.06, 6: 0.08, 7: 0.08, 8: 0.01, 9: -0.012, 10: 0.008}, 20),
      # tests/test_sysid_logs.py: spring law and routing losses
      "gripper": (base_g, "gripper", ("spring_force_deflection", "tension_route"),
                  ("spring_a", "spring_b", "spring_c", "constant_loss[0:2]", "constant_loss[2:4]", "pin_mu"),
                  (1.3, 0.7, 1.45, 1.25, 0.75, 1.35), {"pin_mu": (0.0, 1.0)}, {}, 10),
  }


def _compile(f, *args):
  """AOT-compiled f and the seconds to trace, lower and compile it."""
  import jax
  t = time.perf_counter()
  c = jax.jit(f).lower(*args).compile()
  return c, time.perf_counter() - t


def _first_below(stamps, err, target):
  """(time, evaluation count) of the first recorded point with err below target, else (None, None)."""
  for k, (t, z) in enumerate(stamps):
    if err(z) < target:
      return t, k + 1
  return None, None


def simulated_logs(spec):
  """The problem's logs, simulated at its truth (the slow part of `build`, eager)."""
  import jax
  import jax.numpy as jnp

  from tendonsim.sysid import experiments, fit, logs
  base, mech, protocols, names, factors, bounds, overrides, key0 = spec
  items, base, b0, truth = _start(spec)
  p_true = fit.apply(base, items, jnp.asarray(truth))
  loaded = []
  for k, protocol in enumerate(protocols):
    cols, noise = experiments.simulate(p_true, mech, protocol, jax.random.PRNGKey(key0 + k))
    loaded.append(logs.Log(f"<{protocol}>", {"mechanism": mech, "protocol": protocol, "noise": noise}, cols))
  return loaded


def _start(spec):
  """(items, base params with the start overrides, start values, truth) of a problem."""
  import jax.numpy as jnp
  import numpy as np

  from tendonsim.sysid import fit
  base, mech, protocols, names, factors, bounds, overrides, key0 = spec
  items = fit.parse(type(base), list(names), bounds)
  b0 = fit.values(base, items)
  for k, v in overrides.items():
    b0[k] = v
  return items, fit.apply(base, items, jnp.asarray(b0)), b0, b0 * np.array(factors)


def build(spec, loaded=None):
  """The problem's residual in z, start, truth and the error measure; loaded: its logs (default: simulated)."""
  import jax.numpy as jnp
  import numpy as np

  from tendonsim.sysid import experiments, fit
  loaded = simulated_logs(spec) if loaded is None else loaded
  items, base, b0, truth = _start(spec)
  res = experiments.log_residual(base, loaded, items, fit.apply)
  rz = lambda z: res(fit.decode(items, z))
  z0 = np.asarray(fit.encode(items, jnp.asarray(fit.start_inside(items, b0))))

  def err(z):  # in NumPy, off the clock: the largest relative error of the decoded parameters
    theta = np.empty(len(items))
    for k, it in enumerate(items):
      v = float(z[k])
      if it.lo is not None and it.hi is not None:
        theta[k] = it.lo + (it.hi - it.lo) / (1.0 + np.exp(-v))
      elif it.lo is not None:
        theta[k] = it.lo + np.exp(v)
      else:
        theta[k] = v
    return float(np.max(np.abs(theta - truth) / np.abs(truth)))
  return rz, z0, err, len(items)


def run_one(spec, target, repeats):
  import jax
  import jax.numpy as jnp
  import mujoco.minimize
  import numpy as np
  import scipy.optimize

  from tendonsim.sysid import fit
  rz_py, z0, err, n = build(spec)
  z0j = jnp.asarray(z0)
  jax.jit(lambda x: x + 1.0).lower(z0j).compile()  # one-time start-up costs, off the compile timings
  jax.eval_shape(rz_py, z0j)
  limit0 = jnp.asarray(ITERATIONS)
  # each method its own closures, so no method reuses another's trace; the gradient ones first (they pay for
  # any trace the simulator caches)
  rj_loop = fit.value_and_jacobian(rz_py)
  solve, c_solve = _compile(lambda z, lim: fit.lm_solve(rj_loop, z, ITERATIONS, limit=lim), z0j, limit0)
  t = time.perf_counter()
  rj_step = jax.jit(fit.value_and_jacobian(rz_py))
  s_init = fit.lm_init(rj_step, z0j)
  c_init = time.perf_counter() - t
  step, c_step = _compile(lambda s: fit.lm_step(rj_step, s), s_init)
  rz, c_rz = _compile(rz_py, z0j)
  vmapped = jax.vmap(rz_py, in_axes=1, out_axes=1)
  vr1, c_v1 = _compile(vmapped, jnp.zeros((n, 1)))
  vrn, c_vn = _compile(vmapped, jnp.zeros((n, n)))
  m = int(rz(z0j).shape[0])

  # where the compiled loop reaches the target: the step count to stop it after
  _, tr = jax.block_until_ready(solve(z0j, limit0))
  tr = jax.device_get(tr)
  hit_step = next((k for k in range(int(tr.steps)) if tr.accepted[k] and err(tr.z[k]) < target), None)

  def run_jit():
    t0 = time.perf_counter()
    s, _ = jax.block_until_ready(solve(z0j, limit0))
    total = time.perf_counter() - t0
    hit = None
    if hit_step is not None:
      t0 = time.perf_counter()
      jax.block_until_ready(solve(z0j, jnp.asarray(hit_step)))
      hit = time.perf_counter() - t0
    return hit, (hit_step + 1 if hit_step is not None else None), total, np.asarray(s.z), int(tr.steps)

  def run_stepped():  # as levenberg_marquardt with a callback: one compiled step and a host sync per step
    stamps = []
    t0 = time.perf_counter()
    s = s_init
    for _ in range(ITERATIONS + 1):  # the first step evaluates the start
      s = step(s)
      z, done = jax.device_get((s.z, s.done))
      stamps.append((time.perf_counter() - t0, z))
      if done:
        break
    total = time.perf_counter() - t0
    t, k = _first_below(stamps, err, target)
    return t, k, total, stamps[-1][1], len(stamps)

  def run_scipy(method):
    stamps = []
    t0 = time.perf_counter()

    def f(zz):
      r = np.asarray(rz(jnp.asarray(zz)))
      stamps.append((time.perf_counter() - t0, np.array(zz)))
      return r
    sol = scipy.optimize.least_squares(f, z0, jac="2-point", method=method, max_nfev=100 * (n + 1) * ITERATIONS)
    total = time.perf_counter() - t0
    t, k = _first_below(stamps, err, target)
    return t, k, total, sol.x, len(stamps)

  def run_mujoco():
    stamps = []
    t0 = time.perf_counter()

    def f(x):  # (n, k) points -> (m, k) residuals, one batched call
      r = np.asarray((vr1 if x.shape[1] == 1 else vrn)(jnp.asarray(x)))
      now = time.perf_counter() - t0
      stamps.extend((now, x[:, j].copy()) for j in range(x.shape[1]))
      return r
    x, _ = mujoco.minimize.least_squares(z0, f, max_iter=ITERATIONS, verbose=0)
    total = time.perf_counter() - t0
    t, k = _first_below(stamps, err, target)
    return t, k, total, x, len(stamps)

  methods = {"gradient LM, one compiled loop": (run_jit, c_solve),
             "gradient LM, stepped (as the CLI)": (run_stepped, c_init + c_step),
             "SciPy least_squares lm, 2-point FD": (lambda: run_scipy("lm"), c_rz),
             "SciPy least_squares trf, 2-point FD": (lambda: run_scipy("trf"), c_rz),
             "mujoco.minimize, FD vmapped": (run_mujoco, c_v1 + c_vn)}
  runs = {k: [] for k in methods}
  rounds, k = repeats, 0
  while k < rounds:
    t0 = time.perf_counter()
    for name, (fn, _) in methods.items():
      runs[name].append(fn())
    if k == 0:  # fits of milliseconds: more rounds, about 3 s in all, for stabler medians
      rounds = max(repeats, min(200, int(3.0 / (time.perf_counter() - t0))))
    k += 1
  out = {}
  for name, (_, c) in methods.items():
    rs = runs[name]
    hits = [r[0] for r in rs if r[0] is not None]
    out[name] = {"to_target_s": float(np.median(hits)) if len(hits) == len(rs) else None,
                 "evals_to_target": rs[0][1], "total_s": float(np.median([r[2] for r in rs])),
                 "final_err": err(rs[0][3]), "evals": rs[0][4], "compile_s": c,
                 "spread": (min(hits), max(hits)) if hits else None}
  r_s, rj_s = _median_times([rz, rj_step], z0j)
  return out, {"m": m, "n": n, "residual_s": r_s, "rj_s": rj_s, "rounds": rounds}


def _median_times(fns, *args, repeats=9):
  """Median wall time of each of fns(*args), the calls interleaved."""
  import jax
  import numpy as np
  for f in fns:
    jax.block_until_ready(f(*args))
  ts = [[] for _ in fns]
  for _ in range(repeats):
    for f, t in zip(fns, ts):
      t0 = time.perf_counter()
      jax.block_until_ready(f(*args))
      t.append(time.perf_counter() - t0)
  return [float(np.median(t)) for t in ts]
