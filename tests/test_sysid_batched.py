"""The fit's residual solves all its logs' equilibria in two traced Newton solves (`experiments.predict_many`):
the same predictions as the per-protocol solves it replaced, a forward-mode Jacobian equal to central
differences, and `tendonsim bench sysid`, which times it against finite differences."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxtensegrity import geometry as tgeom
from jaxtensegrity import protocols as tprot
from jaxtensegrity import sensors as tsens
from jaxtensegrity import statics as tstat
from command import tendonsim
from tendonsim.sysid import experiments, fit

REQUESTS = [("load_deflection", {"tension_set": np.repeat([3.0, 9.0], 3), "deflection": np.tile([0.0, 0.002, 0.005], 2)}),
            ("static_loads", {"fx": np.array([0.5, 0.0, -3.5]), "fy": np.array([0.0, 2.5, 3.5]), "fz": np.zeros(3)})]
AGREE = 1e-9  # relative: the two layouts round apart, each converged far inside statics.RESIDUAL_TOL (1e-6 N)


def _per_protocol(p, protocol, inputs):
  """The predictions as the residual made them before (one traced solve per protocol and pass): `t1_push` per
  tension, `statics.equilibrium` per load from the 3 N pretension."""
  if protocol == "load_deflection":
    t_in, d_in = inputs["tension_set"], inputs["deflection"]
    tensions, defl = np.unique(t_in), np.unique(d_in)
    force = jax.vmap(lambda t: tprot.t1_push(p, t, jnp.array([1.0, 0.0, 0.0]), jnp.asarray(defl))[0])(
        jnp.asarray(tensions))
    return {"force": force[np.searchsorted(tensions, t_in), np.searchsorted(defl, d_in)]}
  eq0 = tstat.pretension(p, experiments.STATIC_PRETENSION)
  clean = p.replace(tension_noise=jnp.zeros_like(jnp.asarray(p.tension_noise)))

  def one(f):
    eq = tstat.equilibrium(p, eq0.motor_pos, f_ext=f, x0=jnp.concatenate([eq0.B_o, eq0.rotvec]))
    return (tsens.tensions(clean, eq.tension, jnp.zeros(4), jax.random.PRNGKey(0), quantize=False),
            tgeom.matrix_to_euler_zyx(eq.B_R_D) + p.imu_bias)
  t, e = jax.vmap(one)(jnp.stack([jnp.asarray(inputs[c]) for c in ("fx", "fy", "fz")], axis=1))
  return {"t1": t[:, 0], "t2": t[:, 1], "t3": t[:, 2], "t4": t[:, 3], "roll": e[:, 0], "pitch": e[:, 1], "yaw": e[:, 2]}


ITEMS = ("spring_k", "mu_sheath")
THETA = jnp.array([900.0, 0.1])  # N/m, 1: the point both layouts are compared at
TRACED = []  # the Newton solves traced by `_predicted`


def _counting_root(*args, **kw):
  TRACED.append(1)
  return tstat.newton_root_fwd(*args, **kw)


def _items(p):
  return fit.parse(type(p), list(ITEMS), {"mu_sheath": (0.0, 0.3)})


_JITTED = {}


def _predicted(p):
  """theta -> every prediction of REQUESTS, batched: one jitted function for the tests below (p: the session's
  design set)."""
  if id(p) in _JITTED:
    return _JITTED[id(p)]
  items = _items(p)

  def f(theta):
    out = experiments.predict_many(fit.apply(p, items, theta), REQUESTS, root=_counting_root)
    return {f"{pr}:{c}": v for (pr, _), o in zip(REQUESTS, out) for c, v in o.items() if not c.startswith("_")}
  _JITTED[id(p)] = jax.jit(f)
  return _JITTED[id(p)]


def test_batched_equilibria_equal_the_per_protocol_solves(design):
  TRACED.clear()
  new = _predicted(design)(THETA)
  assert len(TRACED) == 2, f"{len(TRACED)} traced Newton solves for 6 pushes, 3 loads and 3 pretensions (want 2)"
  q = fit.apply(design, _items(design), THETA)
  old = jax.jit(lambda q: [_per_protocol(q, pr, ins) for pr, ins in REQUESTS])(q)
  for (protocol, _), b in zip(REQUESTS, old):
    for col in b:
      np.testing.assert_allclose(np.asarray(new[f"{protocol}:{col}"]), np.asarray(b[col]), rtol=AGREE,
                                 atol=AGREE * 1e-3, err_msg=f"{protocol} {col}: batched against per-protocol solves")


def test_forward_mode_jacobian_of_the_batched_solves_is_the_derivative(design):
  f = _predicted(design)
  flat = lambda th: jnp.concatenate([jnp.ravel(v) for v in f(th).values()])
  J = np.asarray(jax.jit(jax.jacfwd(flat))(THETA))
  for k, h in enumerate((1e-3, 1e-7)):  # about 1e-6 of each value
    e = jnp.zeros(2).at[k].set(h)
    fd = (np.asarray(flat(THETA + e)) - np.asarray(flat(THETA - e))) / (2 * h)
    np.testing.assert_allclose(J[:, k], fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(fd)),
                               err_msg=f"d predictions / d {ITEMS[k]}: forward mode against central differences")


@pytest.mark.parametrize("argv,needle", [
    (["--target", "1.5"], "between 0 and 1"),
    (["--repeats", "0"], "repeats"),
    (["--mechanism", "arm"], "mechanism"),
])
def test_bench_sysid_bad_inputs(tmp_path, capsys, argv, needle):
  try:
    rc = tendonsim(["bench", "sysid", *argv, "--out", str(tmp_path / "s.json")])
  except SystemExit as e:  # refused by the argument parser
    rc = e.code
  err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
  assert rc == 2 and len(err) == 1 and err[0].startswith("error: ") and needle in err[0], (rc, err)
  assert not (tmp_path / "s.json").exists()


@pytest.mark.slow
def test_bench_sysid_cold_writes_its_file(tmp_path):
  """`tendonsim bench sysid --cold --mechanism gripper`: both sides in fresh processes reach 2 %; the file says
  what ran, where, and from which commit."""
  out = tmp_path / "s.json"
  assert tendonsim(["bench", "sysid", "--cold", "--mechanism", "gripper", "--out", str(out)]) == 0
  doc = json.loads(out.read_text())
  for side in ("gradient", "fd"):
    assert doc[side]["reached"] and doc[side]["compile_s"] > 0 and doc[side]["cold_s"] >= doc[side]["compile_s"]
    assert len({row["pid"] for row in doc[side]["runs"]}) == len(doc[side]["runs"]), "a fresh process per run"
  assert doc["cold_ratio"] > 0 and doc["warm_ratio"] > 0 and doc["commit"] and doc["device"]
  assert doc["produced_by"]["command"].startswith("tendonsim bench sysid --cold")
  assert tendonsim(["bench", "sysid", "--mechanism", "gripper", "--out", str(out)]) == 2  # exists
