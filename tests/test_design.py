"""`tendonsim design`: the optimised designs meet their constraints and targets, the objective improves,
design gradients through G1, the cam ODE and the implicit statics match central differences (float64),
and the written cam contour round-trips through the independent force route."""

import numpy as np
import pytest

FD_STEP = 1e-6  # relative step of the central differences
FD_TOL = 1e-4  # relative agreement of autodiff and central differences


@pytest.fixture(scope="module")
def gripper_study():
  from jaxgripper import design_problem as design, params
  return design.study(params.design(), design.THESIS, budget=60)


def _check_grads(pr, z, rel=FD_STEP):
  f, g, df, dg = (np.asarray(o) for o in pr.value_and_grad(z))
  for j in range(len(z)):
    h = rel * (pr.hi[j] - pr.lo[j])
    zp, zm = z.copy(), z.copy()
    zp[j] += h
    zm[j] -= h
    fp, gp = (np.asarray(o) for o in pr.value(zp))
    fm, gm = (np.asarray(o) for o in pr.value(zm))
    fd_f, fd_g = (fp - fm) / (2 * h), (gp - gm) / (2 * h)
    scale_f = max(abs(df[j]), abs(fd_f), 1e-8)
    assert abs(df[j] - fd_f) <= FD_TOL * scale_f + 1e-9, f"d objective / d {pr.names[j]}: autodiff {df[j]:.6g}, FD {fd_f:.6g}"
    for i, name in enumerate(pr.constraint_names):
      scale = max(abs(dg[i, j]), abs(fd_g[i]), 1e-6)
      assert abs(dg[i, j] - fd_g[i]) <= FD_TOL * scale + 1e-7, (
          f"d g[{name}] / d {pr.names[j]}: autodiff {dg[i, j]:.6g}, central differences {fd_g[i]:.6g}")


def test_gripper_design_gradients_match_central_differences(gripper_study):
  pr = gripper_study["problem"]
  z = pr.from_unit(0.5 * (pr.to_unit(pr.start) + pr.to_unit(gripper_study["run"].z)))  # interior, off the kinks
  _check_grads(pr, z)


def test_gripper_design_meets_target_and_constraints(gripper_study):
  from jaxgripper import design_problem as design
  run, after = gripper_study["run"], gripper_study["after"]
  assert gripper_study["reached"], "the design target is not reached"
  assert np.max(run.g) <= 1e-6, f"a constraint is violated: {gripper_study['constraints_after']}"
  want = np.array(design.THESIS.k2_range)
  err = np.abs(np.array(after["k2"]) - want) / want
  assert np.all(err <= design.THESIS.tolerance), f"joint-2 stiffness ends {after['k2']} vs {want.tolist()}"
  assert run.f < 0.01 * run.history_f[0], f"objective {run.history_f[0]:.4g} -> {run.f:.4g}"
  assert gripper_study["before"]["k2"][1] < 0.9 * want[1], "the design set should start away from the target"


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


@pytest.fixture(scope="module")
def tensegrity_study():
  from jaxtensegrity import design_problem as design, params
  return design.study(params.design(), design.PAPER, budget=12)


def test_tensegrity_design_meets_target_and_constraints(tensegrity_study):
  """From the design set (T1 stiffness 23-33 % above the paper's) SLSQP reaches the paper's range within 12
  evaluations, with every constraint met and the objective lowered."""
  from jaxtensegrity import design_problem as design
  run, before, after = tensegrity_study["run"], tensegrity_study["before"], tensegrity_study["after"]
  want = np.array(design.PAPER.stiffness_range)
  assert np.min(np.abs(np.array(before["stiffness"]) - want) / want) > 0.1, "the design set should start off target"
  assert tensegrity_study["reached"], f"target not reached: stiffness {after['stiffness']} N/m vs {want.tolist()}"
  err = np.abs(np.array(after["stiffness"]) - want) / want
  assert np.all(err <= design.PAPER.tolerance), f"holder stiffness ends {after['stiffness']} N/m vs {want.tolist()}"
  g = np.array(list(tensegrity_study["constraints_after"].values()))
  assert np.max(g) <= 1e-6, f"a constraint is violated: {tensegrity_study['constraints_after']}"
  assert run.f < 0.1 * run.history_f[0], f"objective {run.history_f[0]:.4g} -> {run.f:.4g}"


def test_tensegrity_design_gradients_match_central_differences(tensegrity_study):
  """The objective's and every constraint's (the target band included) gradients, implicit statics, vs FD."""
  pr = tensegrity_study["problem"]
  z = pr.from_unit(0.5 * (pr.to_unit(pr.start) + pr.to_unit(tensegrity_study["run"].z)))
  _check_grads(pr, z, rel=1e-5)
