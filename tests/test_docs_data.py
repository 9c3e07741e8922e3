"""docs/data's files say where they come from (`produced_by`), and docs/data/INDEX.md says which are current: a file
whose producers changed since its commit is listed as historical with its date, or the test fails."""

import json
import os
import re
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = os.path.join(ROOT, "docs", "data")
FIELDS = ("command", "modules", "commit", "date", "inputs", "inputs_hash", "recorded")


def _index():
  """INDEX.md's table: {file: {"command", "commit", "date", "status"}}."""
  rows = {}
  with open(os.path.join(DATA, "INDEX.md"), encoding="utf-8") as f:
    for line in f:
      m = re.match(r"\| `([^`]+\.json)` \| `(.+?)` \| (.*?) \| (\w+) \| (\d{4}-\d{2}-\d{2}) \| ([^|]+) \|", line)
      if m:
        rows[m[1]] = {"command": m[2], "commit": m[4], "date": m[5], "status": m[6].strip()}
  return rows


@pytest.fixture(scope="module")
def files():
  out = {}
  for name in sorted(os.listdir(DATA)):
    if name.endswith(".json"):
      with open(os.path.join(DATA, name), encoding="utf-8") as f:
        out[name] = json.load(f)
  return out


def _git(*args):
  try:
    return subprocess.run(["git", "-C", ROOT, *args], capture_output=True, text=True, timeout=30)
  except (OSError, subprocess.SubprocessError):
    return None


def _command_exists(command: str) -> bool:
  """The producer's entry point is still there: a `tendonsim` subcommand, a `python -m tendonsim.scripts.X` module
  or a scripts/ shell script."""
  m = re.match(r"tendonsim (\w+)", command)
  if m:
    sources = "".join(open(os.path.join(ROOT, "scripts", n), encoding="utf-8").read()
                      for n in os.listdir(os.path.join(ROOT, "scripts")) if n.endswith(".py"))
    return re.search(r'add_parser\("%s"' % m[1], sources) is not None
  m = re.match(r"python -m tendonsim\.scripts\.(\w+)", command)
  if m:
    return os.path.exists(os.path.join(ROOT, "scripts", m[1] + ".py"))
  m = re.match(r"(scripts/[\w.]+\.sh)", command)
  return bool(m) and os.path.exists(os.path.join(ROOT, m[1]))


def test_every_file_says_where_it_comes_from(files):
  index = _index()
  assert set(index) == set(files), f"INDEX.md and docs/data differ: {sorted(set(index) ^ set(files))}"
  for name, doc in files.items():
    rec = doc.get("produced_by")
    assert isinstance(rec, dict) and all(rec.get(k) not in (None, "", []) for k in FIELDS), \
        f"{name}: produced_by lacks {[k for k in FIELDS if not (rec or {}).get(k)]}"
    assert re.fullmatch(r"[0-9a-f]{7,40}", rec["commit"]), f"{name}: commit {rec['commit']!r}"
    row = index[name]
    assert (row["command"], row["commit"], row["date"]) == (rec["command"], rec["commit"], rec["date"]), \
        f"{name}: INDEX.md says {row}, the file {rec['command']!r} at {rec['commit']} on {rec['date']}"
    assert row["status"] == "current" or re.fullmatch(r"historical \(\d{4}-\d{2}-\d{2}\)", row["status"]), \
        f"{name}: status {row['status']!r}: current, or historical (YYYY-MM-DD)"


def test_a_current_file_is_what_its_producer_now_makes(files):
  """A current file's command and modules exist and the modules are unchanged since its commit (git)."""
  index = _index()
  head = _git("rev-parse", "HEAD")
  if head is None or head.returncode != 0:
    pytest.skip("not a git checkout: the producers' history cannot be read")
  current = [n for n in files if index[n]["status"] == "current"]
  assert current, "no current file in docs/data"
  for name in files:
    rec = files[name]["produced_by"]
    missing = [m for m in rec["modules"] if not os.path.exists(os.path.join(ROOT, m))]
    if index[name]["status"] != "current":
      continue
    assert not missing and _command_exists(rec["command"]), \
        f"{name}: producer {rec['command']!r} / {missing} no longer exists; rerun it or list it as historical"
    if _git("cat-file", "-e", rec["commit"] + "^{commit}").returncode != 0:
      pytest.skip(f"commit {rec['commit']} not in this clone's history")
    diff = _git("diff", "--quiet", rec["commit"], "HEAD", "--", *rec["modules"])
    assert diff.returncode == 0, (f"{name}: {', '.join(rec['modules'])} changed since {rec['commit']}: rerun "
                                  f"{rec['command']!r} or mark it historical in docs/data/INDEX.md with its date")
