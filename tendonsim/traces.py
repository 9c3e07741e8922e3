"""What a `jax.profiler` trace (Chrome trace format, as `bench_sweep --profile DIR` writes it) says of a batched run's
device time: the device's busy time against the traced span, the kernels launched and their mean length, the
kernels taking the most time; per physics step where the number of steps is known, which tells launch latency
(many short kernels, the device idle between them) from memory traffic (few long ones).
`python -m tendonsim.scripts.profile_summary DIR` prints it."""

import collections
import glob
import gzip
import json
import os


def newest(directory: str) -> str | None:
  """The newest directory/**/*.trace.json.gz (by modification time), or None where there is none."""
  files = sorted(glob.glob(os.path.join(directory, "**", "*.trace.json.gz"), recursive=True), key=os.path.getmtime)
  return files[-1] if files else None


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
