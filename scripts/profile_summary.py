"""Summarises a `jax.profiler` trace (as `bench_sweep --profile DIR` writes it): where a batched run's device time goes.

Reads the newest DIR/**/*.trace.json.gz (Chrome trace format) and prints, as JSON: the device's busy time against the
traced span, the number of kernels launched and their mean length, and the kernels taking the most time (name,
count, total). With --steps N (physics steps in the traced call) it adds kernels and device time per step, which
tell launch latency (many short kernels, the device idle between them) from memory traffic (few long ones).

  python -m tendonsim.scripts.profile_summary DIR [--steps N] [--top 12] [--out F.json]
"""

import argparse
import collections
import glob
import gzip
import json
import os
import sys


def load_events(path: str) -> list:
  with gzip.open(path, "rt") as f:
    return json.load(f)["traceEvents"]


def device_pids(events) -> dict:
  """{pid: process name} of the trace's device processes (names holding 'GPU' or 'TPU')."""
  names = {e["pid"]: e.get("args", {}).get("name", "") for e in events
           if e.get("ph") == "M" and e.get("name") == "process_name"}
  return {pid: n for pid, n in names.items() if "GPU" in n or "TPU" in n}


def summarise(events, steps: int = 0, top: int = 12) -> dict:
  """Kernel count, busy time and span on the device processes, the top kernels by total time."""
  pids = device_pids(events)
  threads = {(e["pid"], e["tid"]): e.get("args", {}).get("name", "") for e in events
             if e.get("ph") == "M" and e.get("name") == "thread_name" and e.get("pid") in pids}
  streams = {k for k, n in threads.items() if n.startswith("Stream")}  # kernels; not the derived "XLA Ops" lines
  kernels = [e for e in events if e.get("ph") == "X" and e.get("pid") in pids and "dur" in e
             and (not streams or (e["pid"], e.get("tid")) in streams)]
  if not kernels:
    return {"device_processes": list(pids.values()), "kernels": 0}
  t0 = min(e["ts"] for e in kernels)
  t1 = max(e["ts"] + e["dur"] for e in kernels)
  busy = sum(e["dur"] for e in kernels)
  by = collections.defaultdict(lambda: [0, 0.0])
  for e in kernels:
    by[e["name"]][0] += 1
    by[e["name"]][1] += e["dur"]
  ranked = sorted(by.items(), key=lambda kv: -kv[1][1])[:top]
  lines = sorted({threads.get((e["pid"], e.get("tid")), "") for e in kernels})
  out = {"device_processes": sorted(set(pids.values())), "threads": lines, "kernels": len(kernels), "span_us": t1 - t0,
         "busy_us": busy, "busy_fraction": busy / (t1 - t0), "mean_kernel_us": busy / len(kernels),
         "top": [{"name": n[:120], "count": c, "total_us": d, "share": d / busy} for n, (c, d) in ranked]}
  if steps > 0:
    out.update(steps=steps, kernels_per_step=len(kernels) / steps, span_us_per_step=(t1 - t0) / steps,
               busy_us_per_step=busy / steps)
  return out


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("dir")
  ap.add_argument("--steps", type=int, default=0, help="physics steps in the traced call")
  ap.add_argument("--top", type=int, default=12)
  ap.add_argument("--out", default=None)
  args = ap.parse_args(argv)
  files = sorted(glob.glob(os.path.join(args.dir, "**", "*.trace.json.gz"), recursive=True), key=os.path.getmtime)
  if not files:
    print(f"profile_summary: no *.trace.json.gz under {args.dir}", file=sys.stderr)
    return 2
  res = summarise(load_events(files[-1]), args.steps, args.top)
  res["trace"] = files[-1]
  text = json.dumps(res, indent=1)
  print(text)
  if args.out:
    with open(args.out, "w") as f:
      f.write(text)
  return 0


if __name__ == "__main__":
  sys.exit(main())
