"""Gain tuning of the gripper's pinch controller: the forward-mode gradient against central finite differences, the
random search's evaluation budget, a tiny gradient run's gains lowering the training loss, the CLI's overwrite
guard."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from command import tendonsim
from jaxgripper import model, params, tune
from jaxgripper import scenarios as gscen

HORIZON = 0.4  # s: 0.2 s grasp, 0.2 s hold (6 controller cycles), the ramp unsaturated at these rates
BATCH = 2  # every call below has this batch shape: one compilation per jitted entry point
FD_STEPS = (1e-5, 2e-5)  # in log-gain space, at a fixed point (below); step study: at 1e-4 FD truncates at 2e-5
# over the bristle frictions' stick-slip corners, at these two steps both agree with each other to FD_RTOL
# Central differences of a float64 loss: truncation ~ h^2 |f'''| and rounding ~ 1e-16 / h; measured
# agreement on these scenarios is ~1e-8 relative. 1e-5 leaves room for other CPUs and still catches a wrong sign,
# a dropped term or a gradient of a different loss (each wrong by O(1)).
FD_RTOL, FD_ATOL = 1e-5, 1e-9


@pytest.fixture(scope="module")
def setup():
  base = gscen.base_params(params.design())
  m = model.put_model(base)
  scen = gscen.scenarios(jax.random.PRNGKey(3), BATCH, base, HORIZON)
  return base, m, scen


def _mean_loss(z, base, m, scen):
  return float(np.mean(np.asarray(tune.batch_rows(jnp.asarray(z), base, m, scen, HORIZON, True)["loss"])))


@pytest.mark.slow
def test_gradient_matches_central_differences(setup):
  base, m, scen = setup
  z = np.asarray(tune.to_log(tune.design_gains(base))) + np.array([0.1, -0.2, 0.5])  # off the design point
  v, g = tune.batch_value_and_grad(jnp.asarray(z), base, m, scen, HORIZON, True)
  g = np.asarray(g).mean(axis=0)
  assert np.all(np.isfinite(g)), f"gradient of the loss w.r.t. the log-gains is not finite: {g}"
  assert np.mean(np.asarray(v)) == pytest.approx(_mean_loss(z, base, m, scen), rel=1e-12), \
      "the loss value from the forward-mode pass differs from the plain forward loss"
  fd = np.array([[(_mean_loss(z + h * e, base, m, scen) - _mean_loss(z - h * e, base, m, scen)) / (2 * h)
                  for e in np.eye(3)] for h in FD_STEPS])
  assert np.all(np.abs(g) > 1e3 * FD_ATOL), f"a gain has no effect on the loss, the comparison would be empty: {g}"
  np.testing.assert_allclose(fd[1], fd[0], rtol=FD_RTOL, atol=FD_ATOL,
                             err_msg=f"central FD at steps {FD_STEPS} disagree: the step is not resolved")
  np.testing.assert_allclose(g, fd[0], rtol=FD_RTOL, atol=FD_ATOL,
                             err_msg=f"d loss / d (log kp1, log kp2, log ramp_rate): forward mode vs central FD, "
                                     f"step {FD_STEPS[0]}")


def test_random_search_spends_exactly_the_budget(setup, monkeypatch):
  base, m, scen = setup
  calls = []
  inner = tune.batch_rows

  def counting(z, p, mm, s, h, release, draws=None):
    calls.append(int(s.force.shape[0]))
    return inner(z, p, mm, s, h, release, draws)

  monkeypatch.setattr(tune, "batch_rows", counting)
  budget = 5 * BATCH  # population 2: generations of 2 and 3 (a lone incumbent joins the one before)
  g, hist = tune.tune_random(tune.Problem(base, m, scen, HORIZON), tune.design_gains(base),
                             tune.RandomRun(budget, BATCH, seed=0, population=2))
  assert sum(calls) == budget, f"closed-loop scenario evaluations: {sum(calls)} != budget {budget} ({calls})"
  assert hist["evaluations"][-1] == budget and len(hist["loss"]) == budget // BATCH
  with pytest.raises(ValueError, match="multiple of batch"):
    tune.tune_random(tune.Problem(base, m, scen, HORIZON), tune.design_gains(base),
                     tune.RandomRun(budget + 1, BATCH, seed=0))
  assert hist["incumbent_loss"] == [min(hist["loss"][:2]), min(hist["loss"][2:])], \
      "the incumbent after each generation must be that generation's best on its minibatch"


def test_tuning_sees_a_free_object_by_default(setup):
  """The tuners' rows (the default, release=True) let the object go: a 40 N downward push in the hold phase moves it
  out of the fingers by more than the set-up's fixture (ANCHOR_K) could let it move under that push, and the loss's
  slide term sees it."""
  base, m, scen = setup
  t1, push_n = gscen.grasp_time(HORIZON), 40.0
  push = scen.replace(pulse_force=scen.pulse_force.at[1].set(push_n), pulse_angle=scen.pulse_angle.at[1].set(-np.pi / 2),
                      pulse_start=scen.pulse_start.at[1].set(t1), pulse_duration=scen.pulse_duration.at[1].set(0.1))
  rows = tune.batch_rows(tune.to_log(tune.design_gains(base)), base, m, push, HORIZON, True)
  lost, cause, disp = (np.asarray(rows[k]) for k in ("grasp_lost", "cause", "max_displacement"))
  fixture = push_n / model.ANCHOR_K  # m: the fixture's give under the push
  assert lost[1] and cause[1] in (1, 2) and disp[1] > max(10 * fixture, gscen.DISPLACEMENT_MAX), \
      f"pushed out: lost {lost[1]}, cause {gscen.CAUSES[int(cause[1])]}, moved {1e3 * disp[1]:.1f} mm"
  assert float(rows["loss_slip"][1]) > 0.9, f"the slide term saturates for an object pushed out: {rows['loss_slip']}"


@pytest.mark.slow
def test_tiny_gradient_run_lowers_the_training_loss(setup):
  base, m, scen = setup
  # from half the design's Kp1 three steps of 0.2 end at Kp1 ~610, below `kp1_max` (1029): the bound does not
  # shape this check
  g0 = tune.design_gains(base).replace(kp1=tune.design_gains(base).kp1 / 2)
  g, hist = tune.tune_gradient(tune.Problem(base, m, scen, HORIZON), g0, tune.GradientRun(3, BATCH, lr=0.2, seed=0))
  assert hist["evaluations"] == [BATCH, 2 * BATCH, 3 * BATCH]
  before = _mean_loss(tune.to_log(g0), base, m, scen)
  after = _mean_loss(tune.to_log(g), base, m, scen)
  # Judged by its answer: the gains it returns lower the training loss (both scenarios are every minibatch) from the
  # start, by more than rounding could (1e-9 relative). How much 3 steps lower it is a point on Adam's path, not a
  # property of the method (at this horizon the fingers are still closing and most of the loss is in terms no gain
  # removes in 0.2 s); a wrong-signed or wrong-loss gradient raises it.
  assert after < (1 - 1e-9) * before, f"training loss at the tuned gains {after:.9g} is not below the start's {before:.9g}"


def test_screened_starts_spend_their_share_of_the_budget(setup):
  """starts=2, steps=4: one minibatch evaluated at the initial gains and two Latin-hypercube starts, then one Adam
  step from the best of the three; the history counts 4 x BATCH evaluations in all."""
  base, m, scen = setup
  g0 = tune.design_gains(base)
  _, hist = tune.tune_gradient(tune.Problem(base, m, scen, HORIZON), g0,
                               tune.GradientRun(4, BATCH, lr=0.2, seed=0, starts=2))
  sc = hist["screen"]
  assert len(sc["loss"]) == 3 and hist["evaluations"] == [4 * BATCH], (sc["loss"], hist["evaluations"])
  assert sc["evaluations"] == [BATCH, 2 * BATCH, 3 * BATCH], sc["evaluations"]
  assert sc["loss"][sc["best"]] == min(sc["loss"]), "the descent must start at the screened minimum"
  np.testing.assert_array_equal(hist["log_gains"][0], sc["log_gains"][sc["best"]])
  np.testing.assert_allclose(sc["log_gains"][0], np.asarray(tune.to_log(g0)), rtol=0, atol=1e-15,
                             err_msg="the initial gains are the first screened candidate")
  with pytest.raises(ValueError, match="starts"):
    tune.tune_gradient(tune.Problem(base, m, scen, HORIZON), g0,
                       tune.GradientRun(3, BATCH, lr=0.2, seed=0, starts=2))


def test_tuners_keep_kp1_at_or_below_the_inner_loop_bound(setup):
  """Started 5x above `kp1_max` (g = Kp1 r_a T = 1.25, an unstable blocked-finger loop), both tuners hold log Kp1 at
  or below log kp1_max at every iterate (gradient) and incumbent (random search)."""
  base, m, scen = setup
  cap = np.log(tune.kp1_max(base))
  assert tune.kp1_max(base) * float(base.r_a) * base.control_period == pytest.approx(0.25, rel=1e-12)
  g0 = tune.design_gains(base).replace(kp1=jnp.asarray(5.0 * tune.kp1_max(base)))
  _, hg = tune.tune_gradient(tune.Problem(base, m, scen, HORIZON), g0, tune.GradientRun(2, BATCH, lr=0.2, seed=0))
  _, hr = tune.tune_random(tune.Problem(base, m, scen, HORIZON), g0,
                           tune.RandomRun(4 * BATCH, BATCH, seed=0, population=2, sigma=2.0))
  for name, h in (("gradient", hg), ("random", hr)):
    kp1 = np.array(h["log_gains"])[:, 0]
    assert np.all(kp1 <= cap + 1e-12), f"{name}: log Kp1 {kp1} above the bound {cap:.6f}"
  assert hg["log_gains"][0][0] == pytest.approx(cap, abs=1e-12), "the start is projected onto the bound"


def test_latin_hypercube_puts_one_start_in_every_slice_of_every_axis():
  from tendonsim.starts import latin_hypercube
  center, hw, n = np.array([1.0, -2.0, 0.5]), np.log(10.0), 5
  pts = latin_hypercube(np.random.default_rng(0), n, center, hw)
  assert pts.shape == (n, 3)
  slices = np.floor((pts - (center - hw)) / (2 * hw / n)).astype(int)  # which of the n slices each coordinate is in
  for axis in range(3):
    assert sorted(slices[:, axis]) == list(range(n)), f"axis {axis}: slices {slices[:, axis]} are not one each"
  with pytest.raises(ValueError, match="half_width"):
    latin_hypercube(np.random.default_rng(0), n, center, 0.0)


def test_cli_refuses_to_overwrite_without_force(tmp_path, capsys):
  def refusal(argv) -> str:
    rc = tendonsim(["tune", *argv])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip() and not ln.startswith("warning: ")]
    assert rc == 2 and len(err) == 1 and err[0].startswith("error: "), (argv, rc, err)
    return err[0]
  (tmp_path / "tune.json").write_text("{}")
  assert "--force" in refusal(["--mechanism", "gripper", "--out", str(tmp_path)])
  assert "--batch" in refusal(["--mechanism", "gripper", "--out", str(tmp_path / "x"), "--batch", "9", "--train", "8"])
  assert "--perturbed" in refusal(["--mechanism", "gripper", "--out", str(tmp_path / "x"), "--perturbed"])
  assert "--supported" in refusal(["--mechanism", "tensegrity", "--out", str(tmp_path / "x"), "--supported"])
  assert "--starts" in refusal(["--mechanism", "gripper", "--out", str(tmp_path / "x"), "--starts", "14"])
  assert not (tmp_path / "x").exists() and sorted(os.listdir(tmp_path)) == ["tune.json"], "nothing written"
