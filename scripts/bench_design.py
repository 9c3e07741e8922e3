"""Benchmark of `tendonsim design`: gradient SLSQP against derivative-free COBYLA on the same problem.

  python -m tendonsim.scripts.bench_design [--mechanism gripper|tensegrity] [--starts 4] [--budget 200] [--seed 0] [--out FILE]

From the design set and from --starts random designs inside the bounds, each
method runs on the same objective and constraints with the same budget of
model evaluations (distinct design points; a gradient evaluation counts as
one, its wall time is reported beside it); COBYLA at four trust-region start
radii. Prints the evaluations each needed to first meet the target (every
constraint met, each stiffness end within the target's tolerance) and the
ratio of medians; writes the rows as JSON.
"""

import argparse
import json
import sys

import numpy as np

from tendonsim import registry


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(prog="python -m tendonsim.scripts.bench_design", description=__doc__.split("\n\n")[0])
  ap.add_argument("--mechanism", choices=registry.names(), default="gripper")
  ap.add_argument("--starts", type=int, default=4, help="random starts besides the design set (default: 4)")
  ap.add_argument("--budget", type=int, default=200, help="model evaluations per run (default: 200)")
  ap.add_argument("--seed", type=int, default=0)
  ap.add_argument("--out", default="bench_design.json")
  args = ap.parse_args(argv)
  from tendonsim.scripts import runtime
  runtime.setup(x64=True)
  from tendonsim import design as tdesign
  mech = registry.get(args.mechanism)
  pr = mech.design_problem(mech.params.design(), None)
  starts = np.concatenate([pr.start[None], tdesign.random_starts(pr, args.starts, args.seed)])
  pr.value_and_grad(starts[0]), pr.value(starts[0])  # compile outside the timings
  rows = tdesign.benchmark(pr, starts, args.budget)
  big = 2 * args.budget  # a run that never reached the target counts as twice the budget in the medians
  methods = list(dict.fromkeys(r["method"] for r in rows))
  med = {}
  print(f"{'method':22s} " + " ".join(f"start{i:<3d}" for i in range(len(starts))) + "  median   s/run")
  for m in methods:
    mine = [r for r in rows if r["method"] == m]
    reach = [r["to_target"] if r["to_target"] is not None else big for r in mine]
    med[m] = float(np.median(reach))
    cells = " ".join(f"{(str(r['to_target']) if r['to_target'] else '-'):8s}" for r in mine)
    print(f"{m:22s} {cells} {med[m]:7.1f} {np.mean([r['seconds'] for r in mine]):7.2f}")
  best_dfo = min(v for k, v in med.items() if k != "SLSQP")
  ratio = best_dfo / med["SLSQP"]
  print(f"evaluations to target, median: SLSQP {med['SLSQP']:g}, best COBYLA {best_dfo:g}: {ratio:.1f}x "
        f"('-': not reached within {args.budget}; counted as {big})")
  with open(args.out, "w") as fh:
    json.dump({"mechanism": args.mechanism, "budget": args.budget, "seed": args.seed, "rows": rows,
               "median_to_target": med, "ratio_best_dfo_over_gradient": ratio}, fh, indent=1)
  return 0


if __name__ == "__main__":
  sys.exit(main())
