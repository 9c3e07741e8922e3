"""`tendonsim bench sysid`: a gradient fit against a finite-difference fit of the same problem, compilation
counted, each side in a fresh process with an empty compilation cache (`--cold`).

Both sides fit the same residual (`experiments.log_residual` on the same logs, from the same start, in the
same unconstrained coordinates) until the largest relative parameter error first falls below the target:

  gradient  Levenberg-Marquardt on the forward-mode Jacobian, one compiled `fit.lm_step` per step as
            `tendonsim sysid` runs it (residual and Jacobian from one trace, `fit.value_and_jacobian`);
            compile_s: trace, lower and compile of that step.
  fd        SciPy `least_squares` with 2-point differences (MINPACK "lm" or "trf"), on the jitted residual;
            compile_s: trace, lower and compile of the residual. Its time to target ends at the first
            residual evaluation at such a point (a perturbed point of a difference counts).

cold_s = compile_s + fit_s (the first run, in a process that has compiled nothing of the problem); warm_s: the
same fit run again in that process; *_cpu_s: the same spans in the process's CPU time (all its threads), which
other jobs on a shared machine inflate less than the wall time. The ratios are fd over gradient. The problems are `benchmark.problems()`;
their logs are simulated once, in the calling process, and written where the children read them.
"""

import contextlib
import io
import json
import os
import subprocess
import sys
import tempfile
import time

from tendonsim.errors import InputError

SIDES = ("gradient", "fd")
FD_METHODS = ("lm", "trf")
PROBLEMS = {"tensegrity": "tensegrity", "gripper": "gripper"}  # mechanism -> its problem in `benchmark.problems`


class _Hit(Exception):
  """Raised inside SciPy's residual callback at the first point within the target."""


def fit_side(side: str, rz, z0, err, target: float, fd_method: str = "lm", iterations: int | None = None) -> dict:
  """One fit to target from nothing compiled (compile_s, fit_s, evaluations, reached, final error), then the
  same fit again (warm_s). rz: z -> residuals; err: z -> largest relative parameter error."""
  import jax
  import jax.numpy as jnp
  import numpy as np

  from tendonsim.sysid import benchmark, fit
  iterations = benchmark.ITERATIONS if iterations is None else iterations
  z0j = jnp.asarray(z0)
  t0, c0 = time.perf_counter(), time.process_time()
  if side == "gradient":
    rj = jax.jit(fit.value_and_jacobian(rz))
    s0 = fit.lm_init(rj, z0j)
    step = jax.jit(lambda s: fit.lm_step(rj, s)).lower(s0).compile()
    compile_s, compile_cpu_s = time.perf_counter() - t0, time.process_time() - c0

    def run():
      t, s, z = time.perf_counter(), s0, np.asarray(z0)
      for k in range(1, iterations + 2):  # the first step evaluates the start
        s = step(s)
        z, done = jax.device_get((s.z, s.done))
        if err(z) < target:
          return time.perf_counter() - t, k, True, z
        if done:
          break
      return time.perf_counter() - t, k, False, z
  elif side == "fd":
    import scipy.optimize
    r = jax.jit(rz).lower(z0j).compile()
    compile_s, compile_cpu_s = time.perf_counter() - t0, time.process_time() - c0

    def run():
      seen = [0, np.asarray(z0)]

      def f(zz):
        out = np.asarray(r(jnp.asarray(zz)))
        seen[0] += 1
        seen[1] = np.array(zz)
        if err(zz) < target:
          raise _Hit()
        return out
      t = time.perf_counter()
      try:
        scipy.optimize.least_squares(f, np.asarray(z0), jac="2-point", method=fd_method,
                                     max_nfev=100 * (np.size(z0) + 1) * iterations)
      except _Hit:
        return time.perf_counter() - t, seen[0], True, seen[1]
      return time.perf_counter() - t, seen[0], False, seen[1]
  else:
    raise ValueError(f"side must be one of {SIDES}, got {side!r}")
  c1 = time.process_time()
  fit_s, evals, reached, z = run()
  fit_cpu_s = time.process_time() - c1
  warm_s, _, _, _ = run()
  return {"compile_s": compile_s, "fit_s": fit_s, "cold_s": compile_s + fit_s, "warm_s": warm_s,
          "compile_cpu_s": compile_cpu_s, "cold_cpu_s": compile_cpu_s + fit_cpu_s,
          "evaluations": evals, "reached": reached, "final_err": err(z)}


def child(config: dict) -> dict:
  """One side of a cold comparison, in this (fresh) process: the logs read from config["logdir"]."""
  import jax
  jax.config.update("jax_enable_x64", True)
  jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])  # the parent's empty one
  jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
  with contextlib.redirect_stdout(io.StringIO()):  # MJX prints 'Failed to import warp' at import
    from tendonsim.sysid import benchmark, logs
    spec = benchmark.problems()[config["problem"]]
  loaded = [logs.load(os.path.join(config["logdir"], name)) for name in config["logs"]]
  rz, z0, err, n = benchmark.build(spec, loaded)
  row = fit_side(config["side"], rz, z0, err, config["target"], config["fd"])
  row.update(pid=os.getpid(), load_average=os.getloadavg()[0])
  return row


_CHILD = "import json, sys; from tendonsim.sysid import cold_bench; print(json.dumps(cold_bench.child(json.loads(sys.argv[1]))))"


def _spawn(config: dict, cache: str) -> dict:
  env = dict(os.environ, JAX_COMPILATION_CACHE_DIR=cache)
  out = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(config)], env=env, capture_output=True, text=True)
  if out.returncode != 0:
    raise RuntimeError(f"the {config['side']} side failed (exit {out.returncode}): {out.stderr.strip()[-2000:]}")
  return json.loads(out.stdout.strip().splitlines()[-1])


def compare(mechanism: str, target: float = 0.02, fd_method: str = "lm", repeats: int = 1, cold: bool = True,
            progress=print) -> dict:
  """Gradient against finite-difference fits of `mechanism`'s problem: per side its runs and medians, the cold
  and warm ratios (fd / gradient). cold: each run in a fresh process with an empty compilation cache (the sides
  alternating, so that load from other jobs falls on both); else both sides in this process, where only warm_s
  means what it says."""
  import numpy as np

  from tendonsim.sysid import benchmark, logs
  if mechanism not in PROBLEMS:
    raise InputError(f"bench sysid: unknown mechanism '{mechanism}' (expected one of {', '.join(PROBLEMS)})")
  if not 0.0 < target < 1.0:
    raise InputError(f"bench sysid: --target {target} must lie between 0 and 1 (a relative parameter error)")
  if fd_method not in FD_METHODS:
    raise InputError(f"bench sysid: --fd {fd_method} must be one of {', '.join(FD_METHODS)}")
  if repeats < 1:
    raise InputError(f"bench sysid: --repeats {repeats} must be at least 1")
  problem = PROBLEMS[mechanism]
  spec = benchmark.problems()[problem]
  progress(f"simulating the {problem} problem's logs ...")
  loaded = benchmark.simulated_logs(spec)
  load0 = os.getloadavg()
  runs = {side: [] for side in SIDES}
  with tempfile.TemporaryDirectory(prefix="bench-sysid-") as tmp:
    names = []
    for k, lg in enumerate(loaded):
      name = f"{k}_{lg.protocol}.csv"
      logs.write(os.path.join(tmp, name), lg.mechanism, lg.protocol, lg.columns, lg.meta["noise"],
                 {"truth": "bench sysid"})
      names.append(name)
    if not cold:
      rz, z0, err, _ = benchmark.build(spec, [logs.load(os.path.join(tmp, nm)) for nm in names])
    for r in range(repeats):
      for side in (SIDES if r % 2 == 0 else SIDES[::-1]):
        config = {"problem": problem, "side": side, "logdir": tmp, "logs": names, "target": target, "fd": fd_method}
        if cold:
          cache = tempfile.mkdtemp(prefix="cache-", dir=tmp)
          row = _spawn(config, cache)
        else:
          row = fit_side(side, rz, z0, err, target, fd_method)
        runs[side].append(row)
        progress(f"{side:8s} compile {row['compile_s']:.2f} s, fit {row['fit_s']:.3f} s "
                 f"({row['evaluations']} evaluations{'' if row['reached'] else ', target not reached'}), "
                 f"cold {row['cold_s']:.2f} s, warm {row['warm_s']:.3f} s")
  med = lambda side, key: float(np.median([row[key] for row in runs[side]]))
  doc = {"mechanism": mechanism, "problem": problem, "parameters": list(spec[3]), "target": target,
         "fd_method": fd_method, "repeats": repeats, "cold": cold,
         "load_average": {"start": list(load0), "end": list(os.getloadavg())}}
  for side in SIDES:
    doc[side] = {"runs": runs[side], **{k: med(side, k) for k in ("compile_s", "fit_s", "cold_s", "warm_s",
                                                                  "compile_cpu_s", "cold_cpu_s")},
                 "reached": all(row["reached"] for row in runs[side])}
  doc["cold_ratio"] = doc["fd"]["cold_s"] / doc["gradient"]["cold_s"] if cold else None
  doc["cold_cpu_ratio"] = doc["fd"]["cold_cpu_s"] / doc["gradient"]["cold_cpu_s"] if cold else None
  doc["warm_ratio"] = doc["fd"]["warm_s"] / doc["gradient"]["warm_s"]
  return doc
