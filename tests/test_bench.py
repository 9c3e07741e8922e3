"""The benchmark's C baselines (`scripts/bench_sweep.py`): the gripper's MJCF with native stand-ins is the MJX
model's size with no constraint rows, its springs and joint terms act, and `mujoco.rollout` steps it finitely."""

import mujoco
import numpy as np
import pytest

from jaxgripper import benchmark, model, params, scenarios
from tendonsim import bench


@pytest.fixture(scope="module")
def native():
  p = scenarios.base_params(params.calibrated())
  return p, mujoco.MjModel.from_xml_string(benchmark.native_mjcf(p))


def test_native_gripper_matches_the_mjx_model_and_has_no_constraint_rows(native):
  p, mj = native
  ref = model.mj_model(p)
  assert (mj.nq, mj.nv, mj.nu, mj.na, mj.ntendon) == (ref.nq, ref.nv, ref.nu, ref.na, ref.ntendon)
  d = mujoco.MjData(mj)
  mujoco.mj_forward(mj, d)
  assert d.nefc == 0
  carriers = [mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_TENDON, f"carrier{i + 1}") for i in range(3)]
  assert np.all(mj.tendon_stiffness[carriers] > 0) and np.all(mj.jnt_stiffness > 0) and np.all(mj.dof_damping > 0)
  # the springs carry the start's co-contraction: the carriers pull at q = 0 (spring 3 twice springs 1, 2)
  f = -mj.tendon_stiffness[carriers] * (d.ten_length[carriers] - mj.tendon_lengthspring[carriers, 1])
  assert np.all(f < 0) and f[2] == pytest.approx(2 * f[0], rel=0.05)


def test_rollout_rate_steps_the_native_gripper_finitely(native):
  _, mj = native
  row = bench.rollout_rate(mj, 4, 50, 2)
  assert row["finite"] and row["batch"] == 4 and row["steps"] == 50 and row["world_steps_per_s"] > 0
