"""Test set-up: float64 and a persistent compilation cache, switched on here and never at import; the files in
order of their cold time, slowest first, for `-n 2 --dist loadfile`."""

import os

import jax
import pytest

jax.config.update("jax_enable_x64", True)
_cache = os.environ.get("JAX_COMPILATION_CACHE_DIR") or os.path.join(
    os.path.expanduser("~"), ".cache", "tendonsim", "jax")
os.makedirs(_cache, exist_ok=True)
jax.config.update("jax_compilation_cache_dir", _cache)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


@pytest.fixture(scope="session")
def design():
  from jaxtensegrity import params
  return params.design()


# The test files by their cold time on the 2-core CPU (an empty compilation cache, each file alone; docs/results.md,
# "Test suite (2026-12-22, ...)": the per-file sums of the -n 2 run), slowest first. `-n 2 --dist loadfile` hands whole files to the two workers in
# collection order, so the longest files start first and the short ones fill in at the end (longest processing
# time first). xdist's own order, by number of tests per file, would start the 231-case bad-input corpus first and
# the 6 examples (minutes each) last. A file not listed runs after these.
COLD_ORDER = (
    "test_tensegrity_control.py", "test_gripper.py", "test_examples.py", "test_tensegrity_protocols.py",
    "test_gripper_tune.py", "test_sysid_logs.py", "test_gripper_grasp.py", "test_design.py", "test_lean.py", "test_sweep.py", "test_gripper_evaluation.py",
    "test_tensegrity_statics.py", "test_tensegrity_model.py", "test_sysid.py", "test_replay.py", "test_learn_core.py",
    "test_sysid_honesty.py", "test_sysid_plots.py", "test_crossval.py", "test_bad_inputs.py", "test_bad_inputs_more.py", "test_bench.py", "test_tensegrity_params.py",
    "test_report.py", "test_criteria.py", "test_docs_data.py", "test_param_files.py", "test_layout.py", "test_library.py", "test_tensegrity_contact.py",
    "test_tuning.py", "test_tuners.py", "test_gradient_modes.py")


def pytest_configure(config):
  if hasattr(config.option, "loadscopereorder"):  # pytest-xdist >= 3.7: keep the collection order below
    config.option.loadscopereorder = False


def pytest_collection_modifyitems(config, items):
  rank = {name: i for i, name in enumerate(COLD_ORDER)}
  items.sort(key=lambda item: rank.get(item.path.name, len(COLD_ORDER)))  # stable: each file keeps its own order
