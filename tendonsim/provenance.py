"""Where a result file comes from: the command and the source files that produce it, the commit, the date and a
hash of its inputs (parameters, options, seed), as one JSON-ready dict (`produced_by`).

docs/data's files carry it under "produced_by"; docs/data/INDEX.md lists them, current or historical.
"""

import datetime
import hashlib
import json
import os
import subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def inputs_hash(inputs: dict) -> str:
  """A short, stable hash of the inputs (a JSON-ready dict: parameter set or its hash, options, seed)."""
  blob = json.dumps(inputs, sort_keys=True, separators=(",", ":"), default=str)
  return hashlib.sha256(blob.encode()).hexdigest()[:16]


def git_commit(root: str = ROOT) -> str:
  """The checkout's short commit, with "+dirty" where the working tree differs from it; "unknown" without git."""
  try:
    head = subprocess.run(["git", "-C", root, "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                          timeout=5).stdout.strip()
    dirty = subprocess.run(["git", "-C", root, "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                           text=True, timeout=5).stdout.strip()
  except (OSError, subprocess.SubprocessError):
    return "unknown"
  return (head + "+dirty" if dirty else head) if head else "unknown"


def produced_by(command: str, modules: list[str], inputs: dict, commit: str | None = None,
                date: str | None = None, recorded: str = "by the producer") -> dict:
  """The record a result file carries: command, modules (source files relative to the repository root), commit,
  date (UTC, YYYY-MM-DD), inputs and their hash, and how the record was made."""
  return {"command": command, "modules": list(modules), "commit": commit or git_commit(),
          "date": date or datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d"),
          "inputs": inputs, "inputs_hash": inputs_hash(inputs), "recorded": recorded}
