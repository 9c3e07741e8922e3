"""Benchmark measurements of the tensegrity's closed loop (`scripts/bench_sweep.py` prints and writes them): the
reverse-mode gradient's cost relative to the forward pass, and the MuJoCo C engine's open-loop `mujoco.rollout` on
the same joint as the baseline (the timing itself: `tendonsim.bench`)."""

import time

import jax
import jax.numpy as jnp

from jaxtensegrity import control, model, tune
from tendonsim import bench


def gradient_cost(setup: control.ControlSetup, scen, horizon: float, remat: str = "period",
                  mode: str = "reverse") -> dict:
  """Seconds of the summed tuning loss over scen (`tune.scenario_loss`, the plant itself) and of its gradient
  w.r.t. the log-gains, each compiled ahead of time (compile_*_s) and then timed on one call, and their ratio.
  remat: the closed loop's checkpointing in reverse mode (`control.REMAT`); mode: "reverse" (`jax.grad`) or
  "forward" (`jax.jacfwd`: one tangent per gain, nothing stored)."""
  z = tune.to_log(control.default_gains())
  loss = lambda pol: lambda z, s: jnp.sum(jax.vmap(lambda q: tune.scenario_loss(z, setup, q, horizon, remat=pol)[0])(s))
  fwd = jax.jit(loss("none"))
  grad = jax.jit(jax.grad(loss(remat)) if mode == "reverse" else jax.jacfwd(loss("none")))
  times = {}
  for name, f in (("forward", fwd), ("gradient", grad)):
    t0 = time.perf_counter()
    compiled = f.lower(z, scen).compile()
    times[f"compile_{name}_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(compiled(z, scen))
    times[name] = time.perf_counter() - t0
  return {"batch": int(scen.amplitude.shape[0]), "horizon_s": horizon, **times,
          "ratio": times["gradient"] / times["forward"], "mode": mode, "remat": remat if mode == "reverse" else "none",
          "gains": int(z.shape[0])}


def rollout_baseline(p, n_batch: int, n_steps: int, threads: int):
  """World-steps/s of `mujoco.rollout` on the joint with native tendon springs, `threads` threads."""
  import mujoco
  import numpy as np

  from jaxtensegrity import forces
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
  return bench.rollout_rate(mujoco.MjModel.from_xml_string(xml), n_batch, n_steps, threads)


BENCH_CTRL = (0.004, 0.006, 0.005)  # m, slider commands of `tendonsim bench step`: every tendon taut


def physics_model(p):
  """(the MJX model with p's values written in, its data at rest): what `stepper` steps."""
  m = model.apply_params(model.put_model(p), p)
  return m, model.make_data(p, m)


def stepper(p, physics, forces: bool = True):
  """(step d -> d, d0) of `tendonsim bench step`: the joint at its reference pose under fixed slider commands
  (BENCH_CTRL); forces=False leaves out the tendon and contact wrench (the rigid-body step alone)."""
  m, d0 = physics_model(p)
  ctrl = jnp.asarray(BENCH_CTRL, d0.qpos.dtype)
  if forces:
    return (lambda d: model.step(p, m, d, ctrl, physics=physics)[0]), d0
  return (lambda d: physics(m, d.replace(ctrl=ctrl))), d0
