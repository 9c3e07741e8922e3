"""A third mechanism in one file, as docs/mechanisms.md describes: a pendulum lifted by one tendon through a series
spring from a motor, on MJX. It implements `tendonsim.mechanism.Mechanism`; tests/test_mechanism.py registers it and
runs a sweep and an evaluation through the same calls the command line makes."""

import dataclasses
import time
import types

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from tendonsim import evaluation, smooth, sweep as tsweep
from tendonsim.errors import InputError
from tendonsim.mechanism import SweepOptions

NAME, PACKAGE, GAINS = "pendulum", "toy_pendulum", ("ki",)
CONTROLLERS = ("feedforward", "integral")
EVALUATION_SOURCES = ("tests/toy_pendulum.py",)
DT, STEPS, TARGET = 0.005, 200, 0.6  # s, steps of one scenario (1 s), rad


@dataclasses.dataclass(frozen=True)
class Params:
  mass: float = 0.2  # kg at the tip
  length: float = 0.1  # m
  radius: float = 0.01  # m, the tendon's pulley at the hinge
  spring_k: float = 2000.0  # N/m, the series spring
  slack_width: float = 1e-4  # m, width of the one-sided tendon law
  ki: float = 0.05  # m/(rad s), the integral gain of the angle loop


def _mjcf(p: Params) -> str:
  return (f'<mujoco><option timestep="{DT}"/><worldbody><body><joint name="q" type="hinge" axis="0 1 0" '
          f'damping="0.02"/><geom type="sphere" size="0.01" pos="{p.length} 0 0" mass="{p.mass}"/></body>'
          '</worldbody></mujoco>')


params = types.SimpleNamespace(design=Params, calibrated=Params, load=None)
model = types.SimpleNamespace(mjcf=_mjcf, mj_model=lambda p: mujoco.MjModel.from_xml_string(_mjcf(p)),
                              put_model=lambda p: mjx.put_model(mujoco.MjModel.from_xml_string(_mjcf(p))))


def load_params(spec: str) -> tuple:
  if spec not in ("design", "calibrated"):
    raise InputError(f"--params: the pendulum has no parameter files, got {spec!r}")
  return Params(), spec


def default_config() -> SweepOptions:
  return SweepOptions(n=64, horizon=STEPS * DT)


def scenarios(key, config: SweepOptions) -> tuple:
  """Each scenario's plant: tip mass and spring stiffness spread +-20 % around the design values."""
  factors = jax.random.uniform(key, (config.n, 2), minval=0.8, maxval=1.2)
  return {"mass_factor": factors[:, 0], "spring_factor": factors[:, 1]}, 0


@jax.jit
def _rollout(s, ki):
  """The tip angle's RMS error over the second half of the hold (rad), on the drawn plant; the controller holds
  the nominal model's feed-forward motor position and adds ki times the integrated angle error."""
  p = Params()
  m = model.put_model(p)
  m = m.replace(body_mass=m.body_mass * s["mass_factor"], body_inertia=m.body_inertia * s["mass_factor"])
  k = p.spring_k * s["spring_factor"]
  u_ff = p.radius * TARGET + p.mass * 9.81 * p.length * jnp.cos(TARGET) / (p.radius * p.spring_k)  # equilibrium
  def step(carry, _):
    d, integral = carry
    q = d.qpos[0]  # rad; the lift angle is -q
    tension = k * smooth.ramp(u_ff + ki * integral + p.radius * q, p.slack_width)  # one-sided tendon
    d = mjx.step(m, d.replace(qfrc_applied=jnp.array([-p.radius * tension])))  # hinge axis +y: lifting is -tau
    return (d, integral + DT * (TARGET - (-d.qpos[0]))), -d.qpos[0]
  d0 = mjx.make_data(m).replace(qpos=jnp.array([-TARGET]))
  _, angle = jax.lax.scan(step, (d0, 0.0), None, STEPS)
  err = angle[STEPS // 2:] - TARGET
  return {"angle_rmse": jnp.sqrt(jnp.mean(err ** 2)), "final_angle": angle[-1]}


def sweep(p, options: SweepOptions, progress=None) -> tsweep.SweepStudy:
  batch, in_axes = scenarios(jax.random.PRNGKey(options.seed), options)
  fn = lambda s: tsweep.flag_bad(_rollout(s, p.ki), s)
  return tsweep.SweepStudy(fn=fn, scenarios=batch, in_axes=in_axes, config={"seed": options.seed}, columns={},
                           units={"angle_rmse": "rad"}, histograms=("angle_rmse",), scatter={}, flag=("diverged", "diverged"),
                           title="pendulum sweep", meta={}, worst=lambda rows: int(np.argmax(rows["angle_rmse"])),
                           trace=lambda row: ("none", {}))


def evaluate(p, options: evaluation.Options, progress=None) -> evaluation.Outcome:
  t0 = time.perf_counter()
  batch, _ = scenarios(jax.random.PRNGKey(options.seed), SweepOptions(n=options.n))
  gains = {"feedforward": 0.0, "integral": p.ki}
  values, flags = {}, {}
  for name, ki in gains.items():
    rows = jax.vmap(_rollout, in_axes=(0, None))(batch, ki)
    values[name] = {"angle_rmse": np.asarray(rows["angle_rmse"])}
    flags[name] = {"diverged": ~np.isfinite(values[name]["angle_rmse"])}
  metric = evaluation.Metric("angle_rmse", "rad", "lower", "RMS angle error over the hold's second half")
  return evaluation.Outcome(metrics=(metric,), values=values, flags=flags,
                            scenarios={k: np.asarray(v) for k, v in batch.items()},
                            config={"mechanism": NAME, "plant": options.plant, "seed": options.seed},
                            seconds={"total": time.perf_counter() - t0})


# What the toy does not build refuses with a one-line error; what it has nothing for returns empty.
def _not_built(what):
  raise InputError(f"pendulum: {what} is not built for the toy mechanism")


def check_sweep(options) -> None: pass
def tune(p, options, inputs, progress=None) -> dict: _not_built("tune")
def check_tune(options) -> None: _not_built("tune")
def reproduce(p, seed: int, options, progress=None) -> list: return []  # no document to reproduce
def crossval(params_name: str, reproduced: list, seed: int, options, progress=None) -> dict: return {}
def held_out(params_name: str, reproduced: list, seed: int, options, progress=None) -> dict:
  return {"figures": None, "runs": {}, "not_run": "no calibration to hold out"}
def design_problem(p, target): _not_built("design")
def design(p, options, progress=None) -> tuple: _not_built("design")
def replay_motion(p, seconds: float) -> tuple: _not_built("replay")
def sweep_trace(path: str, record: dict) -> None: _not_built("a worst-case trace")
def tune_plot(path: str, doc: dict) -> str: _not_built("tune")
def report_part(out_dir: str, part, params_name: str) -> str: return ""
