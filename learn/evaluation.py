"""`tendonsim evaluate --mechanism tensegrity`: the joint's networks (restored, or trained here on the plants they
will control), then `jaxtensegrity.evaluation.evaluate` (the controllers on the uncertain plant).

Here rather than in `jaxtensegrity`, which may not import the training code (`learn` sits above it).
"""

import dataclasses

import jax

from jaxtensegrity import uncertainty
from jaxtensegrity.evaluation import BUILTIN, HORIZON, check_plants, controllers_from, evaluate
from jaxtensegrity.params import JointParams
from tendonsim import evaluation
from tendonsim.errors import InputError
from tendonsim.learn import setup as learn_setup, tensegrity as learn_tensegrity

__all__ = ["BUILTIN", "CALIBRATIONS", "SOURCES", "networks", "per_plant", "study"]
SOURCES = ("learn/evaluation.py", "learn/tensegrity.py", "learn/train.py", "jaxtensegrity/evaluation.py",
           "jaxtensegrity/uncertainty.py")  # what makes its results (the networks trained here included)


def networks(p: JointParams, opts: evaluation.Options, progress=None):
  """(pose, comp, origin): restored from opts.models, or trained here: the pose map on the nominal joint (it is the
  estimator's), the compensator on static loads of 16 drawn plants for the uncertain plant (paper §2.3: trained on
  the joint it will control; draws of train_seed, apart from the evaluation's) or of the nominal joint."""
  if opts.models:
    return learn_setup.restore_maps(opts.models, None, p)
  pose, pose_rep = learn_tensegrity.train_pose_map(p, opts.train_seed)
  data = None
  if opts.plant == "uncertain":
    draws = uncertainty.draw(jax.random.fold_in(jax.random.PRNGKey(opts.train_seed), 1000), p, 16)
    data = learn_tensegrity.uncertain_load_dataset(p, pose, draws.plant, opts.train_seed)
  comp, _ = learn_tensegrity.train_compensator(p, p, pose, opts.train_seed, data=data)
  return pose, comp, (f"trained here (seed {opts.train_seed}): pose map on the nominal joint, compensator on "
                      f"{'16 drawn plants' if data is not None else 'the nominal joint'}")


CALIBRATIONS = ("nominal", "per-plant")


def per_plant(p: JointParams, opts: evaluation.Options):
  """calibrate(plants) -> (stacked networks, report) for `evaluate`: each drawn plant's own pose map and
  compensator (`learn.tensegrity.calibrate`, seed train_seed), the estimator's geometry the nominal p."""
  def calibrate(plants):
    poses, comps, report = learn_tensegrity.calibrate(p, plants, opts.train_seed)
    return learn_tensegrity.stacked_nets(poses, comps), report
  return calibrate


def check_calibration(opts: evaluation.Options) -> None:
  """InputError for an unknown calibration, per-plant with restored networks, or a plant count outside 1..n."""
  check_plants(opts.plants, opts.n)
  if opts.calibration not in CALIBRATIONS:
    raise InputError(f"--calibration: expected one of {', '.join(CALIBRATIONS)}, got {opts.calibration!r}")
  if opts.calibration == "per-plant" and opts.models:
    raise InputError("--calibration per-plant trains each plant's networks here: it takes no --models")


def study(p: JointParams, opts: evaluation.Options, progress=None) -> evaluation.Outcome:
  """`evaluate` for the command line: the networks (`networks`), the nominal closed loop, the controllers; with
  calibration "per-plant", each drawn plant's own networks (`per_plant`) in the loop instead."""
  check_calibration(opts)
  specs = evaluation.parse_controllers(opts.controllers, BUILTIN)
  controllers_from(specs, None)  # a bad gain file is an error before the networks are trained
  pose, comp, origin = networks(p, opts, progress)
  setup = learn_setup.control_setup(p, pose, comp, mode="model")
  ctrl = controllers_from(specs, setup.nets)
  calibrate = per_plant(p, opts) if opts.calibration == "per-plant" else None
  if calibrate is not None:
    origin = (f"per plant (seed {opts.train_seed}): each drawn plant's own pose map on its locked-spring poses and "
              "compensator on its static loads, the estimator's geometry nominal (the nominal networks build the "
              "setup only)")
  # the IMU tare maps a reading onto the nominal joint's angles, which the nominal pose map was trained on; a
  # plant's own pose map was trained on that plant's own IMU, mounting bias and start pose included: no tare
  out = evaluate(setup, ctrl, plant=opts.plant, n=opts.n, seed=opts.seed, plants=opts.plants, calibrate=calibrate,
                 horizon=HORIZON if opts.horizon is None else opts.horizon, tare=calibrate is None,
                 progress=progress)
  return dataclasses.replace(out, config={**out.config, "networks": origin, "calibration_mode": opts.calibration})
