"""learn core: the MLP, its training, its functional view and its checkpoints."""

import os
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from tendonsim.learn import checkpoint, nets, train
from tendonsim.errors import InputError

CFG = nets.NetConfig(in_dim=3, out_dim=3, hidden=32, layers=3, activation="tanh", name="smooth")
FIT = dict(epochs=40, batch_size=32, lr=1e-2, seed=3)
HELD_OUT_RMSE = 0.08  # physical units; outputs span about [-3, 3] and the mean predictor scores 0.8 here
FD_RTOL = 1e-7  # central differences in float64 at FD_STEPS agree with each other and with autodiff to this
FD_STEPS = (1e-6, 2e-6)  # step study: truncation ~h^2 and rounding ~1e-16/h both far below FD_RTOL at either step


def _data(n=400, seed=0):
  x = np.random.default_rng(seed).uniform(-1.5, 1.5, (n, 3))
  y = np.stack([np.sin(x[:, 0]) + x[:, 1] * x[:, 2], x[:, 0] ** 2 - 0.5 * x[:, 1], np.cos(x[:, 2]) * x[:, 1]], 1)
  return x, y


def _leaves(model, filt=nnx.Param):
  return [np.asarray(a) for a in jax.tree.leaves(nnx.state(model, filt))]


@pytest.fixture(scope="module")
def trained():
  x, y = _data()
  model = nets.make(CFG, x, y, seed=0)
  history = train.fit(model, x, y, train.FitOptions(**FIT))
  return model, history, x, y


def test_fit_reduces_loss_and_generalises(trained):
  model, h, x, y = trained
  assert len(h["train_loss"]) == FIT["epochs"] and h["n_val"] == 40
  # judged by the trained weights, not by the epoch losses on the way: the training rows' error below the held-out
  # bound, and below the same network's error at its initial weights (seed 0)
  val = np.asarray(h["val_indices"])
  tr = np.setdiff1d(np.arange(len(x)), val)
  fit_err, start_err = (train.evaluate(m, x[tr], y[tr])["rmse"] for m in (model, nets.make(CFG, x, y, seed=0)))
  assert fit_err < HELD_OUT_RMSE and fit_err < start_err, \
      f"training-row RMSE {fit_err:.4f} after {FIT['epochs']} epochs, {start_err:.4f} at the initial weights"
  err = train.evaluate(model, x[val], y[val])
  baseline = float(np.sqrt(np.mean((y[val] - y.mean(0)) ** 2)))
  assert err["rmse"] < HELD_OUT_RMSE, f"held-out RMSE {err['rmse']:.4f} (mean predictor {baseline:.3f})"
  assert err["n"] == 40 and len(err["rmse_per_dim"]) == 3 and err["max_abs"] >= max(err["rmse_per_dim"])


def test_same_seed_same_weights(trained):
  model, h, x, y = trained
  again = nets.make(CFG, x, y, seed=0)
  h2 = train.fit(again, x, y, train.FitOptions(**FIT))
  for a, b in zip(_leaves(model), _leaves(again)):
    np.testing.assert_array_equal(a, b, err_msg="same seed, different weights")
  assert h2["train_loss"] == h["train_loss"] and h2["val_indices"] == h["val_indices"]
  other = nets.make(CFG, x, y, seed=0)
  train.fit(other, x, y, train.FitOptions(**dict(FIT, seed=4, epochs=1)))
  assert not np.array_equal(_leaves(other)[0], _leaves(again)[0]), "the shuffle seed changed nothing"


STACKED_RTOL = 1e-9  # vmap reorders float64 sums; 5 epochs of Adam on 360 rows stay far inside this


def test_fit_stacked_trains_each_network_as_fit_does_alone():
  """train.fit_stacked on two networks, each normalised on its own data: each ends where `fit` with the same seed
  takes it alone (to STACKED_RTOL), and the two differ (each saw its own data)."""
  run = dict(epochs=5, batch_size=32, lr=1e-2, seed=3)
  data = [_data(seed=s) for s in (0, 1)]
  data[1] = (data[1][0], 2.0 * data[1][1] + 1.0)
  alone = [nets.make(CFG, x, y, seed=0) for x, y in data]
  for m, (x, y) in zip(alone, data):
    train.fit(m, x, y, train.FitOptions(**run))
  stacked = [nets.make(CFG, x, y, seed=0) for x, y in data]
  h = train.fit_stacked(stacked, np.stack([d[0] for d in data]), np.stack([d[1] for d in data]), train.FitOptions(**run))
  assert len(h["train_loss"]) == 5 and len(h["train_loss"][0]) == 2
  for i, (a, b) in enumerate(zip(alone, stacked)):
    for u, v in zip(_leaves(a, ...), _leaves(b, ...)):
      np.testing.assert_allclose(v, u, rtol=STACKED_RTOL, atol=1e-12, err_msg=f"network {i}: stacked != alone")
  assert not np.allclose(_leaves(stacked[0])[0], _leaves(stacked[1])[0]), "both networks ended alike"
  with pytest.raises(InputError, match="P = 2"):
    train.fit_stacked(stacked, data[0][0], data[0][1], train.FitOptions(**run))


def test_restore_is_bit_identical(trained, tmp_path):
  model, _, x, _ = trained
  checkpoint.save(str(tmp_path), 40, model, CFG, extra={"val_rmse": 0.01, "seed": 3})
  back, cfg, extra = checkpoint.restore(str(tmp_path))
  assert cfg == CFG and extra == {"val_rmse": 0.01, "seed": 3}
  np.testing.assert_array_equal(np.asarray(back(x)), np.asarray(model(x)), err_msg="restored predictions")
  for a, b in zip(_leaves(model, ...), _leaves(back, ...)):
    np.testing.assert_array_equal(a, b, err_msg="restored state (weights and normalisation)")


def test_npz_export_is_bit_identical_and_bad_files_are_one_line(trained, tmp_path):
  """`checkpoint.export_npz` / `import_npz`: the orbax-free copy the GPU runs load (`--models F.npz`)."""
  model, _, x, _ = trained
  path = str(tmp_path / "nets.npz")
  checkpoint.export_npz(path, {"a": model})
  back, = checkpoint.import_npz(path, ("a",))
  assert back.config == CFG
  np.testing.assert_array_equal(np.asarray(back(x)), np.asarray(model(x)), err_msg="imported predictions")
  f32, = checkpoint.import_npz(path, ("a",), "float32")
  np.testing.assert_allclose(np.asarray(f32(x.astype(np.float32))), np.asarray(model(x)), rtol=0, atol=1e-4,
                             err_msg="float32 import of float64 weights, |prediction difference| (outputs ~3)")
  with pytest.raises(InputError, match=r"not an export with a, b \(KeyError"):
    checkpoint.import_npz(path, ("a", "b"))
  (tmp_path / "junk.npz").write_text("not a zip")
  with pytest.raises(InputError, match="junk.npz"):
    checkpoint.import_npz(str(tmp_path / "junk.npz"), ("a",))


def test_resume_from_checkpoint_continues_bit_for_bit(tmp_path):
  x, y = _data(n=120, seed=1)
  cfg = nets.NetConfig(3, 3, hidden=16, layers=2, name="resume")
  run = dict(epochs=6, batch_size=16, lr=5e-3, seed=7)
  straight = nets.make(cfg, x, y, seed=1)
  train.fit(straight, x, y, train.FitOptions(**run))

  class Killed(Exception):
    pass

  interrupted = nets.make(cfg, x, y, seed=1)

  def on_epoch(epoch, opt_state):
    checkpoint.save(str(tmp_path), epoch + 1, interrupted, cfg, {"epochs_done": epoch + 1}, opt_state=opt_state)
    if epoch == 2:
      raise Killed

  with pytest.raises(Killed):
    train.fit(interrupted, x, y, train.FitOptions(**run), on_epoch=on_epoch)
  assert checkpoint.steps(str(tmp_path)) == [1, 2, 3]
  model, _, extra = checkpoint.restore(str(tmp_path))
  opt_state = checkpoint.restore_opt_state(str(tmp_path))
  train.fit(model, x, y, train.FitOptions(**run), opt_state=opt_state, start_epoch=extra["epochs_done"])
  for a, b in zip(_leaves(straight), _leaves(model)):
    np.testing.assert_array_equal(a, b, err_msg="resumed run differs from the uninterrupted one")


def test_interrupted_save_keeps_the_previous_checkpoint(trained, tmp_path, monkeypatch):
  model, _, x, _ = trained
  d = str(tmp_path)
  checkpoint.save(d, 1, model, CFG)

  def crash(root):
    assert os.path.isdir(os.path.join(root, "state")), "weights should be written before the crash"
    raise OSError("disk gone")

  monkeypatch.setattr(checkpoint, "_sync_tree", crash)
  with pytest.raises(OSError, match="disk gone"):
    checkpoint.save(d, 2, model, CFG)
  monkeypatch.undo()
  assert checkpoint.latest(d) == 1 and not os.path.exists(checkpoint.step_dir(d, 2))
  # a process killed mid-save: its temp dir, and a step dir that lost its marker
  shutil.copytree(checkpoint.step_dir(d, 1), os.path.join(d, f".tmp-step_00000003-{os.getpid() + 1}"))
  shutil.copytree(checkpoint.step_dir(d, 1), checkpoint.step_dir(d, 4))
  os.remove(os.path.join(checkpoint.step_dir(d, 4), checkpoint.MARKER))
  assert checkpoint.latest(d) == 1 and checkpoint.steps(d) == [1]
  back, _, _ = checkpoint.restore(d)
  np.testing.assert_array_equal(np.asarray(back(x)), np.asarray(model(x)))
  with pytest.raises(InputError, match="no complete checkpoint at step 4"):
    checkpoint.restore(d, step=4)


def test_keep_prunes_and_errors_are_one_line(trained, tmp_path):
  model, _, _, _ = trained
  d = str(tmp_path / "ck")
  assert checkpoint.latest(d) is None
  with pytest.raises(InputError, match="does not exist"):
    checkpoint.restore(d)
  os.makedirs(d)
  with pytest.raises(InputError, match="no complete checkpoint"):
    checkpoint.restore(d)
  for s in (1, 2, 3):
    checkpoint.save(d, s, model, CFG, keep=2)
  assert checkpoint.steps(d) == [2, 3]
  assert not [n for n in os.listdir(d) if n.startswith(".")], "temporary directories left behind"


def test_normalisation_is_not_trained(trained):
  _, _, x, y = trained
  model = nets.make(CFG, x, y, seed=5)
  stats_before, params_before = _leaves(model, nets.Stat), _leaves(model)
  _, params, rest = nnx.split(model, nnx.Param, ...)
  assert set(params) == {"hidden", "out"} and set(rest) == {"x_mean", "x_std", "y_mean", "y_std"}
  train.fit(model, x, y, train.FitOptions(epochs=1, batch_size=64, lr=1e-2, seed=0))
  for a, b in zip(stats_before, _leaves(model, nets.Stat)):
    np.testing.assert_array_equal(a, b, err_msg="a normalisation statistic moved in training")
  assert not np.array_equal(params_before[0], _leaves(model)[0]), "training moved no weight"


def test_constant_feature_gives_finite_output():
  x, y = _data(n=50)
  x[:, 1] = 2.0
  y[:, 2] = -1.0
  model = nets.make(CFG, x, y, seed=0)
  assert float(model.x_std[...][1]) == 1.0 and float(model.y_std[...][2]) == 1.0
  out = np.asarray(model(x + 0.1))
  assert np.all(np.isfinite(out)), "a constant feature gave a non-finite output"


def test_split_apply_matches_model_and_fd_gradient(trained):
  """The functional view equals the module; its gradient is checked at a fixed point, the initial weights of seed 0
  (not at the trained ones, which move with the training's rounding)."""
  _, _, x, y = trained
  model = nets.make(CFG, x, y, seed=0)
  apply, params, rest = nets.split(model)
  xb = x[:10].reshape(2, 5, 3)
  np.testing.assert_array_equal(np.asarray(apply(params, rest, xb)), np.asarray(model(xb)))
  np.testing.assert_allclose(np.asarray(jax.jit(apply)(params, rest, xb)), np.asarray(model(xb)).reshape(2, 5, 3),
                             rtol=1e-12, atol=1e-12, err_msg="jitted apply")
  rebuilt = nets.merge(model, params, rest)
  np.testing.assert_array_equal(np.asarray(rebuilt(xb)), np.asarray(model(xb)))

  w = jnp.asarray(np.random.default_rng(2).normal(size=(10, 3)))
  loss = lambda p: jnp.sum(w * apply(p, rest, x[:10]) ** 2)
  g = jax.grad(loss)(params)
  i, j = 3, 4
  kernel = params["hidden"][1]["kernel"][...]

  def at(delta):
    p = jax.tree.map(lambda a: a, params)
    p["hidden"][1]["kernel"][...] = kernel.at[i, j].add(delta)
    return float(loss(p))

  fd = [(at(h) - at(-h)) / (2 * h) for h in FD_STEPS]
  np.testing.assert_allclose(fd[0], fd[1], rtol=FD_RTOL, err_msg=f"central differences at steps {FD_STEPS} disagree")
  np.testing.assert_allclose(float(g["hidden"][1]["kernel"][...][i, j]), fd[0], rtol=FD_RTOL,
                             err_msg=f"d loss / d hidden[1].kernel[3, 4]: autodiff vs central FD, step {FD_STEPS[0]}")


def test_config_round_trip_and_validation():
  assert nets.NetConfig.from_dict(CFG.to_dict()) == CFG
  paper = nets.NetConfig(in_dim=19, out_dim=3, name="compensator")
  assert (paper.hidden, paper.layers, paper.activation) == (100, 10, "tanh")
  with pytest.raises(InputError, match="activation"):
    nets.NetConfig(3, 3, activation="gelu")
  with pytest.raises(InputError, match="unknown field 'width'"):
    nets.NetConfig.from_dict(dict(CFG.to_dict(), width=3))
  with pytest.raises(InputError, match=r"shape \[n, 3\]"):
    nets.make(CFG, np.zeros((10, 2)), np.zeros((10, 3)), seed=0)


def test_last_layer_fine_tuning_moves_only_the_output_layers_of_the_trained_networks():
  """End-to-end `--layers last`: one Adam step changes the output layers' weights and nothing else, of both
  networks (the default, jointly) or of the compensator alone."""
  import optax

  from tendonsim.learn import end_to_end as e2e
  cfg = nets.NetConfig(in_dim=3, out_dim=2, hidden=8, layers=2, dtype="float32")
  x = np.random.default_rng(0).normal(size=(16, 3))
  params = {k: nets.split(nets.make(cfg, x, x[:, :2], seed=i))[1] for i, k in enumerate(("pose", "comp"))}
  grads = jax.tree.map(jnp.ones_like, params)
  for networks, trained in (("both", ("pose", "comp")), ("compensator", ("comp",))):
    labels = e2e.trainable_labels(params, "last", networks)
    tx = optax.multi_transform({"train": optax.adam(1e-2), "freeze": optax.set_to_zero()}, labels)
    new = optax.apply_updates(params, tx.update(grads, tx.init(params), params)[0])
    moved = jax.tree_util.tree_map_with_path(
        lambda path, a, b: ("'out'" in str(path) and str(path[0].key) in trained, bool(jnp.any(a != b))), params, new)
    flags = jax.tree.leaves(moved, is_leaf=lambda v: isinstance(v, tuple))
    assert flags and all(should == changed for should, changed in flags), (networks, flags)
    assert sum(should for should, _ in flags) == 2 * len(trained)  # each output kernel and bias
  with pytest.raises(ValueError, match="layers"):
    e2e.trainable_labels(params, "first")
  with pytest.raises(ValueError, match="networks"):
    e2e.trainable_labels(params, "last", "pose")


def test_restored_networks_say_when_they_were_trained_on_another_plant(tmp_path):
  """`learn.setup.restore_maps` compares the plant each checkpoint was trained on (its `plant_hash`) with the plant
  it will run on: the same set restores quietly, another set warns (`OtherPlant`) and says so in the origin line."""
  import warnings

  from jaxtensegrity import params
  from tendonsim.learn import setup as ls
  from tendonsim import pytree_io
  design, calibrated = params.design(), params.calibrated()
  x7, x19, y = np.ones((4, 7)), np.ones((4, 19)), np.zeros((4, 3))
  make = lambda n, x: nets.make(nets.NetConfig(in_dim=x.shape[1], out_dim=3, hidden=4, layers=1, name=n), x, y, 0)
  rep = {"plant_hash": pytree_io.content_hash(design)}
  ls.save_maps(str(tmp_path), 1, make("pose_map", x7), make("compensator", x19), rep, rep)
  with warnings.catch_warnings():
    warnings.simplefilter("error")
    _, _, origin = ls.restore_maps(str(tmp_path), p=design)
  assert "another parameter set" not in origin, origin
  with pytest.warns(ls.OtherPlant, match="another parameter set"):
    _, _, origin = ls.restore_maps(str(tmp_path), p=calibrated)
  assert pytree_io.content_hash(calibrated) in origin and rep["plant_hash"] in origin, origin


def test_t3_seed_stats_are_the_median_and_quartiles():
  """learn.control_figures.seed_stats against numbers worked by hand (five seeds: 1..5 N/mm)."""
  from tendonsim.learn import control_figures
  per = [{"T3.mode1": v, "T3.mode2": v / 2, "T3.reduction": 0.5} for v in (5.0, 1.0, 4.0, 2.0, 3.0)]
  s = control_figures.seed_stats(per)
  assert s["T3.mode1"] == {"median": 3.0, "q25": 2.0, "q75": 4.0, "min": 1.0, "max": 5.0, "n": 5}, s["T3.mode1"]
  assert s["T3.mode2"]["median"] == 1.5 and s["T3.reduction"]["q75"] == 0.5
