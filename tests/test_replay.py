"""Replay of a rollout's joint positions: the frames follow the run, bad input is refused."""

import os
import subprocess

import mujoco
import numpy as np
import pytest

from command import COMMAND
from tendonsim import replay

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_qpos_checked_against_the_model():
  m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><joint type='slide'/><geom size='.1'/></body>"
                                     "</worldbody></mujoco>")
  with pytest.raises(ValueError, match=r"qpos: must be \(frames, 1\)"):
    replay.frames(m, np.zeros((3, 2)))
  with pytest.raises(ValueError, match="frame 1 is not finite"):
    replay.frames(m, np.array([[0.0], [np.nan]]))


def test_pose_sets_positions_without_stepping():
  m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><joint type='slide' axis='1 0 0'/><geom size='.1'/>"
                                     "</body></worldbody></mujoco>")
  d = mujoco.MjData(m)
  replay.pose(m, d, [0.25])
  assert d.xpos[1, 0] == pytest.approx(0.25) and d.time == 0.0, "the body drawn where qpos puts it, no step taken"


@pytest.mark.slow
def test_replay_command_writes_a_gif_of_the_run(tmp_path):
  """`tendonsim replay` on the gripper's grasp: a GIF whose frames change as the fingers close."""
  out = tmp_path / "grip.gif"
  env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), PYTHONPATH=ROOT)
  r = subprocess.run([*COMMAND, "replay", "--mechanism", "gripper", "--seconds", "0.6",
                      "--fps", "10", "--out", str(out), "--png-dir", str(tmp_path / "png")],
                     cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
  if r.returncode == 2 and "offscreen rendering failed" in r.stderr:
    pytest.skip(f"no offscreen OpenGL here (MUJOCO_GL={env['MUJOCO_GL']}): {r.stderr.strip().splitlines()[-1]}")
  assert r.returncode == 0, r.stderr[-2000:]
  from PIL import Image
  gif = Image.open(out)
  assert gif.n_frames >= 5, f"{gif.n_frames} frames for 0.6 s at 10 fps"
  pngs = sorted((tmp_path / "png").iterdir())
  first, last = (np.asarray(Image.open(pngs[i]), float) for i in (0, -1))
  assert first.shape[2] == 3 and first.std() > 1.0, "a drawn scene, not a blank image"
  assert np.abs(first - last).mean() > 0.5, "the fingers close during the grasp: first and last frames differ"
