"""Benchmark measurements of the gripper's closed-loop sweep (`scripts/bench_sweep.py --mechanism gripper` prints and
writes them): the vmapped sweep (`scenarios.run_one`) as one jitted batched function with its world-steps per
scenario, and the MuJoCo C engine's `mujoco.rollout` of the same MJCF as the baseline (timing: `tendonsim.bench`)."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxgripper import kinematics, model, scenarios, springs
from jaxgripper.params import GripperParams
from tendonsim import bench


def steps_per_scenario(p: GripperParams, horizon_s: float) -> int:
  """Physics steps of one sweep scenario: controller cycles times steps per cycle (`protocols.closed_loop`)."""
  n, _ = scenarios.cycles(p, horizon_s)
  return n * int(round(p.control_period / p.timestep))


def sweep_run(p: GripperParams, horizon_s: float = scenarios.HORIZON_S, unroll: int = 1):
  """(jitted batched run: Scenario batch -> rows, base set, steps per scenario) of the sweep on the base set of p,
  objects released after the grasp, as `tendonsim sweep --mechanism gripper` runs it (one chunk)."""
  base = scenarios.base_params(p)
  m = model.put_model(base)
  run = jax.jit(jax.vmap(lambda s: scenarios.run_one(base, m, s, horizon_s, unroll=unroll)))
  return run, base, steps_per_scenario(base, horizon_s)


def native_mjcf(p: GripperParams) -> str:
  """The gripper's MJCF with MuJoCo-native stand-ins for its custom force laws, which MuJoCo cannot express:

  - the three springs (thesis Eq. 7) as linear springs on the carrier tendons, linearised at the start's 2 N
    co-contraction with the fingers at q = 0 (MuJoCo's default state), one-sided (slack below the length where
    the linearised force reaches zero), twice the spring's rate because each finger sees half the carrier's
    tension through the carrier's coefficients J / 2;
  - the bushings (stick stiffness and viscous drag) as joint stiffness about q = 0 and joint damping;
  - the two fingers' contact on the object as stiffness (twice the object's linear rate object_b) and the
    object's contact damping on its slides, and the same at the rim (times R^2) on its rotation.
  Joint stops and the routing and contact frictions have no stand-in (a native limit or contact would add
  constraint rows, which the MJX model has none of). The motors stay zero-gain integrators, as in the MJX model.
  """
  xml = model.mjcf(p)
  theta = kinematics.theta_for_cocontraction(p, scenarios.START_COCONTRACTION)
  x0 = np.asarray(theta) * float(p.r_a)  # spring deflections at q = 0
  F0 = np.asarray(springs.force(p, x0))
  k = np.asarray(springs.stiffness(p, x0))
  for i in range(3):  # carrier length is J @ mean(q) = 0 at q = 0; the linearised force F0 + k L is zero at -F0 / k
    xml = xml.replace(f'<fixed name="carrier{i + 1}">',
                      f'<fixed name="carrier{i + 1}" stiffness="{2 * k[i]:.9g}" '
                      f'springlength="-10 {-F0[i] / k[i]:.9g}">')
  kj, cj = float(p.joint_stick_k), np.asarray(p.joint_damping)
  for f in ("A", "B"):
    for j in (1, 2):
      xml = xml.replace(f'<joint name="{f}_q{j}" type="hinge"',
                        f'<joint name="{f}_q{j}" stiffness="{kj:.9g}" damping="{float(cj[j - 1]):.9g}" type="hinge"')
  ko, co = 2.0 * float(p.object_b), float(p.object_damping)
  for a in ("x", "y"):
    xml = xml.replace(f'<joint name="object_{a}" type="slide"',
                      f'<joint name="object_{a}" stiffness="{ko:.9g}" damping="{co:.9g}" type="slide"')
  R2 = float(p.object_radius) ** 2  # the same contact springs acting at the rim resist the object's turning
  xml = xml.replace('<joint name="object_r" type="hinge"',
                    f'<joint name="object_r" stiffness="{ko * R2:.9g}" damping="{co * R2:.9g}" type="hinge"')
  return xml


def rollout_baseline(p: GripperParams, n_batch: int, n_steps: int, threads: int) -> dict:
  """World-steps/s of `mujoco.rollout` on `native_mjcf` of the sweep's base set, `threads` threads."""
  import mujoco
  mj = mujoco.MjModel.from_xml_string(native_mjcf(scenarios.base_params(p)))
  return bench.rollout_rate(mj, n_batch, n_steps, threads)


BENCH_CTRL = (2.0, 2.0, 1.0)  # rad/s, motor speeds of `tendonsim bench step`: the fingers close on the object


def physics_model(p):
  """(the MJX model with p's values written in, its data at rest): what `stepper` steps."""
  m = model.apply_params(model.put_model(p), p)
  return m, model.make_data(p, m)


def stepper(p: GripperParams, physics, forces: bool = True):
  """(step d -> d, d0) of `tendonsim bench step`: the gripper from rest closing on its object at fixed motor
  speeds (BENCH_CTRL); forces=False leaves out the custom forces (springs, friction, contact: the rigid-body
  step alone, the bristle update included)."""
  m, d0 = physics_model(p)
  ctrl = jnp.asarray(BENCH_CTRL, d0.qpos.dtype)
  if forces:
    return (lambda d: model.step(p, m, d, ctrl, physics=physics)[0]), d0
  full = jnp.concatenate([ctrl, jnp.zeros(model.N_ACT - model.N_MOTORS, d0.qpos.dtype)])
  return (lambda d: physics(m, d.replace(ctrl=full))), d0
