"""The joint paper's two networks, trained on simulator data (paper §2.2-2.3).

pose map   z = g(R): IMU Euler angles -> holder position, from the locked-modulator
           two-step sampling (`jaxtensegrity.datasets.pose_samples`, 1953 pairs).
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
from learn import nets, train

POSE_IN, POSE_OUT = 3, 3
COMP_IN, COMP_OUT = 19, 3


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


def fit_map(name: str, x, y, settings: TrainSettings, seed: int, progress=None):
  """A fresh network of the settings' size, normalised on (x, y), trained on them; (model, history)."""
  cfg = nets.NetConfig(in_dim=x.shape[1], out_dim=y.shape[1], hidden=settings.hidden, layers=settings.layers,
                       activation=settings.activation, name=name)
  model = nets.make(cfg, x, y, seed=seed)
  hist = train.fit(model, x, y, epochs=settings.epochs, batch_size=settings.batch_size, lr=settings.lr,
                   seed=seed, weight_decay=settings.weight_decay, progress=progress)
  return model, hist


def _jit_pose_samples(p, n):
  return jax.jit(lambda k: datasets.pose_samples(p, k, n))


def pose_dataset(p: JointParams, seed: int, n: int = datasets.POSE_SAMPLES) -> datasets.PoseData:
  d = _jit_pose_samples(p, n)(jax.random.PRNGKey(seed))
  return jax.tree.map(np.asarray, d)


def train_pose_map(p: JointParams, seed: int, settings: TrainSettings = TrainSettings(), data=None,
                   progress=None):
  """Trains g on (IMU, EM) readings; reports the held-out error against the true holder position.

  Returns (model, report) with report in metres.
  """
  data = pose_dataset(p, seed) if data is None else data
  ok = data.ok
  x, y = data.euler[ok], data.z[ok]
  model, hist = fit_map("pose_map", x, y, settings, seed, progress)
  val = np.asarray(hist["val_indices"], dtype=int)
  truth = train.evaluate(model, data.euler[ok][val], data.z_true[ok][val])
  err = np.linalg.norm(np.asarray(model(jnp.asarray(data.euler[ok][val]))) - data.z_true[ok][val], axis=1)
  report = {"samples": int(ok.sum()), "collapsed": int((~ok).sum()), "held_out": int(val.size),
            "held_out_rmse_3d_m": float(np.sqrt(np.mean(err ** 2))), "held_out_max_3d_m": float(err.max()),
            "held_out_vs_truth": truth, "final_train_loss": hist["train_loss"][-1],
            "final_val_loss": hist["val_loss"][-1], "settings": dataclasses.asdict(settings)}
  return model, report


def pose_fn_of(model):
  """(pose_fn, params) for the closed loop: pose_fn(params, euler) -> z."""
  apply, params, rest = nets.split(model)
  return (lambda prm, e: apply(prm[0], prm[1], e)), (params, rest)


def load_dataset(p: JointParams, p_ctrl: JointParams, pose_model, seed: int, repeats: int = 2,
                 tensions=datasets.LOAD_TENSIONS) -> datasets.LoadData:
  pose_fn, pose_params = pose_fn_of(pose_model)
  T, F = datasets.load_grid(tensions, repeats=repeats)
  run = jax.jit(lambda k, prm: datasets.load_samples(p, p_ctrl, k, lambda e: pose_fn(prm, e), T, F))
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
  report = {"samples": int(ok.sum()), "collapsed": int((~ok).sum()), "held_out": int(val.size),
            "eq3_force_error_rms_N": float(np.sqrt(np.mean(raw ** 2))),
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
