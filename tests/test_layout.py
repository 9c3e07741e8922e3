"""The house has one direction: the import graph, read from the source with `ast`, has no cycle; no library
package imports the command line; the mechanism packages import neither each other nor the layers above them,
except their `mechanism.py` (the face each shows the studies, `tendonsim.mechanism`), which nothing in the project
imports by name (the registry names it); `learn` imports nothing from `sysid`; nothing edits a package's
`__path__`."""

import ast
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = ("tendonsim", "jaxtensegrity", "jaxgripper", "learn", "sysid", "scripts")
# package -> the project packages it may import (its own always)
ALLOWED = {"tendonsim": set(), "jaxtensegrity": {"tendonsim"}, "jaxgripper": {"tendonsim"},
           "learn": {"tendonsim", "jaxtensegrity", "jaxgripper"},
           "sysid": {"tendonsim", "jaxtensegrity", "jaxgripper"},
           "scripts": {"tendonsim", "jaxtensegrity", "jaxgripper", "learn", "sysid"}}
# a mechanism package's adapter may import what its studies need: the networks (learn), the fits (sysid)
ADAPTERS = {"jaxtensegrity.mechanism": {"tendonsim", "learn", "sysid"}, "jaxgripper.mechanism": {"tendonsim", "sysid"}}


def _modules():
  """{module name: path} of every project module."""
  out = {}
  for pkg in PACKAGES:
    for dirpath, _, files in os.walk(os.path.join(ROOT, pkg)):
      for f in files:
        if f.endswith(".py"):
          rel = os.path.relpath(os.path.join(dirpath, f), ROOT)[:-3].replace(os.sep, ".")
          out[rel[:-len(".__init__")] if rel.endswith(".__init__") else rel] = os.path.join(dirpath, f)
  return out


def _imports(path: str, mods: dict) -> set:
  """The project modules a file imports, at any depth (function-level imports too)."""
  found = set()
  for node in ast.walk(ast.parse(open(path).read(), path)):
    if isinstance(node, ast.Import):
      names = [a.name for a in node.names]
    elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
      names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
    else:
      continue
    for n in names:
      for sub in ("learn", "sysid", "scripts"):  # installed as tendonsim.learn, ...: the folder's package
        if n == f"tendonsim.{sub}" or n.startswith(f"tendonsim.{sub}."):
          n = n[len("tendonsim."):]
      while n and n not in mods:
        n = n.rpartition(".")[0]
      if n:
        found.add(n)
  return found


@pytest.fixture(scope="module")
def graph():
  mods = _modules()
  return {m: _imports(p, mods) - {m} for m, p in mods.items()}


def _allowed(m: str) -> set:
  return ADAPTERS.get(m, ALLOWED[m.split(".")[0]])


def test_packages_import_only_below_themselves(graph):
  bad = [(m, d) for m, deps in graph.items() for d in deps
         if d.split(".")[0] != m.split(".")[0] and d.split(".")[0] not in _allowed(m)]
  assert not bad, f"imports against the layering (module -> module): {bad}"


def test_no_module_imports_a_mechanism_adapter(graph):
  """The adapters sit on top: reached only through `tendonsim.registry` (an import by string)."""
  bad = [(m, d) for m, deps in graph.items() for d in deps if d in ADAPTERS and not m.startswith("tests")]
  assert not bad, f"modules importing a mechanism adapter: {bad}"


def test_nothing_edits_a_package_search_path():
  bad = []
  for path in _modules().values():
    for node in ast.walk(ast.parse(open(path).read(), path)):
      if (isinstance(node, ast.Attribute) and node.attr == "__path__") or (isinstance(node, ast.Name)
                                                                         and node.id == "__path__"):
        bad.append(path)
  assert not bad, f"__path__ touched in {sorted(set(bad))}"


def test_import_graph_has_no_cycle(graph):
  """Package __init__ modules aside (a package imports its own modules to re-export them)."""
  edges = {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in graph.items()}
  state, stack = {}, []

  def visit(m):
    state[m] = "open"
    stack.append(m)
    for d in sorted(edges.get(m, ())):
      if state.get(d) == "open":
        raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(d):] + [d]))
      if d not in state:
        visit(d)
    stack.pop()
    state[m] = "done"
  for m in sorted(edges):
    if m not in state:
      visit(m)


def test_command_modules_are_thin():
  """Each command module of the front end stays small: argparse, one library call, write, plot, print."""
  long = {}
  for f in os.listdir(os.path.join(ROOT, "scripts")):
    if f.endswith("_cmd.py") or f == "cli.py":
      n = sum(1 for _ in open(os.path.join(ROOT, "scripts", f)))
      if n > 170:
        long[f] = n
  assert not long, f"command modules past 170 lines: {long}"


def test_figure_comparison_names_what_differs():
  from tendonsim import compare
  a = {"figures": [{"id": "T1", "sim": [0.28, 0.35], "paper": [0.2873, 0.3554], "rel_diff": None},
                   {"id": "G5.mass", "sim": None, "paper": 0.4, "rel_diff": None}]}
  b = {"figures": [{"id": "T1", "sim": [0.28, 0.35 * (1 + 2e-9)], "paper": [0.2873, 0.3554], "rel_diff": None},
                   {"id": "G5.mass", "sim": None, "paper": 0.4, "rel_diff": None}]}
  assert compare.differences(a, a) == []
  assert compare.differences(a, b, rtol=1e-8) == []
  assert compare.differences(a, b, rtol=1e-9) == [f"T1.sim[1]: 0.35 vs {0.35 * (1 + 2e-9)!r}"]
  assert compare.differences(a, {"figures": a["figures"][:1]}) == ["G5.mass: only in the first"]


def test_install_puts_nothing_generic_at_the_top_of_site_packages():
  """pyproject.toml installs learn/, sysid/ and scripts/ as tendonsim.learn, tendonsim.sysid, tendonsim.scripts:
  every installed top-level name is one of the project's own."""
  import tomllib
  with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
    tool = tomllib.load(f)["tool"]["setuptools"]
  tops = {p.split(".")[0] for p in tool["packages"]}
  assert tops == {"tendonsim", "jaxtensegrity", "jaxgripper"}, f"installed top-level packages {sorted(tops)}"
  assert tool["package-dir"] == {f"tendonsim.{n}": n for n in ("learn", "sysid", "scripts")}


def test_tests_reach_the_command_line_only_as_a_user_does():
  """No test imports the command line's modules (`tendonsim.scripts`, the folder scripts/): a test runs the
  installed `tendonsim` command (tests/command.py: its console entry point, through `importlib.metadata`, or the
  command in a subprocess) or calls the library."""
  tests = os.path.join(ROOT, "tests")
  bad = []
  for f in sorted(os.listdir(tests)):
    if not f.endswith(".py"):
      continue
    path = os.path.join(tests, f)
    for node in ast.walk(ast.parse(open(path).read(), path)):
      if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
      elif isinstance(node, ast.ImportFrom) and node.module:
        names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
      elif (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", None))
            in ("import_module", "__import__") and node.args and isinstance(node.args[0], ast.Constant)):
        names = [str(node.args[0].value)]  # importlib.import_module("tendonsim.scripts.cli") is an import too
      else:
        continue
      bad += [f"{f}:{node.lineno} {n}" for n in names
              if n.split(".")[0] == "scripts" or n == "tendonsim.scripts" or n.startswith("tendonsim.scripts.")]
  assert not bad, f"tests importing the command line's modules (run the `tendonsim` command instead): {bad}"
