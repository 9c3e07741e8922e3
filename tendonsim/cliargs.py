"""Command-line values checked where they are parsed: one-line errors, exit status 2.

`harden(parser)` walks a parser and its subcommands once, after they are
declared: every float option must be finite (and > 0 where POSITIVE_FLOATS
names it), every integer a plain integer (> 0 for POSITIVE_INTS, >= 0 for
NONNEGATIVE_INTS), `--seed` within a 64-bit signed integer; every size option
at most its cap (INT_MAX, FLOAT_MAX; any other integer below INT_CAP), the cap
stated in its --help; every path option (PATHS) not empty; and argparse's two-line usage-plus-message errors become
the one line `error: ...`.

`only(action, **when)` marks an option that applies to some mechanisms or
modes only; `refuse_inapplicable(args)` refuses such an option given on the
command line where it does not apply (one check for every command).
"""

import argparse
import functools
import math
import sys
import types

from tendonsim import errors

POSITIVE_FLOATS = {"horizon", "lr", "sigma", "friction_width"}
POSITIVE_INTS = {"epochs", "save_every", "steps", "batch", "held_out", "eval_every", "n", "chunk", "train",
                 "population", "starts", "repeats"}
NONNEGATIVE_INTS = {"validation"}
SEED_RANGE = (-2**63, 2**63)  # what jax.random.PRNGKey accepts
INT_MAX = {  # size option -> its cap: far beyond any run in the documents, short of what one machine can hold
    "n": 1 << 24,  # sweep scenarios: 16.8 M rows of ~30 columns are ~16 GiB of table, CSV and plots
    "chunk": 1 << 16,  # scenarios per compiled call (each holds its trace: `tendonsim.limits`)
    "epochs": 100_000, "steps": 100_000,  # optimiser passes (a 300-epoch run takes minutes)
    "batch": 4096,  # scenarios per gradient step: each keeps its reverse-mode tape
    "train": 1 << 20, "held_out": 1 << 20, "validation": 1 << 20,  # scenarios drawn at once
    "population": 1024, "starts": 1024, "robust": 10_000,  # candidates, starts, draws evaluated in full
    "budget": 100_000,  # model evaluations of an optimiser
    "worlds": 1 << 20,  # worlds stepped at once by `bench step` (an MJX data is ~10 KiB a world)
    "save_every": 100_000, "eval_every": 100_000,
    "repeats": 100,  # fresh processes of `bench sysid`, each compiling its fit from nothing
}
INT_CAP = 10**9  # any other integer option (not --seed)
FLOAT_MAX = {  # float option -> its cap
    "horizon": 600.0,  # s simulated per scenario: ten minutes of 20-30 Hz controller records
    "seconds": 60.0,  # s replayed: each frame is rendered and held for the GIF
    "fps": 60.0,  # frames per second of a replay
}
PATHS = {"out", "params", "init", "pose_map", "models", "png_dir"}  # options naming a file or directory: not empty
GIVEN = "_given_options"  # the namespace attribute where `only` options record that they were given


def _float(positive: bool, hi: float | None):
  def parse(text):
    try:
      v = float(text)
    except ValueError:
      raise argparse.ArgumentTypeError(f"expected a number, got {text[:40]!r}") from None
    if not math.isfinite(v):
      raise argparse.ArgumentTypeError(f"must be finite, got {text[:40]!r}")
    if positive and not v > 0:
      raise argparse.ArgumentTypeError(f"must be > 0, got {text[:40]!r}")
    if hi is not None and v > hi:
      raise argparse.ArgumentTypeError(f"must be <= {hi:g}, got {text[:40]}")
    return v
  parse.__name__ = "number"
  return parse


def _int(lo: int | None, hi: int | None = None, below: bool = True):
  def parse(text):
    try:
      v = int(text, 10)
    except ValueError:
      raise argparse.ArgumentTypeError(f"expected an integer, got {text[:40]!r}") from None
    if lo is not None and v < lo:
      raise argparse.ArgumentTypeError(f"must be >= {lo}, got {v}")
    if hi is not None and below and v >= hi:
      raise argparse.ArgumentTypeError(f"must be < 2^63, got {text[:40]}")
    if hi is not None and not below and v > hi:
      raise argparse.ArgumentTypeError(f"must be <= {hi}, got {text[:40]}")
    return v
  parse.__name__ = "integer"
  return parse


def _path(text: str) -> str:
  if not text.strip():
    raise argparse.ArgumentTypeError(f"an empty path ({text!r}); name a file or directory")
  return text


_path.__name__ = "path"


def _error(self, message):
  text = " ".join(str(message).split())
  if len(text) > errors.MAX_MESSAGE:
    text = text[:errors.MAX_MESSAGE - 4] + " ..."
  print(f"error: {self.prog.split()[-1]}: {text}" if " " in self.prog else f"error: {text}", file=sys.stderr)
  sys.exit(2)


def _cap_help(action, cap) -> None:
  if action.help and action.help != argparse.SUPPRESS:
    action.help = f"{action.help}; at most {cap:g}" if isinstance(cap, float) else f"{action.help}; at most {cap}"


def harden(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
  """Checks the parser's (and its subcommands') numeric options as described above; returns the parser."""
  parser.error = types.MethodType(_error, parser)
  for action in parser._actions:
    if isinstance(action, argparse._SubParsersAction):
      for sub in action.choices.values():
        harden(sub)
      continue
    if action.type is None and action.dest in PATHS and action.nargs is None:
      action.type = _path
    elif action.type is float:
      action.type = _float(action.dest in POSITIVE_FLOATS, FLOAT_MAX.get(action.dest))
      if action.dest in FLOAT_MAX:
        _cap_help(action, FLOAT_MAX[action.dest])
    elif action.type is int:
      cap = INT_MAX.get(action.dest, INT_CAP)
      if action.dest == "seed":
        action.type = _int(SEED_RANGE[0], SEED_RANGE[1])
      else:
        lo = 1 if action.dest in POSITIVE_INTS else 0 if action.dest in NONNEGATIVE_INTS else None
        action.type = _int(lo, cap, below=False)
        if action.dest in INT_MAX:
          _cap_help(action, cap)
  return parser


def only(action: argparse.Action, why: str = "", **when) -> argparse.Action:
  """Marks an option (what add_argument returned) as read only where every named option holds one of the
  given values, e.g. only(p.add_argument("--models"), mechanism=("tensegrity",)); `refuse_inapplicable` then
  refuses it elsewhere, with `why` or a sentence made from `when`. Returns the action."""
  action.applies_when, action.applies_why = when, why
  action.__class__ = _recording(type(action))
  return action


@functools.cache
def _recording(cls):
  """A subclass of an argparse action class that records, in the namespace, that the option was given."""
  def __call__(self, parser, namespace, values, option_string=None):
    if self.option_strings or values not in (self.default, [], None):  # a `*` positional is called when absent too
      given = getattr(namespace, GIVEN, None) or {}
      given[self.dest] = (self, option_string or self.dest)
      setattr(namespace, GIVEN, given)
    return cls.__call__(self, parser, namespace, values, option_string)
  return type(cls.__name__, (cls,), {"__call__": __call__})


def _flag(dest: str) -> str:
  return "--" + dest.replace("_", "-")


def _shown(value) -> str:
  if isinstance(value, bool) or value is None:
    return ""
  if isinstance(value, list):
    return " " + (str(value[0])[:60] + (" ..." if len(value) > 1 else "") if value else "")
  return " " + str(value)[:60]


def _why(when_key: str, allowed: tuple, actual) -> str:
  flag = _flag(when_key)
  if tuple(allowed) == (True,):
    return f"applies with {flag} only"
  if tuple(allowed) in ((False,), (None,)):
    return f"does not apply with {flag}{_shown(actual)}"
  return f"applies with {flag} {' or '.join(map(str, allowed))} only, not {flag} {actual}"


def refuse_inapplicable(args) -> None:
  """A one-line InputError for the first `only` option given where its condition does not hold."""
  for dest, (action, option) in (getattr(args, GIVEN, None) or {}).items():
    for key, allowed in action.applies_when.items():
      actual = getattr(args, key, None)
      if actual not in allowed:
        shown = option + _shown(getattr(args, dest, None))
        raise errors.InputError(f"{shown}: {action.applies_why or _why(key, allowed, actual)}")


def flag_error(e: ValueError) -> errors.InputError:
  """A library's "field: why" (a ValueError of an options class) as the command line's "--field: why"."""
  field, _, why = str(e).partition(":")
  return errors.InputError(f"--{field.replace('_', '-')}:{why}")
