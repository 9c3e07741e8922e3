"""`tendonsim design`: the optimiser's answers are checked by what they satisfy (target met, constraints met,
first-order stationarity) from several starts, and the same target is reached from a start moved by 1e-9; design
gradients through G1, the cam ODE and the implicit statics match central differences (float64) at fixed points,
with the difference step from a step study; the problems are finite on the whole box; the written cam contour
round-trips through the independent force route."""

import numpy as np
import pytest

FD_STEPS = (1e-5, 1e-6)  # relative steps (of each variable's range) of the step study
FD_STUDY_TOL = 1e-4  # the two steps' central differences agree to this (relative) where the step is sound
FD_TOL = 1e-4  # relative agreement of autodiff and central differences at the smaller sound step
FD_ABS = 1e-6  # absolute floor, per unit range (f and g are O(1-10); their rounding over a 1e-6 step is ~1e-9)
KKT_TOL = 1e-2  # stationarity residual |grad f + J_A^T lambda| / |grad f| of a converged design
GRIPPER_BUDGET = 200
# Fixed points of the gradient checks, as fractions of each variable's range, written here once (the gripper's
# is the rounded optimum of a 2026-12-22 run, the joint's the box's middle): interior, off the kinks of the
# max() rows; the checks never take a point from a run.
GRIPPER_U = np.array([0.17, 0.2, 0.05, 0.34, 0.3, 0.14, 0.27, 0.32, 0.7, 0.76])
TENSEGRITY_U = np.array([0.45, 0.55, 0.5, 0.5, 0.5])


@pytest.fixture(scope="module")
def gripper_problem():
  from jaxgripper import design_problem as design, params
  return design.problem(params.design(), design.THESIS)


@pytest.fixture(scope="module")
def gripper_multi(gripper_problem):
  """`multi_start`: the default start and three perturbed ones (seed 0)."""
  from tendonsim import design as tdesign
  return tdesign.multi_start(gripper_problem, GRIPPER_BUDGET, starts=3, seed=0)


@pytest.fixture(scope="module")
def gripper_runs(gripper_problem, gripper_multi):
  """Each start's run (the default one and three perturbed), then the default start moved by 1e-9 (relative)."""
  from tendonsim import design as tdesign
  pr = gripper_problem
  starts = [pr.start] + list(tdesign.perturbed_starts(pr, 3, seed=0)) + [pr.start * (1 + 1e-9)]
  return [tdesign.solve(pr, GRIPPER_BUDGET, z0) for z0 in starts]


def test_gripper_multi_start_rows_and_choice(gripper_problem, gripper_multi):
  """One row per start, each reached; the chosen run is one of them, the default where the objectives tie."""
  from tendonsim import design as tdesign
  best, rows = gripper_multi
  assert [r["start"] for r in rows] == ["default", "perturbed 1", "perturbed 2", "perturbed 3"]
  assert all(r["reached"] for r in rows), rows
  assert sum(r["chosen"] for r in rows) == 1
  f = np.array([r["objective"] for r in rows])
  chosen = [r["chosen"] for r in rows].index(True)
  assert abs(best.f - f[chosen]) <= 1e-15 * max(abs(f[chosen]), 1.0)
  tied = np.flatnonzero(f <= f.min() * (1 + tdesign.TIE))
  assert chosen == tied[0], f"objectives {f.tolist()}: the earliest tied start is {tied[0]}, chosen {chosen}"


@pytest.fixture(scope="module")
def gripper_study():
  from jaxgripper import design_problem as design, params
  return design.study(params.design(), design.THESIS, budget=GRIPPER_BUDGET)


def _central(pr, z, j, rel):
  """Central differences of f and g along variable j, per unit of the [0, 1]-scaled variable, step rel."""
  h = rel * (pr.hi[j] - pr.lo[j])
  zp, zm = z.copy(), z.copy()
  zp[j] += h
  zm[j] -= h
  (fp, gp), (fm, gm) = ([np.asarray(o) for o in pr.value(x)] for x in (zp, zm))
  return np.concatenate([[fp - fm], gp - gm]) / (2 * rel)


def _check_grads(pr, z):
  """Autodiff against central differences, per variable and per unit of its scaled range (so f and g, which are
  O(1), carry one absolute tolerance); the step is the smaller of FD_STEPS after a step study shows the two
  steps agree, and each assertion names it."""
  f, g, df, dg = (np.asarray(o) for o in pr.value_and_grad(z))
  span = pr.hi - pr.lo
  names = ("objective",) + tuple(pr.constraint_names)
  for j in range(len(z)):
    auto = np.concatenate([[df[j]], dg[:, j]]) * span[j]
    coarse, fine = (_central(pr, z, j, rel) for rel in FD_STEPS)
    scale = np.maximum(np.abs(coarse), np.abs(fine))
    bad = np.abs(coarse - fine) > FD_STUDY_TOL * scale + FD_ABS
    assert not bad.any(), (f"step study d/d {pr.names[j]}: steps {FD_STEPS} disagree for "
                           f"{[n for n, b in zip(names, bad) if b]}: {coarse[bad]} vs {fine[bad]}")
    bad = np.abs(auto - fine) > FD_TOL * np.maximum(np.abs(auto), np.abs(fine)) + FD_ABS
    assert not bad.any(), (f"d {[n for n, b in zip(names, bad) if b]} / d {pr.names[j]} (per unit range): autodiff "
                           f"{auto[bad]}, central differences (step {FD_STEPS[1]:g} of the range) {fine[bad]}")


def _check_outcome(pr, run, n_constraints):
  from tendonsim import design as tdesign
  assert pr.reached(run.z), f"design target not reached ({run.method}: {run.stages})"
  g = _constraints(pr, n_constraints, run.z)
  assert np.max(g) <= tdesign.FEASIBLE_TOL, f"a constraint is violated: largest g {np.max(g):.3g}"
  assert np.all(np.isfinite(run.z)) and np.isfinite(run.f), "the design holds a non-finite number"
  assert run.f < 0.01 * run.history_f[0], f"objective not lowered 100-fold: {run.history_f[0]:.4g} -> {run.f:.4g}"
  if run.stages[-1]["method"] == "SLSQP" and "successfully" in run.stages[-1]["message"]:
    kkt = tdesign.stationarity(pr, run.z)
    assert kkt["residual"] <= KKT_TOL, f"not stationary: KKT residual {kkt['residual']:.3g} > {KKT_TOL}"


def _constraints(pr, n, z):
  """The first n rows of g at z (the physical constraints; the target band follows them), against their limits
  themselves: the problem's jitted g less its design margin."""
  from tendonsim import design as tdesign
  return np.asarray(pr.value(np.asarray(z))[1])[:n] - tdesign.MARGIN


def test_gripper_design_meets_target_from_several_starts(gripper_problem, gripper_runs):
  """Default start and three perturbed ones (±10 % of each range): target met, constraints met, stationary."""
  from jaxgripper import design_problem as design
  for run in gripper_runs:
    _check_outcome(gripper_problem, run, len(design.CONSTRAINTS))


def test_gripper_design_same_target_from_a_start_moved_by_1e9(gripper_problem, gripper_runs):
  """A start moved by 1e-9 (relative) reaches the same target and the same objective (2 %): the answer does
  not hang on the last bits of the start or of the machine's rounding."""
  base, moved = gripper_runs[0], gripper_runs[-1]
  assert gripper_problem.reached(moved.z)
  assert abs(moved.f - base.f) <= 0.02 * base.f, f"objective {base.f:.6g} vs {moved.f:.6g} from the moved start"


def test_gripper_design_gradients_match_central_differences(gripper_problem):
  pr = gripper_problem
  _check_grads(pr, pr.from_unit(GRIPPER_U))
  _check_grads(pr, pr.start)


def test_gripper_design_is_finite_on_the_box(gripper_problem):
  """Objective, constraints and their derivatives are finite at every corner and at random points of the box."""
  pr = gripper_problem
  rng = np.random.default_rng(1)
  n = len(pr.lo)
  for u in np.concatenate([rng.integers(0, 2, (48, n)).astype(float), rng.uniform(0, 1, (16, n)),
                           np.zeros((1, n)), np.ones((1, n))]):
    out = [np.asarray(o) for o in pr.value_and_grad(pr.from_unit(u))]
    assert all(np.all(np.isfinite(o)) for o in out), f"non-finite at u = {u.tolist()}"


def test_gripper_study_meets_target(gripper_study):
  from jaxgripper import design_problem as design
  after = gripper_study["after"]
  assert gripper_study["reached"], "the design target is not reached"
  want = np.array(design.THESIS.k2_range)
  err = np.abs(np.array(after["k2"]) - want) / want
  assert np.all(err <= design.THESIS.tolerance), f"joint-2 stiffness ends {after['k2']} vs {want.tolist()}"
  assert max(gripper_study["constraints_after"].values()) <= 1e-6, gripper_study["constraints_after"]
  assert gripper_study["before"]["k2"][1] < 0.9 * want[1], "the design set should start away from the target"
  assert [r["start"] for r in gripper_study["starts"]] == ["default"]


def test_gripper_cam_contour_round_trips(gripper_study, tmp_path):
  from jaxgripper import design_problem as design, params
  after = gripper_study["cams"]["after"]
  path = tmp_path / "cam_contour.csv"
  np.savetxt(path, np.stack([after["x_mm"], after["y_mm"]], axis=1), delimiter=",", header="x_mm,y_mm",
             comments="", fmt="%.6f")
  xy = np.loadtxt(path, delimiter=",", skiprows=1) / 1e3
  from jaxgripper import springs
  c = after["cam"]
  cm = springs.CamDesign(k=c["k"], x0=c["x0"], F_p=c["F_p"], R=c["R"], a=after["law"]["a"], c=after["law"]["c"])
  err = design.round_trip_error(cm, after["law"]["b"], xy[:, 0], xy[:, 1], float(params.design().spring_travel))
  assert err < 0.01, f"contour CSV read back by roller geometry: {100 * err:.2f} % force error"


def test_gripper_target_file_errors(tmp_path):
  from jaxgripper import design_problem as design
  from tendonsim.errors import InputError
  bad = tmp_path / "t.json"
  bad.write_text('{"k2_range": [0.7, 0.2]}')
  with pytest.raises(InputError, match="k2_range"):
    design.load_target(str(bad))
  bad.write_text('{"k2range": [0.2, 0.7]}')
  with pytest.raises(InputError, match="k2range"):
    design.load_target(str(bad))
  bad.write_text('[0.2, 0.7]')
  with pytest.raises(InputError, match="JSON object"):
    design.load_target(str(bad))
  with pytest.raises(InputError, match="not a regular file"):
    design.load_target("/dev/zero")


def _toy_problem():
  """One variable, |x - 0.5| >= 0.3 and the objective (x - 0.6)^2: the optimum x = 0.8 on the constraint."""
  import jax.numpy as jnp
  from tendonsim import design as tdesign

  def fg(z):
    return (z[0] - 0.6) ** 2, jnp.stack([0.09 - (z[0] - 0.5) ** 2])

  def fgj(z):
    f, g = fg(z)
    return f, g, jnp.stack([2 * (z[0] - 0.6)]), jnp.stack([jnp.stack([-2 * (z[0] - 0.5)])])

  return tdesign.Problem(names=("x",), units=("m",), start=np.array([0.501]), lo=np.zeros(1), hi=np.ones(1),
                         constraint_names=("gap",), value=fg, value_and_grad=fgj,
                         reached=lambda z: bool(abs(float(z[0]) - 0.8) < 1e-4))


def test_solve_falls_back_where_slsqp_fails(monkeypatch):
  """Where SLSQP reports a failure (forced here: the singular-subproblem status after two evaluations), solve
  restores feasibility, restarts SLSQP, then runs trust-constr, which reaches the optimum and is named."""
  import scipy.optimize
  from tendonsim import design as tdesign
  pr = _toy_problem()

  def failing(problem, c, u0, iterations):
    c(u0), c(np.clip(u0 + 0.01, 0, 1))
    return scipy.optimize.OptimizeResult(x=np.clip(u0 + 0.01, 0, 1), status=5, message="Singular matrix E (forced)")
  monkeypatch.setattr(tdesign, "_slsqp", failing)
  run = tdesign.solve(pr, 100)
  assert [s["method"] for s in run.stages] == ["SLSQP", "restore", "SLSQP", "trust-constr"], run.stages
  assert pr.reached(run.z) and run.method.startswith("trust-constr"), (run.z, run.stages)
  assert run.evaluations <= 100 and np.all(np.isfinite(run.history_f))


def test_solve_keeps_the_best_point_when_the_budget_ends():
  """With a budget too small to converge (from the feasible x = 0.95), solve returns the best point seen
  (feasible, lowest objective), within the budget, never a non-finite number."""
  import dataclasses
  from tendonsim import design as tdesign
  pr = dataclasses.replace(_toy_problem(), start=np.array([0.95]))
  run = tdesign.solve(pr, 3)
  assert run.evaluations <= 3 and np.all(np.isfinite(run.z))
  feasible = run.history_gmax <= tdesign.FEASIBLE_TOL
  assert feasible[0], "the start is feasible"
  assert run.f <= np.min(run.history_f[feasible]) + 1e-15 and run.g[0] <= tdesign.FEASIBLE_TOL


def test_solve_says_so_where_the_start_is_not_finite():
  """A problem whose answer at the start is NaN gives a one-line InputError naming the start, not a traceback."""
  import dataclasses
  import jax.numpy as jnp
  from tendonsim import design as tdesign
  from tendonsim.errors import InputError
  pr = _toy_problem()
  nan = lambda z: (jnp.nan * z[0], jnp.stack([z[0]]), jnp.stack([jnp.nan]), jnp.ones((1, 1)))
  pr = dataclasses.replace(pr, value_and_grad=nan)
  with pytest.raises(InputError, match="no finite model answer"):
    tdesign.solve(pr, 10)


@pytest.fixture(scope="module")
def tensegrity_problem():
  from jaxtensegrity import design_problem as design, params
  return design.problem(params.design(), design.PAPER)


@pytest.mark.slow
def test_tensegrity_design_meets_target_and_constraints(tensegrity_problem):
  """From the design set (T1 stiffness 23-33 % above the paper's) the paper's range is reached with every
  constraint met, stationary where SLSQP converged (the start moved by 1e-9: the gripper's test)."""
  from jaxtensegrity import design_problem as design
  from tendonsim import design as tdesign
  pr = tensegrity_problem
  band = np.asarray(pr.value(pr.start)[1])[len(design.CONSTRAINTS):] - tdesign.MARGIN  # rel / tol - 1 per row
  assert np.all(band[:2] > 1.0), f"the design set should start above both ends by over twice the tolerance: {band}"
  _check_outcome(pr, tdesign.solve(pr, 60), len(design.CONSTRAINTS))


@pytest.mark.slow
def test_tensegrity_design_gradients_match_central_differences(tensegrity_problem):
  """The objective's and every constraint's (the target band included) gradients, implicit statics, vs FD."""
  pr = tensegrity_problem
  _check_grads(pr, pr.from_unit(TENSEGRITY_U))
