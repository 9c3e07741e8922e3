"""The MJX model of the joint: no constraint rows, parity with the C engine, settling to the statics."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jaxtensegrity import forces, geometry, model, params, statics


@pytest.fixture(scope="module")
def mjx_model(design):
  return model.put_model(design)


def _random_poses(p, n, seed=0):
  rng = np.random.default_rng(seed)
  o = np.asarray(geometry.reference_origin(p)) + rng.uniform(-0.004, 0.004, (n, 3))
  r = rng.uniform(-0.3, 0.3, (n, 3))
  return o, r


def test_no_constraint_rows(design, mjx_model):
  m = mujoco.MjModel.from_xml_string(model.mjcf(design))
  d = mujoco.MjData(m)
  mujoco.mj_forward(m, d)
  assert d.nefc == 0, f"C engine: {d.nefc} constraint rows in the generated joint model"
  mx = model.apply_params(mjx_model, design)
  dx = model.make_data(design, mx)
  dx, _ = jax.jit(lambda d: model.step(design, mx, d, jnp.zeros(3)))(dx)
  assert dx._impl.nefc == 0, f"MJX: {dx._impl.nefc} constraint rows in the differentiable joint model"
  assert dx._impl.ncon == 0, f"MJX: {dx._impl.ncon} contacts in the differentiable joint model"


def test_tendon_lengths_and_jacobians_match_c_engine(design, mjx_model):
  from mujoco import mjx
  m = mujoco.MjModel.from_xml_string(model.mjcf(design))
  d = mujoco.MjData(m)
  fwd = jax.jit(lambda d: mjx.forward(mjx_model, d))
  for o, r in zip(*_random_poses(design, 6)):
    q = np.concatenate([o, np.asarray(model.rotvec_to_quat(jnp.asarray(r)))])
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    dx = fwd(model.make_data(design, mjx_model, jnp.asarray(o), jnp.asarray(r)))
    np.testing.assert_allclose(np.asarray(dx.ten_length), d.ten_length, atol=1e-9, rtol=0,
                               err_msg="tendon lengths, MJX vs C engine (m)")
    J_c = np.zeros((m.ntendon, m.nv))
    mujoco.mju_sparse2dense(J_c, d.ten_J, m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind)
    np.testing.assert_allclose(np.asarray(dx._impl.ten_J), J_c, atol=1e-9, rtol=0,
                               err_msg="tendon Jacobians, MJX vs C engine")
    # the force laws' own geometry is the MJCF's geometry
    L = geometry.tendon_vectors(design, jnp.asarray(o), geometry.rotvec_to_matrix(jnp.asarray(r)))
    np.testing.assert_allclose(np.linalg.norm(np.asarray(L), axis=0), d.ten_length, atol=1e-12, rtol=0,
                               err_msg="force-law tendon lengths vs the MJCF's spatial tendons (m)")


@pytest.mark.slow
def test_motor_filter_matches_c_engine(design, mjx_model):
  """The motors' first-order servo (filterexact activation) integrates as in the C engine."""
  m = mujoco.MjModel.from_xml_string(model.mjcf(design))
  d = mujoco.MjData(m)
  mx = model.apply_params(mjx_model, design)
  dx = model.make_data(design, mx)
  ctrl = np.array([0.004, -0.002, 0.001])
  step = jax.jit(lambda d: model.step(params.ideal(design), mx, d, jnp.asarray(ctrl))[0])
  for _ in range(50):
    d.ctrl[:] = ctrl
    mujoco.mj_step(m, d)  # C engine without the custom forces: only act matters here
    dx = step(dx)
  np.testing.assert_allclose(np.asarray(dx.act), d.act, rtol=1e-12, atol=1e-15, err_msg="slider positions (m)")
  tau = 1 / (2 * np.pi * float(design.motor_bandwidth))
  expected = ctrl * (1 - np.exp(-50 * design.timestep / tau))
  np.testing.assert_allclose(d.act, expected, rtol=1e-9, err_msg="first-order servo response (m)")


@pytest.mark.slow
def test_rollout_settles_to_equilibrium(design, mjx_model):
  """Released from a perturbed pose, the frictionless joint comes to rest at the solver's equilibrium."""
  p = params.ideal(design)
  p = p.replace(tendon_damping=p.tendon_damping * 5, angular_damping=p.angular_damping * 5)  # settle sooner; equilibrium unchanged
  eq = jax.jit(lambda p: statics.pretension(p, 3.0))(p)
  mx = model.apply_params(mjx_model, p)
  d0 = model.make_data(p, mx, eq.B_o + jnp.array([0.002, -0.001, 0.001]), jnp.array([0.05, -0.03, 0.02]),
                       eq.motor_pos)
  ctrls = jnp.tile(eq.motor_pos, (8000, 1))  # 4 s
  dN, obs = jax.jit(lambda d0: model.rollout(p, mx, d0, ctrls))(d0)
  err = float(jnp.max(jnp.abs(dN.qpos[:3] - eq.B_o)))
  assert err < 1e-6, f"settled distal origin is {err:.2e} m from the static equilibrium"
  q_eq = model.rotvec_to_quat(eq.rotvec)
  qerr = float(jnp.minimum(jnp.linalg.norm(dN.qpos[3:] - q_eq), jnp.linalg.norm(dN.qpos[3:] + q_eq)))
  assert qerr < 1e-5, f"settled orientation differs from the equilibrium by {qerr:.2e} (quaternion norm)"
  start_err = float(jnp.max(jnp.abs(d0.qpos[:3] - eq.B_o)))
  assert start_err > 1e-3, "the test must start away from equilibrium"


@pytest.mark.slow
def test_wrench_has_no_lag(design, mjx_model):
  """The applied wrench is computed from the state being stepped, not from the previous step."""
  mx = model.apply_params(mjx_model, design)
  d = model.make_data(design, mx, geometry.reference_origin(design) + jnp.array([0.001, 0.0, 0.0005]))
  w, _ = model.applied_wrench(design, d, jnp.zeros(3), geometry.D_holder(design))
  d1, _ = model.step(design, mx, d, jnp.zeros(3))
  np.testing.assert_allclose(np.asarray(d1.xfrc_applied[model.DISTAL_BODY]), np.asarray(w), rtol=0, atol=0,
                             err_msg="xfrc_applied used by the step vs wrench at the step's own state")
  k = model.kinematics(d)
  f, _, _ = forces.distal_wrench(design, k.B_o, k.B_R_D, k.B_v, k.B_w, d.act, jnp.zeros(3), geometry.D_holder(design))
  np.testing.assert_allclose(np.asarray(w[:3]), np.asarray(f), atol=1e-15, err_msg="force row of xfrc_applied (N)")
