"""The gripper's grasp: the bristle friction holds a free object below its slip load and lets it go above,
the stability of the stiff custom forces, and gradients through the friction and contact laws."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgripper import friction, model, params, protocols


@pytest.fixture(scope="module")
def cal():
  import os
  return params.load(os.path.join(os.path.dirname(params.__file__), "data", "calibrated.json"))


def test_bristle_holds_below_capacity_and_slides_at_it():
  cap, k, w = 2.0, 3000.0, 0.02
  hold = jax.jit(lambda z: jax.lax.fori_loop(0, 10000, lambda i, z: friction.bristle(z, 0.0, cap, k, w), z))
  for load in (0.5, 0.9, 0.97):  # 6 s of 0.6 ms steps with no slip: no creep, up to (1 - w) of the capacity
    z = load * cap / k
    assert float(hold(z)) == z, f"a bristle at {load:g} of its capacity must keep its deflection (no creep)"
  zs = friction.bristle(0.0, 1.0, cap, k, w)  # a large slip saturates at the capacity
  np.testing.assert_allclose(float(k * zs), cap, rtol=w, err_msg="sliding force = capacity")
  assert float(friction.bristle_rate(zs, 1e-3, cap, k, w, 6e-4)) < 1e-6, "no bristle rate while sliding"


def test_static_hold_both_sides_of_the_friction_law_and_the_object_turns(cal):
  """Free 50 g object on the middle faces: at 0.5 x and 0.9 x its slip load it drifts < 1 mm in 5 s; at 1.2 x it
  slips. The centred, symmetric grasp leaves it unrotated; a moment pulse (an off-centre push) below the contacts'
  friction moment turns it elastically and it returns, one above it turns it for good, the way it was pushed."""
  p = cal.replace(**{k: jnp.asarray(v) for k, v in protocols.G5_OBJECT.items()}, object_mass=jnp.asarray(0.05))
  m = model.put_model(p)
  run = jax.jit(jax.vmap(lambda lf, tw: protocols.static_hold(p, m, lf, 2.0, twist=tw)))
  drift, dmax, slip_load, (obj, _) = run(jnp.array([0.5, 0.9, 1.2, 0.5, 0.5]), jnp.array([0.0, 0.0, 0.0, 0.3, -1.5]))
  drift, dmax, slip_load, rot = (np.asarray(x) for x in (drift, dmax, slip_load, obj[:, :, 2]))
  assert slip_load[0] > 2.0, f"the pinch must press: slip load {slip_load[0]:.3f} N"
  assert drift[0] < 1e-3, f"held at half the slip load: drift {1e3 * drift[0]:.4f} mm in 5 s"
  assert drift[1] < 1e-3, f"held at 0.9 x the slip load: drift {1e3 * drift[1]:.4f} mm in 5 s"
  assert dmax[2] > 0.05, f"at 1.2 x the slip load the object must slip: moved {1e3 * dmax[2]:.2f} mm"
  still = np.max(np.abs(rot[:3]))
  assert still < 1e-9, f"a centred symmetric grasp must not turn the object: {still:.3g} rad"
  small, big = rot[3], rot[4]
  assert small.max() > 1e-4 and abs(small[-1]) < 0.05 * small.max(), \
      f"a pulse at 0.3 x the friction moment: turned {small.max():.3g} rad, {small[-1]:.3g} rad at the end"
  assert big[-1] < -0.1 and abs(big[-1] - big[-200]) < 1e-3, \
      f"a pulse at 1.5 x the friction moment (clockwise) must turn it for good: {big[-1]:.4f} rad at the end"


def test_stiff_forces_are_stable_at_rest(cal):
  """Semi-implicit Euler step map linearised at a grasp at rest: no eigenvalue beyond the unit circle
  (the regularised Coulomb law gave -66 here: an every-step flip)."""
  p = cal.replace(**{k: jnp.asarray(v) for k, v in protocols.G5_OBJECT.items()}, object_mass=jnp.asarray(0.05))
  m = model.apply_params(model.put_model(p), p)
  y0 = -(p.L1 + 0.5 * p.L2)
  d0 = model.make_data(p, m, jnp.array([0.03, -0.03]), None, jnp.array([0.0, float(y0)]))

  def step_map(x):
    n = model.NQ
    d = d0.replace(qpos=x[:n], qvel=x[n:2 * n], act=d0.act.at[3:].set(x[2 * n:]))
    d1, _ = model.step(p, m, d, jnp.zeros(3), jnp.array([0.0, float(y0)]))
    return jnp.concatenate([d1.qpos, d1.qvel, d1.act[3:]])
  x0 = jnp.concatenate([d0.qpos, d0.qvel, d0.act[3:]])
  A = np.asarray(jax.jit(jax.jacfwd(step_map))(x0))
  ev = np.abs(np.linalg.eigvals(A))
  assert ev.max() < 1.0 + 1e-6, f"largest |eigenvalue| of the step map {ev.max():.4f}"


@pytest.mark.slow
def test_friction_and_contact_gradients_match_central_differences(cal):
  """d(object position and rotation, bristles after 40 steps)/d(friction, contact and object parameters), reverse
  mode vs central FD."""
  p = cal.replace(**{k: jnp.asarray(v) for k, v in protocols.G5_OBJECT.items()}, object_mass=jnp.asarray(0.05))
  m = model.apply_params(model.put_model(p), p)
  y0 = float(-(p.L1 + 0.5 * p.L2))
  d0 = model.make_data(p, m, jnp.array([0.05, -0.05]), None, jnp.array([0.0, y0 + 1e-3]))
  d0 = d0.replace(qvel=jnp.array([0.2, -0.1, 0.1, 0.3, 0.01, -0.02, 0.5]),  # the object turning too
                  act=d0.act.at[3:].set(jnp.array([1e-4, -2e-4, 1e-4, 3e-4, 2e-5, -3e-5, 1e-5, 1e-3, -2e-3, 5e-4, 1e-4,
                                                      0.05, 0.02, 0.1])))  # relaxed tension (N) last
  names = ("contact_mu", "contact_kt", "contact_ct", "object_b", "joint_mu", "joint_stick_k", "route_slip", "stick_width",
           "object_mass", "object_radius", "relax_fraction", "relax_time")  # object_*: also through its inertia
  scale = np.array([float(getattr(p, n)) for n in names])

  def loss(t):
    q = p.replace(**{n: jnp.asarray(getattr(p, n)) * (1.0 + t[i]) for i, n in enumerate(names)})
    mm = model.apply_params(m, q)

    def body(d, _):
      return model.step(q, mm, d, jnp.array([0.5, -0.3, 0.2]))[0], None
    d, _ = jax.lax.scan(body, d0, None, length=40)
    return jnp.sum(d.qpos[4:] * jnp.array([3.0, 1.0, 0.05])) * 1e3 + jnp.sum(d.act[3:] * 1e3)

  grad = np.asarray(jax.jit(jax.grad(loss))(jnp.zeros(len(names))))
  f = jax.jit(loss)
  eye = np.eye(len(names))
  fd = np.array([[(float(f(h * eye[i])) - float(f(-h * eye[i]))) / (2 * h) for i in range(len(names))]
                 for h in FD_STEPS])  # (steps, names)
  assert np.all(scale > 0)
  tol = dict(rtol=2e-5, atol=1e-7 * np.max(np.abs(fd[0])))
  np.testing.assert_allclose(fd[1], fd[0], **tol, err_msg=f"central FD at steps {FD_STEPS} disagree for {names}")
  np.testing.assert_allclose(grad, fd[0], **tol, err_msg=f"reverse mode vs FD (step {FD_STEPS[0]}) for {names}")


# Central differences in the relative parameter changes t at t = 0 (the state above). Step study: FD at both steps
# must agree before either is compared with reverse mode.
FD_STEPS = (1e-6, 2e-6)
