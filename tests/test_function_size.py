"""No library function a reader must scroll: at most 80 lines and 8 parameters (read from the source with `ast`).

`DEBT` names the functions over either limit today, each to be split; the test fails on any other function over a
limit, and on a listed one that no longer is (so the list only shrinks)."""

import ast
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LIBRARY = ("tendonsim", "jaxtensegrity", "jaxgripper", "learn", "sysid")
MAX_LINES, MAX_PARAMS = 80, 8
DEBT = {  # module:function -> (lines, parameters) when listed
    "jaxtensegrity/control.py:closed_loop": (121, 8),
    "jaxtensegrity/evaluation.py:evaluate": (54, 12),
    "jaxtensegrity/statics.py:pushed": (18, 9),
    "jaxgripper/evaluation.py:evaluate": (76, 9),
    "jaxgripper/protocols.py:closed_loop": (51, 9),
    "jaxgripper/report.py:gripper_section": (105, 3),
    "sysid/benchmark.py:run_one": (109, 3),
}


def _sizes():
  """{module:function: (lines, parameters)} of every function in the library (methods without self / cls)."""
  out = {}
  for pkg in LIBRARY:
    for dirpath, _, files in os.walk(os.path.join(ROOT, pkg)):
      for f in sorted(files):
        if not f.endswith(".py"):
          continue
        path = os.path.join(dirpath, f)
        for node in ast.walk(ast.parse(open(path).read(), path)):
          if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs] + [x.arg for x in (a.vararg, a.kwarg) if x]
            n = len(names) - (names[:1] in (["self"], ["cls"]))
            out[f"{os.path.relpath(path, ROOT)}:{node.name}"] = (node.end_lineno - node.lineno + 1, n)
  return out


def test_no_library_function_is_over_80_lines_or_8_parameters():
  over = {k: v for k, v in _sizes().items() if v[0] > MAX_LINES or v[1] > MAX_PARAMS}
  new = {k: v for k, v in over.items() if k not in DEBT}
  assert not new, f"functions over {MAX_LINES} lines or {MAX_PARAMS} parameters (lines, parameters): {new}"
  paid = sorted(k for k in DEBT if k not in over)
  assert not paid, f"within the limits now: remove from DEBT {paid}"
