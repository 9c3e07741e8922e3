"""The tensegrity closed loop's setup with its two networks: trained here or restored from checkpoints.

`control_setup` is the one recipe every study uses: the estimator's networks
(`estimators`), then `jaxtensegrity.experiments.control_setup` (the T1 stiffness
model, the start state, the gains, the feedback mode).
"""

import os
import warnings

from jaxtensegrity import control, experiments
from jaxtensegrity.params import JointParams
from tendonsim.learn import checkpoint
from tendonsim.learn import tensegrity as lt
from tendonsim import progress as progress_
from tendonsim import pytree_io

MAP_NAMES = ("pose_map", "compensator")  # the checkpoints' directory (and .npz entry) names


def train_maps(p: JointParams, seed: int, settings: lt.TrainSettings = lt.TrainSettings(), *,
               pose_inputs: str = "imu", progress=None):
  """Pose map, then compensator (whose data need the pose map), on plant p. pose_inputs: "imu" (the paper's
  z = g(R)) or "imu+tension" (`learn.tensegrity.train_pose_map`). progress: a bar factory (`tendonsim.progress`),
  one bar per map. Returns (pose, comp, pose report, comp report)."""
  def epochs(bar):
    return lambda e, tl, vl: (bar.set_postfix(loss=f"{tl:.3g}"), bar.update(1))
  bar = progress_.bar(progress, total=settings.epochs, unit="epoch",
                      desc="pose map g(R)" if pose_inputs == "imu" else "pose map g(R, F_t)")
  pose, pose_rep = lt.train_pose_map(p, seed, settings, inputs=pose_inputs, progress=epochs(bar))
  bar.close()
  bar = progress_.bar(progress, total=settings.epochs, desc="compensator h(L, F_t, F^)", unit="epoch")
  comp, comp_rep = lt.train_compensator(p, p, pose, seed, settings, progress=epochs(bar))
  bar.close()
  return pose, comp, pose_rep, comp_rep


def save_maps(out_dir: str, epochs: int, pose, comp, pose_rep: dict, comp_rep: dict) -> None:
  """Checkpoints of both maps under out_dir/pose_map and out_dir/compensator, each with its report."""
  checkpoint.save(os.path.join(out_dir, "pose_map"), epochs, pose, pose.config, {"report": pose_rep})
  checkpoint.save(os.path.join(out_dir, "compensator"), epochs, comp, comp.config, {"report": comp_rep})


class OtherPlant(UserWarning):
  """Networks restored for a plant other than the one they were trained on."""


def plant_check(extras: dict, p: JointParams) -> str:
  """"" when every checkpoint's recorded plant (`plant_hash`, written at training) is p, else a sentence saying
  which were trained on another parameter set or do not record theirs. extras: {map name: checkpoint extra}."""
  here = pytree_io.content_hash(p)
  found = {name: (e.get("report") or {}).get("plant_hash") or e.get("plant_hash") for name, e in extras.items()}
  other = [f"{n} ({h})" for n, h in found.items() if h is not None and h != here]
  unknown = [n for n, h in found.items() if h is None]
  parts = ([f"trained on another parameter set: {', '.join(other)}, this plant {here}"] if other else []) + \
          ([f"no recorded plant: {', '.join(unknown)}"] if unknown else [])
  return "; ".join(parts)


def restore_maps(models: str, dtype: str | None = None, p: JointParams | None = None):
  """(pose, comp, origin) from a directory of pose_map/ and compensator/ checkpoints, or from an .npz export of
  them (`learn.checkpoint.export_npz`). origin: one line saying where they came from. With the plant p, networks
  trained on another parameter set (or not saying which) are named in origin and warned of (`OtherPlant`)."""
  if models.endswith(".npz"):
    pose, comp = checkpoint.import_npz(models, MAP_NAMES, dtype)
    extras = {name: {} for name in MAP_NAMES}
  else:
    pose, _, pose_extra = checkpoint.restore(os.path.join(models, "pose_map"), dtype=dtype)
    comp, _, comp_extra = checkpoint.restore(os.path.join(models, "compensator"), dtype=dtype)
    extras = {"pose_map": pose_extra, "compensator": comp_extra}
  inputs = {v: k for k, v in lt.POSE_INPUTS.items()}.get(pose.config.in_dim, "?")
  origin = f"restored from {models} (pose map inputs {inputs})"
  mismatch = plant_check(extras, p) if p is not None else ""
  if mismatch:
    warnings.warn(f"networks in {models}: {mismatch}", OtherPlant, stacklevel=2)
    origin += f"; {mismatch}"
  return pose, comp, origin


def estimators(p: JointParams, *, models: str | None = None, seed: int = 0, pose_inputs: str = "imu",
               dtype: str | None = None, progress=None):
  """(pose, comp, origin): restored from `models` (`restore_maps`) or else trained here on p (seeded, the small
  default size, the pose map's inputs from pose_inputs). dtype "float32" needs `models` (the networks are
  trained in float64): ValueError otherwise."""
  if models:
    return restore_maps(models, dtype, p)
  if dtype == "float32":
    raise ValueError("float32 estimators must be restored from trained checkpoints (models)")
  pose, comp, _, _ = train_maps(p, seed, lt.TrainSettings(), pose_inputs=pose_inputs, progress=progress)
  s = lt.TrainSettings()
  return pose, comp, f"trained here (seed {seed}, {s.layers} x {s.hidden}, pose map inputs {pose_inputs})"


def control_setup(p: JointParams, pose, comp, *, mode: str = "compensated", gains: control.Gains | None = None,
                  cfg: control.LoopConfig = control.LoopConfig(), t1_points: int = 21) -> control.ControlSetup:
  """The closed loop's setup on plant p (the controller's model p too) with the two trained networks."""
  nets, pose_fn, comp_fn = lt.estimator_fns(pose, comp)
  return experiments.control_setup(p, nets, pose_fn, comp_fn, mode=mode, gains=gains, cfg=cfg, t1_points=t1_points)
