"""`tendonsim evaluate --mechanism tensegrity`: the joint's networks (restored, or trained here on the plants they
will control), then `jaxtensegrity.evaluation.evaluate` (the controllers on the uncertain plant).

Here rather than in `jaxtensegrity`, which may not import the training code (`learn` sits above it).
"""

import dataclasses

import jax

from jaxtensegrity import uncertainty
from jaxtensegrity.evaluation import BUILTIN, HORIZON, controllers_from, evaluate
from jaxtensegrity.params import JointParams
from tendonsim import evaluation
from tendonsim.learn import setup as learn_setup, tensegrity as learn_tensegrity

__all__ = ["BUILTIN", "SOURCES", "networks", "study"]
SOURCES = ("learn/evaluation.py", "jaxtensegrity/evaluation.py", "jaxtensegrity/uncertainty.py")  # what makes its results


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


def study(p: JointParams, opts: evaluation.Options, progress=None) -> evaluation.Outcome:
  """`evaluate` for the command line: the networks (`networks`), the nominal closed loop, the controllers."""
  specs = evaluation.parse_controllers(opts.controllers, BUILTIN)
  controllers_from(specs, None)  # a bad gain file is an error before the networks are trained
  pose, comp, origin = networks(p, opts, progress)
  setup = learn_setup.control_setup(p, pose, comp, mode="model")
  ctrl = controllers_from(specs, setup.nets)
  out = evaluate(setup, ctrl, plant=opts.plant, n=opts.n, seed=opts.seed,
                 horizon=HORIZON if opts.horizon is None else opts.horizon, progress=progress)
  return dataclasses.replace(out, config={**out.config, "networks": origin})
