"""Supervised training of one of the joint's networks with resumable checkpoints (`tendonsim train`).

The pose map learns the holder position from the IMU (or the IMU and the tension readings) on the
locked-modulator samples; the compensator learns Eq. (4)'s F_tilde on static loads, its inputs from a trained
pose map (`learn.tensegrity`). Checkpoints (orbax, `learn.checkpoint`) are written every `save_every` epochs
with the optimiser state, so a run resumes where it stopped.
"""

import dataclasses

import jax.numpy as jnp
import numpy as np

from jaxtensegrity.params import JointParams
from tendonsim.learn import checkpoint, nets, train
from tendonsim.learn import tensegrity as lt
from tendonsim import progress as progress_
from tendonsim import pytree_io


@dataclasses.dataclass(frozen=True)
class Job:
  """One supervised run: which network, on what data, where its checkpoints go."""

  network: str  # "pose-map" or "compensator"
  out: str  # checkpoint directory
  seed: int = 0
  settings: lt.TrainSettings = lt.TrainSettings()
  inputs: str = "imu"  # pose map: "imu" or "imu+tension" (`learn.tensegrity.POSE_INPUTS`)
  pose_map: str | None = None  # compensator: the trained pose map's checkpoint directory
  save_every: int = 50  # epochs between checkpoints
  resume: bool = False  # continue from the newest checkpoint in out


def data(p: JointParams, job: Job):
  """(x, y, in_dim, out_dim, truth of the held-out error or None) of the job's network on plant p."""
  if job.network == "pose-map":
    d, x, _ = lt.pose_training_data(p, job.seed, job.inputs)
    return x[d.ok], d.z[d.ok], lt.POSE_INPUTS[job.inputs], lt.POSE_OUT, d.z_true[d.ok]
  pose, _, _ = checkpoint.restore(job.pose_map)
  d = lt.load_dataset(p, p, pose, job.seed)
  return d.features[d.ok], d.target[d.ok], lt.COMP_IN, lt.COMP_OUT, None


def run(p: JointParams, job: Job, meta: dict, progress=None):
  """Trains (or resumes) the job's network on plant p; checkpoints carry meta. Returns (model, report,
  epoch resumed from)."""
  x, y, in_dim, out_dim, truth = data(p, job)
  meta = {**meta, "plant_hash": pytree_io.content_hash(p)}  # `learn.setup.restore_maps` compares it
  s = job.settings
  cfg = nets.NetConfig(in_dim=in_dim, out_dim=out_dim, hidden=s.hidden, layers=s.layers, activation=s.activation,
                       name=job.network)
  model = nets.make(cfg, x, y, seed=job.seed)
  start, opt_state = 0, None
  last = checkpoint.latest(job.out) if job.resume else None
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
    hist = train.fit(model, x, y, epochs=s.epochs, batch_size=s.batch_size, lr=s.lr, seed=job.seed,
                     weight_decay=s.weight_decay, opt_state=opt_state, start_epoch=start, on_epoch=on_epoch,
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
