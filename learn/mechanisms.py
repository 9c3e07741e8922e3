"""The registry of mechanisms: each answers to the same names, so a front end or a study never branches on one.

A `Mechanism` holds its parameter module (design(), load(path), save(), validate(), to_json()), its model module
(mjcf(p), mj_model(p), put_model(p)), the pieces of one closed-loop scenario in the manner of MuJoCo Playground
(`default_config()`; `prepare(p, config)` -> the simulated loop; `scenarios(key, config)` -> (batch, in_axes) for
one `jax.vmap`; `run_one(loop, scenario, config)` -> metrics; `loss(loop, scenario, log_gains, config)` -> the
tuner's loss), and its studies: the documents' figures (`reproduce`), the robustness sweep (`sweep`) and the gain
tuning (`tune`).
"""

import dataclasses
import importlib
from types import ModuleType
from typing import Callable


@dataclasses.dataclass(frozen=True)
class ReproduceOptions:
  """What `reproduce` may vary beyond the parameters and the seed (the tensegrity's networks)."""

  paper_size: bool = False  # T3-T5 with the paper's 10 x 100 networks instead of 4 x 64
  pose_inputs: str = "imu"  # the pose map's inputs: "imu" (the paper's z = g(R)) or "imu+tension" (beyond the paper)


@dataclasses.dataclass(frozen=True)
class SweepOptions:
  """A robustness sweep's options common to both mechanisms, and those only one reads (marked)."""

  n: int = 4096  # scenarios
  seed: int = 0  # seed of the scenario draws (and of the networks trained here)
  horizon: float | None = None  # s per scenario; None: the mechanism's default
  release: bool = True  # gripper: let the object go after the grasp (Exp. 5) instead of holding it (Exp. 4)
  mode: str = "compensated"  # tensegrity: feedback mode, `jaxtensegrity.control.MODES`
  models: str | None = None  # tensegrity: trained networks (`learn.setup.restore_maps`); None: train them here
  pose_inputs: str = "imu"  # tensegrity, networks trained here: the pose map's inputs
  float32: bool = False  # tensegrity: restore the networks in single precision


@dataclasses.dataclass(frozen=True)
class Part:
  """One part of a mechanism's reproduction: its figures (figures.json rows), raw results and wall times."""

  name: str
  figures: list
  raw: dict
  timings: dict


@dataclasses.dataclass(frozen=True)
class Mechanism:
  """One mechanism's names. Its modules load on first use (`--help` and parameter files need no MJX)."""

  name: str
  package: str  # the mechanism's package, e.g. "jaxtensegrity"
  reproduce: Callable  # (p, seed, ReproduceOptions, models_dir | None, progress) -> list[Part]
  sweep: Callable  # (p, SweepOptions, progress) -> tendonsim.sweep.SweepStudy
  tune: Callable  # (p, tendonsim.tuning.TuneOptions, TuneInputs, progress) -> tune.json document
  gain_names: tuple  # the tuned gains, in their log-vector's order
  check_tune: Callable  # (TuneOptions) -> None; ValueError "field: why" for options it cannot run
  default_config: Callable  # () -> SweepOptions with the mechanism's defaults filled in
  prepare: Callable  # (p, SweepOptions, progress) -> the closed loop one scenario runs on
  scenarios: Callable  # (key, SweepOptions) -> (scenario batch, in_axes)
  run_one: Callable  # (loop, scenario, SweepOptions) -> {metric: scalar}
  loss: Callable  # (loop, scenario, log-gains, SweepOptions) -> the tuner's loss of one scenario

  @property
  def params(self) -> ModuleType:
    return importlib.import_module(f"{self.package}.params")

  @property
  def model(self) -> ModuleType:
    return importlib.import_module(f"{self.package}.model")


def _tensegrity_reproduce(p, seed: int, options: ReproduceOptions, models_dir, progress=None) -> list[Part]:
  """T1-T2 (`jaxtensegrity.figures`), then T3-T5 with the networks trained here (`learn.control_figures`, their
  checkpoints under models_dir)."""
  from jaxtensegrity import figures
  from tendonsim.learn import control_figures
  from tendonsim.learn import tensegrity as lt
  parts = [Part("protocols", *figures.run(p, seed, progress))]
  settings = lt.TrainSettings.paper() if options.paper_size else lt.TrainSettings()
  parts.append(Part("control", *control_figures.run(p, seed, models_dir, settings, options.pose_inputs, progress)))
  return parts


def _gripper_reproduce(p, seed: int, options: ReproduceOptions, models_dir, progress=None) -> list[Part]:
  """The thesis's protocols (`jaxgripper.figures`); the options and models_dir do not apply."""
  from jaxgripper import figures
  return [Part("protocols", *figures.run(p, seed, progress))]


TENSEGRITY_SWEEP_HORIZON = 12.0  # s: a T3 segment's length
GRIPPER_SWEEP_HORIZON = 3.5  # s: 1.5 s grasp, 2 s hold (jaxgripper.scenarios.HORIZON_S)


def _tensegrity_sweep(p, options: SweepOptions, progress=None):
  """The stiffness-control sweep (`jaxtensegrity.scenarios.sweep_study`) with the networks of `learn.setup`, the
  plant perturbed within the shipped fit's intervals (`sysid.paper.perturbation_sigmas`)."""
  import jax
  import jax.numpy as jnp

  from jaxtensegrity import scenarios
  from tendonsim.learn import setup as ls
  from tendonsim.sysid import paper
  horizon = TENSEGRITY_SWEEP_HORIZON if options.horizon is None else options.horizon
  pose, comp, origin = ls.estimators(p, models=options.models, seed=options.seed, pose_inputs=options.pose_inputs,
                                     dtype="float32" if options.float32 else None, progress=progress)
  setup = ls.control_setup(p, pose, comp, mode=options.mode, t1_points=11)
  names = paper.TENSEGRITY_FIT
  weights = [float(jnp.sum(jnp.abs(x))) for x in jax.tree.leaves(setup.nets)]
  study = scenarios.sweep_study(setup, options.n, options.seed, horizon, perturb_names=names,
                                perturb_sigma=paper.perturbation_sigmas(names),
                                config={"estimators": origin, "weights": weights})
  return dataclasses.replace(study, meta={**study.meta, "estimators": origin})


def _gripper_sweep(p, options: SweepOptions, progress=None):
  """The pinch sweep (`jaxgripper.scenarios.sweep_study`)."""
  from jaxgripper import scenarios
  horizon = scenarios.HORIZON_S if options.horizon is None else options.horizon
  return scenarios.sweep_study(p, options.n, options.seed, horizon, options.release)


@dataclasses.dataclass(frozen=True)
class TuneInputs:
  """What a tuning study needs beyond its options: the tensegrity's networks (`learn.setup.estimators`)."""

  models: str | None = None
  pose_inputs: str = "imu"


def _tensegrity_tune(p, opts, inputs: TuneInputs = TuneInputs(), progress=None) -> dict:
  """`jaxtensegrity.tune.study` with the networks of `learn.setup`, perturbations from `sysid.paper`."""
  from jaxtensegrity import tune
  from tendonsim.learn import setup as ls
  from tendonsim.sysid import paper
  pose, comp, origin = ls.estimators(p, models=inputs.models, seed=opts.seed, pose_inputs=inputs.pose_inputs,
                                     progress=progress)
  setup = ls.control_setup(p, pose, comp, t1_points=11)
  names = paper.TENSEGRITY_FIT
  doc = tune.study(setup, opts, perturb_names=names, perturb_sigma=paper.perturbation_sigmas(names) if opts.perturbed
                   else (), progress=progress)
  doc["meta"]["estimators"] = origin
  return doc


def _check_tune(package: str):
  """The mechanism's `tune.check`."""
  return lambda opts: importlib.import_module(f"{package}.tune").check(opts)


def _gripper_tune(p, opts, inputs: TuneInputs = TuneInputs(), progress=None) -> dict:
  """`jaxgripper.tune.study`; the inputs do not apply."""
  from jaxgripper import tune
  return tune.study(p, opts, progress)


def _tensegrity_prepare(p, config: SweepOptions, progress=None):
  """The `ControlSetup` on p with the networks of `learn.setup.estimators`."""
  from tendonsim.learn import setup as ls
  pose, comp, _ = ls.estimators(p, models=config.models, seed=config.seed, pose_inputs=config.pose_inputs,
                                dtype="float32" if config.float32 else None, progress=progress)
  return ls.control_setup(p, pose, comp, mode=config.mode, t1_points=11)


def _tensegrity_scenarios(key, config: SweepOptions):
  from jaxtensegrity import scenarios
  from tendonsim.sysid import paper
  s = scenarios.draw(key, config.n, config.horizon, perturb_sigma=paper.perturbation_sigmas(paper.TENSEGRITY_FIT))
  return s, scenarios.in_axes(s)


def _tensegrity_run_one(setup, s, config: SweepOptions):
  from jaxtensegrity import scenarios
  from tendonsim.sysid import paper
  return scenarios.run(setup, s, config.horizon, perturb_names=paper.TENSEGRITY_FIT)


def _tensegrity_loss(setup, s, z, config: SweepOptions):
  from jaxtensegrity import tune
  return tune.scenario_loss(z, setup, s, config.horizon)[0]


def _gripper_prepare(p, config: SweepOptions, progress=None):
  """(the base set, its MJX model)."""
  from jaxgripper import model, scenarios
  base = scenarios.base_params(p)
  return base, model.put_model(base)


def _gripper_scenarios(key, config: SweepOptions):
  from jaxgripper import params, scenarios
  return scenarios.scenarios(key, config.n, scenarios.base_params(params.design()), config.horizon), scenarios.IN_AXES


def _gripper_run_one(loop, s, config: SweepOptions):
  from jaxgripper import scenarios
  return scenarios.run_one(*loop, s, config.horizon, config.release)


def _gripper_loss(loop, s, z, config: SweepOptions):
  from jaxgripper import tune
  return tune.scenario_loss(z, *loop, s, config.horizon, config.release)


REGISTRY = {
    "tensegrity": Mechanism("tensegrity", "jaxtensegrity", _tensegrity_reproduce, _tensegrity_sweep, _tensegrity_tune,
                            ("ki", "kp", "bandwidth", "excitation"), _check_tune("jaxtensegrity"),
                            lambda: SweepOptions(horizon=TENSEGRITY_SWEEP_HORIZON), _tensegrity_prepare,
                            _tensegrity_scenarios, _tensegrity_run_one, _tensegrity_loss),
    "gripper": Mechanism("gripper", "jaxgripper", _gripper_reproduce, _gripper_sweep, _gripper_tune,
                         ("kp1", "kp2", "ramp_rate"), _check_tune("jaxgripper"),
                         lambda: SweepOptions(horizon=GRIPPER_SWEEP_HORIZON), _gripper_prepare, _gripper_scenarios,
                         _gripper_run_one, _gripper_loss),
}


def get(name: str) -> Mechanism:
  """The registered mechanism `name`; ValueError names the known ones."""
  if name not in REGISTRY:
    raise ValueError(f"mechanism: expected one of {', '.join(REGISTRY)}, got {name!r}")
  return REGISTRY[name]
