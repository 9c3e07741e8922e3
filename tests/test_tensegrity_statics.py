"""Equilibrium solver, Eq. (3) force estimate and implicit gradients of the joint."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxtensegrity import geometry, params, sensors, statics

LOADS = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, -1.5, 0.5], [0.7, 0.7, -1.0], [-2.0, 0.5, 0.0]])


@pytest.fixture(scope="module")
def solve():
  """Jitted equilibrium under a load at the holder, for motor positions giving a pretension."""
  def f(p, tension, load):
    eq0 = statics.pretension(p, tension)
    return statics.equilibrium(p, eq0.motor_pos, f_ext=load)
  return jax.jit(jax.vmap(f, in_axes=(None, None, 0)))


def test_residual_below_1e9(design, solve):
  for tension in (2.0, 3.0, 12.0):
    eq = solve(design, tension, jnp.asarray(LOADS))
    wrench = np.abs(np.asarray(eq.wrench_residual))
    assert wrench[:, :3].max() < 1e-9, f"residual force {wrench[:, :3].max():.2e} N at {tension} N pretension"
    assert wrench[:, 3:].max() < 1e-9, f"residual moment {wrench[:, 3:].max():.2e} N m at {tension} N pretension"
    assert not np.any(np.asarray(eq.collapsed)), f"unexpected collapse at {tension} N pretension"


def test_pretension_hits_targets(design):
  eq = jax.jit(lambda p: statics.pretension(p, jnp.array([3.0, 4.0, 5.0])))(design)
  np.testing.assert_allclose(eq.tension[:3], [3.0, 4.0, 5.0], atol=1e-9, err_msg="joint-side tensions vs targets (N)")
  m, _, _ = geometry.mass_properties(design)
  # straight-ish pose: central tendon carries the sum less the weight along the axis (paper §2)
  assert abs(float(eq.tension[3]) - (12.0 - float(m) * 9.81)) < 0.2, "central tension vs sum of actuation tensions"


def _eq3_error(p, solve, load):
  """Relative error of Eq. (3) (gravity removed) against the applied load, sensors on a rising tension."""
  eq = solve(p, 3.0, jnp.asarray(load)[None])
  L, t = eq.L[0], eq.tension[0]
  read = sensors.tensions(p, t, jnp.ones(4), jax.random.PRNGKey(0), quantize=False)  # rising tension, noise 0 in ideal sets
  m, _, _ = geometry.mass_properties(p)
  f_hat = statics.estimate_force(L, read) - m * jnp.asarray(p.gravity)  # Eq. (3) folds gravity in
  return float(jnp.linalg.norm(f_hat - load) / jnp.linalg.norm(load))


def test_eq3_exact_for_ideal_joint(design, solve):
  ideal = params.ideal(design)
  for load in LOADS[1:]:
    err = _eq3_error(ideal, solve, load)
    assert err < 1e-6, f"Eq. (3) relative error {err:.2e} for load {load} with ideal sensors, no friction, no bending"


def test_eq3_error_grows_with_bending_and_friction(design, solve):
  ideal = params.ideal(design)
  load = np.array([1.0, 0.5, 0.0])
  bend = [_eq3_error(ideal.replace(central_bend=np.float64(k)), solve, load) for k in (0.0, 0.02, 0.05)]
  assert bend[0] < 1e-6 < bend[1] < bend[2], f"Eq. (3) error vs central_bend 0, 0.02, 0.05 N m/rad: {bend}"
  fric = [_eq3_error(ideal.replace(hinge_friction=np.full(4, h)), solve, load) for h in (0.0, 0.02, 0.05)]
  assert fric[0] < 1e-6 < fric[1] < fric[2], f"Eq. (3) error vs hinge_friction 0, 0.02, 0.05: {fric}"


def test_collapse_at_low_tension(design, solve):
  eq = solve(design, 0.3, jnp.array([[2.5, 0.0, 0.0]]))
  assert bool(eq.collapsed[0]), "a 2.5 N side load at 0.3 N pretension should slacken a tendon / lose equilibrium"
  eq = solve(design, 3.0, jnp.array([[0.5, 0.0, 0.0]]))
  assert not bool(eq.collapsed[0]), "0.5 N at 3 N pretension is a normal operating point"


GRAD_FIELDS = ("spring_k", "central_bend", "d_fix", "distal_mass", "mu_hole")


@pytest.fixture(scope="module")
def implicit_gradients(design):
  """d(holder x under load, mm + tendon 1's tension, N)/d(scale of each of GRAD_FIELDS): the implicit
  (custom_root) gradient, one compile for all fields, and central differences from one compiled forward."""
  load = jnp.array([1.0, 0.3, 0.2])
  slide = jnp.array([0.8, -0.6, 0.3, 0.0])  # quasi-static sliding so that friction acts
  motor = jax.jit(lambda p: statics.pretension(p, 3.0).motor_pos)(design)

  def out(scales):
    p = design.replace(**{k: jnp.asarray(getattr(design, k)) * scales[i] for i, k in enumerate(GRAD_FIELDS)})
    eq = statics.equilibrium(p, motor, f_ext=load, slide=slide)
    return statics.holder_position(p, eq)[0] * 1e3 + eq.tension[0]  # mm + N: pose and tension both checked

  one, n = jnp.ones(len(GRAD_FIELDS)), len(GRAD_FIELDS)
  g = np.asarray(jax.jit(jax.grad(out))(one))
  eye = jnp.eye(n)
  steps = jnp.concatenate([one + h * eye for h in FD_STEPS] + [one - h * eye for h in FD_STEPS])
  f = np.asarray(jax.jit(jax.vmap(out))(steps)).reshape(2, len(FD_STEPS), n)  # one compile for every step
  return g, (f[0] - f[1]) / (2 * np.asarray(FD_STEPS)[:, None])  # (steps, fields)


# Central differences in the fields' scales at the point above (the design set, 3 N pretension, that load and
# slide). Step study: the statics are Newton-converged to 1e-13 N, so truncation ~h^2 dominates down to ~1e-6;
# FD at both steps must agree to FD_RTOL before either is compared with the implicit gradient (measured 2026-12-22:
# the two steps agree to 6e-8, the implicit gradient and FD at 1e-4 to 2e-8, relative).
FD_STEPS = (1e-4, 2e-4)
FD_RTOL = 1e-5


@pytest.mark.parametrize("field", GRAD_FIELDS)
def test_implicit_gradient_matches_central_differences(implicit_gradients, field):
  """d(holder x under load)/d(scale of field) by custom_root vs central finite differences."""
  grad, fd = implicit_gradients
  i = GRAD_FIELDS.index(field)
  g, (d, d2) = float(grad[i]), (float(v) for v in fd[:, i])
  assert abs(d - d2) <= FD_RTOL * max(abs(d), 1e-3), f"d/d{field}: central FD at steps {FD_STEPS}: {d:.10g} vs {d2:.10g}"
  assert abs(g - d) <= FD_RTOL * max(abs(d), 1e-3), \
      f"d/d{field}: implicit {g:.10g} vs central FD {d:.10g} (step {FD_STEPS[0]})"


@pytest.mark.slow
def test_linear_stiffness_matches_push_slope(design):
  """T1's slope at small deflection equals the compliance from the autodiff stiffness matrix."""
  p = params.ideal(design)
  eq0 = jax.jit(statics.pretension)(p, 3.0)
  x0 = jnp.concatenate([eq0.B_o, eq0.rotvec])
  d = jnp.array([1.0, 0.0, 0.0])
  D_h = geometry.D_holder(p)
  zero = jnp.zeros(3)

  def point_disp(f):  # holder displacement under a small force at the holder, through the linearised statics
    def wrench(x):
      return statics.net_wrench(p, x, eq0.motor_pos, zero, D_h, jnp.zeros(4))[0]
    J = jax.jacfwd(wrench)(x0)
    B_o, R = statics.pose(x0)
    g = jnp.concatenate([f, jnp.cross(R @ D_h, f)])
    dx = jnp.linalg.solve(J, -g)
    return jax.jvp(lambda x: statics.pose(x)[0] + statics.pose(x)[1] @ D_h, (x0,), (dx,))[1]

  k_lin = 1.0 / float(jnp.dot(d, jax.jit(point_disp)(d)))
  start = statics.holder_position(p, eq0)
  _, force = jax.jit(lambda p: statics.pushed(p, eq0.motor_pos, d, 1e-5, start, x0=x0))(p)
  k_push = float(force) / 1e-5
  assert abs(k_push - k_lin) / k_lin < 1e-3, f"push slope {k_push:.6g} N/m vs linearised {k_lin:.6g} N/m"


def test_lock_keeps_equilibrium_and_stiffens(design):
  """Clamping the springs (paper Fig. 2c) changes no tension at the lock, then makes the joint far stiffer."""
  p = params.ideal(design)
  eq0 = statics.pretension(p, 3.0)
  locked = statics.lock_at(p, eq0)
  eq1 = statics.equilibrium(locked, eq0.motor_pos)
  np.testing.assert_allclose(np.asarray(eq1.tension), np.asarray(eq0.tension), atol=1e-6,
                             err_msg="tensions just after locking (N)")
  start = statics.holder_position(p, eq0)
  x0 = jnp.concatenate([eq0.B_o, eq0.rotvec])
  push = jax.jit(lambda q: statics.pushed(q, eq0.motor_pos, jnp.array([1.0, 0, 0]), 5e-4, start, x0=x0)[1])
  k_free, k_locked = float(push(p)) / 5e-4, float(push(locked)) / 5e-4
  assert k_locked > 2.0 * k_free, f"locked stiffness {k_locked:.1f} N/m vs free {k_free:.1f} N/m"
  rigid_spring = p.replace(spring_k=np.full(3, 1e9), spring_travel=np.full(3, 1.0))  # same line, spring never yields
  eq_r = statics.pretension(rigid_spring, 3.0)
  start_r = statics.holder_position(rigid_spring, eq_r)
  k_rigid = float(statics.pushed(rigid_spring, eq_r.motor_pos, jnp.array([1.0, 0, 0]), 5e-4, start_r,
                                 x0=jnp.concatenate([eq_r.B_o, eq_r.rotvec]))[1]) / 5e-4
  assert abs(k_locked - k_rigid) / k_rigid < 1e-3, f"locked {k_locked:.2f} N/m vs infinitely stiff spring {k_rigid:.2f} N/m"


def test_sensor_models(design):
  t = jnp.array([3.0, 4.0, 5.0, 9.0])
  key = jax.random.PRNGKey(0)
  clean = design.replace(tension_noise=np.float64(0.0), hinge_friction=np.zeros(4),
                         tension_cal_error=np.array([0.02, 0.0, -0.01, 0.0]))
  read = sensors.tensions(clean, t, jnp.zeros(4), key, quantize=False)
  np.testing.assert_allclose(np.asarray(read), np.asarray(t) / np.array([1.02, 1.0, 0.99, 1.0]), rtol=1e-12,
                             err_msg="calibration error of the lever ratio scales the reading by 1/(1+e)")
  q = sensors.tensions(clean.replace(tension_cal_error=np.zeros(4)), t + 0.0012, jnp.zeros(4), key)
  np.testing.assert_allclose(np.asarray(q) / float(design.tension_resolution),
                             np.round(np.asarray(q) / float(design.tension_resolution)), atol=1e-9,
                             err_msg="readings are multiples of the resolution")
  many = jax.vmap(lambda k: sensors.tensions(design, t, jnp.zeros(4), k, quantize=False))(jax.random.split(key, 4000))
  assert abs(float(jnp.std(many[:, 0])) - float(design.tension_noise)) < 0.1 * float(design.tension_noise), "noise std"
  R = geometry.euler_zyx_to_matrix(jnp.array([0.1, -0.2, 0.3]))
  e = sensors.imu(design.replace(imu_noise=np.float64(0.0)), R, key)
  np.testing.assert_allclose(np.asarray(e), [0.1, -0.2, 0.3], atol=1e-12, err_msg="IMU Euler angles (rad)")
