"""The sweep runner on the gripper: diverging rows stay apart, sharding over host devices, resume after an interruption,
and the float32 path against float64."""

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgripper import model, params
from jaxgripper import scenarios as gscen
from tendonsim import sweep
from tendonsim.errors import InputError

HORIZON = 0.4  # s: 0.2 s grasp, 0.2 s hold with the pulse
N, CHUNK = 6, 3
BAD = [1, 4]  # one row in each chunk
CONFIG = {"test": "tests/test_sweep.py", "horizon_s": HORIZON}
# float32 vs float64, largest differences measured on these 6 scenarios (0.4 s): 1.8e-5 N, 1.1e-3 rad (q2 while
# the fingers snap shut after the object drops), 1.1e-6 m, 6e-9 s. On 512 scenarios of the 3.5 s run the flags agree
# everywhere, but rows where a finger snaps off the object differ after it (up to 5 N): see jaxgripper/scenarios.py
F32_ATOL = {"N": 1e-3, "rad": 5e-3, "m": 1e-5, "s": 1e-6}
F32_RTOL = 5e-3

SUBPROCESS = r"""
import json, os, sys
import jax
import numpy as np
jax.config.update("jax_enable_x64", sys.argv[2] == "float64")
cache = (os.environ.get("JAX_COMPILATION_CACHE_DIR")
         or os.path.join(os.path.expanduser("~"), ".cache", "tendonsim", "jax"))
jax.config.update("jax_compilation_cache_dir", cache)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
from jaxgripper import model, params, scenarios as gscen
from tendonsim import sweep
horizon, n, chunk = float(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
base = gscen.base_params(params.design())
m = model.put_model(base)
scen = gscen.scenarios(jax.random.PRNGKey(0), n, base, horizon)
rows, info = sweep.execute(lambda s: gscen.run_one(base, m, s, horizon), scen, chunk=chunk, out_dir=None, config={},
                           in_axes=gscen.IN_AXES)
np.savez(sys.argv[1], **rows)
print("INFO " + json.dumps({"devices": info.devices, "chunk": info.chunk, "x64": jax.config.jax_enable_x64}))
"""


def _subprocess(tmp_path, dtype, devices):
  """Runs the same sweep in a fresh process (XLA_FLAGS and x64 must be set before JAX starts)."""
  out = tmp_path / f"rows_{dtype}_{devices}.npz"
  env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}", JAX_PLATFORMS="cpu")
  res = subprocess.run([sys.executable, "-c", SUBPROCESS, str(out), dtype, str(HORIZON), str(N), str(CHUNK)],
                       env=env, capture_output=True, text=True, timeout=600)
  assert res.returncode == 0, res.stderr[-3000:]
  info = json.loads([ln for ln in res.stdout.splitlines() if ln.startswith("INFO ")][-1][5:])
  with np.load(out) as z:
    return {k: z[k] for k in z.files}, info


@pytest.fixture(scope="module")
def gripper():
  base = gscen.base_params(params.design())
  m = model.put_model(base)
  fn = lambda s: gscen.run_one(base, m, s, HORIZON)  # one function object: one compilation for the module
  return fn, gscen.scenarios(jax.random.PRNGKey(0), N, base, HORIZON)


@pytest.fixture(scope="module")
def clean(gripper, tmp_path_factory):
  fn, scen = gripper
  rows = sweep.run(fn, scen, chunk=CHUNK, out_dir=str(tmp_path_factory.mktemp("clean")), config=CONFIG,
                   in_axes=gscen.IN_AXES)
  assert not rows["diverged"].any(), f"the clean batch must not diverge: {rows['diverged']}"
  return rows


def test_scenarios_are_seeded_and_in_range(gripper):
  fn, scen = gripper
  base = gscen.base_params(params.design())
  again = gscen.scenarios(jax.random.PRNGKey(0), N, base, HORIZON)
  other = gscen.scenarios(jax.random.PRNGKey(1), N, base, HORIZON)
  for k in gscen.RANGES:
    np.testing.assert_array_equal(np.asarray(getattr(again, k)), np.asarray(getattr(scen, k)), err_msg=f"{k}: same key")
    assert not np.array_equal(np.asarray(getattr(other, k)), np.asarray(getattr(scen, k))), f"{k}: another key"
  big = gscen.scenarios(jax.random.PRNGKey(2), 2000, base)
  d, x = np.asarray(big.diameter), np.asarray(big.offset)
  assert 0.025 <= d.min() and d.max() <= 0.065, "diameter 25-65 mm"
  assert 0.1 <= float(big.mass.min()) and float(big.mass.max()) <= 0.4, "mass 100-400 g"
  assert np.all(np.abs(x) + 0.5 * d <= gscen.centre_clearance(base) - gscen.CLEARANCE_MARGIN + 1e-9), \
      "every placement starts clear of the fingers"
  assert np.all(np.asarray(big.pulse_start) >= gscen.grasp_time(gscen.HORIZON_S)), "the pulse comes after release"


def test_diverging_rows_are_flagged_and_leave_the_others_bit_identical(gripper, clean):
  fn, scen = gripper
  bad = scen.replace(pulse_force=scen.pulse_force.at[BAD[0]].set(jnp.nan),  # NaN parameter
                     mass=scen.mass.at[BAD[1]].set(1e-9))  # absurd: the fixture's 1e4 N/m makes explicit Euler explode
  got = sweep.run(fn, bad, chunk=CHUNK, out_dir=None, config={}, in_axes=gscen.IN_AXES)
  assert got["diverged"].tolist() == [i in BAD for i in range(N)], f"flagged rows: {got['diverged']}"
  assert got["cause"][BAD].tolist() == [4] * len(BAD), f"diverged rows' cause: {got['cause']}"
  assert np.array_equal(clean["cause"] == 0, ~clean["grasp_lost"].astype(bool)), "a cause on every lost row only"
  keep = np.setdiff1d(np.arange(N), BAD)
  for k in clean:
    np.testing.assert_array_equal(got[k][keep], clean[k][keep], err_msg=f"'{k}' of a healthy row changed")
  s = sweep.summary(got)
  assert s["diverged"] == len(BAD) and s["count"] == N
  want = sweep.summary({k: v[keep] for k, v in clean.items()})
  assert s["metrics"] == want["metrics"], "summary statistics use the healthy rows only"
  assert all(np.isfinite(v).all() for st in s["metrics"].values() for v in st.values()), "no NaN in the summary"


@pytest.mark.slow
def test_sharded_over_four_host_devices_equals_one_device(clean, tmp_path):
  rows, info = _subprocess(tmp_path, "float64", 4)
  assert len(info["devices"]) == 4 and info["chunk"] == 8, f"4 CPU devices, chunk 3 rounded up to 2 per device: {info}"
  assert list(rows) == list(clean), "same metrics in the same order"
  for k in clean:  # a row does not depend on the chunk size or the device it lands on: flags and causes equal,
    # values to rounding (XLA compiles each batch shape apart and may order a reduction differently; the
    # bristle friction's clip corners pass such last-bit differences on, 1e-14 relative seen)
    err = f"'{k}': sharded over 4 devices (one chunk of 8) vs 1 device (two chunks of 3)"
    if np.asarray(clean[k]).dtype.kind in "biu":
      np.testing.assert_array_equal(rows[k], clean[k], err_msg=err)
    else:
      np.testing.assert_allclose(rows[k], clean[k], rtol=1e-10, atol=1e-13, err_msg=err)


@pytest.mark.slow
def test_float32_agrees_with_float64(clean, tmp_path):
  rows, info = _subprocess(tmp_path, "float32", 1)
  assert not info["x64"] and rows["max_contact_force"].dtype == np.float32
  for k in gscen.RANGES:
    np.testing.assert_array_equal(rows[k].astype(np.float64), clean[k], err_msg=f"scenario '{k}': drawn in float32")
  for k in ("grasp_lost", "diverged"):
    np.testing.assert_array_equal(rows[k], clean[k], err_msg=k)
  for k in ("max_contact_force", "grasp_force", "final_force_error", "time_to_loss", "max_displacement",
            "q2_deviation"):
    np.testing.assert_allclose(rows[k].astype(np.float64), clean[k], rtol=F32_RTOL, atol=F32_ATOL[gscen.UNITS[k]],
                               err_msg=f"'{k}' ({gscen.UNITS[k]}): float32 vs float64")


def test_interrupted_sweep_resumes_to_the_same_table(gripper, clean, tmp_path):
  fn, scen = gripper
  out = str(tmp_path / "sweep")

  def stop(done, total, elapsed):
    raise KeyboardInterrupt

  with pytest.raises(KeyboardInterrupt):
    sweep.run(fn, scen, chunk=CHUNK, out_dir=out, config=CONFIG, progress=stop, in_axes=gscen.IN_AXES)
  assert sorted(os.listdir(os.path.join(out, "chunks"))) == ["chunk_00000.npz"], "the first chunk is kept, whole"
  seen = []
  resumed, info = sweep.execute(fn, scen, chunk=CHUNK, out_dir=out, config=CONFIG,
                                progress=lambda d, n, e: seen.append(d), in_axes=gscen.IN_AXES)
  assert (info.loaded, info.computed, seen) == (CHUNK, N - CHUNK, [CHUNK, N]), "chunk 0 loaded, not recomputed"
  a, b = str(tmp_path / "uninterrupted.csv"), str(tmp_path / "resumed.csv")
  sweep.write_table(a, {"scenario": np.arange(N), **clean})
  sweep.write_table(b, {"scenario": np.arange(N), **resumed})
  assert open(a, "rb").read() == open(b, "rb").read(), "resumed CSV is byte-identical to the uninterrupted one"
  with pytest.raises(InputError, match="exists"):
    sweep.write_table(a, clean)

  _, info = sweep.execute(fn, scen, chunk=CHUNK, out_dir=out, config=CONFIG, in_axes=gscen.IN_AXES)
  assert (info.loaded, info.computed) == (N, 0), "a finished sweep is only loaded"
  with pytest.raises(InputError, match="holds a different sweep.*config_hash") as e:
    sweep.run(fn, scen, chunk=CHUNK, out_dir=out, config=dict(CONFIG, horizon_s=1.0), in_axes=gscen.IN_AXES)
  assert "\n" not in str(e.value), "one-line message"
  _, info = sweep.execute(fn, scen, chunk=CHUNK, out_dir=out, config=dict(CONFIG, horizon_s=1.0),
                          in_axes=gscen.IN_AXES, overwrite=True)
  assert (info.loaded, info.computed) == (0, N), "overwrite starts afresh"


def test_altered_chunk_is_recomputed_and_said(gripper, clean, tmp_path):
  fn, scen = gripper
  out = str(tmp_path / "sweep")
  sweep.run(fn, scen, chunk=CHUNK, out_dir=out, config=CONFIG, in_axes=gscen.IN_AXES)
  path = os.path.join(out, "chunks", "chunk_00000.npz")
  with np.load(path) as z:
    doc = {k: z[k] for k in z.files}
  name = next(k for k in doc if k != sweep.CONTENT and doc[k].dtype.kind == "f")
  doc[name] = doc[name] + 1.0  # well-formed, plausible, not this sweep's numbers; the old hash kept
  with open(path, "wb") as fh:
    np.savez(fh, **doc)
  rows, info = sweep.execute(fn, scen, chunk=CHUNK, out_dir=out, config=CONFIG, in_axes=gscen.IN_AXES)
  assert info.recomputed_chunks == [0] and (info.loaded, info.computed) == (N - CHUNK, CHUNK)
  np.testing.assert_array_equal(rows[name], clean[name])


def test_labelled_ranges():
  lab = sweep.labelled_ranges(gscen.RANGES, gscen.RANGE_UNITS)
  assert lab["offset"]["unit"].startswith("1 (fraction") and lab["diameter"] == {"lo": 0.025, "hi": 0.065, "unit": "m"}
  from jaxtensegrity import scenarios
  assert set(sweep.labelled_ranges(scenarios.RANGES, scenarios.RANGE_UNITS)) == set(scenarios.RANGES)
