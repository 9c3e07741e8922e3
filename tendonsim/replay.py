"""Watching a simulated run: a rollout's joint positions replayed on the MuJoCo model.

The exported MJCF alone cannot be simulated faithfully: the tendon, spring, friction and contact forces are custom
laws applied from JAX (`xfrc_applied`, `qfrc_applied`), not part of the model, so the C engine (and
`python -m mujoco.viewer`) steps it without them and it flies apart. Replay does not step the model: it sets each
frame's `qpos` from the rollout and runs only MuJoCo's position stage (`mj_fwdPosition`: kinematics and tendon
paths), so what is drawn is exactly the simulated motion.

Offscreen rendering (`frames`, `save_gif`, `save_pngs`) needs an OpenGL backend: set `MUJOCO_GL=egl` (GPU or Mesa)
or `MUJOCO_GL=osmesa` before mujoco is imported. `view` needs a display.
"""

import os
import time

import mujoco
import numpy as np


def _check(mj_model: mujoco.MjModel, qpos) -> np.ndarray:
  qpos = np.asarray(qpos, dtype=np.float64)
  if qpos.ndim != 2 or qpos.shape[1] != mj_model.nq:
    raise ValueError(f"qpos: must be (frames, {mj_model.nq}) for this model, got shape {qpos.shape}")
  if not np.all(np.isfinite(qpos)):
    bad = int(np.argmax(~np.all(np.isfinite(qpos), axis=1)))
    raise ValueError(f"qpos: frame {bad} is not finite (the rollout diverged)")
  return qpos


def pose(mj_model: mujoco.MjModel, d: mujoco.MjData, q) -> None:
  """Writes q into d and computes the positions that drawing needs (bodies, sites, tendon paths)."""
  d.qpos[:] = q
  mujoco.mj_fwdPosition(mj_model, d)


def frames(mj_model: mujoco.MjModel, qpos, width: int = 480, height: int = 360, camera=-1,
           every: int = 1) -> np.ndarray:
  """RGB images of every `every`-th frame of qpos (frames, nq): (n, height, width, 3) uint8.

  camera: a camera name or id of the model, or -1 for the free camera, aimed at the model's centre.
  """
  qpos = _check(mj_model, qpos)[::every]
  d = mujoco.MjData(mj_model)
  cam = mujoco.MjvCamera()
  if camera == -1:
    mujoco.mjv_defaultFreeCamera(mj_model, cam)
  out = np.empty((len(qpos), height, width, 3), np.uint8)
  renderer = mujoco.Renderer(mj_model, height, width)
  try:
    for i, q in enumerate(qpos):
      pose(mj_model, d, q)
      renderer.update_scene(d, camera=cam if camera == -1 else camera)
      out[i] = renderer.render()
  finally:
    renderer.close()
  return out


def save_gif(path: str, images: np.ndarray, fps: float) -> str:
  """An animated GIF of images (n, h, w, 3) at fps frames per second."""
  from PIL import Image
  pics = [Image.fromarray(im) for im in images]
  pics[0].save(path, save_all=True, append_images=pics[1:], duration=max(1, round(1000 / fps)), loop=0)
  return path


def save_pngs(directory: str, images: np.ndarray) -> list[str]:
  """One PNG per image, frame_00000.png ... in directory."""
  from PIL import Image
  os.makedirs(directory, exist_ok=True)
  paths = [os.path.join(directory, f"frame_{i:05d}.png") for i in range(len(images))]
  for im, path in zip(images, paths):
    Image.fromarray(im).save(path)
  return paths


def view(mj_model: mujoco.MjModel, qpos, dt: float, loop: bool = False) -> None:
  """Plays qpos (frames, nq), one frame every dt seconds, in MuJoCo's interactive viewer (needs a display)."""
  import mujoco.viewer
  qpos = _check(mj_model, qpos)
  d = mujoco.MjData(mj_model)
  with mujoco.viewer.launch_passive(mj_model, d) as v:
    while v.is_running():
      for q in qpos:
        if not v.is_running():
          return
        t0 = time.perf_counter()
        pose(mj_model, d, q)
        v.sync()
        time.sleep(max(0.0, dt - (time.perf_counter() - t0)))
      if not loop:
        return
