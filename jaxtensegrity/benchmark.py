"""Benchmark measurements of the tensegrity's closed loop (`scripts/bench_sweep.py` prints and writes them): the
vmapped sweep's world-steps per second, the reverse-mode gradient's cost relative to the forward pass, and the
MuJoCo C engine's open-loop `mujoco.rollout` on the same joint as the baseline."""

import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxtensegrity import control, tune


def throughput(run, scen, steps: int):
  """(metrics, row) of a jitted batched run on scen, timed on its second call: compile time, seconds,
  world-steps per second (steps per scenario), rows diverged, peak memory where the device keeps it."""
  b = scen.amplitude.shape[0]
  t0 = time.perf_counter()
  out = jax.block_until_ready(run(scen))
  first = time.perf_counter() - t0
  t0 = time.perf_counter()
  out = jax.block_until_ready(run(scen))
  dt = time.perf_counter() - t0
  row = {"batch": b, "compile_and_first_s": first, "compile_s": first - dt, "seconds": dt,
         "world_steps_per_s": b * steps / dt, "diverged": int(np.sum(out["diverged"]))}
  try:
    row["peak_bytes"] = int(jax.devices()[0].memory_stats().get("peak_bytes_in_use", 0))
  except Exception:  # CPU devices keep no memory statistics
    import resource
    row["peak_rss_bytes"] = int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
  return out, row


def gradient_cost(setup: control.ControlSetup, scen, horizon: float) -> dict:
  """Seconds of the summed tuning loss over scen (`tune.scenario_loss`, the plant itself) and of its reverse-mode
  gradient w.r.t. the log-gains, each timed on its second call, and their ratio."""
  z = tune.to_log(control.default_gains())
  fwd = jax.jit(lambda z, s: jnp.sum(jax.vmap(lambda q: tune.scenario_loss(z, setup, q, horizon)[0])(s)))
  grad = jax.jit(jax.grad(fwd))
  times = {}
  for name, f in (("forward", fwd), ("gradient", grad)):
    jax.block_until_ready(f(z, scen))
    t0 = time.perf_counter()
    jax.block_until_ready(f(z, scen))
    times[name] = time.perf_counter() - t0
  return {"batch": int(scen.amplitude.shape[0]), "horizon_s": horizon, **times,
          "ratio": times["gradient"] / times["forward"], "remat": "jax.checkpoint per 50 ms control period"}


def rollout_baseline(p, n_batch: int, n_steps: int, threads: int):
  """World-steps/s of `mujoco.rollout` on the joint with native tendon springs, `threads` threads."""
  import mujoco
  import numpy as np
  from mujoco import rollout

  from jaxtensegrity import forces, model
  xml = model.mjcf(p)
  ref = np.asarray(forces.reference_lengths(p))
  k_ser = float(np.mean(p.spring_k * p.cable_k / (p.spring_k + p.cable_k)))
  pre = float(np.mean(p.spring_preload))
  for i in range(3):  # one-sided spring: slack above the length where the take-up reaches zero
    xml = xml.replace(f'<spatial name="t{i + 1}" width="0.0006"',
                      f'<spatial name="t{i + 1}" width="0.0006" stiffness="{k_ser:.9g}" damping="1" '
                      f'springlength="0 {ref[i] - pre:.9g}"')
  xml = xml.replace('<spatial name="t4" width="0.0008"',
                    f'<spatial name="t4" width="0.0008" stiffness="{float(p.central_k):.9g}" damping="15" '
                    f'springlength="0 {float(p.central_length):.9g}"')
  mj = mujoco.MjModel.from_xml_string(xml)
  data = [mujoco.MjData(mj) for _ in range(threads)]
  d0 = mujoco.MjData(mj)
  state0 = np.zeros(mujoco.mj_stateSize(mj, mujoco.mjtState.mjSTATE_FULLPHYSICS))
  mujoco.mj_getState(mj, d0, state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
  init = np.tile(state0, (n_batch, 1))
  ctrl = np.zeros((n_batch, n_steps, mj.nu))
  with rollout.Rollout(nthread=threads) as r:
    r.rollout([mj] * n_batch, data, init, ctrl[:, :10])  # warm-up
    t0 = time.perf_counter()
    st, _ = r.rollout([mj] * n_batch, data, init, ctrl)
    dt = time.perf_counter() - t0
  return {"batch": n_batch, "steps": n_steps, "threads": threads, "seconds": dt,
          "world_steps_per_s": n_batch * n_steps / dt, "finite": bool(np.all(np.isfinite(st)))}
