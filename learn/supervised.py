"""Supervised training of one of the joint's networks with resumable checkpoints (`tendonsim train`).

The pose map learns the holder position from the IMU (or the IMU and the tension readings) on the
locked-modulator samples; the compensator learns Eq. (4)'s F_tilde on static loads, its inputs from a trained
pose map (`learn.tensegrity`). Checkpoints (orbax, `learn.checkpoint`) are written every `save_every` epochs
with the optimiser state, so a run resumes where it stopped.
"""

import dataclasses
import warnings

import jax.numpy as jnp
import numpy as np

from jaxtensegrity.params import JointParams
from tendonsim.learn import checkpoint, nets, train
from tendonsim.learn import tensegrity as learn_tensegrity
from tendonsim import progress as progress_
from tendonsim import pytree_io
from tendonsim.errors import InputError

# what a training run writes in its directory (`tendonsim train --out`): the checkpoints, their temporaries, the
# reports of the supervised and the end-to-end runs; `--force` removes these only (`tendonsim.outputs.clear_owned`)
OWNED = ("step_*", ".tmp*", "report.json", "end_to_end.json", "end_to_end.png")

@dataclasses.dataclass(frozen=True)
class Job:
  """One supervised run: which network, on what data, where its checkpoints go."""

  network: str  # "pose-map" or "compensator"
  out: str  # checkpoint directory
  seed: int = 0
  settings: learn_tensegrity.TrainSettings = learn_tensegrity.TrainSettings()
  inputs: str = "imu"  # pose map: "imu" or "imu+tension" (`learn.tensegrity.POSE_INPUTS`)
  pose_map: str | None = None  # compensator: the trained pose map's checkpoint directory
  save_every: int = 50  # epochs between checkpoints
  resume: bool = False  # continue from the newest checkpoint in out


def data(p: JointParams, job: Job):
  """(x, y, in_dim, out_dim, truth of the held-out error or None) of the job's network on plant p."""
  if job.network == "pose-map":
    d, x, _ = learn_tensegrity.pose_training_data(p, job.seed, job.inputs)
    return x[d.ok], d.z[d.ok], learn_tensegrity.POSE_INPUTS[job.inputs], learn_tensegrity.POSE_OUT, d.z_true[d.ok]
  pose, _, _ = checkpoint.restore(job.pose_map)
  d = learn_tensegrity.load_dataset(p, p, pose, job.seed)
  return d.features[d.ok], d.target[d.ok], learn_tensegrity.COMP_IN, learn_tensegrity.COMP_OUT, None


def resumable(out: str) -> int | None:
  """The checkpoint step in `out` a resume continues from: the newest that reads back, each newer damaged one
  skipped with a one-line warning (`checkpoint.newest_readable`); None if there is none, an InputError if
  every one is damaged."""
  step, skipped = checkpoint.newest_readable(out)
  if step is None and skipped:
    raise InputError(f"--resume: every checkpoint in '{out}' is damaged ({skipped[0]}); start over with --force "
                     "(without --resume)")
  for line in skipped:
    warnings.warn(line, stacklevel=2)
  return step


SETTING_FLAGS = {"epochs": "--epochs", "lr": "--lr", "weight_decay": None, "batch_size": None, "activation": None}


def check_resume(job: Job) -> int | None:
  """The step a resume continues from (`resumable`), None if there is none. It continues the checkpoint's own
  run: the same pose-map inputs, network size, optimiser settings and seed (`train.fit`'s condition for
  continuing bit for bit); else a one-line InputError naming the option."""
  step = resumable(job.out)
  if step is None:
    return None
  cfg, extra = checkpoint.describe(job.out, step)
  s, where = job.settings, f"the checkpoint in '{job.out}'"
  if job.network == "pose-map" and extra.get("inputs", "imu") != job.inputs:
    raise InputError(f"--inputs {job.inputs}: {where} was trained with --inputs {extra.get('inputs', 'imu')}; "
                     "resume with that, or start over with --force (without --resume)")
  if (cfg.hidden, cfg.layers) != (s.hidden, s.layers):
    raise InputError(f"--resume: {where} has {cfg.layers} hidden layers of {cfg.hidden}, these settings {s.layers} "
                     f"of {s.hidden} (--paper-size); resume with the same, or start over with --force (without --resume)")
  old = extra.get("settings") or {}
  for name, flag in SETTING_FLAGS.items():
    if name in old and old[name] != getattr(s, name):
      shown = f"{flag} {getattr(s, name)}" if flag else f"--resume: {name} {getattr(s, name)}"
      raise InputError(f"{shown}: {where} was trained with {flag or name} {old[name]}; a resumed run keeps its settings "
                       "(resume with the same, or start over with --force, without --resume)")
  if "seed" in extra and extra["seed"] != job.seed:
    raise InputError(f"--seed {job.seed}: {where} was trained with --seed {extra['seed']}; a resumed run keeps "
                     "its seed")
  return step


def run(p: JointParams, job: Job, meta: dict, progress=None):
  """Trains (or resumes) the job's network on plant p; checkpoints carry meta. Returns (model, report,
  epoch resumed from)."""
  last = check_resume(job) if job.resume else None  # before any work
  x, y, in_dim, out_dim, truth = data(p, job)
  meta = {**meta, "plant_hash": pytree_io.content_hash(p)}  # `learn.setup.restore_maps` compares it
  s = job.settings
  cfg = nets.NetConfig(in_dim=in_dim, out_dim=out_dim, hidden=s.hidden, layers=s.layers, activation=s.activation,
                       name=job.network)
  model = nets.make(cfg, x, y, seed=job.seed)
  start, opt_state = 0, None
  if last is not None:
    model, _, extra = checkpoint.restore(job.out, last)
    opt_state = checkpoint.restore_opt_state(job.out, last)
    start = int(extra["epochs_done"])

  def on_epoch(epoch, state):
    done = epoch + 1
    if done % job.save_every == 0 or done == s.epochs:
      checkpoint.save(job.out, done, model, cfg, {"epochs_done": done, **meta}, opt_state=state)

  bar = progress_.bar(progress, total=s.epochs, initial=start, desc=f"train {job.network}", unit="epoch")
  try:
    hist = train.fit(model, x, y, train.FitOptions(s.epochs, s.batch_size, s.lr, job.seed, weight_decay=s.weight_decay),
                     opt_state=opt_state, start_epoch=start, on_epoch=on_epoch,
                     progress=lambda e, tl, vl: (bar.set_postfix(loss=f"{tl:.4g}", val=f"{vl:.4g}"), bar.update(1)))
  finally:
    bar.close()
  val = np.asarray(hist["val_indices"], dtype=int)
  if truth is not None:  # the pose map against the true holder position, not the noisy EM reading
    err = np.linalg.norm(np.asarray(model(jnp.asarray(x[val]))) - truth[val], axis=1)
    metrics = {"held_out_rmse_3d_m": float(np.sqrt(np.mean(err ** 2))), "held_out_max_3d_m": float(err.max())}
  else:
    metrics = train.evaluate(model, x[val], y[val])
  report = {**meta, "network": job.network, "samples": int(x.shape[0]), "held_out": int(val.size),
            "metrics": metrics, "final_train_loss": hist["train_loss"][-1] if hist["train_loss"] else None}
  return model, report, start
