"""`tendonsim params`, `export-mjcf` and `simulate`: a parameter file, the generated MJCF, a simulated bench log."""

import sys

from tendonsim.scripts import frontend
from tendonsim.errors import InputError


def add_arguments(sub) -> None:
  e = sub.add_parser("export-mjcf", help="write the generated MJCF (bodies, tendons, motors; not the custom forces)",
                     description="Write the MJCF generated from a parameter set. The tendon, spring, friction and "
                                 "contact forces are custom laws applied from JAX and are not in the file: opened "
                                 "alone in `python -m mujoco.viewer` and simulated, the model flies apart. To watch "
                                 "a simulated run, use `tendonsim replay`.")
  e.add_argument("--mechanism", choices=frontend.MECHANISMS, default="tensegrity")
  e.add_argument("--params", default=frontend.DEFAULT_PARAMS, help=frontend.PARAMS_HELP)
  e.add_argument("--out", default=None, help="output file (default: MECHANISM.xml)")
  e.add_argument("--seed", type=int, default=0, help="unused; accepted for uniformity")
  e.add_argument("--force", action="store_true", help="overwrite an existing file")
  sm = sub.add_parser("simulate", help="run a protocol and write a bench log with the set's sensor noise",
                      description="Simulate a protocol and write LOG.csv with its JSON sidecar.")
  sm.add_argument("--mechanism", choices=frontend.MECHANISMS, required=True)
  sm.add_argument("--protocol", required=True, help="tensegrity: load_deflection; gripper: spring_force_deflection, "
                                                      "tension_route, torque_deflection")
  sm.add_argument("--params", default=frontend.DEFAULT_PARAMS, help=frontend.PARAMS_HELP)
  sm.add_argument("--seed", type=int, default=0, help="noise seed (default: 0)")
  sm.add_argument("--out", required=True, help="LOG.csv to write (LOG.csv.json beside it)")
  sm.add_argument("--force", action="store_true", help="overwrite an existing log")
  pp = sub.add_parser("params", help="print or write a full parameter file",
                      description="Print or write a full parameter file (design defaults, optionally changed).")
  pp.add_argument("--mechanism", choices=frontend.MECHANISMS, required=True)
  pp.add_argument("--params", default=frontend.DEFAULT_PARAMS, help=frontend.PARAMS_HELP)
  pp.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="change a parameter (JSON value)")
  pp.add_argument("--out", default=None, help="write here instead of printing")
  pp.add_argument("--seed", type=int, default=0, help="unused; accepted for uniformity")
  pp.add_argument("--force", action="store_true", help="overwrite an existing file")


def run_export_mjcf(args) -> int:
  from tendonsim.scripts import runtime
  from tendonsim import pytree_io
  args.out = f"{args.mechanism}.xml" if args.out is None else args.out
  from tendonsim import outputs
  outputs.check_inputs({"--params": frontend.params_path(args.params)}, [args.out])
  outputs.check_files([args.out], args.force)
  with runtime.quiet_stdout():
    model = frontend.model_module(args.mechanism)
  p, _ = frontend.load_params(args.params, args.mechanism)
  text = model.mjcf(p)
  model.mj_model(p)  # fails loudly here, not in the viewer, if the MJCF is bad
  pytree_io.write_atomic(args.out, text, overwrite=True)
  print(f"wrote {args.out}: the model's structure only; the custom forces are not in it, so simulated alone (e.g. "
        f"python -m mujoco.viewer --mjcf={args.out}) it flies apart; watch a simulated run with `tendonsim replay`",
        file=sys.stderr)
  return 0


def run_simulate(args) -> int:
  from tendonsim.scripts import runtime
  from tendonsim import outputs
  outputs.check_inputs({"--params": frontend.params_path(args.params)}, [args.out, args.out + ".json"])
  outputs.check_files([args.out, args.out + ".json"], args.force, marker=args.out)  # the CSV is written last
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    import jax

    from tendonsim.sysid import experiments, logs
  if args.protocol not in experiments.SIMULATED[args.mechanism]:
    raise InputError(f"--protocol: '{args.protocol}' is not simulated for the {args.mechanism} "
                     f"(choose from {', '.join(experiments.SIMULATED[args.mechanism])})")
  p, name = frontend.load_params(args.params, args.mechanism)
  cols, noise = experiments.simulate(p, args.mechanism, args.protocol, jax.random.PRNGKey(args.seed))
  logs.write(args.out, args.mechanism, args.protocol, cols, noise,
             {"simulated": True, "params": name, "seed": args.seed}, overwrite=True)
  print(f"wrote {args.out} and {args.out}.json", file=sys.stderr)
  return 0


def run_params(args) -> int:
  from tendonsim.scripts import runtime
  from tendonsim import outputs, pytree_io
  if args.out is not None:
    outputs.check_inputs({"--params": frontend.params_path(args.params)}, [args.out])
    outputs.check_files([args.out], args.force)
  with runtime.quiet_stdout():
    p, _ = frontend.load_params(args.params, args.mechanism)
  mod = frontend.params_module(args.mechanism)
  data = pytree_io.set_values(type(p), pytree_io.to_dict(p), args.set)  # a scalar fills a vector field
  q = mod.validate(pytree_io.from_dict(type(p), data, "--set"))
  text = mod.to_json(q)
  if args.out is not None:
    pytree_io.write_atomic(args.out, text, overwrite=args.force)
    print(f"wrote {args.out}", file=sys.stderr)
  else:
    sys.stdout.write(text)
  return 0
