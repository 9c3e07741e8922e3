"""The gripper's controllers on one set of held-out scenarios, each scenario on its own plant (issue 30).

Scenarios are the sweep's pinch (`scenarios.scenarios`: object diameter, stiffness, mass, placement, a push,
the force and co-contraction setpoints), drawn from `seed` on a stream of its own (`EVAL_STREAM`), so that no
seed of `tendonsim tune` draws them; each scenario's plant is a draw of `uncertainty.Uncertainty`
(`plant="uncertain"`) or the parameter set (`"nominal"`). Every controller keeps the nominal model: its setpoint
map (Eq. 20), the springs' inverse (Eq. 7), its gains and the operator's pinch setpoint come from the parameter
set with the scenario's nominal object.

Controllers:
  feedforward - open loop: the motor trajectory the nominal model gives for the scenario (the force loop run
    on the nominal plant, the object centred and not pushed), replayed on the motors' own encoders. Its joint
    angles are the model's, never read (`protocols.Sensing.feedforward`): it has no feedback on the measured
    spring deflection or pose.
  force_loop - the thesis's force loop (Fig. 7, Eq. 20: P on the measured spring deflections, P on q2) with the
    parameter set's Kp1, Kp2 and Exp. 4's co-contraction ramp (2.5 N/s, `tune.design_gains`).
  NAME=PATH - a gain file of `tendonsim tune --mechanism gripper` (tune.json; its "gradient" set, or
    PATH#random / PATH#initial), run as force_loop with those gains.
All run through one jitted, vmapped function with the gains and the feed-forward switch as traced arguments
(one compilation serves every controller and the feed-forward's nominal run).

Metrics per scenario: contact_force_rmse (N), the RMS over the hold phase's controller cycles of the mean
finger contact force less the distal setpoint (`scenarios.metrics`' force: the norm of each finger's force on
the object, friction included); held (1 if the grasp survives release and push: `scenarios.metrics`' grasp_lost
negated). A diverged scenario has NaN in both and is flagged.
"""

import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxgripper import kinematics, model, protocols, tune, uncertainty
from jaxgripper import scenarios as gripper_scenarios
from jaxgripper.params import GripperParams
from tendonsim import provenance, evaluation, progress as progress_
from tendonsim.errors import InputError
from tendonsim.sweep import chunked, flag_bad, labelled_ranges

BUILTIN = ("feedforward", "force_loop")
SOURCES = ("jaxgripper/evaluation.py", "jaxgripper/uncertainty.py")  # what makes its results (provenance)
HORIZON_S = gripper_scenarios.HORIZON_S  # s: 1.5 s grasp, 2 s hold with the push and the co-contraction ramp
EVAL_STREAM = 0x6576616C  # fold_in tag of the evaluation's draws ("eval"): tune draws fold_in(seed) 0 and 1
CHUNK = 64  # scenarios per compiled call (the last padded): one shape, one compilation
GAIN_SETS = ("gradient", "random", "cmaes", "initial")  # what a tune.json holds; the first is the default

METRICS = (
    evaluation.Metric("contact_force_rmse", "N", "lower",
                      "RMS over the hold phase of the mean finger contact force less the distal setpoint"),
    evaluation.Metric("held", "1", "higher", "1 if the grasp is held through release and push, else 0"),
)
CAUSE_FLAGS = {1: "slip", 2: "ejection", 3: "let_go"}  # scenarios.CAUSES of a lost grasp, as flags


def run(z, feedforward, p_base: GripperParams, m, s: gripper_scenarios.Scenario, draw: uncertainty.Draw, joints,
        horizon_s: float):
  """One scenario: (metrics, the joint angles at each cycle's reading (cycles, 2) rad).

  z: (3,) log-gains (`tune.to_log`); feedforward: () bool, the joint angles come from `joints` (the nominal
  model's) instead of the encoders; p_base: the nominal set (`scenarios.base_params`); draw: this scenario's
  plant (unbatched). The controller is p_base with the scenario's object and the gains; the plant is that
  set with the draw applied (`uncertainty.plant`).
  """
  p_task = gripper_scenarios.scenario_params(p_base, s)
  ctrl, sp = tune.apply(p_task, s, tune.from_log(z), horizon_s)
  plant = uncertainty.plant(p_task, draw)
  n, n1 = gripper_scenarios.cycles(p_task, horizon_s)
  sense = uncertainty.sensing(draw, n, joints, feedforward)
  c0 = jnp.stack([s.offset, jnp.asarray(protocols.g4_object_y(p_task), s.offset.dtype)])
  d0 = model.make_data(plant, m, gripper_scenarios.start_pose(p_task), None, c0,
                       kinematics.theta_for_cocontraction(ctrl, gripper_scenarios.START_COCONTRACTION))
  fo = gripper_scenarios.pulse(p_task, s, horizon_s)
  head, tail = slice(0, n1), slice(n1, n)
  cut = lambda sl: (lambda x: x[sl])
  d1, tr1 = protocols.closed_loop(plant, m, d0, jax.tree_util.tree_map(cut(head), sp), anchor=c0, f_object=fo[head],
                                  ctrl=ctrl, sensing=uncertainty.slice_sensing(sense, head))
  _, tr2 = protocols.closed_loop(plant, m, d1, jax.tree_util.tree_map(cut(tail), sp), f_object=fo[tail], ctrl=ctrl,
                                 sensing=uncertainty.slice_sensing(sense, tail))
  tr2 = tr2.replace(t=tr2.t + p_task.control_period * n1)
  tr = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), tr1, tr2)
  f_set = gripper_scenarios.pinch_setpoint(p_task, s)  # the operator's: nominal mass and contact friction
  err = jnp.mean(tr.contact[n1:], axis=1) - f_set
  rows = gripper_scenarios.metrics(s, tr, n1, f_set)
  out = {"contact_force_rmse": jnp.sqrt(jnp.mean(err**2)), "held": 1.0 - rows["grasp_lost"].astype(err.dtype),
         "setpoint": f_set, "cause": rows["cause"], "final_force_error": rows["final_force_error"]}
  out = flag_bad(out, (tr.qA, tr.qB, tr.obj, tr.F, tr.contact), bound=gripper_scenarios.STATE_BOUND)
  q = 0.5 * (tr.qA + tr.qB)  # at the end of each cycle: the reading at the start of the next
  q_read = jnp.concatenate([gripper_scenarios.start_pose(p_task)[None], q[:-1]])
  return out, q_read


batch_run = jax.jit(jax.vmap(run, in_axes=(None, None, None, None, 0, 0, 0, None)), static_argnums=(7,))


def load_gains(name: str, spec: str) -> tuple[tune.Gains, dict]:
  """(gains, origin) of a controller given as NAME=PATH[#SET]: a tune.json of `tendonsim tune --mechanism
  gripper`, its gain set SET (default: the file's meta.default_set, the tuner `tendonsim tune` recommends, else
  "gradient"). InputError, one line naming the file and field, otherwise."""
  path, _, which = spec.partition("#")
  where = f"--controller {name}: {path}"
  if which and which not in GAIN_SETS:
    raise InputError(f"{where}: gain set '#{which}' is not one of {', '.join(GAIN_SETS)}")
  try:
    with open(path) as f:
      doc = json.load(f)
  except FileNotFoundError:
    raise InputError(f"{where}: no such file") from None
  except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
    raise InputError(f"{where}: not a tune.json ({type(e).__name__}: {e})") from None
  meta = doc.get("meta") if isinstance(doc, dict) else None
  mech = meta.get("mechanism") if isinstance(meta, dict) else None
  if mech != "gripper":
    raise InputError(f"{where}: field 'meta.mechanism' is {mech!r}, expected 'gripper' (a gain file of "
                     "`tendonsim tune --mechanism gripper`)")
  which = which or (meta.get("default_set") if meta.get("default_set") in GAIN_SETS else GAIN_SETS[0])
  gains = doc.get("gains", {}).get(which) if isinstance(doc.get("gains"), dict) else None
  if not isinstance(gains, dict):
    raise InputError(f"{where}: field 'gains.{which}' is missing")
  vals = {}
  for k in tune.NAMES:
    v = gains.get(k)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
      raise InputError(f"{where}: field 'gains.{which}.{k}' must be a positive number, got {v!r}")
    vals[k] = float(v)
  origin = {"kind": "tuned gains", "path": os.path.abspath(path), "gain_set": which, "gains": vals,
            "tune_seed": meta.get("seed"), "tune_commit": meta.get("git_commit")}
  return tune.Gains(**{k: jnp.asarray(v, dtype=jnp.result_type(float)) for k, v in vals.items()}), origin  # not weak-typed: the built-ins' compilation serves it


def draws(p: GripperParams, n: int, seed: int, plant: str, horizon_s: float, u=None):
  """(scenarios, plant draws) of an evaluation: the same (seed, n, plant, horizon) give the same numbers."""
  base = gripper_scenarios.base_params(p)
  key = jax.random.fold_in(jax.random.PRNGKey(seed), EVAL_STREAM)
  scen = gripper_scenarios.scenarios(jax.random.fold_in(key, 0), n, base, horizon_s)
  u = (uncertainty.Uncertainty() if u is None else u) if plant == "uncertain" else uncertainty.nominal()
  return scen, uncertainty.draw(jax.random.fold_in(key, 1), base, n, u), u


def evaluate(p: GripperParams, *, plant: str = "uncertain", n: int = 256, seed: int = 9001, controllers=None,
             horizon: float | None = None, progress=None, uncertainty_config=None, chunk: int = CHUNK
             ) -> evaluation.Outcome:
  """Every controller on the same n scenarios and plants (see the module docstring).

  controllers: {name: path or None} (`tendonsim.evaluation.parse_controllers(specs, BUILTIN)`); None: BUILTIN.
  uncertainty_config: an `uncertainty.Uncertainty` (default: its defaults) for plant "uncertain".
  """
  n = evaluation.check_n(n)
  plant = evaluation.check_plant(plant)
  horizon = HORIZON_S if horizon is None else float(horizon)
  controllers = {c: None for c in BUILTIN} if controllers is None else dict(controllers)
  unknown = [c for c, path in controllers.items() if path is None and c not in BUILTIN]
  if unknown:
    raise InputError(f"controller {unknown[0]!r}: not a built-in ({', '.join(BUILTIN)}); name a gain file as "
                     "NAME=PATH")
  base = gripper_scenarios.base_params(p)
  gripper_scenarios.cycles(base, horizon)  # a bad horizon is an error before any work
  design = tune.design_gains(base)
  gains, origin = {}, {}
  for c, path in controllers.items():
    if path is None:
      gains[c] = design
      origin[c] = ({"kind": "open loop", "gains": tune.as_dict(design),
                    "what": "the force loop's motor trajectory on the nominal plant (object centred, no push), "
                            "replayed; joint angles from the model"} if c == "feedforward" else
                   {"kind": "thesis force loop (Fig. 7, Eq. 20)", "gains": tune.as_dict(design),
                    "what": "the parameter set's kp1, kp2 and Exp. 4's 2.5 N/s co-contraction ramp"})
    else:
      gains[c], origin[c] = load_gains(c, path)
  t0 = time.perf_counter()
  scen, drawn, u = draws(p, n, seed, plant, horizon, uncertainty_config)
  m = model.put_model(base)
  cyc, _ = gripper_scenarios.cycles(base, horizon)
  zeros = jnp.zeros((n, cyc, 2))
  chunks = -(-n // chunk)
  steps = chunks * (len(controllers) + ("feedforward" in controllers))
  bar = progress_.bar(progress, total=steps, desc="evaluate gripper", unit="chunk")

  def go(z, ff, s, d, joints):
    def f(b):
      out = batch_run(z, ff, base, m, *b, horizon)
      bar.update(1)
      return out
    return chunked(f, (s, d, joints), min(chunk, n), pad=True)

  values, flags, seconds = {}, {}, {"setup_s": time.perf_counter() - t0}
  joints_ff = None
  for c in controllers:
    t1 = time.perf_counter()
    z = tune.to_log(gains[c])
    if c == "feedforward":
      calm = scen.replace(offset=0.0 * scen.offset, pulse_force=0.0 * scen.pulse_force)  # the model's scenario
      nominal_draw = uncertainty.draw(jax.random.PRNGKey(0), base, n, uncertainty.nominal())
      _, joints_ff = go(z, jnp.asarray(False), calm, nominal_draw, zeros)
      rows, _ = go(z, jnp.asarray(True), scen, drawn, jnp.asarray(joints_ff))
    else:
      rows, _ = go(z, jnp.asarray(False), scen, drawn, zeros)
    seconds[f"{c}_s"] = time.perf_counter() - t1
    bad = np.asarray(rows["diverged"], bool)
    values[c] = {mt.name: np.where(bad, np.nan, np.asarray(rows[mt.name], float)) for mt in METRICS}
    cause = np.asarray(rows["cause"])
    flags[c] = {"diverged": bad, "unmeasurable": ~np.isfinite(values[c]["contact_force_rmse"]),
                **{name: (cause == code) & ~bad for code, name in CAUSE_FLAGS.items()}}
  bar.close()
  seconds["total_s"] = time.perf_counter() - t0
  columns = {k: np.asarray(getattr(scen, k)) for k in gripper_scenarios.RANGES}
  columns["setpoint"] = np.asarray(rows["setpoint"])
  columns.update(uncertainty.columns(drawn))
  config = {"mechanism": "gripper", "plant": plant, "seed": int(seed), "horizon_s": horizon,
            "grasp_s": gripper_scenarios.grasp_time(horizon), "release": True, "dtype": str(jnp.dtype(jnp.result_type(float))),
            "commit": provenance.git_commit(), "scenario_ranges": labelled_ranges(gripper_scenarios.RANGES, gripper_scenarios.RANGE_UNITS),
            "uncertainty": uncertainty.ranges(u), "redrawn_unholdable": drawn.redrawn,
            "controllers": origin, "stream": f"fold_in(PRNGKey(seed), {EVAL_STREAM:#x}), then 0: scenarios, 1: plants"}
  return evaluation.Outcome(metrics=METRICS, values=values, flags=flags, scenarios=columns, config=config,
                            seconds=seconds)


def study(p: GripperParams, opts: evaluation.Options, progress=None) -> evaluation.Outcome:
  """`evaluate` for the command line (`tendonsim.evaluation.run`)."""
  return evaluate(p, plant=opts.plant, n=opts.n, seed=opts.seed, horizon=opts.horizon, progress=progress,
                  controllers=evaluation.parse_controllers(opts.controllers, BUILTIN))
