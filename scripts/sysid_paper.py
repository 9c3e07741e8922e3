"""`tendonsim sysid --target paper`: fit both mechanisms to the documents' figures."""

import os
import time

import jax.numpy as jnp
import numpy as np

from sysid import fit, paper


def _fit_one(mech, p, names, bounds, make_res, out_dir, progress, save):
  items = fit.parse(type(p), list(names), bounds)
  theta0 = fit.start_inside(items, fit.values(p, items))
  res = make_res(p, items)
  bar = progress(total=40, desc=f"sysid {mech}", unit="step")
  path = os.path.join(out_dir, f"{mech}.json")

  def callback(k, z, cost):
    bar.set_postfix(cost=f"{cost:.4g}")
    bar.update(1)
    save(fit.apply(p, items, fit.decode(items, z)), path)  # the last good parameters, atomically

  t0 = time.perf_counter()
  z, history = fit.levenberg_marquardt(lambda z: res(fit.decode(items, z)), fit.encode(items, jnp.asarray(theta0)),
                                       iterations=40, callback=callback)
  bar.close()
  theta = np.asarray(fit.decode(items, z))
  fitted = fit.apply(p, items, jnp.asarray(theta))
  save(fitted, path)
  stats = fit.statistics(res, jnp.asarray(theta))
  r = stats["r"]
  return {"mechanism": mech, "names": [it.name for it in items], "initial": fit.values(p, items).tolist(),
          "fitted": theta.tolist(), "ci95": stats["ci95"].tolist(), "corr": stats["corr"].tolist(),
          "eig": stats["eig"].tolist(), "directions": stats["directions"].tolist(), "residuals_sigma": r.tolist(),
          "cost": history, "seconds": time.perf_counter() - t0,
          "bounds": [[it.lo, it.hi] for it in items]}, fitted


def run(out_dir, progress):
  from jaxgripper import params as gparams
  from jaxtensegrity import params as tparams
  results = {}
  results["tensegrity"], _ = _fit_one("tensegrity", tparams.design(), paper.TENSEGRITY_FIT, paper.TENSEGRITY_BOUNDS,
                                      paper.tensegrity_residual, out_dir, progress,
                                      lambda q, path: tparams.save(_np(q), path, overwrite=True))
  results["gripper"], _ = _fit_one("gripper", gparams.design(), paper.GRIPPER_FIT, paper.GRIPPER_BOUNDS,
                                   paper.gripper_residual, out_dir, progress,
                                   lambda q, path: gparams.save(_np(q), path, overwrite=True))
  return results


def _np(params):
  """A parameter set with NumPy float64 leaves (as saved and validated)."""
  import jax
  return jax.tree_util.tree_map(lambda x: np.asarray(x, dtype=np.float64), params)


def report(results) -> str:
  lines = ["# tendonsim sysid --target paper", "",
           "Targets: T1 (0.2873 -> 0.3554 N/mm over 3 -> 12 N, the paper's linear law at 6 and 9 N), "
           "G1 (k1 0.46-1.39, k2 0.25-0.72 N m/rad at 10 and 110 N), G3 (efficiencies at positions 2-4, 20 and 90 N). "
           "Residuals are in units of the tolerance (T1 0.002 N/mm, G1 2 %, G3 0.01).", ""]
  for mech, r in results.items():
    lines += [f"## {mech}", "", "| parameter | design | fitted | change | 95 % CI (+-) | bounds |", "|---|---|---|---|---|---|"]
    for n, a, b, ci, bd in zip(r["names"], r["initial"], r["fitted"], r["ci95"], r["bounds"]):
      ch = f"{100 * (b - a) / a:+.1f} %" if a else "from 0"
      at = " (at bound)" if any(v is not None and abs(b - v) <= 1e-3 * max(abs(v), 1e-9) + 1e-9 for v in bd) else ""
      lines.append(f"| `{n}` | {a:.5g} | {b:.5g}{at} | {ch} | {ci:.3g} | {bd} |")
    res = np.array(r["residuals_sigma"])
    lines += ["", f"Residuals (tolerance units): {', '.join(f'{v:+.2f}' for v in res)}; cost "
              f"{r['cost'][0]:.4g} -> {r['cost'][-1]:.4g} in {len(r['cost']) - 1} accepted steps, {r['seconds']:.1f} s.", ""]
    eig = np.array(r["eig"])
    weak = [i for i, v in enumerate(eig) if v < 1e-6 * eig.max()]
    if weak:
      for i in weak:
        vec = np.array(r["directions"])[:, i]
        combo = " ".join(f"{c:+.2f} {n}" for c, n in zip(vec, r["names"]) if abs(c) > 0.1)
        lines.append(f"Unidentifiable direction (relative eigenvalue {eig[i] / eig.max():.1e}): {combo}.")
    else:
      lines.append("No unidentifiable direction: the scaled Gauss-Newton Hessian's smallest eigenvalue is "
                   f"{eig.min() / eig.max():.1e} of its largest.")
    corr = np.array(r["corr"])
    strong = [(r["names"][i], r["names"][j], corr[i, j]) for i in range(len(corr)) for j in range(i) if abs(corr[i, j]) > 0.9]
    if strong:
      lines.append("Strong correlations: " + ", ".join(f"{a} ~ {b} ({c:+.2f})" for a, b, c in strong) + ".")
    lines.append("")
  lines += ["## Plausibility", "",
            "- Tensegrity: the modulator spring, the fixation depth and the sheath friction stay within the ranges "
            "argued in `jaxtensegrity/params.py` when the fitted values lie inside their bounds (table above).",
            "- Gripper: a and b replace the thesis's a = 2 N/cm^2, b = 0, which cannot give G1's range (see the "
            "reproduce report); the losses are Coulomb-like per element, and proportional friction (bushing, pins) "
            "is driven to its lower bound where the table says so: Exp. 2's losses do not grow with tension.", ""]
  return "\n".join(lines)
