"""`tendonsim reproduce`: the documents' experiments in simulation, figures.json, report.md and the plots."""

import os
import shutil
import sys
import tempfile

from tendonsim import cliargs, registry
from tendonsim.scripts import frontend
from tendonsim.errors import InputError


def add_arguments(sub) -> None:
  r = sub.add_parser("reproduce", help="run the documents' protocols and write figures.json, report.md and plots",
                     description="Run the documents' experiments in simulation and compare with their figures.")
  r.add_argument("--mechanism", choices=frontend.MECHANISMS + ("all",), default="all",
                 help="which mechanism (default: all built)")
  r.add_argument("--params", default=frontend.DEFAULT_PARAMS, help=frontend.PARAMS_HELP)
  r.add_argument("--out", default="reproduce-out", help="output directory (default: reproduce-out)")
  r.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default: 0)")
  r.add_argument("--force", action="store_true", help="replace an existing output directory")
  r.add_argument("--no-progress", action="store_true", help="no progress bars")
  r.add_argument("--paper-size", action="store_true", help="T3-T5 with the paper's 10 x 100 networks (slower)")
  r.add_argument("--pose-inputs", choices=("imu", "imu+tension"), default="imu",
                 help="T3-T5 pose map: z = g(R) from the IMU alone (default: the paper's inputs, which hold under "
                      "load on the calibrated joint, as on the prototype) or g(R, F_t) from the IMU and the tension "
                      "readings, trained on the static loads as well (beyond the paper)")
  for action in r._actions:
    if action.dest in ("paper_size", "pose_inputs"):
      cliargs.only(action, "applies to the tensegrity's T3-T5 only",
                   mechanism=registry.reading("reproduce", action.dest) + ("all",))


def run(args) -> int:
  from tendonsim.scripts import runtime
  out = os.path.abspath(args.out)
  from tendonsim import outputs
  outputs.check_inputs({"--params": frontend.params_path(args.params)}, dirs=[args.out])
  outputs.check_dir(args.out, args.force, owned=("figures.json", "crossval.json", "report.md", "*.png",
                                                             "models"))
  mechanisms = frontend.MECHANISMS if args.mechanism == "all" else (args.mechanism,)
  if args.params not in ("design", "calibrated") and len(mechanisms) > 1:
    raise InputError("--params PATH holds one mechanism's parameters: pass --mechanism tensegrity or gripper with it")
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    from tendonsim import mechanism, reproduction
  sets = {m: frontend.load_params(args.params, m) for m in mechanisms}  # validate every input before any work
  os.makedirs(os.path.dirname(out), exist_ok=True)
  work = tempfile.mkdtemp(dir=os.path.dirname(out), prefix=".tmp-reproduce-")
  try:
    options = mechanism.ReproduceOptions(paper_size=args.paper_size, pose_inputs=args.pose_inputs,
                                         models_dir=os.path.join(work, "models"))
    reproduction.write(work, reproduction.run(sets, args.seed, options, work, frontend.git_commit(),
                                              frontend.progress(args.no_progress)))
    if os.path.exists(out):
      old = out + ".old-" + str(os.getpid())
      os.rename(out, old)
      os.rename(work, out)
      shutil.rmtree(old, ignore_errors=True)
    else:
      os.rename(work, out)
  except BaseException:
    shutil.rmtree(work, ignore_errors=True)
    raise
  print(f"wrote {out}/figures.json, crossval.json, report.md and plots", file=sys.stderr)
  return 0
