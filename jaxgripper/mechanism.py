"""The gripper under `tendonsim.mechanism.Mechanism`: what the studies and the command line call."""

import os
import time

import jax.numpy as jnp

import jax

from jaxgripper import demo, evaluation as gripper_evaluation, figures, model, params, plots, protocols, report
from jaxgripper import design_problem as gripper_design
from jaxgripper import scenarios as gripper_scenarios, tune as gripper_tune
from tendonsim import criteria, evaluation, targets, tuning
from tendonsim.errors import InputError
from tendonsim.mechanism import DesignOptions, Part, load_named, ReproduceOptions, SweepOptions, TuneInputs
from tendonsim.sysid import crossval as sysid_crossval, paper
from tendonsim.verdicts import CRITERIA

__all__ = ["model", "params"]
NAME = "gripper"
PACKAGE = "jaxgripper"
GAINS = gripper_tune.NAMES
CONTROLLERS = gripper_evaluation.BUILTIN
EVALUATION_SOURCES = gripper_evaluation.SOURCES


def load_params(spec: str) -> tuple:
  """design | calibrated | a path -> (GripperParams, the set's name)."""
  return load_named(params, spec)


def default_config() -> SweepOptions:
  return SweepOptions(horizon=gripper_scenarios.HORIZON_S)


def scenarios(key, config: SweepOptions) -> tuple:
  """config.n pinch scenarios (`jaxgripper.scenarios.scenarios`) around the design set."""
  horizon = gripper_scenarios.HORIZON_S if config.horizon is None else config.horizon
  return gripper_scenarios.scenarios(key, config.n, gripper_scenarios.base_params(params.design()), horizon), gripper_scenarios.IN_AXES


def check_sweep(options: SweepOptions) -> None:
  """Every option the sweep takes runs (the horizon's range is the command line's)."""


def sweep(p, options: SweepOptions, progress=None):
  """The pinch sweep (`jaxgripper.scenarios.sweep_study`)."""
  horizon = gripper_scenarios.HORIZON_S if options.horizon is None else options.horizon
  return gripper_scenarios.sweep_study(p, options.n, options.seed, horizon, options.release)


def tune(p, options: tuning.TuneOptions, inputs: TuneInputs, progress=None) -> dict:
  """`jaxgripper.tune.study`; the inputs (networks) do not apply."""
  return gripper_tune.study(p, options, progress)


def check_tune(options: tuning.TuneOptions) -> None:
  gripper_tune.check(options)


def evaluate(p, options: evaluation.Options, progress=None) -> evaluation.Outcome:
  """`jaxgripper.evaluation.study`: open loop and the force loop on the uncertain plant."""
  return gripper_evaluation.study(p, options, progress)


def reproduce(p, seed: int, options: ReproduceOptions, progress=None) -> list:
  """The thesis's protocols (`jaxgripper.figures`); the options do not apply."""
  return [Part("protocols", *figures.run(p, seed, progress))]


def crossval(params_name: str, reproduced: list, seed: int, options: ReproduceOptions, progress=None) -> dict:
  """The calibration's leave-one-figure-out run at the shipped calibrated set (`sysid.crossval`), with the runs
  at the held-out values of the entries fitted on one figure each (`held_out`)."""
  return sysid_crossval.run(NAME, params.calibrated(), progress,
                            held_out(params_name, reproduced, seed, options, progress))


def _target(name: str | None):
  """The thesis's target ("thesis", None) or a target file."""
  return gripper_design.THESIS if name in (None, "thesis") else gripper_design.load_target(name)


def design_problem(p, target: str | None):
  return gripper_design.problem(p, _target(target))


def design(p, options: DesignOptions, progress=None) -> tuple:
  """`jaxgripper.design_problem.study` from p toward `_target(options.target)`; robust draws of the spring law from
  the shipped fit's covariance (sysid/data/paper_fit.json)."""
  target = _target(options.target)
  draws = None
  if options.robust:
    draws = gripper_design.law_draws_from_sysid(paper.shipped_fit(NAME), options.robust, options.seed)
  return target, gripper_design.study(p, target, options.budget, draws, starts=options.starts, seed=options.seed)


def replay_motion(p, seconds: float) -> tuple:
  """`jaxgripper.demo.grasp_and_release`: half the time grasping, half holding; one record a control cycle."""
  m = model.put_model(p)
  qpos = jax.jit(lambda q: demo.grasp_and_release(q, m, grasp_time=seconds / 2, hold_time=seconds / 2))(p)
  return model.mj_model(p, object_y=0.0), qpos, float(p.control_period)


def held_out(params_name: str, reproduced: list, seed: int, options: ReproduceOptions, progress=None) -> dict:
  """G6 with its hand-set error sources held out, and Fig. 21's envelope grasp at its first case
  (`sysid.crossval.held_out_spec`), on the calibrated set; the seed and options do not apply."""
  skipped = sysid_crossval.not_calibrated(params_name)
  if skipped is not None:
    return skipped
  p = params.calibrated()
  spec = sysid_crossval.held_out_spec(NAME, "G6.sources")
  q = p.replace(**{k: jnp.full_like(getattr(p, k), v) for k, v in spec["value"].items()},
                **{k: getattr(p, v) for k, v in spec.get("from", {}).items()})
  runs = {}
  t0 = time.perf_counter()
  rows, _ = figures.g6(q)
  runs["G6.sources"] = {"figures": rows, "seconds": time.perf_counter() - t0,
                        "set": {k: float(getattr(q, k)) for k in ("knot_slip", "plate_k", "diff_mu")}}
  t0 = time.perf_counter()
  case = protocols.fig21_envelope_first(p)
  rows, env = figures.envelope_run(p, case)
  runs["Fig21.envelope"] = {"figures": rows, "seconds": time.perf_counter() - t0, "set": env["case"]}
  mine = criteria.load(criteria.path(NAME)).rows
  return {"figures": [f for f in reproduced if f["id"] in mine], "runs": runs, "not_run": None}


def sweep_trace(path: str, record: dict) -> None:
  plots.sweep_trace(path, record["tr"], record["t_release"], record["force"], record["pulse"], record["title"])


def tune_plot(path: str, doc: dict) -> str:
  return plots.tune_summary(path, doc)


def report_part(out_dir: str, part: Part, params_name: str) -> str:
  """The protocols' plots (cam, G1-G5) and the gripper's section of report.md."""
  if part.name != "protocols":
    raise InputError(f"reproduction part: expected protocols, got {part.name!r}")
  raw, paper = part.raw, targets.GRIPPER
  path = lambda name: os.path.join(out_dir, name)
  plots.cam(path("cam_spring.png"), raw["cam"])
  plots.g1_family(path("g1_torque_deflection.png"), raw["G1"], paper)
  plots.g3_route(path("g3_tension_route.png"), raw["G3"], paper["G3"])
  plots.g3_pause(path("g3_pause.png"), raw["G3"]["pause"])
  plots.g4_traces(path("g4_stiffening.png"), raw["G4"], change=CRITERIA["G4.change"].value,
                  q2_dev=CRITERIA["G4.q2_dev"].value, factor=paper["G4.k_factor"])  # a target, judged +-1 %
  plots.g5_grasp(path("g5_grasp.png"), raw["G5"], paper["G5.mass"])
  plots.g5_map(path("g5_map.png"), raw["G5"])
  plots.g5_fig21(path("g5_fig21.png"), raw["G5"]["fig21"])
  plots.g2_loops(path("g2_hysteresis.png"), raw["G2"], paper["G2.k2"], paper["G2.k2_err"])
  return report.gripper_section(part.figures, raw, params_name)
