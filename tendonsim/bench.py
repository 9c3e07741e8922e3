"""Benchmark timing both mechanisms share (`scripts/bench_sweep.py`): a jitted batched run's world-steps per second,
and the MuJoCo C engine's `mujoco.rollout` of an MjModel on host threads as its baseline."""

import json
import os
import time

import jax
import numpy as np


def batch_size(scen) -> int:
  """Leading-axis length of a scenario batch (every leaf shares it)."""
  return int(jax.tree_util.tree_leaves(scen)[0].shape[0])


def peak_memory() -> dict:
  """{"peak_bytes": device peak} where the device keeps statistics, else {"peak_rss_bytes": the process's}."""
  try:
    return {"peak_bytes": int(jax.devices()[0].memory_stats().get("peak_bytes_in_use", 0))}
  except Exception:  # CPU devices keep no memory statistics
    import resource
    return {"peak_rss_bytes": int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)}


WARM_S = 5.0  # s


def throughput(run, scen, steps: int):
  """(metrics, row) of a jitted batched run on scen: compiled ahead of time (compile_s), then timed on one call
  (seconds; the arguments already on the device), on a second where the first took under WARM_S (one-time
  costs of a first call matter only there): world-steps per second (steps per scenario), rows diverged, peak
  memory (`peak_memory`)."""
  b = batch_size(scen)
  scen = jax.device_put(scen)
  t0 = time.perf_counter()
  compiled = run.lower(scen).compile()
  compile_s = time.perf_counter() - t0
  t0 = time.perf_counter()
  out = jax.block_until_ready(compiled(scen))
  dt = time.perf_counter() - t0
  if dt < WARM_S:
    t0 = time.perf_counter()
    out = jax.block_until_ready(compiled(scen))
    dt = time.perf_counter() - t0
  row = {"batch": b, "compile_s": compile_s, "seconds": dt, "world_steps_per_s": b * steps / dt,
         "diverged": int(np.sum(out["diverged"]))}
  row.update(peak_memory())
  return out, row


def rollout_rate(mj, n_batch: int, n_steps: int, threads: int, ctrl=None) -> dict:
  """World-steps/s of `mujoco.rollout` of mj from its default state, n_batch worlds of n_steps steps each on
  `threads` threads (ctrl (n_batch, n_steps, nu), default zero), timed after a 10-step warm-up; and whether
  every state stayed finite."""
  import mujoco
  from mujoco import rollout
  data = [mujoco.MjData(mj) for _ in range(threads)]
  d0 = mujoco.MjData(mj)
  state0 = np.zeros(mujoco.mj_stateSize(mj, mujoco.mjtState.mjSTATE_FULLPHYSICS))
  mujoco.mj_getState(mj, d0, state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
  init = np.tile(state0, (n_batch, 1))
  ctrl = np.zeros((n_batch, n_steps, mj.nu)) if ctrl is None else ctrl
  with rollout.Rollout(nthread=threads) as r:
    r.rollout([mj] * n_batch, data, init, ctrl[:, :10])  # warm-up
    t0 = time.perf_counter()
    st, _ = r.rollout([mj] * n_batch, data, init, ctrl)
    dt = time.perf_counter() - t0
  return {"batch": n_batch, "steps": n_steps, "threads": threads, "seconds": dt,
          "world_steps_per_s": n_batch * n_steps / dt, "finite": bool(np.all(np.isfinite(st)))}


def worlds(d0, batch: int, seed: int = 0):
  """`batch` copies of d0 with velocities spread by 1e-3 of a unit (seeded)."""
  keys = jax.random.split(jax.random.PRNGKey(seed), batch)
  return jax.vmap(lambda k: d0.replace(qvel=d0.qvel + 1e-3 * jax.random.normal(k, d0.qvel.shape, d0.qvel.dtype)))(keys)


def one_step_difference(step_a, step_b, d0, batch: int, seed: int = 0) -> float:
  """Largest state difference after one step of each from the same `worlds` (the steps' own disagreement,
  before a sensitive state amplifies it over many steps)."""
  ws = worlds(d0, batch, seed)
  return state_difference(jax.jit(jax.vmap(step_a))(ws), jax.jit(jax.vmap(step_b))(ws))


def step_rate(step, d0, batch: int, steps: int, seed: int = 0):
  """(final data, row) of `batch` worlds (`worlds`) stepped `steps` times by one vmapped step in a jitted scan:
  compiled ahead of time (compile_s), then timed on its second call (seconds, steps_per_s; cpu_seconds, this
  process's CPU time over all its threads, which other jobs on a shared machine disturb less than the wall time)."""
  worlds_ = worlds(d0, batch, seed)
  run = jax.jit(lambda ds: jax.lax.scan(lambda dd, _: (jax.vmap(step)(dd), None), ds, None, length=steps)[0])
  t0 = time.perf_counter()
  compiled = run.lower(worlds_).compile()
  compile_s = time.perf_counter() - t0
  jax.block_until_ready(compiled(worlds_))
  t0, c0 = time.perf_counter(), time.process_time()
  out = jax.block_until_ready(compiled(worlds_))
  dt, cpu = time.perf_counter() - t0, time.process_time() - c0
  return out, {"batch": batch, "steps": steps, "compile_s": compile_s, "seconds": dt, "cpu_seconds": cpu,
               "steps_per_s": batch * steps / dt}


def state_difference(a, b) -> float:
  """Largest absolute difference of the state (qpos, qvel, act) between two data of the same shape."""
  return float(max(np.max(np.abs(np.asarray(getattr(a, f)) - np.asarray(getattr(b, f))), initial=0.0)
                   for f in ("qpos", "qvel", "act")))


def _median_seconds(fn, x, reps: int) -> float:
  """Median wall seconds of fn(x) over reps calls, after one call that compiles it."""
  jax.block_until_ready(fn(x))
  times = []
  for _ in range(reps):
    t0 = time.perf_counter()
    jax.block_until_ready(fn(x))
    times.append(time.perf_counter() - t0)
  return float(np.median(times))


def _per_world_step_us(fn, ws, batch: int, steps: int, reps: int) -> float:
  """Microseconds a world-step of fn (d -> d, one world) vmapped over ws and scanned `steps` times in one jitted
  call (so that the call's dispatch is spread over the steps): the median of reps calls."""
  run = jax.jit(lambda ds: jax.lax.scan(lambda dd, _: (jax.vmap(fn)(dd), None), ds, None, length=steps)[0])
  return _median_seconds(run, ws, reps) / (batch * steps) * 1e6


def stage_profile(pipeline: list, d0, batch: int, steps: int = 50, reps: int = 5, seed: int = 0) -> list[dict]:
  """Microseconds a world-step each stage of `pipeline` ([(name, d -> d)], `tendonsim.lean.pipeline`) takes on
  `batch` worlds (`worlds`): each of the pipeline's prefixes jitted, vmapped and scanned whole
  (`_per_world_step_us`), a stage's time the difference of the prefixes that end at it and before it (so that XLA
  fuses as in the full step). Rows {"stage", "us_per_world_step", "cumulative_us"}; a stage cheaper than the
  timing's noise can come out slightly negative."""
  ws = worlds(d0, batch, seed)
  rows, before = [], 0.0
  for k in range(1, len(pipeline) + 1):
    stages_ = [fn for _, fn in pipeline[:k]]

    def prefix(d, stages_=stages_):
      for fn in stages_:
        d = fn(d)
      return d
    t = _per_world_step_us(prefix, ws, batch, steps, reps)
    rows.append({"stage": pipeline[k - 1][0], "us_per_world_step": t - before, "cumulative_us": t})
    before = t
  return rows


def stages_report(m, d0, step, bare_step, batch: int, steps: int = 50, reps: int = 5, seed: int = 0) -> dict:
  """One step's time by stage (`stage_profile`) on `batch` worlds: the lean pipeline (`tendonsim.lean.pipeline` at
  m's own stages), the same pipeline with every optional stage on (what mjx.step runs at nefc = 0), mjx.step
  whole, and the mechanism's custom forces (its step less the same step without them: step, bare_step)."""
  from mujoco import mjx

  from tendonsim import lean
  lean.check(m, d0)
  ws = worlds(d0, batch, seed)
  per_step = lambda fn: _per_world_step_us(fn, ws, batch, steps, reps)
  run = lean.stages(m)
  everything = {k: True for k in run} | {"sensors": run["sensors"]}
  return {"batch": batch, "steps_per_call": steps, "reps": reps,
          "skipped_by_lean": sorted(k for k, v in run.items() if not v),
          "lean": stage_profile(lean.pipeline(m, run), d0, batch, steps, reps, seed),
          "all_stages": stage_profile(lean.pipeline(m, everything), d0, batch, steps, reps, seed),
          "mjx_step_us": per_step(lambda d: mjx.step(m, d)), "lean_step_us": per_step(lambda d: lean.step(m, d)),
          "mechanism_step_us": per_step(step), "mechanism_step_without_forces_us": per_step(bare_step)}


def document(command: str, settings: dict, body: dict, modules=("scripts/bench_cmd.py", "tendonsim/bench.py",
                                                               "tendonsim/lean.py")) -> dict:
  """A benchmark's output: `produced_by` (the command, its modules, the settings as inputs), the settings, the
  machine (device, host cores), commit and date, then the numbers (body)."""
  import datetime

  from tendonsim import provenance
  return {"produced_by": provenance.produced_by(command, list(modules), settings), **settings,
          "device": str(jax.devices()[0].device_kind), "host_cores": os.cpu_count(), "commit": provenance.git_commit(),
          "date": datetime.date.today().isoformat(), **body}


def write(path: str, doc: dict) -> None:
  """doc as JSON at path, atomically (NaN refused: a benchmark that produced one is a bug)."""
  from tendonsim import pytree_io
  pytree_io.write_atomic(path, json.dumps(doc, indent=1, allow_nan=False), overwrite=True)
