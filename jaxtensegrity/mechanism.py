"""The joint under `tendonsim.mechanism.Mechanism`: what the studies and the command line call.

The joint's closed loop needs its two networks (the pose map and the compensator), which `learn` trains; this
module is the one place of `jaxtensegrity` that sits above `learn` (tests/test_layout.py), and nothing in the
package imports it. The plant perturbations of the sweep and the tuning are the shipped fit's intervals
(`sysid.paper.perturbation_sigmas`).
"""

import dataclasses
import os
import time

import jax
import jax.numpy as jnp

from jaxtensegrity import demo, experiments, figures, model, params, plots, report
from jaxtensegrity import design_problem as joint_design
from jaxtensegrity import scenarios as joint_scenarios, tune as joint_tune
from jaxtensegrity.evaluation import BUILTIN
from tendonsim import criteria, evaluation, targets, tuning
from tendonsim.errors import InputError
from tendonsim.learn import (control_figures, evaluation as learn_evaluation, setup as learn_setup,
                             tensegrity as learn_tensegrity)
from tendonsim.mechanism import DesignOptions, Part, load_named, ReproduceOptions, SweepOptions, TuneInputs
from tendonsim.sysid import crossval as sysid_crossval, paper

__all__ = ["model", "params"]
NAME = "tensegrity"
PACKAGE = "jaxtensegrity"
GAINS = joint_tune.NAMES
CONTROLLERS = BUILTIN
EVALUATION_SOURCES = learn_evaluation.SOURCES
SWEEP_HORIZON = 12.0  # s: a T3 segment's length


def load_params(spec: str) -> tuple:
  """design | calibrated | a path -> (JointParams, the set's name)."""
  return load_named(params, spec)


def default_config() -> SweepOptions:
  return SweepOptions(horizon=SWEEP_HORIZON)


def scenarios_config(config: SweepOptions) -> SweepOptions:
  return config if config.horizon is not None else dataclasses.replace(config, horizon=SWEEP_HORIZON)


def scenarios(key, config: SweepOptions) -> tuple:
  """config.n held-out T3-like scenarios (`jaxtensegrity.joint_scenarios.draw`), the plant perturbed within the fit's
  intervals."""
  s = joint_scenarios.draw(key, config.n, scenarios_config(config).horizon,
                     perturb_sigma=paper.perturbation_sigmas(paper.TENSEGRITY_FIT))
  return s, joint_scenarios.in_axes(s)


def _setup(p, models, seed, pose_inputs, mode="compensated", float32=False, progress=None):
  pose, comp, origin = learn_setup.estimators(p, models=models, seed=seed, pose_inputs=pose_inputs,
                                              dtype="float32" if float32 else None, progress=progress)
  return learn_setup.control_setup(p, pose, comp, mode=mode, t1_points=11), origin


def check_sweep(options: SweepOptions) -> None:
  """The horizon within [1, 600] s (at least a 1 s window of Eq. 1); float32 only with networks to restore (they
  train in float64)."""
  if options.horizon is not None and not 1.0 <= options.horizon <= 600.0:
    raise ValueError(f"horizon: must be in [1, 600] s, got {options.horizon}")
  if options.float32 and not options.models:
    raise ValueError("float32: for the tensegrity needs --models DIR (networks trained in float64, e.g. by "
                     "`tendonsim reproduce`, under DIR/models)")


def sweep(p, options: SweepOptions, progress=None):
  """The stiffness-control sweep (`jaxtensegrity.joint_scenarios.sweep_study`) with the networks of `learn.setup`, the
  plant perturbed within the shipped fit's intervals (`sysid.paper.perturbation_sigmas`)."""
  options = scenarios_config(options)
  setup, origin = _setup(p, options.models, options.seed, options.pose_inputs, options.mode, options.float32,
                         progress)
  names = paper.TENSEGRITY_FIT
  weights = [float(jnp.sum(jnp.abs(x))) for x in jax.tree.leaves(setup.nets)]
  study = joint_scenarios.sweep_study(setup, options.n, options.seed, options.horizon, perturb_names=names,
                                perturb_sigma=paper.perturbation_sigmas(names),
                                config={"estimators": origin, "weights": weights})
  return dataclasses.replace(study, meta={**study.meta, "estimators": origin})


def tune(p, options: tuning.TuneOptions, inputs: TuneInputs, progress=None) -> dict:
  """`jaxtensegrity.tune.study` with the networks of `learn.setup`, perturbations from `sysid.paper`."""
  setup, origin = _setup(p, inputs.models, options.seed, inputs.pose_inputs, progress=progress)
  names = paper.TENSEGRITY_FIT
  doc = joint_tune.study(setup, options, perturb_names=names,
                         perturb_sigma=paper.perturbation_sigmas(names) if options.perturbed else (),
                         progress=progress)
  doc["meta"]["estimators"] = origin
  return doc


def check_tune(options: tuning.TuneOptions) -> None:
  joint_tune.check(options)


def evaluate(p, options: evaluation.Options, progress=None) -> evaluation.Outcome:
  """`learn.evaluation.study`: the networks, then every controller on the uncertain plant."""
  return learn_evaluation.study(p, options, progress)


def reproduce(p, seed: int, options: ReproduceOptions, progress=None) -> list:
  """T1-T2 (`jaxtensegrity.figures`), then T3-T5 with the networks trained here (`learn.control_figures`, their
  checkpoints under options.models_dir)."""
  parts = [Part("protocols", *figures.run(p, seed, progress))]
  settings = learn_tensegrity.TrainSettings.paper() if options.paper_size else learn_tensegrity.TrainSettings()
  parts.append(Part("control", *control_figures.run(p, seed, options.models_dir, settings, options.pose_inputs,
                                                    progress)))
  return parts


def crossval(params_name: str, reproduced: list, seed: int, options: ReproduceOptions, progress=None) -> dict:
  """The calibration's leave-one-figure-out run at the shipped calibrated set (`sysid.crossval`), with the runs
  at the held-out values of the entries fitted on one figure each (`held_out`)."""
  return sysid_crossval.run(NAME, params.calibrated(), progress,
                            held_out(params_name, reproduced, seed, options, progress))


def _target(name: str | None):
  """The paper's target ("paper", None), "wide", or a target file."""
  named = {None: joint_design.PAPER, "paper": joint_design.PAPER, "wide": joint_design.WIDE}
  return named[name] if name in named else joint_design.load_target(name)


def design_problem(p, target: str | None):
  return joint_design.problem(p, _target(target))


def design(p, options: DesignOptions, progress=None) -> tuple:
  """`jaxtensegrity.design_problem.study` from p toward `_target(options.target)`; robust draws from the shipped
  fit's covariance (sysid/data/paper_fit.json)."""
  target = _target(options.target)
  draws = None
  if options.robust:
    draws = joint_design.draws_from_sysid(paper.shipped_fit(NAME), options.robust, options.seed)
  return target, joint_design.study(p, target, options.budget, draws, starts=options.starts, seed=options.seed)


def replay_motion(p, seconds: float) -> tuple:
  """`jaxtensegrity.demo.motion`: the joint swung by its motors."""
  m = model.put_model(p)
  qpos = jax.jit(lambda q: demo.motion(q, m, seconds=seconds))(p)
  return model.mj_model(p), qpos, float(p.timestep)


def _t3_held_out(seed: int, options: ReproduceOptions, progress=None) -> dict:
  """T3 with the fixation radius at its held-out value: T1's calibration refitted from the design set there, both
  maps trained on that joint, T3 once (`learn.control_figures.t3_run`)."""
  t0 = time.perf_counter()
  q, fit = sysid_crossval.refit_open(NAME, sysid_crossval.held_out_spec(NAME, "r_distal")["value"])
  settings = learn_tensegrity.TrainSettings.paper() if options.paper_size else learn_tensegrity.TrainSettings()
  rows, _, timings, _ = control_figures.t3_run(q, seed, settings, options.pose_inputs, progress)
  return {"figures": rows, "seconds": time.perf_counter() - t0, "set": fit, "timings": timings}


def _t5_held_out(p, reproduced: list) -> dict:
  """T5 with the free-drive arm at its held-out value: the rigid probe's peak rerun, the joint's peak (which the
  arm does not enter) taken from the reproduction's T5.joint_peak row."""
  t0 = time.perf_counter()
  impulse = experiments.impulse_setup()
  value = sysid_crossval.held_out_spec(NAME, "arm_mass")["value"]
  impulse = impulse.replace(**{k: jnp.full_like(getattr(impulse, k), v) for k, v in value.items()})
  joint = next(f["sim"] for f in reproduced if f["id"] == "T5.joint_peak")
  t5 = {"joint_peak_N": joint, "rigid_peak_N": float(experiments.rigid_peak(impulse, p.timestep)),
        "setup": {k: float(getattr(impulse, k)) for k in ("arm_mass", "arm_damping")}}
  return {"figures": control_figures.t5_figures(t5), "seconds": time.perf_counter() - t0, "set": t5["setup"]}


def held_out(params_name: str, reproduced: list, seed: int, options: ReproduceOptions, progress=None) -> dict:
  """T3 with the fixation radius held out (`_t3_held_out`) and T5 with the arm held out (`_t5_held_out`), beside
  the calibrated set's figures; for another set, nothing is run (the fitted errors are the calibrated set's)."""
  skipped = sysid_crossval.not_calibrated(params_name)
  if skipped is not None:
    return skipped
  runs = {"r_distal": _t3_held_out(seed, options, progress), "arm_mass": _t5_held_out(params.calibrated(), reproduced)}
  mine = criteria.load(criteria.path(NAME)).rows
  return {"figures": [f for f in reproduced if f["id"] in mine], "runs": runs, "not_run": None}


def sweep_trace(path: str, record: dict) -> None:
  plots.sweep_trace(path, record["rec"], record["title"])


def tune_plot(path: str, doc: dict) -> str:
  return plots.tune_summary(path, doc)


def report_part(out_dir: str, part: Part, params_name: str) -> str:
  """T1-T2's plots and section ("protocols"), or T3-T5's and Fig. 9's ("control")."""
  paper_figures = targets.TENSEGRITY
  if part.name == "protocols":
    part.raw["T1"]["set"] = params_name
    plots.t1_curves(os.path.join(out_dir, "t1_force_deflection.png"), part.raw["T1"], paper_figures["T1"])
    plots.t2_bode(os.path.join(out_dir, "t2_bode.png"), part.raw["T2"], paper_figures["T2"])
    return report.tensegrity_section(part.figures, part.raw, params_name)
  if part.name == "control":
    plots.t3_control(os.path.join(out_dir, "t3_stiffness_control.png"), part.raw["T3"],
                     (paper_figures["T3.mode1"], paper_figures["T3.mode2"]))
    plots.t5_impulse(os.path.join(out_dir, "t5_impulse.png"), part.raw["T5"], paper_figures["T5.rigid_over_joint"],
                     paper_figures["T5.joint"])
    plots.fig9_scan(os.path.join(out_dir, "fig9_scan.png"), part.raw["Fig9"], paper_figures["Fig9.rc"],
                    paper_figures["Fig9.joint"])
    return report.control_section(part.figures, part.raw)
  raise InputError(f"reproduction part: expected protocols or control, got {part.name!r}")
