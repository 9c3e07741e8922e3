"""The gripper: springs and the cam (Eq. 7, 21-23), friction (Eq. 14-15), stiffness (Eq. 11),
contact torques (Eq. 16-19), the MJX model, and gradients through the closed loop."""

import json
import pathlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from command import tendonsim
from jaxgripper import contact, friction, kinematics, model, params, protocols, springs
from tendonsim.errors import InputError


@pytest.fixture(scope="module")
def gp():
  return params.design()


def test_eq11_equals_autodiff(gp):
  rng = np.random.default_rng(0)
  for _ in range(5):
    theta = jnp.asarray(rng.uniform(3.0, 8.0, 3))  # rad: deflections of 2-6 cm, all springs loaded
    q = jnp.asarray(rng.uniform(-0.3, 0.3, 2))
    for b in (0.0, 150.0):
      p = gp.replace(spring_b=np.float64(b))
      auto = kinematics.stiffness_autodiff(p, theta, q)
      closed = kinematics.stiffness_closed_form(p, theta, q)
      np.testing.assert_allclose(np.asarray(auto), np.asarray(closed), rtol=1e-10, atol=0,
                                 err_msg=f"Eq. (11) vs autodiff stiffness (N m/rad), b = {b}")


def test_k1_independent_of_q1(gp):
  theta = jnp.array([5.0, 5.0, 5.0])
  k = [float(kinematics.stiffness_autodiff(gp, theta, jnp.array([q1, 0.1]))[0]) for q1 in (-0.2, 0.0, 0.3)]
  np.testing.assert_allclose(k, k[0], rtol=1e-12, err_msg="k1 does not depend on q1 (thesis §III-C)")


def test_capstan_and_pulley_efficiency():
  np.testing.assert_allclose(float(friction.capstan_eta(0.15, np.pi / 2)), np.exp(-0.15 * np.pi / 2), rtol=1e-14)
  assert float(friction.capstan_eta(0.0, 3.0)) == 1.0, "no friction, no loss"
  # Eq. (15) by hand: alpha = 10, included angle pi/2 -> (100 - sqrt(199)) / 99
  np.testing.assert_allclose(float(friction.pulley_eta(10.0, np.pi / 2)), (100 - np.sqrt(199)) / 99, rtol=1e-14)
  np.testing.assert_allclose(float(friction.pulley_eta(10.0, 0.0)), 9.0 / 11.0, rtol=1e-14,
                             err_msg="line doubling back: (alpha - 1) / (alpha + 1)")
  np.testing.assert_allclose(float(friction.pulley_eta(10.0, np.pi)), 1.0, rtol=1e-14, err_msg="straight through: no load")
  assert float(friction.pulley_eta(1e5, 1.0)) > 0.9999, "frictionless bearing limit"
  np.testing.assert_allclose(float(friction.included_angle(0.25 * np.pi + 2 * np.pi)), float(friction.included_angle(0.25 * np.pi)),
                             rtol=1e-12, err_msg="an extra full winding does not change Eq. (15) (thesis Exp. 2)")


def test_constant_loss_and_direction(gp):
  p = gp.replace(constant_loss=np.full(8, 2.0))
  t_in = 20.0
  haul = float(friction.pass_on(t_in, 0.9, 2.0, 1.0))
  pay = float(friction.pass_on(t_in, 0.9, 2.0, -1.0))
  np.testing.assert_allclose([haul, pay], [0.9 * 20 - 2, 20 / 0.9 + 2], rtol=1e-14, err_msg="hauling vs paying out")
  lo, hi = (np.asarray(protocols.g3(p))[:, 2])
  assert lo < hi, "a constant loss costs more efficiency at 20 N than at 90 N (thesis Exp. 2)"


def test_relaxation_converges(gp):
  state, t = jnp.asarray(0.0), 50.0
  for _ in range(2000):
    state, relaxed = friction.relax(state, t, gp, 0.01)
  np.testing.assert_allclose(float(relaxed), t * (1 - float(gp.relax_fraction)), rtol=1e-6,
                             err_msg="tension relaxes by relax_fraction at a long pause")


def test_relaxation_in_the_dynamics_at_a_motor_pause(gp):
  """Exp. 2's pause through model.step: the spring (encoders) holds its force while the line tension at the joint
  decays towards (1 - relax_fraction) of it with relax_time, as the lag law gives."""
  m = model.put_model(gp)
  t, fs, fl = (np.asarray(v) for v in jax.jit(lambda q: protocols.g3_pause(q, m, 90.0, 2.0, 3.0))(gp))
  i = int(np.searchsorted(t, 2.0)) + 1  # the first sample after the motor stopped
  assert abs(fs[-1] - fs[i]) < 1e-3 * fs[-1], f"spring force over the pause: {fs[i]:.4f} -> {fs[-1]:.4f} N"
  loss0, dt = fs[i] - fl[i], t[-1] - t[i]
  frac, tau = float(gp.relax_fraction), float(gp.relax_time)
  want = frac * fs[-1] + (loss0 - frac * fs[-1]) * np.exp(-dt / tau)
  np.testing.assert_allclose(fs[-1] - fl[-1], want, rtol=1e-3,
                             err_msg="relaxed tension (N) lost at the joint after the pause vs the first-order lag")
  assert fl[i] - fl[-1] > 0.5 * frac * fs[-1] * (1 - np.exp(-dt / tau)), \
      "the line tension must fall while the motor pauses"


@pytest.mark.parametrize("a", [2.0, 4.0])
def test_cam_contour_gives_designed_force(a):
  cam = springs.thesis_cam(a)
  branches = springs.cam_branches(cam)
  assert len(branches) == 2, f"Eq. (23) has two positive-slope branches at the start, found {branches}"
  xc, yc, sl = jax.jit(springs.cam_contour, static_argnums=(0,))(cam, branches[0])
  xr = jnp.linspace(0.0, 0.08, 401)
  f = springs.cam_force_geometric(cam, xc, yc, xr)[1:-1]
  want = (cam.a * xr**2 + cam.c)[1:-1]
  err = float(jnp.max(jnp.abs(f - want) / want))
  assert err < 0.01, f"cam force by roller geometry vs a x^2 + c: {100 * err:.2f} % (a = {a} N/cm^2)"


def test_inverse_spring_law(gp):
  x = jnp.array([0.02, 0.05, 0.07])
  np.testing.assert_allclose(np.asarray(springs.deflection_for(gp, springs.force(gp, x))), np.asarray(x), rtol=1e-9,
                             err_msg="Eq. (7) and its inverse (m)")
  f = springs.force(gp, x)
  np.testing.assert_allclose(np.asarray(f), np.array([1, 1, 2]) * (2e4 * np.asarray(x) ** 2 + 1.0), rtol=1e-6,
                             err_msg="springs 1, 2 at (a, b, c), spring 3 at (2a, 2b, 2c)")


def test_contact_torques_match_virtual_work(gp):
  """Eq. (16)-(19) moment-arm torques equal J^T f, the Jacobian of the contact points by autodiff."""
  p = gp.replace(object_radius=np.float64(0.03))
  for side in (-1, 1):
    for q in (jnp.array([0.1, 0.4]), jnp.array([-0.1, 0.9])):
      c = jnp.array([0.0, -0.07])
      s = contact.nearest_params(p, q, side, c)
      pts = contact.contact_points(p, q, side, s)
      f, sq = contact.spring_forces(p, pts, c)
      assert float(jnp.max(sq)) > 1e-3, "the test needs real contact"
      tau = contact.joint_torques(p, q, side, pts, f)
      J = jax.jacfwd(lambda qq: contact.contact_points(p, qq, side, s))(q)  # (3, 2, 2)
      # closing is counter-clockwise for finger A (side -1), clockwise for B: the hinge axis sign
      vw = jnp.einsum("pc,pcj->j", f, J)
      np.testing.assert_allclose(np.asarray(tau), np.asarray(vw), rtol=1e-10, atol=1e-14,
                                 err_msg=f"contact torques (N m), side {side}, q {np.asarray(q)}")


def test_contact_power_balances_on_the_turning_object(gp):
  """The contact forces do work only through the slip: joint torques . q' + force on the object . c' + its moment .
  omega = sum of f . (relative velocity at the contacts), the object turning; and a turning object alone
  (fingers and centre still) is braked by the friction (negative power)."""
  p = gp.replace(object_radius=np.float64(0.03))
  rng = np.random.default_rng(4)
  c = jnp.array([0.004, -0.07])
  for side in (-1, 1):
    q = jnp.array([0.1, 0.45])
    z = jnp.asarray(rng.uniform(-1e-4, 1e-4, 2))
    qd, vc, om = jnp.asarray(rng.normal(size=2)), jnp.asarray(0.05 * rng.normal(size=2)), float(rng.normal())
    tau, f_obj, moment, sq = contact.finger_object(p, q, side, qd, z, contact.ObjectMotion(c, vc, om), 6e-4)
    assert float(jnp.max(sq)) > 1e-3, "the test needs real contact"
    pts, rel = contact.relative_velocity(p, q, side, c, qd, vc, om)
    f, _ = contact.contact_forces(p, pts, c, rel, z, 6e-4)
    power = float(tau @ qd + f_obj @ vc + moment * om)
    np.testing.assert_allclose(power, float(jnp.sum(f * rel)), rtol=1e-10, err_msg=f"side {side}")
    assert abs(float(moment)) > 1e-5, "friction must turn the object"
    _, _, m_spin, _ = contact.finger_object(p, q, side, jnp.zeros(2), jnp.zeros(2),
                                          contact.ObjectMotion(c, jnp.zeros(2), 2.0), 6e-4)
    assert float(m_spin) < 0, f"turning counter-clockwise, friction's moment must brake it: {float(m_spin):.3g} N m"


def test_contact_jacobian_at_a_known_centre(gp):
  """J_c's tip row at a known object's contact equals the normal speed of the material point it touches."""
  q = jnp.array([0.15, 0.2])
  feature, s = 2, 1.0 / 3.0  # the quarter circle's 30 deg point
  pt, n = contact.surface_point(gp, q, -1, feature, s)
  centre = pt + 0.025 * n  # a 25 mm ball touching there
  want = n @ jax.jacfwd(lambda qq: contact.surface_point(gp, qq, -1, feature, s)[0])(q)
  at_centre = contact.contact_jacobian(gp, q, -1, centre)
  np.testing.assert_allclose(np.asarray(at_centre[1]), np.asarray(want), rtol=1e-9, atol=1e-12,
                             err_msg="J_c tip row (m/rad) at the object's contact vs that point's normal speed")


@pytest.mark.slow
def test_no_constraint_rows_and_c_engine_tendons(gp):
  from mujoco import mjx
  m = model.mj_model(gp)
  d = mujoco.MjData(m)
  mujoco.mj_forward(m, d)
  assert d.nefc == 0, f"C engine: {d.nefc} constraint rows"
  mx = model.put_model(gp)
  dx = model.make_data(gp, mx, jnp.array([0.3, 0.5]), jnp.array([0.1, -0.2]))
  dx, _ = jax.jit(lambda d: model.step(gp, model.apply_params(mx, gp), d, jnp.zeros(3)))(dx)
  assert dx._impl.nefc == 0, f"MJX: {dx._impl.nefc} constraint rows in the differentiable gripper"
  rng = np.random.default_rng(1)
  fwd = jax.jit(lambda d: mjx.forward(mx, d))
  J = np.asarray(kinematics.tendon_jacobian(gp))
  for _ in range(4):
    q = rng.uniform(-0.3, 1.2, model.NQ)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    dxx = fwd(model.make_data(gp, mx, jnp.asarray(q[:2]), jnp.asarray(q[2:4]), jnp.asarray(q[4:])))
    np.testing.assert_allclose(np.asarray(dxx.ten_length), d.ten_length, atol=1e-12, rtol=0,
                               err_msg="fixed-tendon lengths, MJX vs C engine (m)")
    want = np.concatenate([J @ q[:2], J @ q[2:4], J @ (0.5 * (q[:2] + q[2:4]))])
    np.testing.assert_allclose(d.ten_length, want, atol=1e-12, err_msg="MJCF tendons vs Eq. (8) and the differential")


def test_remote_sensing_exact_without_error_sources(gp):
  p = gp.replace(outlet_angle=np.float64(0.0), encoder_resolution=np.float64(1e-12))
  qA, qB = jnp.array([0.2, 0.9]), jnp.array([0.4, 0.3])
  l1, q4 = kinematics.differential(p, qA, qB)
  np.testing.assert_allclose(float(kinematics.remote_q2(p, qA[0], l1, q4)), 0.9, atol=1e-12, err_msg="Eq. (13)")
  _, err = protocols.g6(gp, 2.0)
  _, err_par = protocols.g6(gp.replace(outlet_angle=np.float64(0.0)), 2.0)
  assert float(jnp.max(jnp.abs(err))) > float(jnp.max(jnp.abs(err_par))), "the 7 deg outlet adds error"


@pytest.fixture(scope="module")
def short_g4(gp):
  """G4 over 8 controller cycles from a pinch equilibrium-ish start: the final mean contact force."""
  # b = 50 N/m, not the design's 0: at b = 0 the inverse of Eq. (7) has its vertex (a kink) at the floor force c
  p4 = protocols.g4_params(gp).replace(spring_b=np.float64(50.0))
  y = float(protocols.g4_object_y(p4))
  m = model.put_model(p4, y)
  d0 = protocols.g4_start(p4, m, y)
  sp = jax.tree_util.tree_map(lambda x: x[:8], protocols.g4_setpoints(p4))
  names = ("spring_a", "spring_b", "spring_c", "pin_mu", "kp1")
  dirs = jnp.array([2e4, 100.0, 1.0, 0.15, 1.0 / (0.2 * 0.0075)])  # a natural scale of each parameter

  def final_force(t):
    q = p4.replace(**{n: jnp.asarray(getattr(p4, n)) + t[i] * dirs[i] for i, n in enumerate(names)})
    _, tr = protocols.closed_loop(q, m, d0, sp, anchor=jnp.array([0.0, y]))
    return jnp.mean(tr.contact[-1])

  f = jax.jit(final_force)
  grad = np.asarray(jax.jit(jax.grad(final_force))(jnp.zeros(5)))
  eye = np.eye(5)
  fd = np.array([[(float(f(h * eye[i])) - float(f(-h * eye[i]))) / (2 * h) for i in range(5)] for h in G4_FD_STEPS])
  return dict(zip(names, zip(grad, fd.T))), float(f(jnp.zeros(5)))


# Step study of the central differences at t = 0 (the point above): the bristle frictions' stick-slip corners make
# 1e-4 truncate at 4e-5 (spring_c); at 1e-5 and 2e-5 FD agree with each other and with reverse mode to ~1e-8.
G4_FD_STEPS = (1e-5, 2e-5)
G4_RTOL = 1e-5


@pytest.mark.slow
@pytest.mark.parametrize("name", ["spring_a", "spring_b", "spring_c", "pin_mu", "kp1"])
def test_g4_gradient_matches_central_differences(short_g4, name):
  """Reverse-mode gradient of G4's contact force through the scanned closed loop vs central FD (float64)."""
  results, f0 = short_g4
  g, (fd, fd2) = results[name]
  assert f0 > 0.1, "the short G4 run must be in contact"
  tol = lambda d: G4_RTOL * max(abs(d), 1e-6) + 1e-9
  assert abs(fd - fd2) <= tol(fd), f"d(contact force)/d{name}: central FD at steps {G4_FD_STEPS}: {fd:.10g} vs {fd2:.10g}"
  assert abs(g - fd) <= tol(fd), \
      f"d(contact force)/d{name}: reverse mode {g:.10g} vs FD {fd:.10g} (step {G4_FD_STEPS[0]})"


def _cases():
  d = json.loads(params.to_json(params.design()))
  wide = json.loads(json.dumps(d)); wide["params"]["object_radius"] = 0.032; wide["params"]["q_min"] = [0.0, 0.0]
  neg = json.loads(json.dumps(d)); neg["params"]["spring_a"] = -2e4
  travel = json.loads(json.dumps(d)); travel["params"]["spring_travel"] = 0.05
  return [("wide", wide, "object_radius", False), ("negative", neg, "spring_a", False),
          ("travel", travel, "spring_travel", True)]


@pytest.mark.parametrize("case,doc,needle,at_run", _cases(), ids=[c[0] for c in _cases()])
def test_bad_gripper_setups(tmp_path, capsys, case, doc, needle, at_run):
  path = tmp_path / f"{case}.json"
  path.write_text(json.dumps(doc))
  if not at_run:
    with pytest.raises(InputError, match=needle):
      params.load(str(path))
    rc = tendonsim(["export-mjcf", "--mechanism", "gripper", "--params", str(path), "--out", str(tmp_path / "g.xml")])
  else:
    rc = tendonsim(["reproduce", "--mechanism", "gripper", "--params", str(path), "--out", str(tmp_path / "out"),
                    "--no-progress"])
  err = capsys.readouterr().err.strip().splitlines()[-1]
  assert rc == 2 and err.startswith("error: ") and needle in err, f"one-line error naming {needle}: {err!r}"
  assert not (tmp_path / "out").exists() and not (tmp_path / "g.xml").exists(), "nothing written"


@pytest.mark.slow
def test_reproduce_gripper_figures(tmp_path):
  out = tmp_path / "out"
  assert tendonsim(["reproduce", "--mechanism", "gripper", "--out", str(out), "--no-progress"]) == 0
  doc = json.loads((out / "figures.json").read_text())
  ids = {f["id"] for f in doc["figures"]}
  assert {"G1.k1", "G1.k2", "G1.ratio", "G3.20N", "G3.90N", "G4.force", "G4.k2_factor", "G5.mass", "G6.slow",
          "G6.fast", "G3.relax", "G4.force_relaxed"} <= ids, ids
  figs = {f["id"]: f for f in doc["figures"]}
  assert figs["G1.k2"]["paper"] == [0.25, 0.72] and figs["G3.20N"]["paper"] == [0.72, 0.61, 0.54]
  k2 = figs["G1.k2"]["sim"]
  assert 0 < k2[0] < k2[1], "joint-2 stiffness grows with co-contraction"
  assert figs["G5.offcentre_drop"]["sim"] < 0.01 and figs["G5.envelope_drop"]["sim"] < 0.01, "Fig. 21's grasps hold"
  assert figs["G3.relax"]["sim"] > 0, "the line tension at the joint falls while the motor pauses (Fig. 17)"
  assert figs["G5.envelope_contact"]["sim"] > 0.05 and figs["G5.envelope_gap"]["sim"] > 0, \
      "the envelope grasp presses with both phalanges of both fingers, the fingertips clear of each other"
  qA1, _, qB1, _ = figs["G5.offcentre_q"]["sim"]
  assert qA1 > qB1 + 0.02, f"off centre towards B, finger A must close further (common mode): q1 {qA1:.3f}, {qB1:.3f}"
  for png in ("cam_spring.png", "g1_torque_deflection.png", "g3_tension_route.png", "g3_pause.png", "g4_stiffening.png",
              "g5_grasp.png",
              "g5_fig21.png"):
    assert (out / png).stat().st_size > 10_000, png
  assert "Eq. (11) gives the same numbers" in (out / "report.md").read_text()
  # issue 32: the refactored interface reproduces the figures of 1572211 value for value (tests/data)
  from tendonsim import compare
  before = json.loads((pathlib.Path(__file__).parent / "data" / "figures_1572211_gripper_calibrated_seed0.json")
                      .read_text())
  assert compare.differences(before, doc, rtol=1e-9) == [], "figures.json differs from 1572211's"
