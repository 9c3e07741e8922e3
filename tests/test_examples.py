"""The examples run as scripts and print what they claim; the README shows them exactly as they are."""

import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = ("fit_log", "sweep", "tune_gains", "train_networks", "gradient_rollout", "evaluate")


def _run(name, cwd):
  env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
  r = subprocess.run([sys.executable, os.path.join(ROOT, "examples", f"{name}.py")], cwd=cwd, env=env,
                     capture_output=True, text=True, timeout=900)
  assert r.returncode == 0, f"examples/{name}.py exited {r.returncode}:\n{r.stderr[-3000:]}"
  return r.stdout


def _numbers(line):
  return [float(v) for v in re.findall(r"[-+]?\d+\.?\d*(?:e[-+]?\d+)?", line)]


def test_fit_log(tmp_path):
  out = _run("fit_log", tmp_path)
  a = _numbers(re.search(r"fitted spring_a = (\S+)", out).group(1))[0]
  assert abs(a / 2.6e4 - 1) < 0.01, f"the fit recovers the bench's spring_a 2.6e4 within 1 %: {a}"
  assert (tmp_path / "spring.csv").exists() and (tmp_path / "spring.csv.json").exists(), "the log and its sidecar"


@pytest.mark.slow
def test_gradient_rollout(tmp_path):
  out = _run("gradient_rollout", tmp_path)
  auto, fd = (float(v) for v in re.search(r"autodiff (\S+) m, central difference (\S+) m", out).groups())
  assert auto != 0 and abs(auto - fd) <= 1e-4 * abs(fd), f"reverse mode against central difference: {auto} vs {fd}"


@pytest.mark.slow
def test_sweep(tmp_path):
  out = _run("sweep", tmp_path)
  n, diverged = (int(v) for v in re.search(r"(\d+) scenarios, (\d+) diverged", out).groups())
  assert n == 16 and diverged == 0, out
  force = float(re.search(r"median largest contact force (\S+) N", out).group(1))
  assert 0.5 < force < 50.0, f"a grasp's contact force in newtons: {force}"


@pytest.mark.slow
def test_tune_gains(tmp_path):
  out = _run("tune_gains", tmp_path)
  losses = _numbers(out.split("minibatch loss before each step:")[1])
  assert len(losses) == 3 and all(0.0 <= v < 1e3 for v in losses), f"three finite minibatch losses: {out}"
  assert "design {'kp1'" in out and "tuned {'kp1'" in out


@pytest.mark.slow
def test_train_networks(tmp_path):
  out = _run("train_networks", tmp_path)
  pose_mm = float(re.search(r"pose map: (\S+) mm", out).group(1))
  eq3, eq4 = (float(v) for v in re.search(r"(\S+) N \(Eq\. 3 alone\) -> (\S+) N", out).groups())
  assert pose_mm < 5.0, f"pose map held-out error {pose_mm} mm"
  assert eq4 < eq3, f"the compensator reduces Eq. (3)'s force error: {eq3} -> {eq4} N"
  for name in ("pose_map", "compensator"):
    assert any(d.startswith("step_") for d in os.listdir(tmp_path / "models" / name)), f"{name} checkpoint"


@pytest.mark.slow
def test_evaluate(tmp_path):
  out = _run("evaluate", tmp_path)
  rows = dict(re.findall(r"^(\w+) contact-force RMSE \(N\): (.*?) held:", out, flags=re.M))
  assert set(rows) == {"feedforward", "force_loop"}, out
  for c, v in rows.items():
    rmse = _numbers(v)
    assert len(rmse) == 4 and all(0.0 <= x < 10.0 for x in rmse), f"{c}: 4 finite RMSEs in newtons: {v}"


def _readme_blocks():
  text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
  return re.findall(r"`examples/(\w+)\.py`[^\n]*\n+```python\n(.*?)```", text, flags=re.S)


def test_readme_examples_are_the_files():
  blocks = dict(_readme_blocks())
  assert set(blocks) == set(EXAMPLES), f"README shows {sorted(blocks)}, examples/ has {sorted(EXAMPLES)}"
  for name, code in blocks.items():
    with open(os.path.join(ROOT, "examples", f"{name}.py"), encoding="utf-8") as fh:
      assert code == fh.read(), f"README's block for examples/{name}.py differs from the file"
  assert sorted(f[:-3] for f in os.listdir(os.path.join(ROOT, "examples")) if f.endswith(".py")) == sorted(EXAMPLES)
