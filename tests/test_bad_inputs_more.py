"""Bad inputs that need more than a file corpus (issue 29): a pipe as a parameter file, damaged and mismatched
training checkpoints, sizes cut or stated, a fit's infinite interval, an incomplete output set.

Each refusal is one line, exit status 2 through the `tendonsim` command (tests/command.py), with nothing written;
nothing here compiles a model.
"""

import os
import threading
import warnings

import numpy as np
import pytest

from command import tendonsim
from tendonsim import outputs
from tendonsim.errors import InputError, OutputExists


def _one_line(capsys, rc):
  err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip() and not ln.startswith("warning: ")]
  assert rc == 2 and len(err) == 1 and err[0].startswith("error: "), (rc, err)
  return err[0]


def test_a_pipe_as_parameter_file_is_refused_without_blocking(tmp_path, capsys):
  fifo = str(tmp_path / "p.json")
  os.mkfifo(fifo)
  result = {}
  t = threading.Thread(target=lambda: result.update(rc=tendonsim(["params", "--mechanism", "gripper", "--params", fifo])))
  t.start()
  t.join(30)
  if t.is_alive():  # unblock the reader so that the test process can end, then fail
    with open(fifo, "w"):
      pass
    pytest.fail("reading a pipe as a parameter file blocked")
  assert "not a regular file" in _one_line(capsys, result["rc"])


@pytest.fixture()
def checkpoints(tmp_path):
  """Two complete pose-map checkpoints (steps 50, 100) of a small run, as `tendonsim train` writes them."""
  from tendonsim.learn import checkpoint, nets
  from tendonsim.learn import tensegrity as lt
  x = np.random.default_rng(0).normal(size=(8, lt.POSE_INPUTS["imu"]))
  y = np.random.default_rng(1).normal(size=(8, lt.POSE_OUT))
  s = lt.TrainSettings()
  cfg = nets.NetConfig(x.shape[1], y.shape[1], hidden=s.hidden, layers=s.layers, name="pose-map")
  model = nets.make(cfg, x, y, seed=0)
  out = str(tmp_path / "run")
  for step in (50, 100):
    checkpoint.save(out, step, model, cfg, {"epochs_done": step, "inputs": "imu", "seed": 0, "settings": s.__dict__,
                                            "params": "design"})
  return out, s


def _truncate_largest(directory):
  files = [os.path.join(d, f) for d, _, fs in os.walk(directory) for f in fs]
  big = max(files, key=os.path.getsize)
  with open(big, "r+b") as fh:
    fh.truncate(os.path.getsize(big) // 2)


def test_a_damaged_newest_checkpoint_falls_back_to_the_one_before(checkpoints):
  from tendonsim.learn import checkpoint, supervised
  out, _ = checkpoints
  _truncate_largest(os.path.join(out, "step_00000100"))
  assert checkpoint.steps(out) == [50, 100], "the damaged one is still marked complete"
  with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    assert supervised.resumable(out) == 50
  assert len(w) == 1 and "step_00000100' is damaged" in str(w[0].message) and "falling back" in str(w[0].message)
  _truncate_largest(os.path.join(out, "step_00000050"))
  with pytest.raises(InputError, match="every checkpoint in .* is damaged"):
    supervised.resumable(out)


@pytest.mark.parametrize("argv, needle", [
    (["--lr", "0.1"], "--lr 0.1: the checkpoint in '{out}' was trained with --lr 0.003"),
    (["--epochs", "400"], "--epochs 400: the checkpoint in '{out}' was trained with --epochs 300"),
    (["--seed", "3"], "--seed 3: the checkpoint in '{out}' was trained with --seed 0"),
])
def test_resume_refuses_other_settings_before_any_work(checkpoints, capsys, argv, needle):
  out, _ = checkpoints
  before = sorted((d, f, os.path.getsize(os.path.join(d, f))) for d, _, fs in os.walk(out) for f in fs)
  rc = tendonsim(["train", "pose-map", "--out", out, "--resume", "--params", "design", "--no-progress", *argv])
  assert needle.format(out=out) in _one_line(capsys, rc)
  after = sorted((d, f, os.path.getsize(os.path.join(d, f))) for d, _, fs in os.walk(out) for f in fs)
  assert after == before, "a refused resume leaves the checkpoints as they were"


def test_sweep_chunk_is_cut_to_n_and_sizes_are_stated_in_help(tmp_path, capsys, monkeypatch):
  from tendonsim import limits
  assert limits.sweep_chunk(8, 60000) == 8 and limits.sweep_chunk(4096, 256) == 256
  # `tendonsim sweep` cuts the chunk before its memory check: on a machine of 8 GiB a chunk of 65536 tensegrity
  # scenarios of 600 s (~600 GiB of records) is refused, the sweep's 8 (~75 MiB) pass, and the check after it
  # (--float32 without --models) is the one that refuses
  monkeypatch.setattr(limits, "memory_bytes", lambda: 8 << 30)
  with pytest.raises(InputError, match="--chunk 65536"):
    limits.check_sweep(8, 65536, 600.0)
  rc = tendonsim(["sweep", "--mechanism", "tensegrity", "--n", "8", "--chunk", "65536", "--horizon", "600",
                  "--float32", "--out", str(tmp_path / "sw")])
  assert "--float32: for the tensegrity needs --models" in _one_line(capsys, rc) and not (tmp_path / "sw").exists()
  for argv, cap in ((["sweep"], "at most 16777216"), (["sweep"], "at most 65536"), (["sweep"], "at most 600"),
                    (["train"], "at most 100000"), (["tune"], "at most 4096"), (["design"], "at most 100000")):
    assert tendonsim(argv + (["pose-map"] if argv == ["train"] else []) + ["--help"]) == 0
    assert cap in " ".join(capsys.readouterr().out.split()), f"{argv[0]} --help does not state {cap!r}"


def test_a_fit_with_an_infinite_interval_is_an_error():
  from tendonsim.sysid import fit
  fit.check_intervals(["spring_a"], np.array([2e4]), {"ci95": np.array([np.nan])})  # unidentified: a warning
  with pytest.raises(InputError, match=r"fit spring_a: fitted 20000 \+- inf"):
    fit.check_intervals(["spring_a"], np.array([2e4]), {"ci95": np.array([np.inf])})


def test_an_incomplete_output_set_is_named_and_force_replaces_it(tmp_path):
  log = str(tmp_path / "x.csv")
  (tmp_path / "x.csv.json").write_text("{}")  # a killed run wrote the sidecar, not the CSV (written last)
  with pytest.raises(OutputExists, match=r"incomplete run \(no '.*x.csv', which is written last\)") as e:
    outputs.check_files([log, log + ".json"], force=False, marker=log)
  assert e.value.action == "replace it"
  outputs.check_files([log, log + ".json"], force=True, marker=log)
  (tmp_path / "x.csv").write_text("a\n")
  with pytest.raises(OutputExists, match=r"exists$"):
    outputs.check_files([log, log + ".json"], force=False, marker=log)


def test_an_output_that_is_an_input_is_refused_by_any_name(tmp_path):
  src = tmp_path / "p.json"
  src.write_text("{}")
  os.link(src, tmp_path / "hard.json")
  os.symlink(src, tmp_path / "soft.json")
  for name in ("p.json", "hard.json", "soft.json", "./p.json"):
    with pytest.raises(InputError, match="is the input --params"):
      outputs.check_inputs({"--params": str(src)}, [str(tmp_path / name)])
  with pytest.raises(InputError, match="holds the input --params"):
    outputs.check_inputs({"--params": str(src)}, dirs=[str(tmp_path)])
  outputs.check_inputs({"--params": str(src), "--models": None}, [str(tmp_path / "other.json")], [str(tmp_path / "d")])


@pytest.mark.parametrize("mechanism", ["tensegrity", "gripper"])
@pytest.mark.parametrize("argv, needle", [
    (["--n", "0"], "--n"),
    (["--controller", "tuned"], "NAME=PATH"),
    (["--controller", "mode1=t.json"], "is taken"),
    (["--controller", "other=OTHER"], "mechanism"),
])
def test_evaluate_refuses_bad_controllers_and_counts_before_any_work(tmp_path, capsys, mechanism, argv, needle):
  """`tendonsim evaluate`: an unknown controller name (no gain file), a built-in's name, a tune result of the other
  mechanism, N <= 0: one line naming it, exit 2, nothing written."""
  other = {"tensegrity": "gripper", "gripper": "tensegrity"}[mechanism]
  tune = tmp_path / "tune.json"
  tune.write_text('{"meta": {"mechanism": "%s"}, "held_out": {"gradient": {"gains": {}}}}' % other)
  argv = [a.replace("OTHER", str(tune)) for a in argv]
  if mechanism == "gripper" and argv[-1] == "mode1=t.json":
    argv = ["--controller", "force_loop=t.json"]
  out = tmp_path / "out"
  rc = tendonsim(["evaluate", "--mechanism", mechanism, "--out", str(out), "--no-progress", *argv])  # argparse's too
  err = _one_line(capsys, rc)
  assert needle in err, f"the error names the problem ({needle!r}): {err}"
  assert not out.exists(), "nothing written"


@pytest.mark.parametrize("argv, needle", [
    (["--n", "4", "--plants", "0"], "--plants"),
    (["--n", "4", "--plants", "5"], "--plants"),
    (["--calibration", "per-plant", "--models", "MODELS"], "--models"),
])
def test_evaluate_refuses_bad_plant_grouping_before_any_work(tmp_path, capsys, argv, needle):
  """`tendonsim evaluate --mechanism tensegrity`: a plant count outside 1..N, or per-plant calibration with restored
  networks: one line naming it, exit 2, nothing written."""
  models = tmp_path / "models"
  models.mkdir()
  argv = [a.replace("MODELS", str(models)) for a in argv]
  out = tmp_path / "out"
  rc = tendonsim(["evaluate", "--mechanism", "tensegrity", "--out", str(out), "--no-progress", *argv])
  err = _one_line(capsys, rc)
  assert needle in err, f"the error names the problem ({needle!r}): {err}"
  assert not out.exists(), "nothing written"
