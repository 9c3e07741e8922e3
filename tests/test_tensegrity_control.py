"""Estimator, learned maps and the closed loop of the stiffness-controlled joint (paper §2.2-3.3)."""

import os
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from command import tendonsim
from jaxtensegrity import control, estimator, geometry, scenarios, statics
from jaxtensegrity import experiments as st
from tendonsim.learn import setup as ls
from tendonsim.learn import tensegrity as lt


@pytest.fixture(scope="module")
def calibrated():
  from jaxtensegrity import params
  return params.load(os.path.join(os.path.dirname(params.__file__), "data", "calibrated.json"))


@pytest.fixture(scope="module")
def pose_map(calibrated):
  return lt.train_pose_map(calibrated, seed=0, settings=lt.TrainSettings(layers=3, hidden=48, epochs=200))


def test_estimator_with_true_pose_is_eq3(calibrated):
  p = calibrated
  eq = statics.equilibrium(p, statics.pretension(p, 5.0).motor_pos, f_ext=jnp.array([1.5, -0.5, 0.0]))
  z = statics.holder_position(p, eq)
  euler = geometry.matrix_to_euler_zyx(eq.B_R_D)
  est = estimator.estimate(p, euler, eq.tension, lambda e, f: z)
  np.testing.assert_allclose(est.L, eq.L, atol=1e-12, err_msg="tendon vectors rebuilt from (R, z)")
  np.testing.assert_allclose(est.F_hat, statics.estimate_force(eq.L, eq.tension), atol=1e-12,
                             err_msg="Eq. (3) force from the rebuilt tendon vectors")


def test_window_stiffness_recovers_a_known_slope():
  key = jax.random.PRNGKey(3)
  z = jnp.linspace(0.0, 0.008, 40)[:, None] * jnp.array([1.0, 0.2, 0.0])
  F = 300.0 * z + 0.02 * jax.random.normal(key, z.shape)  # 0.3 N/mm plus 20 mN noise
  k, rms = estimator.window_stiffness(F, z)
  assert abs(float(k) - 300.0) < 6.0, f"windowed Eq. (1) slope {float(k):.1f} N/m, expected 300 +- 6"
  assert float(rms) > 1e-3


def test_cycle_stiffness_matches_the_least_squares_slope():
  t = 0.05 * jnp.arange(1, 161)  # 8 s at 20 Hz, 0.25 Hz: two cycles
  x = 0.004 * (1 - jnp.cos(2 * jnp.pi * 0.25 * t))
  k_true = jnp.where(t < 4.0, 280.0, 340.0)
  rec = control.Record(t=t, push=x, deflection=x, force=k_true * x + 0.3, force_peak=k_true * x + 0.3, k_hat=0 * t, k_true=0 * t, trust=0 * t,
                       k_target=k_true, tension_cmd=0 * t, tension=jnp.zeros((160, 4)), F_e=jnp.zeros((160, 3)), z_hat=jnp.zeros((160, 3)),
                       z_err=0 * t, bend=0 * t)
  k, kt, valid = control.cycle_stiffness(rec, 0.25, 3)
  np.testing.assert_allclose(k[:2], [280.0, 340.0], rtol=1e-9, err_msg="per-cycle slope of an exact line")
  np.testing.assert_array_equal(np.asarray(valid), [True, True, False])  # the third cycle is outside the run
  np.testing.assert_allclose(kt[:2], [280.0, 340.0])


def test_t3_function_reads_limits_rise_and_estimate_bias():
  """`t3_function` on a made-up run: 40 periods, the second half's command within 0.3 N of the 25 N top for 5 of
  20 periods in mode 1 and never in mode 2; achieved stiffness rising at 0.8x and falling at -0.5x the targets;
  K^ 10 % high and 20 % low."""
  tg = [0.28, 0.30, 0.32, 0.34]
  cmd = np.full((2, 40), 10.0)
  cmd[0, 30:35] = 24.9
  cmd[1, :10] = 24.9  # first half: not counted
  t3 = {"tension_limits_N": [1.0, 25.0], "tension_cmd": cmd.tolist(), "targets": tg,
        "per_target": [[0.3 + 0.8 * (t - 0.31) for t in tg], [0.3 - 0.5 * (t - 0.31) for t in tg]],
        "k_hat_mean_last_half": [0.33, 0.24], "k_true_mean_last_half": [0.30, 0.30]}
  fn = st.t3_function(t3)
  np.testing.assert_allclose(fn["at_limit"], [0.25, 0.0], atol=1e-12, err_msg="fraction of the second half at a limit")
  np.testing.assert_allclose(fn["at_top"], [0.25, 0.0], atol=1e-12, err_msg="at the top")
  np.testing.assert_allclose(fn["at_floor"], [0.0, 0.0], atol=1e-12, err_msg="at the floor")
  np.testing.assert_allclose(fn["rise"], [0.8, -0.5], rtol=1e-12, err_msg="least-squares slope over the targets")
  np.testing.assert_allclose(fn["k_hat_rel"], [0.1, -0.2], rtol=1e-12, err_msg="K^ / K_true - 1")


def test_pose_map_held_out_error_under_half_a_millimetre(pose_map):
  """The paper's 1953 two-step samples; on the calibrated joint (fixations at 17.4 mm) the largest swings
  (drawn above ~16 deg about P, locked at 4 N) collapse and drop out: at most a tenth of them."""
  _, rep = pose_map
  assert rep["samples"] + rep["collapsed"] == 1953 and rep["collapsed"] <= 195, rep
  assert rep["held_out_rmse_3d_m"] < 5e-4, f"pose map held-out error {rep['held_out_rmse_3d_m'] * 1e3:.3f} mm RMS"


@pytest.fixture(scope="module")
def loaded_pose_map(calibrated):
  """z = g(R, F_t), the pose map reproduce runs."""
  return lt.train_pose_map(calibrated, seed=0, settings=lt.TrainSettings(layers=3, hidden=48, epochs=200),
                           inputs="imu+tension")


@pytest.mark.slow
def test_loaded_pose_map_holds_under_load(calibrated, pose_map, loaded_pose_map):
  """z = g(R, F_t), trained on the static loads as well, against the paper's z = g(R) on fresh loaded
  equilibria (other noise draws): under a 0.5-5 N push at the holder the frame translates as the rope
  swings about P, which R alone does not show."""
  p = calibrated
  loaded, rep = loaded_pose_map
  assert rep["inputs"] == "imu+tension" and rep["samples"] + rep["collapsed"] > 3000 and (
      rep["collapsed"] <= 0.12 * (rep["samples"] + rep["collapsed"])), rep  # the largest swings collapse (above)
  test = lt.loaded_pose_dataset(p, seed=11)
  ok = test.ok

  def rms(model):
    fn, prm = lt.pose_fn_of(model)
    z = jax.vmap(lambda e, f: fn(prm, e, f))(jnp.asarray(test.euler), jnp.asarray(test.tension))
    return float(np.sqrt(np.mean(np.sum((np.asarray(z) - test.z_true) ** 2, axis=1)[ok])))
  with_t, imu_only = rms(loaded), rms(pose_map[0])
  assert with_t < 0.5 * imu_only, (f"holder error on loaded equilibria: {with_t * 1e3:.3f} mm RMS with the "
                                   f"tensions vs {imu_only * 1e3:.3f} mm from the IMU alone")
  assert rep["held_out_rmse_3d_m"] < 6e-4, f"loaded pose map held-out error {rep['held_out_rmse_3d_m'] * 1e3:.3f} mm"


@pytest.fixture(scope="module")
def compensator(calibrated, pose_map):
  pose, _ = pose_map
  return lt.train_compensator(calibrated, calibrated, pose, seed=0,
                              settings=lt.TrainSettings(layers=3, hidden=32, epochs=120))


def test_compensator_reduces_the_static_force_error(compensator):
  _, rep = compensator
  assert rep["eq4_force_error_rms_N"] < 0.2 * rep["eq3_force_error_rms_N"], rep


def loop_setup(calibrated, pose_map, compensator, cfg=control.LoopConfig()):
  """The closed-loop tests' `ControlSetup` ("compensated"), its stiffness model from a 6-point T1."""
  return ls.control_setup(calibrated, pose_map[0], compensator[0], cfg=cfg, t1_points=6)


@pytest.fixture(scope="module")
def base_setup(calibrated, pose_map, compensator):
  """`loop_setup` built once (its T1 and start state); tests change its cfg with `.replace(cfg=...)`."""
  return loop_setup(calibrated, pose_map, compensator)


def at_preload(setup, tension0=4.0):
  """setup started at rest under tension0 N, its stiffness model's operating point moved there."""
  d0 = st.start_state(setup.plant, setup.m, tension0)
  return setup.replace(d0=d0, sm=setup.sm.replace(tension0=jnp.asarray(tension0), slider0=d0.act))


def _stiffness_loss(setup, eps, gains):
  """A 1 s closed loop of `setup` under a 2 Hz, 4 mm disturbance with `gains`, the compensator's output kernel
  scaled by (1 + eps) (a constant force offset, the bias, cancels in Eq. (1)'s deltas): the relative error of the
  two loading half cycles' stiffness against the target, and the record."""
  prm, rest = setup.nets["comp"]
  is_out_kernel = lambda path: "'out'" in str(path) and "kernel" in str(path)
  prm = jax.tree_util.tree_map_with_path(lambda path, x: x * (1.0 + eps) if is_out_kernel(path) else x, prm)
  s = setup.replace(nets={"pose": setup.nets["pose"], "comp": (prm, rest)}, gains=gains)
  _, rec = control.closed_loop(s, control.t3_disturbance(0.004, 2.0), jnp.array([300.0]), jax.random.PRNGKey(0),
                               segment=1.0, n_periods=20)
  k, kt, valid = control.cycle_stiffness(rec, 2.0, 2)
  return jnp.sum(jnp.where(valid, ((k - kt) / kt) ** 2, 0.0)), rec


@pytest.fixture(scope="module")
def short_loop(base_setup):
  """`_stiffness_loss` compiled once with the set-up, eps and the gains as arguments (value, and the gradient with
  respect to eps and the gains), for two set-ups that differ only in array values: the plant itself and
  `tune.smoothed_setup`'s. A 10-sample window; no ADC rounding (it has no derivative; FD would see its steps)."""
  from jaxtensegrity import tune
  setup = base_setup.replace(cfg=control.LoopConfig(window=10, quantize=False))
  plain = at_preload(setup)
  plain = plain.replace(gains=plain.gains.replace(ki=jnp.asarray(0.3)))
  smooth = at_preload(tune.smoothed_setup(setup))
  value = jax.jit(_stiffness_loss)
  grad = jax.jit(jax.grad(lambda s, e, g: _stiffness_loss(s, e, g)[0], argnums=(1, 2)))
  return value, grad, plain, smooth


@pytest.mark.slow
def test_closed_loop_runs_finite_and_excites_the_estimator(short_loop):
  value, _, plain, _ = short_loop
  val, rec = value(plain, jnp.zeros(()), plain.gains)
  assert np.isfinite(float(val))
  assert np.all(np.isfinite(np.asarray(rec.force)))
  assert float(np.max(rec.trust)) > 0.5, "the 4 mm disturbance must excite the K_hat window"
  assert float(np.ptp(rec.tension_cmd)) > 0.0, "the controller must move the tension command"


@pytest.mark.slow
def test_period_averaged_tensions_track_the_arm_force_better(base_setup):
  """The loop senses the tensions averaged over each control period (`LoopConfig.average_tensions`): the
  capstan friction chatters within a period while the motion is slow, and the last step alone aliases that
  into the force estimate. Over 2 s of a breath-like push (0.25 Hz) the estimated force must follow the arm's
  force at least 2.5 times as closely with the average (0.34 of the last step's error on the 17.4 mm set,
  2026-12-21; the bound was 0.3 on the 17.8 mm set).
  The calibrated set's T1 fit drives the sheath friction to 0, so the plant
  here carries the design's PTFE sheath, 0.10."""
  setup = at_preload(base_setup)
  setup = setup.replace(plant=setup.plant.replace(mu_sheath=np.full(3, 0.10)))
  dist = control.t3_disturbance(0.004, 0.25)

  def force_error(average):
    cfg = control.LoopConfig(window=10, average_tensions=average)
    run = jax.jit(lambda s: control.closed_loop(s, dist, jnp.array([300.0]), jax.random.PRNGKey(0), segment=2.0,
                                                n_periods=40, remat=False)[1])
    rec = run(setup.replace(cfg=cfg))
    # F_e is sensed at the start of a period, the arm force recorded at its end: pair each with the previous record
    e = np.asarray(rec.F_e[1:, 0]) - np.asarray(rec.force[:-1])
    return float(np.std(e))
  averaged, last_step = force_error(True), force_error(False)
  assert averaged < 0.4 * last_step, (f"F_e - arm force, std over the run: {averaged:.3f} N averaged over the "
                                      f"period vs {last_step:.3f} N from its last step")


@pytest.mark.slow
def test_closed_loop_gradient_matches_central_differences(short_loop):
  value, grad, plain, _ = short_loop
  e0 = jnp.zeros(())
  loss = lambda e: value(plain, e, plain.gains)
  g = float(grad(plain, e0, plain.gains)[0])
  assert np.isfinite(g), "closed-loop gradient is not finite"
  # eps: relative change of the compensator's output kernel, at the fixed point eps = 0. Step study (calibrated plant):
  # FD's truncation is 3.7e-3 of the gradient at 1e-4 and 3.8e-4 at 1e-5; below 3e-6 the loop's stick-slip rounding
  # takes over (1e-2 at 3e-6). FD at both steps must agree before either is compared with the gradient.
  steps = (1e-5, 2e-5)
  fd, fd2 = ((float(loss(e0 + h)[0]) - float(loss(e0 - h)[0])) / (2 * h) for h in steps)
  assert abs(fd) > 1e-6, f"the loss must respond to the compensator (central FD {fd:.3e})"
  tol = 1e-3 * abs(fd) + 1e-8
  assert abs(fd - fd2) <= tol, f"central FD at steps {steps}: {fd:.6e} vs {fd2:.6e}"
  assert abs(g - fd) <= tol, f"d loss / d eps {g:.6e} vs central FD {fd:.6e} (step {steps[0]})"


@pytest.mark.slow
def test_scenarios_flag_rows_on_their_own(base_setup):
  """A scenario with an absurd (diverging) amplitude is flagged; its neighbours' metrics are bit-identical."""
  setup = base_setup
  s = scenarios.draw(jax.random.PRNGKey(5), 3, 1.0)
  run = jax.jit(jax.vmap(lambda s: scenarios.run(setup, s, 1.0)))
  clean = run(s)
  bad = run(s.replace(amplitude=s.amplitude.at[1].set(jnp.nan)))
  assert bool(bad["diverged"][1]) and not bool(clean["diverged"][1])
  assert bool(jnp.all(clean["no_cycle"])) and not bool(bad["no_cycle"][1]), \
      "a 1 s run measures no stiffness cycle (no_cycle); a diverged row is flagged diverged instead"
  for k in clean:
    np.testing.assert_array_equal(np.asarray(bad[k])[[0, 2]], np.asarray(clean[k])[[0, 2]], err_msg=k)


def test_tension_quantisation_passes_gradients_straight_through(calibrated):
  from jaxtensegrity import sensors
  p = calibrated
  read = lambda T: sensors.tensions(p, T, jnp.zeros(4), jax.random.PRNGKey(0))
  T = jnp.array([2.0, 3.0, 4.0, 5.0])
  r = jax.jit(read)(T)
  step = float(p.tension_resolution)
  np.testing.assert_allclose(np.asarray(r) / step, np.round(np.asarray(r) / step), atol=1e-9,
                             err_msg="readings lie on the ADC grid")
  J = jax.jit(jax.jacfwd(read))(T)
  assert float(jnp.max(jnp.abs(jnp.diag(J)))) > 0.1, "rounding must not cut the reading's derivative"


@pytest.mark.slow
def test_gain_gradient_through_the_smoothed_plant_matches_central_differences(short_loop):
  """`tune.smoothed`: the exact gradient of a 1 s closed-loop stiffness loss w.r.t. the log-gains, through the
  whole loop (no truncation), against central differences on the same smoothed plant."""
  from jaxtensegrity import tune
  value, grad, _, smooth = short_loop
  z0 = tune.to_log(control.default_gains().replace(ki=jnp.asarray(0.3)))
  f = lambda z: float(value(smooth, jnp.zeros(()), tune.from_log(z))[0])
  dg = grad(smooth, jnp.zeros(()), tune.from_log(z0))[1]  # d loss / d gains; the log-gains' by the chain rule
  g = np.array([float(getattr(dg, n)) for n in tune.NAMES]) * np.exp(np.asarray(z0))
  assert np.all(np.isfinite(g)), g
  # at the fixed point z0 (the default gains, ki 0.3, kp at its floor); step study: FD at both steps must agree
  # before either is compared with the gradient
  steps = (1e-4, 2e-4)
  fd = np.array([[(f(z0.at[i].add(h)) - f(z0.at[i].add(-h))) / (2 * h) for i in (0, 2)] for h in steps])
  assert np.max(np.abs(fd[0])) > 1e-6, f"the loss must respond to ki and the bandwidth (FD {fd[0]})"
  np.testing.assert_allclose(fd[1], fd[0], rtol=1e-3, atol=1e-7, err_msg=f"central FD at steps {steps} disagree")
  np.testing.assert_allclose(g[[0, 2]], fd[0], rtol=1e-3, atol=1e-7,
                             err_msg=f"d loss / d (log ki, log bandwidth): exact gradient vs central FD, step {steps[0]}")


def _one_error_line(capsys, rc) -> str:
  """The command's refusal: exit status 2 and one line `error: ...` on stderr; returns the line."""
  err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip() and not ln.startswith("warning: ")]
  assert rc == 2 and len(err) == 1 and err[0].startswith("error: "), (rc, err)
  return err[0]


def test_train_cli_refuses_pose_inputs_for_the_compensator(tmp_path, capsys):
  rc = tendonsim(["train", "compensator", "--out", str(tmp_path / "c"), "--pose-map", str(tmp_path / "p"),
                  "--inputs", "imu+tension"])
  line = _one_error_line(capsys, rc)
  assert re.search(r"--inputs imu\+tension", line), line
  assert not (tmp_path / "c").exists(), "a refused command must not create its output"


def test_train_cli_refuses_to_resume_a_checkpoint_of_other_inputs_or_size(tmp_path, capsys):
  from tendonsim.learn import checkpoint, nets
  x = np.zeros((4, lt.POSE_INPUTS["imu"]))
  y = np.zeros((4, lt.POSE_OUT))
  for name, (hidden, layers), argv, msg in (
      ("imu", (64, 4), ["--inputs", "imu+tension"], r"--inputs imu\+tension: .* trained with --inputs imu"),
      ("size", (16, 2), ["--inputs", "imu"], r"--resume: .* 2 hidden layers of 16, these settings 4 of 64")):
    cfg = nets.NetConfig(x.shape[1], y.shape[1], hidden=hidden, layers=layers, name="pose-map")
    checkpoint.save(str(tmp_path / name), 50, nets.make(cfg, x, y, seed=0), cfg, {"epochs_done": 50, "inputs": "imu"})
    before = sorted(os.listdir(tmp_path / name))
    rc = tendonsim(["train", "pose-map", "--out", str(tmp_path / name), "--resume", *argv])
    line = _one_error_line(capsys, rc)
    assert re.search(msg, line), line
    assert sorted(os.listdir(tmp_path / name)) == before, "a refused resume leaves the checkpoints as they were"


def test_tuning_starts_detuned_within_a_factor_ten_and_parses_explicit_gains():
  from jaxtensegrity import tune
  g = control.default_gains()
  z0 = np.asarray(tune.to_log(g))
  draws = np.stack([np.asarray(tune.to_log(tune.detuned(g, s))) for s in range(32)])
  assert np.all(np.abs(draws - z0) <= np.log(tune.START_FACTOR) + 1e-12), "detuned start: within a factor 10 per gain"
  assert np.all(np.ptp(draws, axis=0) > 0.5 * np.log(tune.START_FACTOR)), "detuned starts spread over the box"
  np.testing.assert_array_equal(np.asarray(tune.to_log(tune.detuned(g, 3))), draws[3], err_msg="same seed, same start")
  h = tune.with_values(g, "ki=0.1, bandwidth=4")
  assert (float(h.ki), float(h.bandwidth), float(h.kp), float(h.excitation)) == (0.1, 4.0, 0.0, 1e-3)
  for bad, msg in (("ki", "NAME=VALUE"), ("gain=1", "NAME=VALUE"), ("ki=x", "ki: 'x' is not a number"),
                   ("kp=0", "kp: must be a finite number > 0")):
    with pytest.raises(ValueError, match=msg):
      tune.with_values(g, bad)


def test_reported_start_is_where_both_tuners_start():
  """The held-out "initial" row is the point the tuners' log-gains (`tune.to_log`, kp raised to its floor) begin at.
  Before, a detuned kp below the floor (half the seeds; seed 17's 6.5e-4) was reported but not tuned from."""
  from jaxtensegrity import tune
  g = control.default_gains()
  for text, seed in (("default", 0), ("detuned", 3), ("detuned", 17), ("kp=1e-4", 0)):
    g0 = tune.start_gains(text, g, seed)
    sets = dict(tune.held_out_sets(g0, g0, g0, g))
    start = np.exp(np.asarray(tune.to_log(g0)))  # where tune_gradient and tune_random begin
    np.testing.assert_allclose([float(getattr(sets["initial"], n)) for n in tune.NAMES], start, rtol=1e-12,
                               err_msg=f"--start {text} seed {seed}: the reported start is not where the tuners begin")
    assert float(sets["feedforward_only"].ki) == float(sets["feedforward_only"].kp) == 0.0, "feed-forward: no feedback"
    assert float(sets["default"].kp) == 0.0 and float(sets["default"].ki) == float(g.ki), "the default row"
  assert float(tune.start_gains("detuned", g, 17).kp) < tune.FLOOR["kp"], "the case the test is for"


def test_tune_landscape_points_of_a_run():
  """scripts.tune_landscape --run: the points it evaluates, from a tune.json's gains and gradient iterates."""
  from jaxtensegrity import landscape as tl
  zs = [[np.log(0.02), np.log(1e-3), np.log(2.0), np.log(1e-3)]]
  zs += [[0.1 * i - 3, -7.0, 0.5, -7.0] for i in range(1, 31)]
  gains = lambda kp: {"ki": 0.02, "kp": kp, "bandwidth": 2.0, "excitation": 1e-3}
  run = {"history": {"gradient": {"log_gains": zs}},
         "held_out": {k: {"gains": gains(2e-4)} for k in ("initial", "gradient", "random_search", "feedforward_only")}}
  pts = tl.points(run, 10)
  assert list(pts) == ["initial", "gradient", "random_search", "start_as_tuned", "iterate_10", "iterate_20"]
  assert pts["start_as_tuned"]["kp"] == pytest.approx(1e-3) and pts["initial"]["kp"] == 2e-4
  assert pts["iterate_20"]["ki"] == pytest.approx(np.exp(-1.0))
  assert list(tl.points(run, 10, ["start_as_tuned", "gradient"])) == ["start_as_tuned", "gradient"], "first: base"
  with pytest.raises(ValueError, match="names others than"):
    tl.points(run, 10, ["iterate_7"])


@pytest.mark.parametrize("argv, msg", [
    (["--start", "ki=-1"], "--start: ki: must be a finite number > 0, got -1"),
    (["--population", "8"], r"--population 8: applies with --mechanism gripper only, not --mechanism tensegrity"),
    (["--lr", "0"], "argument --lr: must be > 0, got '0'")])  # the parser's (cliargs.harden)
def test_tune_cli_refuses_bad_options_before_writing(tmp_path, capsys, argv, msg):
  rc = tendonsim(["tune", "--mechanism", "tensegrity", *argv, "--out", str(tmp_path / "t")])
  line = _one_error_line(capsys, rc)
  assert re.search(msg, line), line
  assert not (tmp_path / "t").exists(), "a refused command must not create its output"


@pytest.mark.slow
def test_integral_removes_a_stiffness_model_error_that_feed_forward_keeps(calibrated, loaded_pose_map):
  """20 s of closed loop (mode 2) under T3's push (8 mm, 0.25 Hz, the one-breath K_hat window), at a 0.31 N/mm
  target, with the controller's stiffness model (tension = a + b K) offset by MODEL_ERROR N: the feed-forward
  alone then commands the wrong tension and keeps an error in K_hat (the model error and the estimator's own bias
  together), which the integral must cut to under 0.35 of it. Both runs share one compiled loop (the gains are traced):
  the default gains and the same with ki = 0. The error is the target minus K_hat over the last second (what the
  integral nulls). On the calibrated joint b / ki is ~6 s, but K_hat rises with the tension at only about a
  third of the true stiffness's rate here, so the loop settles slower than that; 20 s leave 0.26 of it
  (2.0 of 7.7 N/m, 2026-12-21; the bound was a quarter at the old 2 Hz push).
  In the feedback run the command stays off the limits for at least four fifths of the run and K_hat stays
  positive once the window is full. The estimator is the loaded pose map g(R, F_t) and a compensator trained
  with it. At faster pushes (1-2 Hz, one-cycle windows) K_hat on the 17.4 mm joint hardly rises with the
  tension, and no integral nulls its error there (docs/results.md)."""
  MODEL_ERROR, TARGET = 1.5, 310.0
  comp = lt.train_compensator(calibrated, calibrated, loaded_pose_map[0], seed=0,
                              settings=lt.TrainSettings(layers=3, hidden=32, epochs=120))
  setup = loop_setup(calibrated, loaded_pose_map, comp)
  sm = setup.sm
  setup = at_preload(setup, sm.a + sm.b * TARGET)  # at rest at the right tension; the model then errs
  wrong = setup.sm.replace(a=sm.a + MODEL_ERROR)
  run = jax.jit(lambda g: control.closed_loop(setup.replace(sm=wrong, gains=g), control.t3_disturbance(0.008, 0.25),
                                              jnp.array([TARGET]), jax.random.PRNGKey(0), segment=20.0,
                                              n_periods=400)[1])
  fb, ff = run(setup.gains), run(setup.gains.replace(ki=jnp.asarray(0.0)))
  err = lambda rec: float(np.mean(TARGET - np.asarray(rec.k_hat)[-20:]))
  e_fb, e_ff = err(fb), err(ff)
  assert abs(e_ff) > 0.01 * TARGET, f"feed-forward alone: K_hat error {e_ff:.1f} N/m, under 1 % of the target"
  assert abs(e_fb) < 0.35 * abs(e_ff), f"K_hat error {e_fb:.1f} N/m with the integral vs {e_ff:.1f} N/m without"
  cmd = np.asarray(fb.tension_cmd)
  at_limit = np.mean((cmd < float(sm.t_min) + 0.3) | (cmd > float(sm.t_max) - 0.3))
  assert at_limit <= 0.2, f"command at a limit {at_limit:.0%} of the run ({cmd.min():.2f}-{cmd.max():.2f} N)"
  kh, ktr = np.asarray(fb.k_hat)[10:], np.asarray(fb.k_true)[10:]
  assert np.all(kh > 0.0), f"K_hat {kh.min():.1f} N/m (the window's true stiffness {np.mean(ktr):.1f} N/m)"


@pytest.mark.slow
def test_feedback_waits_one_window_after_a_target_step(base_setup):
  """2 s of closed loop, the target stepping 300 -> 330 N/m at 1 s, a 10-period window: for the window after
  the step the command is the new feed-forward plus the integral frozen (constant to 1e-9 N, as the window still
  holds the old operating point's samples); before it and after it the feedback moves the command. With 0.5 s
  targets (10 periods) the hold is half a target, 5 periods."""
  cfg = control.LoopConfig(window=10, quantize=False)
  setup = at_preload(base_setup.replace(cfg=cfg))
  setup = setup.replace(gains=setup.gains.replace(ki=jnp.asarray(0.3)))
  _, rec = jax.jit(lambda s: control.closed_loop(s, control.t3_disturbance(0.004, 2.0), jnp.array([300.0, 330.0]),
                                                 jax.random.PRNGKey(0), segment=1.0, n_periods=40))(setup)
  cmd, k = np.asarray(rec.tension_cmd), np.asarray(rec.k_target)
  i = int(np.argmax(k > 310.0))  # the first period at the new target
  assert i == 20, f"the step falls at period {i}"
  assert control.hold_periods(cfg, 1.0) == cfg.window and control.hold_periods(cfg, 0.5) == 5
  assert control.hold_periods(cfg.replace(hold_after_step=False), 1.0) == 0
  held = cmd[i:i + cfg.window]
  assert np.ptp(held) < 1e-9, f"command while held: {held.min():.6f}-{held.max():.6f} N"
  assert abs(held[0] - cmd[i - 1]) > 0.1 * float(setup.sm.b) * 30.0, "the feed-forward carries the step"
  assert np.ptp(cmd[i + cfg.window:]) > 1e-6, "the feedback resumes once the window is refilled"


# --- evaluation on the uncertain plant (`jaxtensegrity.evaluation`) ---

def test_uncertain_plant_draws_have_the_stated_spreads(calibrated):
  """uncertainty.draw: the nominal config reproduces the parameter set exactly; the default one spreads each
  spring's rate by its 5 % (fit covariance off) and the IMU bias by 0.5 deg, within 10 % of the sigma over 4000
  draws (the standard error of a sample sigma is sigma / sqrt(2 n) = 1.1 %); the delay stays in [0, delay_max]."""
  from jaxtensegrity import uncertainty
  p = calibrated
  d0 = uncertainty.draw(jax.random.PRNGKey(3), p, 8, uncertainty.NOMINAL)
  for name in ("spring_k", "d_fix", "mu_hole", "imu_bias", "tension_cal_error", "probe_mass"):
    assert np.array_equal(np.asarray(getattr(d0.plant, name))[0], np.asarray(getattr(p, name))), name
  assert float(jnp.max(d0.delay)) == 0.0 and np.all(np.asarray(d0.coupling) == 1.0)
  u = uncertainty.Uncertainty(fit_scale=0.0)
  d = uncertainty.draw(jax.random.PRNGKey(4), p, 4000, u)
  rel = np.asarray(d.plant.spring_k) / np.asarray(p.spring_k) - 1.0
  assert abs(rel.std() / u.spring_k - 1.0) < 0.10, f"spring_k relative sigma {rel.std():.4f} vs {u.spring_k}"
  bias = np.asarray(d.plant.imu_bias) - np.asarray(p.imu_bias)
  assert abs(bias.std() / u.imu_bias - 1.0) < 0.10, f"imu_bias sigma {bias.std():.5f} rad vs {u.imu_bias}"
  assert 0.0 <= float(d.delay.min()) and float(d.delay.max()) <= u.delay_max
  assert np.all(np.asarray(d.plant.mu_sheath) >= 0.0), "sheath friction is never negative"


def test_evaluation_is_paired_and_repeatable(base_setup):
  """Two controllers on the same 3 scenarios of 8 s: paired n = 3 for each metric; the same seed twice gives identical
  numbers; the controllers' model stays nominal (the runner never writes a drawn plant into ctrl or sm)."""
  from jaxtensegrity import evaluation as te
  from tendonsim import evaluation
  setup = base_setup.with_mode("model")
  ctrl = te.controllers_from({"feedforward": None, "mode1": None}, setup.nets)
  run = lambda: te.evaluate(setup, ctrl, plant="uncertain", n=3, seed=5, horizon=8.0)
  a, b = run(), run()
  sa, sb = evaluation.summarise(a), evaluation.summarise(b)
  assert sa["paired"] == sb["paired"] and sa["controllers"] == sb["controllers"], "same seed, same numbers"
  pair = sa["paired"]["mode1_vs_feedforward"]
  assert pair["measurable"]["n"] == 3, f"paired n {pair['measurable']['n']} != N = 3"
  rmse, meas = a.values["mode1"]["stiffness_rel_rmse"], a.values["mode1"]["measurable"]
  assert np.array_equal(np.isfinite(rmse), meas == 1.0) and meas.any(), f"measurable iff an RMSE: {rmse}, {meas}"
  assert not np.array_equal(a.values["mode1"]["estimate_rel_error"], a.values["feedforward"]["estimate_rel_error"])
  assert len(set(np.round(a.scenarios["spring_k_0"], 12))) == 3, "each scenario has its own plant"


GROUPED_RTOL = 1e-5


@pytest.mark.slow
def test_evaluation_grouped_on_plants_runs_each_plants_own_networks(base_setup):
  """3 scenarios grouped on 2 drawn plants (scenario i on plant i % 2), each plant's networks from `calibrate`:
  plant 0 given the nominal networks reproduces the run with the nominal networks broadcast (scenarios 0 and 2),
  plant 1 given a pose map whose deflection reads 10 % large does not (scenario 1); paired n = N; the plants'
  parameters repeat. GROUPED_RTOL: the stacked weights are another XLA program than the broadcast ones, and 8 s of
  closed loop grows its rounding to ~1e-7 (measured 1.1e-7)."""
  from jaxtensegrity import evaluation as te
  from tendonsim import evaluation
  setup = base_setup.with_mode("model")
  ctrl = te.controllers_from({"feedforward": None, "mode1": None}, setup.nets)
  prm, rest = setup.nets["pose"]
  shifted = jax.tree_util.tree_map_with_path(lambda path, x: x * 1.1 if "y_std" in str(path) else x, rest)
  both = {"pose": jax.tree.map(lambda a, b: jnp.stack([a, b]), (prm, rest), (prm, shifted)),
          "comp": jax.tree.map(lambda a: jnp.stack([a, a]), setup.nets["comp"])}
  kw = dict(plant="uncertain", n=3, seed=5, horizon=8.0, plants=2)
  own = te.evaluate(setup, ctrl, calibrate=lambda q: (both, {"plants": q.spring_k.shape[0]}), **kw)
  shared = te.evaluate(setup, ctrl, **kw)
  assert list(own.scenarios["plant"]) == [0, 1, 0] and own.config["calibration"]["plants"] == 2
  k0 = own.scenarios["spring_k_0"]
  assert k0[0] == k0[2] != k0[1], f"scenario i on plant i % 2: spring_k_0 {k0}"
  a, b = own.values["mode1"]["estimate_rel_error"], shared.values["mode1"]["estimate_rel_error"]
  np.testing.assert_allclose(a[[0, 2]], b[[0, 2]], rtol=GROUPED_RTOL, err_msg="plant 0's networks are the nominal")
  assert abs(a[1] - b[1]) > 100 * GROUPED_RTOL * abs(b[1]), f"plant 1's scaled pose map: {a[1]} vs {b[1]}"
  assert evaluation.summarise(own)["paired"]["mode1_vs_feedforward"]["measurable"]["n"] == 3
