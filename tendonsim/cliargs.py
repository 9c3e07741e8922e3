"""Command-line values checked where they are parsed: one-line errors, exit status 2.

`harden(parser)` walks a parser and its subcommands once, after they are
declared: every float option must be finite (and > 0 where POSITIVE_FLOATS
names it), every integer a plain integer (> 0 for POSITIVE_INTS, >= 0 for
NONNEGATIVE_INTS), `--seed` within a 64-bit signed integer; and argparse's
two-line usage-plus-message errors become the one line `error: ...`.
"""

import argparse
import math
import sys
import types

from tendonsim import errors

POSITIVE_FLOATS = {"horizon", "lr", "sigma", "friction_width"}
POSITIVE_INTS = {"epochs", "save_every", "steps", "batch", "held_out", "eval_every", "n", "chunk", "train",
                 "population", "starts"}
NONNEGATIVE_INTS = {"validation"}
SEED_RANGE = (-2**63, 2**63)  # what jax.random.PRNGKey accepts


def _float(positive: bool):
  def parse(text):
    try:
      v = float(text)
    except ValueError:
      raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
      raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    if positive and not v > 0:
      raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v
  parse.__name__ = "number"
  return parse


def _int(lo: int | None, hi: int | None = None):
  def parse(text):
    try:
      v = int(text, 10)
    except ValueError:
      raise argparse.ArgumentTypeError(f"expected an integer, got {text[:40]!r}") from None
    if lo is not None and v < lo:
      raise argparse.ArgumentTypeError(f"must be >= {lo}, got {v}")
    if hi is not None and v >= hi:
      raise argparse.ArgumentTypeError(f"must be < 2^63, got {text[:40]}")
    return v
  parse.__name__ = "integer"
  return parse


def _error(self, message):
  text = " ".join(str(message).split())
  if len(text) > errors.MAX_MESSAGE:
    text = text[:errors.MAX_MESSAGE - 4] + " ..."
  print(f"error: {self.prog.split()[-1]}: {text}" if " " in self.prog else f"error: {text}", file=sys.stderr)
  sys.exit(2)


def harden(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
  """Checks the parser's (and its subcommands') numeric options as described above; returns the parser."""
  parser.error = types.MethodType(_error, parser)
  for action in parser._actions:
    if isinstance(action, argparse._SubParsersAction):
      for sub in action.choices.values():
        harden(sub)
      continue
    if action.type is float:
      action.type = _float(action.dest in POSITIVE_FLOATS)
    elif action.type is int:
      if action.dest == "seed":
        action.type = _int(SEED_RANGE[0], SEED_RANGE[1])
      elif action.dest in POSITIVE_INTS:
        action.type = _int(1)
      elif action.dest in NONNEGATIVE_INTS:
        action.type = _int(0)
      else:
        action.type = _int(None)
  return parser
