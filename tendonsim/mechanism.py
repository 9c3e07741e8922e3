"""The one interface both mechanisms answer to, and the registry that names them.

A mechanism is a module, `<package>/mechanism.py`, holding the names of `Mechanism` below with the signatures given
there (tests/test_mechanism.py checks them with `inspect.signature`, name by name). The studies (`tendonsim
reproduce`, `sweep`, `tune`, `evaluate`) and the command line call a mechanism only through these names, so that
neither branches on which mechanism it runs. `tendonsim.registry` names them; a third mechanism is one more module
and one more line there (docs/mechanisms.md).

Options shared by the studies live here as frozen dataclasses with their defaults in one place.
"""

import dataclasses
import os
from types import ModuleType
from typing import Any, Protocol, runtime_checkable

from tendonsim import evaluation, sweep, tuning

@dataclasses.dataclass(frozen=True)
class ReproduceOptions:
  """What `reproduce` may vary beyond the parameters and the seed (read by the mechanisms that train networks)."""

  paper_size: bool = False  # networks of the documents' size (10 x 100) instead of 4 x 64
  pose_inputs: str = "imu"  # the pose map's inputs: "imu" (the paper's z = g(R)) or "imu+tension" (beyond the paper)
  models_dir: str | None = None  # where networks trained during the reproduction are checkpointed


@dataclasses.dataclass(frozen=True)
class SweepOptions:
  """A robustness sweep's options. Each mechanism reads those that apply to it (`cliargs.only` in the front end
  refuses the others), and fills `horizon` with its own default."""

  n: int = 4096  # scenarios
  seed: int = 0  # seed of the scenario draws (and of networks trained here)
  horizon: float | None = None  # s per scenario; None: the mechanism's default
  release: bool = True  # let the object go after the grasp (Exp. 5) instead of holding it (Exp. 4)
  mode: str = "compensated"  # feedback mode of a loop with an estimator (`jaxtensegrity.control.MODES`)
  models: str | None = None  # trained networks to restore; None: train them here
  pose_inputs: str = "imu"  # networks trained here: the pose map's inputs
  float32: bool = False  # restore the networks in single precision


@dataclasses.dataclass(frozen=True)
class TuneInputs:
  """What a tuning study needs beyond its options: trained networks, where the mechanism has any."""

  models: str | None = None
  pose_inputs: str = "imu"


@dataclasses.dataclass(frozen=True)
class DesignOptions:
  """A design optimisation's options (`tendonsim design`)."""

  target: str | None = None  # a target's name the mechanism knows, or a JSON file; None: the documents' target
  budget: int = 200  # model evaluations
  robust: int = 0  # parameter draws from the shipped fit's covariance the design must hold on (0: nominal only)
  starts: int = 0  # multi-start: extra starting designs
  seed: int = 0


@dataclasses.dataclass(frozen=True)
class Part:
  """One part of a mechanism's reproduction: its figures (figures.json rows), raw results and wall times."""

  name: str
  figures: list
  raw: dict
  timings: dict


@runtime_checkable
class Mechanism(Protocol):
  """What `<package>/mechanism.py` holds. Constants first, then the functions, each documented where it is
  implemented; `p` is the mechanism's parameter pytree, `progress` a `tendonsim.progress` factory or None."""

  NAME: str  # the registry's name
  PACKAGE: str  # the package, e.g. "jaxtensegrity"
  GAINS: tuple  # the tuned gains, in their log-vector's order
  CONTROLLERS: tuple  # the built-in controllers of `evaluate`; the first is the feed-forward baseline
  EVALUATION_SOURCES: tuple  # the source files that make `evaluate`'s numbers (provenance)
  params: ModuleType  # design(), calibrated(), load(path), save(), validate(), to_json()
  model: ModuleType  # mjcf(p), mj_model(p), put_model(p)

  def load_params(self, spec: str) -> tuple:
    """design | calibrated | a path -> (p, the set's name)."""

  def default_config(self) -> SweepOptions:
    """The sweep's options with the mechanism's defaults filled in."""

  def scenarios(self, key: Any, config: SweepOptions) -> tuple:
    """config.n scenarios drawn from key -> (batch, in_axes) as one `jax.vmap` takes them."""

  def sweep(self, p: Any, options: SweepOptions, progress=None) -> sweep.SweepStudy:
    """The robustness sweep, ready for `tendonsim.sweep.run`."""

  def check_sweep(self, options: SweepOptions) -> None:
    """ValueError "field: why" for sweep options the mechanism cannot run (before any work)."""

  def tune(self, p: Any, options: tuning.TuneOptions, inputs: TuneInputs, progress=None) -> dict:
    """The gain tuning study -> the tune.json document."""

  def check_tune(self, options: tuning.TuneOptions) -> None:
    """ValueError "field: why" for tuning options the mechanism cannot run."""

  def evaluate(self, p: Any, options: evaluation.Options, progress=None) -> evaluation.Outcome:
    """Every controller on the same held-out scenarios (`tendonsim.evaluation`)."""

  def reproduce(self, p: Any, seed: int, options: ReproduceOptions, progress=None) -> list:
    """The documents' figures -> [Part]."""

  def crossval(self, params_name: str, reproduced: list, seed: int, options: ReproduceOptions, progress=None) -> dict:
    """The calibration's hold-out run at the shipped calibrated set, with `held_out`'s runs beside the
    reproduction's judged rows (reproduced): crossval.json's part for the mechanism."""

  def design_problem(self, p: Any, target: str | None) -> Any:
    """The design problem (`tendonsim.design.Problem`) from p for a target name or file (None: the documents')."""

  def design(self, p: Any, options: DesignOptions, progress=None) -> tuple:
    """The design optimisation from p -> (its target, the study's result: params, reached, run, ...)."""

  def replay_motion(self, p: Any, seconds: float) -> tuple:
    """A demonstration motion for `tendonsim replay` -> (mujoco.MjModel, qpos per step (T, nq), seconds a step)."""

  def held_out(self, params_name: str, reproduced: list, seed: int, options: ReproduceOptions, progress=None) -> dict:
    """The runs at the held-out values of the calibration entries fitted on one figure each, beside the
    reproduction's figures.json rows (reproduced): {"figures", "runs" {fold: {"figures", "seconds", "set"}}, "not_run"}
    (`sysid.crossval.dynamic`)."""

  def sweep_trace(self, path: str, record: dict) -> None:
    """Plots the sweep's worst-case record (the second item of `SweepStudy.trace(row)`) to path."""

  def tune_plot(self, path: str, doc: dict) -> str:
    """Plots a tune.json document to path; returns the command's summary line."""

  def report_part(self, out_dir: str, part: Part, params_name: str) -> str:
    """Writes one reproduction part's plots under out_dir; returns its section of report.md."""


def load_named(params: ModuleType, spec: str) -> tuple:
  """A mechanism's `load_params` from its parameter module (design(), calibrated(), load(path)): design |
  calibrated | a path -> (p, the set's name: the path made absolute)."""
  if spec == "design":
    return params.design(), "design"
  if spec == "calibrated":
    return params.calibrated(), "calibrated"
  return params.load(spec), os.path.abspath(spec)


NAMES = tuple(Mechanism.__annotations__)  # the constants and modules every mechanism holds
FUNCTIONS = tuple(n for n, v in vars(Mechanism).items() if callable(v) and not n.startswith("_"))
