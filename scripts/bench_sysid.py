"""Benchmark: gradient identification (LM on the JAX Jacobian) vs finite differences (SciPy least_squares).

Both fit the same simulator to the same simulated log, from the same start, in
the same unconstrained coordinates; the baseline's Jacobian comes from
2-point finite differences over the jitted residual. Prints, per problem, the
time each needs to bring the largest relative parameter error below the
target, the final errors, and the residual evaluations. Compilation is timed
separately (the first call of each jitted function).

  python -m scripts.bench_sysid [--problems gripper,tensegrity] [--target 0.01]
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from scripts import runtime  # noqa: E402


def problems():
  import jax.numpy as jnp
  import numpy as np

  from jaxgripper import params as gparams
  from jaxtensegrity import params as tparams
  from sysid import fit
  base_g = gparams.load(os.path.join(os.path.dirname(gparams.__file__), "data", "calibrated.json"))
  base_g = base_g.replace(pin_mu=np.float64(0.15), bushing_mu=np.float64(0.15))
  return {
      "gripper": (base_g, "gripper", ("spring_force_deflection", "tension_route"),
                  ("spring_a", "spring_b", "spring_c", "constant_loss[0:2]", "constant_loss[2:4]", "pin_mu"),
                  (1.3, 0.7, 1.45, 1.25, 0.75, 1.35), {"pin_mu": (0.0, 1.0)}),
      "tensegrity": (tparams.design(), "tensegrity", ("load_deflection",), ("spring_k", "mu_sheath", "d_fix"),
                     (0.7, 1.3, 0.9), {"spring_k": (100.0, 5000.0), "mu_sheath": (0.0, 0.3), "d_fix": (0.02, 0.045)}),
  }, fit, jnp, np


def run_one(name, spec, target, fit, jnp, np):
  import jax
  import scipy.optimize

  from sysid import experiments, logs
  base, mech, protocols, names, factors, bounds = spec
  items = fit.parse(type(base), list(names), bounds)
  truth = fit.values(base, items) * np.array(factors)
  p_true = fit.apply(base, items, jnp.asarray(truth))
  loaded = []
  for k, protocol in enumerate(protocols):
    cols, noise = experiments.simulate(p_true, mech, protocol, jax.random.PRNGKey(10 + k))
    loaded.append(logs.Log(f"<{protocol}>", {"mechanism": mech, "protocol": protocol, "noise": noise}, cols))
  res = experiments.log_residual(base, loaded, items, fit.apply)
  rz = jax.jit(lambda z: res(fit.decode(items, z)))
  z0 = fit.encode(items, jnp.asarray(fit.start_inside(items, fit.values(base, items))))
  dec = jax.jit(lambda z: fit.decode(items, z))
  err = lambda z: float(np.max(np.abs(np.asarray(dec(jnp.asarray(z))) - truth) / np.abs(truth)))
  err(z0)  # compile the error measure outside the timings

  out = {}
  # gradient: LM with the forward-mode Jacobian
  t = time.perf_counter()
  rj = jax.jit(lambda z: (rz(z), jax.jacfwd(rz)(z)))
  jax.block_until_ready(rj(z0))
  compile_s = time.perf_counter() - t
  trace = []
  t0 = time.perf_counter()
  z, _ = fit.levenberg_marquardt(rz, z0, iterations=60, residual_and_jacobian=rj,
                                 callback=lambda k, z, c: trace.append((time.perf_counter() - t0, err(z))))
  total = time.perf_counter() - t0
  hit = next((tt for tt, e in trace if e < target), None)
  out["jax"] = {"time_to_target_s": hit, "total_s": total, "final_err": err(z), "compile_s": compile_s}

  # baseline: SciPy least_squares, 2-point finite differences over the jitted residual
  t = time.perf_counter()
  jax.block_until_ready(rz(z0))
  compile_b = time.perf_counter() - t
  calls = []
  t0 = time.perf_counter()

  def f(zz):
    r = np.asarray(rz(jnp.asarray(zz)))
    calls.append((time.perf_counter() - t0, err(zz)))
    return r
  sol = scipy.optimize.least_squares(f, np.asarray(z0), jac="2-point", method="lm", xtol=1e-12, ftol=1e-12, max_nfev=4000)
  total_b = time.perf_counter() - t0
  best, hit_b = np.inf, None
  for tt, e in calls:
    best = min(best, e)
    if best < target and hit_b is None:
      hit_b = tt
  out["fd"] = {"time_to_target_s": hit_b, "total_s": total_b, "final_err": err(sol.x), "compile_s": compile_b,
               "evaluations": len(calls)}
  return out


def main(argv=None):
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--problems", default="gripper,tensegrity")
  ap.add_argument("--target", type=float, default=0.01, help="largest relative parameter error to reach")
  ap.add_argument("--seed", type=int, default=0, help="unused: the logs' noise seeds are fixed")
  args = ap.parse_args(argv)
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    import jax
    probs, fit, jnp, np = problems()
  print(f"device: {jax.devices()[0].device_kind}, cores: {os.cpu_count()}, float64")
  for name in args.problems.split(","):
    r = run_one(name, probs[name], args.target, fit, jnp, np)
    j, b = r["jax"], r["fd"]
    speed = (b["time_to_target_s"] / j["time_to_target_s"]) if j["time_to_target_s"] and b["time_to_target_s"] else None
    print(f"{name}: target max rel. param error {args.target:g}")
    print(f"  gradient LM : {j['time_to_target_s']} s to target, {j['total_s']:.2f} s total, final err {j['final_err']:.2e}, compile {j['compile_s']:.1f} s")
    print(f"  FD baseline : {b['time_to_target_s']} s to target, {b['total_s']:.2f} s total, final err {b['final_err']:.2e}, "
          f"{b['evaluations']} evaluations, compile {b['compile_s']:.1f} s")
    print(f"  speed-up to target: {speed:.2f}x" if speed else "  speed-up: n/a (a method did not reach the target)")


if __name__ == "__main__":
  main()
