"""`tendonsim replay`: watch a short simulated run, rendered to an animated GIF or played in MuJoCo's viewer."""

import os
import sys

from tendonsim import cliargs
from tendonsim.scripts import frontend
from tendonsim.errors import InputError


def add_arguments(sub, mechanisms):
  r = sub.add_parser("replay", help="watch a short simulated run: an animated GIF (offscreen) or MuJoCo's viewer",
                     description="Simulate a short run (tensegrity: antagonistic motor motion from a 3 N pretension; "
                                 "gripper: the G5 pinch of the 50 mm cylinder, then its release) and replay its "
                                 "joint positions on the MuJoCo model. Offscreen rendering uses MUJOCO_GL (default "
                                 "here: egl).")
  r.add_argument("--mechanism", choices=mechanisms, default="tensegrity")
  r.add_argument("--params", default=frontend.DEFAULT_PARAMS, help=frontend.PARAMS_HELP)
  r.add_argument("--seconds", type=float, default=2.0, help="simulated time (default: 2; gripper: split equally "
                                                              "between grasp and hold)")
  r.add_argument("--fps", type=float, default=25.0, help="frames per second of the replay (default: 25)")
  r.add_argument("--out", default=None, help="GIF to write (default: MECHANISM_replay.gif)")
  r.add_argument("--png-dir", default=None, help="also write every frame as a PNG into this directory")
  r.add_argument("--viewer", action="store_true", help="play in mujoco.viewer (needs a display) instead of a GIF")
  r.add_argument("--seed", type=int, default=0, help="unused: the run draws no noise; accepted for uniformity")
  r.add_argument("--force", action="store_true", help="overwrite an existing GIF")
  for action in r._actions:
    if action.dest in ("out", "png_dir", "force"):
      cliargs.only(action, "does not apply with --viewer (nothing is written)", viewer=(False,))


def run(args, load_params) -> int:
  if not args.seconds > 0 or not args.fps > 0:
    raise InputError(f"--seconds and --fps must be > 0, got {args.seconds:g} and {args.fps:g}")
  out = f"{args.mechanism}_replay.gif" if args.out is None else args.out
  from tendonsim import outputs
  outputs.check_inputs({"--params": frontend.params_path(args.params)}, [out], [args.png_dir])
  if not args.viewer and os.path.exists(out) and not args.force:
    raise InputError(f"output '{out}' exists; pass --force to overwrite it")
  if not args.viewer:
    os.environ.setdefault("MUJOCO_GL", "egl")
  from tendonsim.scripts import runtime
  runtime.setup(x64=True)
  with runtime.quiet_stdout():
    import numpy as np
    from tendonsim import registry, replay
  p, _ = load_params(args.params, args.mechanism)
  mj, qpos, dt = registry.get(args.mechanism).replay_motion(p, args.seconds)
  every = max(1, round(1.0 / (args.fps * dt)))
  qpos = np.asarray(qpos)
  if args.viewer:
    replay.view(mj, qpos[::every], every * dt)
    return 0
  try:
    images = replay.frames(mj, qpos, every=every)
  except Exception as e:  # no OpenGL context: say which backend to try
    raise InputError(f"offscreen rendering failed with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} ({type(e).__name__}: "
                     f"{str(e).splitlines()[0] if str(e) else ''}); try MUJOCO_GL=egl or osmesa, or --viewer") from None
  replay.save_gif(out, images, 1.0 / (every * dt))
  if args.png_dir:
    replay.save_pngs(args.png_dir, images)
  print(f"wrote {out}: {len(images)} frames of {args.seconds:g} s at {1.0 / (every * dt):.3g} fps"
        + (f", PNGs in {args.png_dir}" if args.png_dir else ""), file=sys.stderr)
  return 0
