"""Benchmark: gradient identification (LM on the JAX Jacobian) vs finite-difference least squares.

Both sides fit the same simulator to the same simulated logs, from the same
start, in the same unconstrained coordinates, through the same jitted residual
(noise-weighted, all logs concatenated); they differ only in where the
Jacobian comes from. The problems are the recovery cases of the tests: six
tensegrity parameters from a load-deflection and a static-load log (5
pretensions, 44 pushes in two passes and 24 loaded poses: implicit equilibrium
solves, batched into two traced Newton solves), six gripper parameters from the
spring and tension-route logs (closed-form laws: a residual takes
microseconds, so there the figures measure overheads); and the tensegrity
case with every load-cell gain and IMU bias of the static-load log freed as
well (11 parameters), where finite differences pay n + 1 = 12 evaluations of
the simulator per Jacobian.

  gradient    `fit.lm_solve`: the whole Levenberg-Marquardt loop as one
              compiled program, the Jacobian by forward mode with the residual
              evaluated once (`fit.value_and_jacobian`); and the same step
              driven from Python one compiled step at a time, as `tendonsim
              sysid` runs it (progress and a checkpoint after each step).
  FD          SciPy `least_squares` with its default 2-point differences
              (n + 1 residual evaluations per Jacobian), method "lm" (MINPACK)
              and the default "trf", all other options at SciPy's defaults;
              and `mujoco.minimize.least_squares`, the finite-difference
              Gauss-Newton under `mujoco.sysid`, given the residual vmapped
              over the perturbed points (one batched call per Jacobian).

`mujoco.sysid` itself does not apply: in mujoco 3.17.0 it imports only with
the `mujoco[sysid]` extras (colorama, tabulate, yaml), and it identifies
`MjSpec` parameters from `mujoco.rollout` sensor traces, whereas these logs are
predicted by custom force laws in JAX (tendon friction along the routes,
quasi-static equilibria by implicit Newton solves) that native MuJoCo cannot
express. Its optimiser is what the third baseline runs.

Time to target: wall time until the largest relative parameter error first
falls below --target (FD: the first residual evaluation at such a point; the
compiled loop: a run stopped after the step that gets there). Each figure is
the median of --repeats runs, the methods interleaved in every round, so load
from other processes falls on all of them alike. Compilation (trace, lower,
compile, with the persistent cache off) is reported apart and added in the
"+compile" column. The load average of the machine is printed with the table.

  python -m tendonsim.scripts.bench_sysid [--problems tensegrity,tensegrity-11,gripper] [--target 0.02] [--repeats 5]
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from tendonsim.scripts import runtime  # noqa: E402

def main(argv=None):
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--problems", default="tensegrity,tensegrity-11,gripper")
  ap.add_argument("--target", type=float, default=0.02,
                  help="largest relative parameter error to reach (the recovery tests' 2 %%)")
  ap.add_argument("--repeats", type=int, default=5, help="runs of each method, interleaved; medians are reported")
  args = ap.parse_args(argv)
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    import jax
    jax.config.update("jax_enable_compilation_cache", False)  # compile times as a fresh machine sees them
    from tendonsim.sysid import benchmark
    probs = benchmark.problems()
  load0 = os.getloadavg()
  print(f"device: {jax.devices()[0].device_kind}, {os.cpu_count()} cores, float64; jax {jax.__version__}; "
        f"load average at start {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
  for name in args.problems.split(","):
    la = os.getloadavg()[0]
    with runtime.quiet_stdout():
      out, info = benchmark.run_one(probs[name], args.target, args.repeats)
    print(f"\n{name}: {info['n']} parameters, {info['m']} residuals; target: largest relative parameter error "
          f"< {args.target:g}; median of {info['rounds']}; 1-min load {la:.1f} -> {os.getloadavg()[0]:.1f}")
    print(f"  one residual {1e3 * info['residual_s']:.2f} ms, residual + forward-mode Jacobian "
          f"{1e3 * info['rj_s']:.2f} ms ({info['rj_s'] / info['residual_s']:.2f} residuals)")
    print("  seconds; evals: residual evaluations (gradient: residual + Jacobian), to the target and in all")
    print(f"  {'method':38s} {'to target':>10s} {'(min-max)':>17s} {'+compile':>9s} {'compile':>8s} "
          f"{'evals':>6s} {'total':>8s} {'evals':>6s} {'final err':>9s}")
    for meth, r in out.items():
      tt = f"{r['to_target_s']:.4f}" if r["to_target_s"] is not None else "not hit"
      sp = f"({r['spread'][0]:.4f}-{r['spread'][1]:.4f})" if r["spread"] else ""
      tc = f"{r['to_target_s'] + r['compile_s']:.2f}" if r["to_target_s"] is not None else "-"
      print(f"  {meth:38s} {tt:>10s} {sp:>17s} {tc:>9s} {r['compile_s']:8.2f} {str(r['evals_to_target']):>6s} "
            f"{r['total_s']:8.3f} {r['evals']:6d} {r['final_err']:9.2e}")
    compared = set()
    for label, pick in (("SciPy", lambda k: k.startswith("SciPy")), ("any FD", lambda k: not k.startswith("gradient"))):
      fds = {k: v for k, v in out.items() if pick(k) and v["to_target_s"] is not None}
      if not fds:
        print(f"  vs the fastest {label}: n/a (no finite-difference fit reached the target)")
        continue
      best = min(fds, key=lambda k: fds[k]["to_target_s"])
      if best in compared:
        continue
      compared.add(best)
      b = fds[best]
      for meth in ("gradient LM, one compiled loop", "gradient LM, stepped (as the CLI)"):
        g = out[meth]
        if g["to_target_s"] is None:
          print(f"  {meth} vs {best}: n/a (did not reach the target)")
          continue
        print(f"  speed-up to target, {meth} vs {best}: {b['to_target_s'] / g['to_target_s']:.1f}x run, "
              f"{(b['to_target_s'] + b['compile_s']) / (g['to_target_s'] + g['compile_s']):.1f}x with compilation")
  load1 = os.getloadavg()
  print(f"\nload average at end {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")


if __name__ == "__main__":
  main()
