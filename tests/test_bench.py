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


def test_profile_summary_counts_stream_kernels_only(tmp_path):
  """`tendonsim.traces` on a made-up trace: kernels on the GPU's stream threads are counted, the derived "XLA Ops"
  line and the host's events are not; busy time, span and per-step figures follow from them. The command that prints
  it, `python -m tendonsim.scripts.profile_summary DIR`, writes that summary and ends with 0, or with 2 where DIR
  holds no trace."""
  import gzip
  import json
  import subprocess
  import sys

  from tendonsim import traces
  ev = [{"ph": "M", "name": "process_name", "pid": 1, "args": {"name": "/device:GPU:0"}},
        {"ph": "M", "name": "process_name", "pid": 2, "args": {"name": "/host:CPU"}},
        {"ph": "M", "name": "thread_name", "pid": 1, "tid": 7, "args": {"name": "Stream #13(Compute)"}},
        {"ph": "M", "name": "thread_name", "pid": 1, "tid": 8, "args": {"name": "XLA Ops"}}]
  ev += [{"ph": "X", "pid": 1, "tid": 7, "name": "fusion_a" if k % 3 else "fusion_b", "ts": 10.0 * k, "dur": 4.0}
         for k in range(9)]  # 9 kernels of 4 us, one every 10 us: span 84 us
  ev += [{"ph": "X", "pid": 1, "tid": 8, "name": "op", "ts": 0.0, "dur": 90.0},
         {"ph": "X", "pid": 2, "tid": 1, "name": "host", "ts": 0.0, "dur": 500.0}]
  d = tmp_path / "plugins" / "profile" / "run"
  d.mkdir(parents=True)
  with gzip.open(d / "vm.trace.json.gz", "wt") as f:
    json.dump({"traceEvents": ev}, f)
  path = traces.newest(str(tmp_path))
  assert path == str(d / "vm.trace.json.gz") and traces.newest(str(tmp_path / "none")) is None
  s = traces.summarise(traces.load_events(path), steps=3)
  assert s["kernels"] == 9 and s["busy_us"] == pytest.approx(36.0) and s["span_us"] == pytest.approx(84.0)
  assert s["kernels_per_step"] == pytest.approx(3.0) and s["busy_fraction"] == pytest.approx(36.0 / 84.0)
  assert s["top"][0]["name"] == "fusion_a" and s["top"][0]["count"] == 6
  command = [sys.executable, "-m", "tendonsim.scripts.profile_summary"]
  r = subprocess.run([*command, str(tmp_path), "--steps", "3", "--out", str(tmp_path / "s.json")], capture_output=True,
                     text=True, timeout=120)
  assert r.returncode == 0 and json.loads((tmp_path / "s.json").read_text()) == {**s, "trace": path}, r.stderr
  assert subprocess.run([*command, str(tmp_path / "none")], capture_output=True, timeout=120).returncode == 2


def test_stage_profile_splits_a_pipeline_into_prefix_differences():
  """`bench stages`' arithmetic on a two-stage stand-in (no MJX): one row per stage in order, the increments adding
  up to the whole pipeline's time, each stage's work done (the pipeline's output equals the composed stages')."""
  import flax.struct
  import jax.numpy as jnp

  from tendonsim import bench
  D = flax.struct.dataclass(type("D", (), {"__annotations__": {"qvel": jnp.ndarray}}))  # `worlds` reads qvel
  d0 = D(qvel=jnp.arange(3.0))
  pipeline = [("double", lambda d: d.replace(qvel=2.0 * d.qvel)), ("sine", lambda d: d.replace(qvel=jnp.sin(d.qvel)))]
  rows = bench.stage_profile(pipeline, d0, batch=4, steps=3, reps=2)
  assert [r["stage"] for r in rows] == ["double", "sine"]
  assert abs(sum(r["us_per_world_step"] for r in rows) - rows[-1]["cumulative_us"]) < 1e-9
  assert all(r["cumulative_us"] > 0 for r in rows)


def test_the_lean_pipeline_runs_mjx_steps_stages_in_order_less_the_unused():
  from jaxtensegrity import model, params
  from tendonsim import lean
  p = params.design()
  m = model.apply_params(model.put_model(p), p)
  lean_names = [n for n, _ in lean.pipeline(m, lean.stages(m))]
  every = [n for n, _ in lean.pipeline(m, {k: True for k in lean.stages(m)} | {"sensors": False})]
  assert lean_names == ["kinematics", "com_pos", "crb", "factor_m", "velocity_inputs", "com_vel", "rne", "actuation",
                        "acceleration", "integrate"]
  assert [n for n in every if n in lean_names] == lean_names, "the same order"
  assert set(every) - set(lean_names) == {"tendon", "tendon_armature", "transmission", "passive", "tendon_bias"}
