"""Output paths checked before any work: no silent overwrite, nothing outside what a command owns.

A command lists every file it will write, companions included (a log's
`.json` sidecar, a fit's `.fit.json` and residual plots), and calls
`check_files` before it computes anything; a directory it fills is checked by
`check_dir`. `force` replaces those files only; `clear_owned` removes a
directory's entries that the command wrote earlier and leaves every other file
alone. `check_inputs` refuses an output that is one of the command's inputs
(or a directory holding one), with or without force.

A set of outputs is complete when its marker, the file a command writes last,
exists: a set found without it (a killed run) is named incomplete, and force
replaces it.
"""

import fnmatch
import os
import shutil

from tendonsim.errors import InputError, OutputExists

SYSTEM = ("/proc", "/sys", "/dev")  # pseudo file systems: never an output


def _where(path: str) -> str:
  """Checks the place of an output: not in a pseudo file system, its nearest existing ancestor a writable directory."""
  if not str(path).strip():
    raise InputError(f"output {str(path)!r}: an empty path; name a file")
  full = os.path.abspath(path)
  real = os.path.realpath(full)
  for s in SYSTEM:
    if any(x == s or x.startswith(s + os.sep) for x in (full, real)):
      raise InputError(f"output '{path}': under {s}, a system directory, not a place for outputs")
  parent = os.path.dirname(full)
  while not os.path.exists(parent):
    if os.path.islink(parent):
      raise InputError(f"output '{path}': '{parent}' is a broken symbolic link")
    parent = os.path.dirname(parent)
  if not os.path.isdir(parent):
    raise InputError(f"output '{path}': '{parent}' is a file, not a directory")
  if not os.access(parent, os.W_OK | os.X_OK):
    raise InputError(f"output '{path}': directory '{parent}' is not writable")
  return full


def check_files(paths, force: bool, replaceable=(), marker: str | None = None) -> None:
  """Every output file may be written: each is absent, or present as a file and `force` (or in `replaceable`,
  e.g. the file a fit resumes from) replaces it; a directory in its place is an error even with force.
  marker: the file of `paths` written last; others present without it are an incomplete set, said so."""
  incomplete = marker is not None and not os.path.lexists(marker)
  for path in paths:
    full = _where(path)
    if os.path.isdir(full):
      raise InputError(f"output '{path}' is a directory; name a file")
    if os.path.lexists(full) and not force and path not in replaceable:
      raise OutputExists(f"output '{path}' exists" + (f", from an incomplete run (no '{marker}', which is written "
                                                      "last)" if incomplete else ""),
                         "replace it" if incomplete else "overwrite it")


def _same(a: str, b: str) -> bool:
  """Whether paths a and b name one file: one real path, or (both existing) one inode, a hard link."""
  if os.path.realpath(a) == os.path.realpath(b):
    return True
  try:
    return os.path.samefile(a, b)
  except OSError:
    return False


def _inside(path: str, directory: str) -> bool:
  real, d = os.path.realpath(path), os.path.realpath(directory)
  return real == d or real.startswith(d.rstrip(os.sep) + os.sep)


def check_inputs(inputs: dict, files=(), dirs=(), option: str = "--out") -> None:
  """No output is an input: no output file names an input file (after links, hard links too), no output
  directory holds one. inputs: option -> a path, a list of paths or None. Refused even with --force: the
  command would destroy what it reads."""
  for opt, given in inputs.items():
    for src in ([given] if isinstance(given, str) else list(given or ())):
      for out in files:
        if out and _same(out, src):
          raise InputError(f"{option} '{out}': is the input {opt} '{src}'; an output never replaces an input, "
                           "even with --force")
      for d in dirs:
        if d and _inside(src, d):
          raise InputError(f"{option} '{d}': holds the input {opt} '{src}'; write elsewhere (refused even with "
                           "--force)")


def check_dir(path: str, force: bool, resume: bool = False, owned=None, marker: str | None = None) -> None:
  """An output directory may be filled: absent, or a real directory that `force` or `resume` lets us use.

  owned (fnmatch patterns): for a command that replaces the whole directory,
  the names it writes there; with force, a directory holding anything else is
  refused rather than deleted. marker: the name written there last; a directory
  without it is said to hold an incomplete run.
  """
  full = _where(os.path.join(path, "x"))
  full = os.path.dirname(full)
  if os.path.islink(path) and (force or resume):
    raise InputError(f"output directory '{path}' is a symbolic link; replacing or resuming acts on a real directory only")
  if os.path.exists(full) and not os.path.isdir(full):
    raise InputError(f"output directory '{path}' is a file, not a directory")
  if resume and not os.path.isdir(full):
    return
  if os.path.isdir(full) and not (force or resume):
    partial = marker is not None and bool(os.listdir(full)) and not os.path.lexists(os.path.join(full, marker))
    raise OutputExists(f"output directory '{path}' exists" + (f", holding an incomplete run (no '{marker}', which is "
                                                              "written last)" if partial else ""),
                       "replace what this command wrote there")
  if os.path.isdir(full) and force and owned is not None:
    other = [n for n in sorted(os.listdir(full)) if not any(fnmatch.fnmatchcase(n, pat) for pat in owned)]
    if other:
      raise InputError(f"output directory '{path}' holds files this command did not write ('{other[0]}'"
                       f"{f' and {len(other) - 1} more' if len(other) > 1 else ''}); replacing it replaces the whole "
                       "directory, so move them or choose another output directory")


def clear_owned(directory: str, patterns) -> list[str]:
  """Removes the entries of `directory` whose names match `patterns` (fnmatch); others stay. Returns the names."""
  if not os.path.isdir(directory) or os.path.islink(directory):
    return []
  gone = []
  for name in sorted(os.listdir(directory)):
    if any(fnmatch.fnmatchcase(name, pat) for pat in patterns):
      path = os.path.join(directory, name)
      if os.path.isdir(path) and not os.path.islink(path):
        shutil.rmtree(path)
      else:
        os.unlink(path)
      gone.append(name)
  return gone
