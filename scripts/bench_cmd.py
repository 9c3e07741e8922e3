"""`tendonsim bench step`: world-steps per second of a mechanism's step, lean against mjx.step;
`tendonsim bench sysid`: a gradient fit against a finite-difference fit, compilation counted.

  tendonsim bench step --mechanism M [--batch 256] [--steps 1000] [--impl lean|mjx|both] [--dtype float64]
                       [--baseline rollout] [--seed 0] --out F.json [--force]

Each impl runs `--batch` worlds of the mechanism's own step (custom forces
included; `<package>.benchmark.stepper`) for `--steps` steps in one vmapped,
jitted scan, compiled ahead of time without the persistent compilation cache
(compile_s is a cold compile), timed on its second call. forces_share: the
share of the step's time the custom forces take, 1 - t(step without them) /
t(step) (forces_share_cpu: the same from the process's CPU time). With --impl both: one_step_state_diff and max_state_diff, the
largest qpos/qvel/act difference between the two after one step from the
same worlds and after the run (a state that amplifies rounding, as the
joint's stick-slip does, grows the second from the first). --baseline rollout adds MuJoCo's C
engine (`mujoco.rollout`, every host core) on the mechanism's MJCF with native
stand-ins for the custom forces.

`bench sysid` fits the mechanism's recovery problem (`sysid.benchmark.problems`) by Levenberg-Marquardt on the JAX
Jacobian and by SciPy least_squares on 2-point finite differences, from the same start through the same residual,
until the largest relative parameter error falls below --target; with --cold each side in a fresh process with an
empty JAX compilation cache, so that its time counts tracing and compiling. --out gets per side compile_s, fit_s,
cold_s and warm_s, the cold and warm ratios (fd / gradient), device, load average, commit and produced_by.
"""

import datetime
import importlib
import os
import sys

from tendonsim import outputs
from tendonsim.errors import InputError
from tendonsim.scripts import frontend

IMPLS = ("lean", "mjx")


def add_arguments(sub) -> None:
  bp = sub.add_parser("bench", help="benchmarks: world-steps per second of the step (lean against mjx.step)",
                      description="Benchmarks of the simulator; writes a JSON file with machine, commit and numbers.")
  which = bp.add_subparsers(dest="bench", required=True)
  st = which.add_parser("step", help="world-steps/s of a mechanism's step, lean and mjx.step, and its forces' share",
                        description=__doc__.split("\n\n")[1])
  st.add_argument("--mechanism", choices=frontend.MECHANISMS, required=True)
  st.add_argument("--batch", dest="worlds", type=int, default=256, help="worlds stepped at once (default: 256)")
  st.add_argument("--steps", type=int, default=1000, help="steps of each world (default: 1000)")
  st.add_argument("--impl", choices=IMPLS + ("both",), default="both", help="which step (default: both)")
  st.add_argument("--dtype", choices=("float32", "float64"), default="float64", help="precision (default: float64)")
  st.add_argument("--baseline", choices=("none", "rollout"), default="none",
                  help="rollout: MuJoCo's C engine on every host core, same worlds and steps (default: none)")
  st.add_argument("--params", default=frontend.DEFAULT_PARAMS, help=frontend.PARAMS_HELP)
  st.add_argument("--seed", type=int, default=0, help="seed of the worlds' initial velocity spread (default: 0)")
  st.add_argument("--out", required=True, help="the JSON file written")
  st.add_argument("--force", action="store_true", help="replace an existing --out")
  sg = which.add_parser("stages", help="one step's time by stage, lean and with every stage mjx.step runs",
                        description="Microseconds a world-step each stage takes (`tendonsim.bench.stages_report`).")
  sg.add_argument("--mechanism", choices=frontend.MECHANISMS, required=True)
  sg.add_argument("--batch", dest="worlds", type=int, default=256, help="worlds stepped at once (default: 256)")
  sg.add_argument("--steps", type=int, default=50, help="steps scanned in each timed call (default: 50)")
  sg.add_argument("--reps", type=int, default=5, help="timed calls per prefix, their median taken (default: 5)")
  sg.add_argument("--dtype", choices=("float32", "float64"), default="float64", help="precision (default: float64)")
  sg.add_argument("--params", default=frontend.DEFAULT_PARAMS, help=frontend.PARAMS_HELP)
  sg.add_argument("--seed", type=int, default=0, help="seed of the worlds' initial velocity spread (default: 0)")
  sg.add_argument("--out", required=True, help="the JSON file written")
  sg.add_argument("--force", action="store_true", help="replace an existing --out")
  sy = which.add_parser("sysid", help="gradient against finite-difference system identification, compile included",
                        description=__doc__.split("\n\n")[3])
  sy.add_argument("--mechanism", choices=frontend.MECHANISMS, default="tensegrity",
                  help="whose recovery problem (default: tensegrity: 6 parameters from 2 logs of 68 equilibria)")
  sy.add_argument("--cold", action="store_true",
                  help="each fit in a fresh process with an empty compilation cache (else both in this process)")
  sy.add_argument("--target", type=float, default=0.02,
                  help="largest relative parameter error to reach (default: 0.02, the recovery tests' 2 %%)")
  sy.add_argument("--fd", choices=("lm", "trf"), default="lm", help="SciPy least_squares method (default: lm)")
  sy.add_argument("--repeats", type=int, default=1, help="runs of each side, alternating; medians (default: 1)")
  sy.add_argument("--out", required=True, help="the JSON file written")
  sy.add_argument("--force", action="store_true", help="replace an existing --out")


def _record(args, name: str, body: dict) -> dict:
  from tendonsim import bench
  settings = {"mechanism": args.mechanism, "params": name, "batch": args.worlds, "dtype": args.dtype, "seed": args.seed}
  return bench.document("tendonsim " + " ".join(sys.argv[1:]), settings, body)


def _stages(args, benchmark, p, name) -> int:
  from tendonsim import bench, lean
  m, d0 = benchmark.physics_model(p)
  step, _ = benchmark.stepper(p, lean.step)
  bare, _ = benchmark.stepper(p, lean.step, forces=False)
  doc = _record(args, name, bench.stages_report(m, d0, step, bare, args.worlds, args.steps, args.reps, args.seed))
  for impl in ("lean", "all_stages"):
    print(f"{impl}: " + ", ".join(f"{r['stage']} {r['us_per_world_step']:.2f}" for r in doc[impl]) + " us")
  print(f"whole steps (us per world-step): mjx.step {doc['mjx_step_us']:.2f}, lean {doc['lean_step_us']:.2f}, the "
        f"mechanism's {doc['mechanism_step_us']:.2f} ({doc['mechanism_step_without_forces_us']:.2f} without its forces)")
  bench.write(args.out, doc)
  return 0


def run(args) -> int:
  return run_sysid(args) if args.bench == "sysid" else run_step(args)


def run_sysid(args) -> int:
  import jax
  jax.config.update("jax_enable_x64", True)
  outputs.check_files([args.out], args.force)
  from tendonsim import bench, provenance
  from tendonsim.sysid import cold_bench
  doc = cold_bench.compare(args.mechanism, args.target, args.fd, args.repeats, args.cold)
  inputs = {"mechanism": args.mechanism, "target": args.target, "fd": args.fd, "repeats": args.repeats,
            "cold": args.cold}
  doc.update(device=str(jax.devices()[0].device_kind), host_cores=os.cpu_count(), commit=provenance.git_commit(),
             date=datetime.date.today().isoformat(),
             produced_by=provenance.produced_by(
                 "tendonsim bench sysid" + (" --cold" if args.cold else "") + f" --mechanism {args.mechanism}"
                 f" --target {args.target:g} --fd {args.fd} --repeats {args.repeats}",
                 ["scripts/bench_cmd.py", "sysid/cold_bench.py", "sysid/benchmark.py", "sysid/fit.py",
                  "sysid/experiments.py", "jaxtensegrity/statics.py"], inputs))
  if args.cold:
    print(f"cold: fd / gradient {doc['cold_ratio']:.2f}x ({doc['cold_cpu_ratio']:.2f}x in CPU time); "
          f"warm {doc['warm_ratio']:.2f}x")
  else:
    print(f"warm: fd / gradient {doc['warm_ratio']:.2f}x (not cold: add --cold)")
  bench.write(args.out, doc)
  return 0


def run_step(args) -> int:
  import jax
  jax.config.update("jax_enable_x64", args.dtype == "float64")
  if args.worlds < 1 or args.steps < 1:
    raise InputError(f"option '--batch' and '--steps': {args.worlds}, {args.steps} must be at least 1")
  outputs.check_files([args.out], args.force)
  from mujoco import mjx
  from tendonsim import bench, lean
  from tendonsim import registry
  benchmark = importlib.import_module(f"{registry.get(args.mechanism).PACKAGE}.benchmark")
  p, name = frontend.load_params(args.params, args.mechanism)
  if args.bench == "stages":
    return _stages(args, benchmark, p, name)
  impls = IMPLS if args.impl == "both" else (args.impl,)
  rows, finals, steps = {}, {}, {}
  for impl in impls:
    physics = lean.step if impl == "lean" else mjx.step
    step, d0 = benchmark.stepper(p, physics)
    steps[impl] = step
    finals[impl], rows[impl] = bench.step_rate(step, d0, args.worlds, args.steps, args.seed)
    bare, d0 = benchmark.stepper(p, physics, forces=False)
    _, rigid = bench.step_rate(bare, d0, args.worlds, args.steps, args.seed)
    rows[impl]["rigid_body_steps_per_s"] = rigid["steps_per_s"]
    rows[impl]["forces_share"] = 1.0 - rigid["seconds"] / rows[impl]["seconds"]
    rows[impl]["forces_share_cpu"] = 1.0 - rigid["cpu_seconds"] / rows[impl]["cpu_seconds"]
    print(f"{impl:5s} {rows[impl]['steps_per_s']:.4g} world-steps/s (compile {rows[impl]['compile_s']:.1f} s), "
          f"custom forces {100 * rows[impl]['forces_share']:.0f} % of the step")
  doc = _record(args, name, {"steps": args.steps, "impls": rows})
  if len(impls) == 2:
    doc["speedup_lean_over_mjx"] = rows["lean"]["steps_per_s"] / rows["mjx"]["steps_per_s"]
    doc["speedup_lean_over_mjx_cpu_time"] = rows["mjx"]["cpu_seconds"] / rows["lean"]["cpu_seconds"]
    doc["max_state_diff"] = bench.state_difference(finals["lean"], finals["mjx"])
    doc["one_step_state_diff"] = bench.one_step_difference(steps["lean"], steps["mjx"], d0, args.worlds, args.seed)
    print(f"lean / mjx: {doc['speedup_lean_over_mjx']:.2f}x, largest state difference after one step "
          f"{doc['one_step_state_diff']:.3g}, after {args.steps} {doc['max_state_diff']:.3g}")
  if args.baseline == "rollout":
    doc["rollout"] = benchmark.rollout_baseline(p, args.worlds, args.steps, os.cpu_count())
    print(f"mujoco.rollout ({os.cpu_count()} threads): {doc['rollout']['world_steps_per_s']:.4g} world-steps/s")
  bench.write(args.out, doc)
  return 0
