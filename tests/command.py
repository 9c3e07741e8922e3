"""The `tendonsim` command as a user runs it: the installed console entry point, found through the package's
metadata (`importlib.metadata`), never by importing `tendonsim.scripts` (tests/test_layout.py holds the tests to
that). `tendonsim(argv)` runs it in this process (pytest's capsys sees its stdout and stderr); `COMMAND` is the
argument list that starts it in a subprocess."""

import os
import sys
from importlib.metadata import entry_points


def tendonsim(argv) -> int:
  """`tendonsim ARGV...` in this process: its exit status, as the console script would end with it (argparse's own
  exits included: 0 after --help, 2 for a usage error)."""
  main = entry_points(group="console_scripts", name="tendonsim")["tendonsim"].load()
  try:
    return main(list(argv))
  except SystemExit as e:
    return 0 if e.code is None else e.code


_SCRIPT = os.path.join(os.path.dirname(sys.executable), "tendonsim")
# the installed script beside this Python; else the same entry point through -m
COMMAND = [_SCRIPT] if os.path.exists(_SCRIPT) else [sys.executable, "-m", "tendonsim.scripts.cli"]
