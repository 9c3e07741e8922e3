"""Compares two `tendonsim reproduce` figures.json files: every figure's simulated value, to a relative tolerance.

  python -m tendonsim.scripts.compare_figures OLD/figures.json NEW/figures.json [--rtol 1e-9]

Prints one line per figure that differs (or is missing on one side) and exits with status 1 if any does.
"""

import argparse
import json
import sys

from tendonsim import compare


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("old")
  ap.add_argument("new")
  ap.add_argument("--rtol", type=float, default=1e-9, help="relative tolerance (default: 1e-9)")
  args = ap.parse_args(argv)
  docs = []
  for path in (args.old, args.new):
    try:
      with open(path) as f:
        docs.append(json.load(f))
    except (OSError, ValueError) as e:
      print(f"error: {path}: {e}", file=sys.stderr)
      return 2
  diff = compare.differences(*docs, rtol=args.rtol)
  for line in diff:
    print(line)
  n = len(docs[0]["figures"])
  print(f"{n - len({d.split(':')[0].split('.')[0] for d in diff})} of {n} figures equal to {args.rtol:g} relative"
        if diff else f"all {n} figures equal to {args.rtol:g} relative", file=sys.stderr)
  return 1 if diff else 0


if __name__ == "__main__":
  sys.exit(main())
