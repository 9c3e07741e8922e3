"""The joint paper's two networks, trained on simulator data (paper §2.2-2.3).

pose map   z = g(R): IMU Euler angles -> holder position, from the locked-modulator
           two-step sampling (`jaxtensegrity.datasets.pose_samples`, 1953 pairs);
           or, with inputs="imu+tension" (an extension, see `datasets`), z = g(R, F_t)
           from those samples plus the static-load equilibria.
compensator F_tilde = h(L, F_t, F_hat): from static loads 0.5-5 N in 8 directions
           (`datasets.load_samples`), with L and F_hat from the trained pose map.

`estimator_fns` turns the two trained models into the pure functions and the
parameter pytree the closed loop (`jaxtensegrity.control.closed_loop`) takes.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxtensegrity import datasets
from jaxtensegrity.params import JointParams
from tendonsim.learn import nets, train
from tendonsim import pytree_io

POSE_OUT = 3
COMP_IN, COMP_OUT = 19, 3
POSE_INPUTS = {"imu": 3, "imu+tension": 7}  # pose-map inputs -> in_dim: Euler angles, then the 4 tension readings


def pose_inputs(euler, F_t, in_dim: int):
  """The pose map's input for its in_dim: the IMU angles (3), or the angles and the tension readings (7)."""
  if in_dim == POSE_INPUTS["imu"]:
    return euler
  if in_dim == POSE_INPUTS["imu+tension"]:
    return jnp.concatenate([euler, F_t], axis=-1)
  raise ValueError(f"pose map in_dim: expected 3 (imu) or 7 (imu+tension), got {in_dim}")


@dataclasses.dataclass(frozen=True)
class TrainSettings:
  """Network size and optimisation of one map. The paper: 10 hidden layers of 100."""

  layers: int = 4
  hidden: int = 64
  epochs: int = 300
  batch_size: int = 64
  lr: float = 3e-3
  weight_decay: float = 0.0
  activation: str = "tanh"

  @staticmethod
  def paper(epochs: int = 400) -> "TrainSettings":
    return TrainSettings(layers=10, hidden=100, epochs=epochs, lr=1e-3, weight_decay=1e-3)

  def fit_options(self, seed: int) -> train.FitOptions:
    """`learn.train.fit`'s options for these settings and seed."""
    return train.FitOptions(self.epochs, self.batch_size, self.lr, seed, weight_decay=self.weight_decay)


def fit_map(name: str, x, y, settings: TrainSettings, seed: int, progress=None):
  """A fresh network of the settings' size, normalised on (x, y), trained on them; (model, history)."""
  cfg = nets.NetConfig(in_dim=x.shape[1], out_dim=y.shape[1], hidden=settings.hidden, layers=settings.layers,
                       activation=settings.activation, name=name)
  model = nets.make(cfg, x, y, seed=seed)
  hist = train.fit(model, x, y, settings.fit_options(seed), progress=progress)
  return model, hist


def _jit_pose_samples(p, n):
  return jax.jit(lambda k: datasets.pose_samples(p, k, n))


def pose_dataset(p: JointParams, seed: int, n: int = datasets.POSE_SAMPLES) -> datasets.PoseData:
  d = _jit_pose_samples(p, n)(jax.random.PRNGKey(seed))
  return jax.tree.map(np.asarray, d)


def loaded_pose_dataset(p: JointParams, seed: int, repeats: int = 4,
                        tensions=datasets.LOAD_TENSIONS) -> datasets.PoseData:
  """The static-load equilibria of the compensator's grid (other noise draws), as pose samples."""
  T, F = datasets.load_grid(tensions, repeats=repeats)
  run = jax.jit(lambda k: datasets.loaded_pose_samples(p, k, T, F))
  return jax.tree.map(np.asarray, run(jax.random.PRNGKey(seed + 104729)))


def _concat(a: datasets.PoseData, b: datasets.PoseData) -> datasets.PoseData:
  return jax.tree.map(lambda x, y: np.concatenate([x, y]), a, b)


def pose_training_data(p: JointParams, seed: int, inputs: str = "imu", data=None):
  """(data, inputs x (n, 3 or 7), loaded (n,) bool) of the pose map: the locked-modulator samples, followed
  by the static-load samples for inputs="imu+tension". data: the locked-modulator samples if already drawn."""
  if inputs not in POSE_INPUTS:
    raise ValueError(f"pose map inputs: expected one of {sorted(POSE_INPUTS)}, got {inputs!r}")
  data = pose_dataset(p, seed) if data is None else data
  n0 = data.ok.shape[0]
  if inputs == "imu+tension":
    data = _concat(data, loaded_pose_dataset(p, seed))
  x = np.asarray(pose_inputs(jnp.asarray(data.euler), jnp.asarray(data.tension), POSE_INPUTS[inputs]))
  return data, x, np.arange(data.ok.shape[0]) >= n0


def train_pose_map(p: JointParams, seed: int, settings: TrainSettings = TrainSettings(), data=None,
                   progress=None, inputs: str = "imu"):
  """Trains g on (IMU, EM) readings, or on (IMU + tension, EM) readings of the locked-modulator and the
  static-load samples with inputs="imu+tension"; reports the held-out error against the true holder
  position (and, for the loaded map, on the loaded samples alone).

  Returns (model, report) with report in metres.
  """
  data, x, loaded = pose_training_data(p, seed, inputs, data)
  ok = data.ok
  x, y = x[ok], data.z[ok]
  model, hist = fit_map("pose_map", x, y, settings, seed, progress)
  val = np.asarray(hist["val_indices"], dtype=int)
  truth = train.evaluate(model, x[val], data.z_true[ok][val])
  err = np.linalg.norm(np.asarray(model(jnp.asarray(x[val]))) - data.z_true[ok][val], axis=1)
  report = {"inputs": inputs, "plant_hash": pytree_io.content_hash(p), "samples": int(ok.sum()), "collapsed": int((~ok).sum()), "held_out": int(val.size),
            "held_out_rmse_3d_m": float(np.sqrt(np.mean(err ** 2))), "held_out_max_3d_m": float(err.max()),
            "held_out_vs_truth": truth, "final_train_loss": hist["train_loss"][-1],
            "final_val_loss": hist["val_loss"][-1], "settings": dataclasses.asdict(settings)}
  lv = loaded[ok][val]
  if lv.any():
    report["held_out_loaded_rmse_3d_m"] = float(np.sqrt(np.mean(err[lv] ** 2)))
  return model, report


def pose_fn_of(model):
  """(pose_fn, params) for the closed loop: pose_fn(params, euler, F_t) -> z (the map's in_dim picks its inputs)."""
  apply, params, rest = nets.split(model)
  n = model.config.in_dim
  return (lambda prm, e, f: apply(prm[0], prm[1], pose_inputs(e, f, n))), (params, rest)


def load_dataset(p: JointParams, p_ctrl: JointParams, pose_model, seed: int, repeats: int = 4,
                 tensions=datasets.LOAD_TENSIONS) -> datasets.LoadData:
  pose_fn, pose_params = pose_fn_of(pose_model)
  T, F = datasets.load_grid(tensions, repeats=repeats)
  run = jax.jit(lambda k, prm: datasets.load_samples(p, p_ctrl, k, lambda e, f: pose_fn(prm, e, f), T, F))
  return jax.tree.map(np.asarray, run(jax.random.PRNGKey(seed + 7919), pose_params))


def train_compensator(p: JointParams, p_ctrl: JointParams, pose_model, seed: int,
                      settings: TrainSettings = TrainSettings(), data=None, progress=None):
  """Trains h on static loads; reports the held-out force error before (Eq. 3) and after (Eq. 4)."""
  data = load_dataset(p, p_ctrl, pose_model, seed) if data is None else data
  ok = data.ok
  x, y = data.features[ok], data.target[ok]
  model, hist = fit_map("compensator", x, y, settings, seed, progress)
  val = np.asarray(hist["val_indices"], dtype=int)
  raw = np.linalg.norm(y[val], axis=1)  # |F_e - F_hat|: Eq. (3)'s error
  left = np.linalg.norm(np.asarray(model(jnp.asarray(x[val]))) - y[val], axis=1)
  report = {"plant_hash": pytree_io.content_hash(p), "samples": int(ok.sum()), "collapsed": int((~ok).sum()),
            "tensions_N": sorted({float(t) for t in np.asarray(data.tension)}),
            "held_out": int(val.size), "eq3_force_error_rms_N": float(np.sqrt(np.mean(raw ** 2))),
            "eq4_force_error_rms_N": float(np.sqrt(np.mean(left ** 2))),
            "final_train_loss": hist["train_loss"][-1], "final_val_loss": hist["val_loss"][-1],
            "settings": dataclasses.asdict(settings)}
  return model, report


def comp_fn_of(model):
  apply, params, rest = nets.split(model)
  return (lambda prm, x: apply(prm[0], prm[1], x)), (params, rest)


def estimator_fns(pose_model, comp_model):
  """(nets, pose_fn, comp_fn) for `jaxtensegrity.control.closed_loop`."""
  pose_fn, pp = pose_fn_of(pose_model)
  comp_fn, cp = comp_fn_of(comp_model)
  return {"pose": pp, "comp": cp}, pose_fn, comp_fn


def uncertain_load_dataset(p: JointParams, pose_model, plants: JointParams, seed: int,
                           tensions=datasets.LOAD_TENSIONS) -> datasets.LoadData:
  """The compensator's static loads (`load_dataset`, one grid repeat) on each of a batch of drawn plants
  (`jaxtensegrity.uncertainty.draw`, leading axis on every leaf), the estimator's geometry the nominal p:
  the data of a compensator trained on the joints it will control. One compilation serves every plant."""
  pose_fn, pose_params = pose_fn_of(pose_model)
  T, F = datasets.load_grid(tensions, repeats=1)
  one = jax.jit(lambda q, k, prm: datasets.load_samples(q, p, k, lambda e, f: pose_fn(prm, e, f), T, F))
  n = jax.tree.leaves(plants)[0].shape[0]
  keys = jax.random.split(jax.random.PRNGKey(seed + 7919), n)
  parts = [jax.tree.map(np.asarray, one(jax.tree.map(lambda x: x[i], plants), keys[i], pose_params))
           for i in range(n)]
  return jax.tree.map(lambda *xs: np.concatenate(xs), *parts)


def _filled(ok: np.ndarray) -> np.ndarray:
  """(n,) row indices: every equilibrium that was found, in order, then the found ones again until n rows (so
  that plants with different collapsed counts share one shape); ValueError if none was found."""
  rows = np.flatnonzero(ok)
  if rows.size == 0:
    raise ValueError("a plant's calibration found no equilibrium")
  return np.resize(rows, ok.shape[0])


def _net(name: str, x, y, settings: TrainSettings, seed: int):
  """A fresh network of the settings' size, normalised on (x, y) (`fit_map` without the training)."""
  cfg = nets.NetConfig(in_dim=x.shape[1], out_dim=y.shape[1], hidden=settings.hidden, layers=settings.layers,
                       activation=settings.activation, name=name)
  return nets.make(cfg, x, y, seed=seed)


def _deflection_ratio(est, true, ok, blocks: int) -> float:
  """The least-squares slope of est's change over true's change from the unloaded sample of each block of the load
  grid (`datasets.load_grid`: per tension the unloaded sample first): what Eq. (1)'s deltas see of a bias in est,
  e.g. the pose map's loaded deflection against the true one (> 1: it overstates it). Rows not ok are left out."""
  est, true, ok = (np.asarray(a).reshape(blocks, -1, *np.shape(a)[1:]) for a in (est, true, ok))
  keep = (ok & ok[:, :1])[..., None]
  de, dt = (est - est[:, :1]) * keep, (true - true[:, :1]) * keep
  return float(np.sum(de * dt) / np.sum(dt * dt))


def calibrate(p_ctrl: JointParams, plants: JointParams, seed: int, settings: TrainSettings = TrainSettings(),
              tensions=datasets.LOAD_TENSIONS, repeats: int = 4, n_pose: int = datasets.POSE_SAMPLES):
  """Each of a batch of plants (leading axis P on every leaf) calibrated as a user calibrates their own joint
  (paper §2.2-2.3): its own pose map z = g(R) on its n_pose locked-spring samples, then its own compensator on its
  static loads (`load_dataset`'s grid, `repeats` noise draws), the estimator's geometry p_ctrl (nominal). Data one
  plant at a time through one compiled program each; both maps trained for all plants at once (`train.fit_stacked`:
  one seed, so one initialisation and one shuffle for all). Collapsed samples are replaced by repeats of found ones
  (`_filled`), which weighs those rows twice and can put a copy of a training row among the held-out ones.
  Returns (pose models, comp models, report), the report's lists one entry per plant: the pose map's held-out error
  against the true holder position; its error and its deflection ratio (`_deflection_ratio`) on the static-load
  equilibria, which it never saw; Eq. (3)'s and Eq. (4)'s held-out force error; Eq. (3)'s and Eq. (4)'s force
  ratios on the compensator's own grid (Eq. (4)'s in-sample)."""
  n = jax.tree.leaves(plants)[0].shape[0]
  at = lambda i: jax.tree.map(lambda a: a[i], plants)
  key = jax.random.PRNGKey(seed)
  pose_run = jax.jit(lambda q, k: datasets.pose_samples(q, k, n_pose))
  T, F = datasets.load_grid(tensions, repeats=repeats)
  T1, F1 = datasets.load_grid(tensions, repeats=1)
  loaded_run = jax.jit(lambda q, k: datasets.loaded_pose_samples(q, k, T1, F1))
  pdata = [jax.tree.map(np.asarray, pose_run(at(i), jax.random.fold_in(key, 3 * i))) for i in range(n)]
  rows = [_filled(d.ok) for d in pdata]
  xs = np.stack([d.euler[r] for d, r in zip(pdata, rows)])
  ys = np.stack([d.z[r] for d, r in zip(pdata, rows)])
  poses = [_net("pose_map", x, y, settings, seed) for x, y in zip(xs, ys)]
  hist = train.fit_stacked(poses, xs, ys, settings.fit_options(seed))
  val = np.asarray(hist["val_indices"], int)
  rep = {"plants": n, "seed": seed, "settings": dataclasses.asdict(settings), "pose_collapsed": [],
         "pose_held_out_rmse_3d_m": [], "pose_loaded_rmse_3d_m": [], "pose_loaded_lateral_rmse_m": [],
         "eq3_force_error_rms_N": [], "eq4_force_error_rms_N": [], "load_collapsed": [],
         "pose_loaded_deflection_ratio": [], "eq3_force_ratio": [], "eq4_force_ratio": []}
  pose_fn = pose_fn_of(poses[0])[0]  # one graphdef for all: each plant's weights are an argument
  load_run = jax.jit(lambda q, k, prm: datasets.load_samples(q, p_ctrl, k, lambda e, f: pose_fn(prm, e, f), T, F))
  cdata = []
  for i, (m, d, r) in enumerate(zip(poses, pdata, rows)):
    q = at(i)
    err = np.linalg.norm(np.asarray(m(jnp.asarray(d.euler[r][val]))) - d.z_true[r][val], axis=1)
    lp = jax.tree.map(np.asarray, loaded_run(q, jax.random.fold_in(key, 3 * i + 1)))
    le = np.asarray(m(jnp.asarray(lp.euler[lp.ok]))) - lp.z_true[lp.ok]
    ld = jax.tree.map(np.asarray, load_run(q, jax.random.fold_in(key, 3 * i + 2), pose_fn_of(m)[1]))
    cdata.append(ld)
    rep["pose_collapsed"].append(int((~d.ok).sum()))
    rep["pose_held_out_rmse_3d_m"].append(float(np.sqrt(np.mean(err ** 2))))
    rep["pose_loaded_rmse_3d_m"].append(float(np.sqrt(np.mean(np.sum(le ** 2, axis=1)))))
    rep["pose_loaded_lateral_rmse_m"].append(float(np.sqrt(np.mean(np.sum(le[:, :2] ** 2, axis=1)))))
    rep["load_collapsed"].append(int((~ld.ok).sum()))
    rep["pose_loaded_deflection_ratio"].append(_deflection_ratio(np.asarray(m(jnp.asarray(lp.euler))), lp.z_true,
                                                                 lp.ok, len(tensions)))
    rep["eq3_force_ratio"].append(_deflection_ratio(ld.F_hat, ld.F_e, ld.ok, len(tensions) * repeats))
  rows = [_filled(d.ok) for d in cdata]
  xs = np.stack([d.features[r] for d, r in zip(cdata, rows)])
  ys = np.stack([d.target[r] for d, r in zip(cdata, rows)])
  comps = [_net("compensator", x, y, settings, seed) for x, y in zip(xs, ys)]
  hist = train.fit_stacked(comps, xs, ys, settings.fit_options(seed))
  val = np.asarray(hist["val_indices"], int)
  for m, x, y, d in zip(comps, xs, ys, cdata):
    rep["eq3_force_error_rms_N"].append(float(np.sqrt(np.mean(np.sum(y[val] ** 2, axis=1)))))
    left = np.asarray(m(jnp.asarray(x[val]))) - y[val]
    rep["eq4_force_error_rms_N"].append(float(np.sqrt(np.mean(np.sum(left ** 2, axis=1)))))
    F_e = d.F_hat + np.asarray(m(jnp.asarray(d.features)))
    rep["eq4_force_ratio"].append(_deflection_ratio(F_e, d.F_e, d.ok, len(tensions) * repeats))
  return poses, comps, rep


def stacked_nets(poses: list, comps: list):
  """The closed loop's network parameters ({"pose", "comp"}, `estimator_fns`) of each plant, stacked on a leading
  axis (P, ...) for a vmap over plants."""
  parts = [estimator_fns(a, b)[0] for a, b in zip(poses, comps)]
  return jax.tree.map(lambda *a: jnp.stack(a), *parts)
