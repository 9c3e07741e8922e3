"""Summarises a `jax.profiler` trace (as `bench_sweep --profile DIR` writes it): where a batched run's device time goes.

Reads the newest DIR/**/*.trace.json.gz (Chrome trace format) and prints, as JSON: the device's busy time against the
traced span, the number of kernels launched and their mean length, and the kernels taking the most time (name,
count, total). With --steps N (physics steps in the traced call) it adds kernels and device time per step, which
tell launch latency (many short kernels, the device idle between them) from memory traffic (few long ones).

  python -m tendonsim.scripts.profile_summary DIR [--steps N] [--top 12] [--out F.json]
"""

import argparse
import json
import sys

from tendonsim import traces


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("dir")
  ap.add_argument("--steps", type=int, default=0, help="physics steps in the traced call")
  ap.add_argument("--top", type=int, default=12)
  ap.add_argument("--out", default=None)
  args = ap.parse_args(argv)
  path = traces.newest(args.dir)
  if path is None:
    print(f"profile_summary: no *.trace.json.gz under {args.dir}", file=sys.stderr)
    return 2
  res = traces.summarise(traces.load_events(path), args.steps, args.top)
  res["trace"] = path
  text = json.dumps(res, indent=1)
  print(text)
  if args.out:
    with open(args.out, "w") as f:
      f.write(text)
  return 0


if __name__ == "__main__":
  sys.exit(main())
