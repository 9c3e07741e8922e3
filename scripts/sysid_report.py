"""The Markdown report of `tendonsim sysid --target paper`."""

import numpy as np

from tendonsim import targets


def report(results) -> str:
  t1, k1, k2 = targets.TENSEGRITY["T1"], targets.GRIPPER["G1.k1"], targets.GRIPPER["G1.k2"]
  lines = ["# tendonsim sysid --target paper", "",
           f"Targets: T1 ({t1[3.0]} -> {t1[12.0]} N/mm over 3 -> 12 N, the paper's linear law at 6 and 9 N), "
           f"G1 (k1 {k1[0]}-{k1[1]}, k2 {k2[0]}-{k2[1]} N m/rad at 10 and 110 N), G3 (efficiencies at positions 2-4, "
           "20 and 90 N). "
           "Residuals are in units of the tolerance (T1 0.002 N/mm, G1 2 %, G3 0.01).", ""]
  for mech, r in results.items():
    lines += [f"## {mech}", "", "| parameter | design | fitted | change | 95 % CI (+-) | bounds |", "|---|---|---|---|---|---|"]
    for n, a, b, ci, bd in zip(r["names"], r["initial"], r["fitted"], r["ci95"], r["bounds"]):
      ch = f"{100 * (b - a) / a:+.1f} %" if a else "from 0"
      at = " (at bound)" if any(v is not None and abs(b - v) <= 1e-3 * max(abs(v), 1e-9) + 1e-9 for v in bd) else ""
      lines.append(f"| `{n}` | {a:.5g} | {b:.5g}{at} | {ch} | {ci:.3g} | {bd} |")
    res = np.array(r["residuals_sigma"])
    lines += ["", f"Residuals (tolerance units): {', '.join(f'{v:+.2f}' for v in res)}; cost "
              f"{r['cost'][0]:.4g} -> {r['cost'][-1]:.4g} in {len(r['cost']) - 1} accepted steps, {r['seconds']:.1f} s.",
              "", f"chi^2/dof {r['reduced_chi2']:.3g} on {r['dof']} dof (p = {r['p_value']:.3g}; the tolerance "
              "plays the noise, so this says whether the model reaches the figures within it"
              + ("; T1's 6 and 9 N targets lie on the paper's line through its two measured end points, so the "
                 "figures are two numbers and the test has effectively no degree of freedom" if mech == "tensegrity"
                 else "") + ").", ""]
    for n, f in r.get("fixed", {}).items():
      lines += [f"Fixed before the fit, not by these figures: `{n}` {f['value']:.5g} (design {f['design']:.5g}); "
                "T1 cannot determine it, the closed loop's T3 does (`sysid.paper.TENSEGRITY_OPEN`, docs/results.md).", ""]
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
            "argued in `jaxtensegrity/params.py` when the fitted values lie inside their bounds (table above). A "
            "sheath friction at its lower bound means T1 alone asks for none at this fixation radius: it trades "
            "against the spring (at 30 mm the fit gave 0.07 with a 524 N/m spring), so T1 does not determine it "
            "and the sweeps do not perturb it.",
            "- Gripper: a and b replace the thesis's a = 2 N/cm^2, b = 0, which cannot give G1's range (see the "
            "reproduce report); the losses are Coulomb-like per element, and proportional friction (bushing, pins) "
            "is driven to its lower bound where the table says so: Exp. 2's losses do not grow with tension.", ""]
  return "\n".join(lines)
