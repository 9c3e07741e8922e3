"""The lean physics step (`tendonsim.lean.step`) equals mjx.step on both mechanisms' own steps, custom forces
included (float64, 1000 steps, 1e-12), and refuses a model with constraint rows."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

STEPS = 1000
TOL = 1e-12  # largest state difference, float64 (state units: m, rad, m/s, rad/s, activations)


def _rollout(step, d0):
  """The final data of STEPS steps of step(d) -> d, jitted."""
  return jax.jit(lambda d: jax.lax.scan(lambda dd, _: (step(dd), None), d, None, length=STEPS)[0])(d0)


def _assert_same(a, b, name):
  for f in ("qpos", "qvel", "act", "qacc", "time"):
    diff = float(jnp.max(jnp.abs(getattr(a, f) - getattr(b, f)), initial=0.0))
    assert diff <= TOL, f"{name}: lean step vs mjx.step, largest {f} difference {diff:.3g} > {TOL}"


def test_lean_step_equals_mjx_step_on_the_joint():
  """The joint under motor commands that tension the tendons and a push at the holder: 1000 steps (2 s at
  the model's 2 ms), the tendon forces (xfrc_applied) recomputed from the state at every step."""
  from jaxtensegrity import model, params
  from tendonsim import lean
  p = params.design()
  m = model.apply_params(model.put_model(p), p)
  assert not any(lean.stages(m).values()), f"the joint needs no optional stage: {lean.stages(m)}"
  d0 = model.make_data(p, m)
  ctrl = jnp.array([0.004, 0.006, 0.005])
  push = jnp.array([0.5, -0.2, 0.0])

  def stepper(physics):
    return lambda d: model.step(p, m, d, ctrl, push, physics=physics)[0]
  _assert_same(_rollout(stepper(mjx.step), d0), _rollout(stepper(lean.step), d0), "joint")
  from tendonsim import bench  # `bench step`'s one-step difference, on these steps: 0 where they agree
  assert bench.one_step_difference(stepper(mjx.step), stepper(lean.step), d0, 4) == 0.0


def test_lean_step_equals_mjx_step_on_the_gripper():
  """The gripper closing on its object (motor speeds on all three actuators): contact, bristle friction and
  spring forces (qfrc_applied) recomputed from the state at every step."""
  from jaxgripper import model, params
  from tendonsim import lean
  p = params.design()
  m = model.apply_params(model.put_model(p), p)
  assert not any(lean.stages(m).values()), f"the gripper needs no optional stage: {lean.stages(m)}"
  d0 = model.make_data(p, m)
  ctrl = jnp.array([2.0, 2.0, 1.0])

  def stepper(physics):
    return lambda d: model.step(p, m, d, ctrl, physics=physics)[0]
  _assert_same(_rollout(stepper(mjx.step), d0), _rollout(stepper(lean.step), d0), "gripper")


def test_lean_step_runs_the_stages_a_model_needs():
  """A damped, sprung hinge with a motor: the passive, actuator-force and implicit-damping stages run, and the
  step still equals mjx.step (200 steps)."""
  from tendonsim import lean
  xml = """<mujoco><option timestep="0.002"/><worldbody><body><joint name="h" type="hinge" damping="0.3"
  stiffness="2"/><geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0" mass="0.5"/></body></worldbody>
  <actuator><motor joint="h" gear="1"/></actuator></mujoco>"""
  m = mjx.put_model(mujoco.MjModel.from_xml_string(xml))
  run = lean.stages(m)
  assert run["passive"] and run["actuator_force"] and run["eulerdamp"], run
  d0 = mjx.make_data(m).replace(qpos=jnp.array([0.4]), ctrl=jnp.array([0.1]))
  roll = lambda step: jax.jit(lambda d: jax.lax.scan(lambda dd, _: (step(m, dd), None), d, None, length=200)[0])(d0)
  _assert_same(roll(mjx.step), roll(lean.step), "damped hinge")


def test_lean_step_refuses_a_model_with_constraint_rows():
  from tendonsim import lean
  xml = """<mujoco><worldbody><body><joint type="hinge" limited="true" range="-0.1 0.1"/>
  <geom type="sphere" size="0.05" mass="1"/></body></worldbody></mujoco>"""
  m = mjx.put_model(mujoco.MjModel.from_xml_string(xml))
  d = mjx.make_data(m)
  with pytest.raises(ValueError, match="constraint rows"):
    lean.step(m, d)


@pytest.mark.slow
def test_bench_step_writes_its_file(tmp_path):
  """`tendonsim bench step --impl lean` (4 joint worlds, 5 steps, float64): a rate, compile time and forces
  share, and the run's settings (`--impl both`'s comparison is the equivalence tests' `one_step_difference`)."""
  import json
  from command import tendonsim
  out = tmp_path / "step.json"
  assert tendonsim(["bench", "step", "--mechanism", "tensegrity", "--params", "design", "--batch", "4", "--steps", "5",
                    "--impl", "lean", "--out", str(out)]) == 0
  doc = json.loads(out.read_text())
  row = doc["impls"]["lean"]
  # forces_share is 1 - t(without forces) / t(with): below 1 by construction; at 4 worlds x 5 steps (~1 ms) its
  # value is timing noise (a loaded machine gave -2.0), so only its presence and bound are checked here
  assert row["steps_per_s"] > 0 and row["compile_s"] > 0 and np.isfinite(row["forces_share"]) and row["forces_share"] < 1.0, row
  assert list(doc["impls"]) == ["lean"] and "max_state_diff" not in doc
  assert doc["batch"] == 4 and doc["steps"] == 5 and doc["dtype"] == "float64" and doc["commit"]
  assert tendonsim(["bench", "step", "--mechanism", "tensegrity", "--batch", "4", "--out", str(out)]) == 2  # exists
