"""figures.json and report.md from the reproduced figures."""

import numpy as np


def _fmt(v, digits=4):
  if v is None:
    return "-"
  if isinstance(v, (list, tuple)):
    return ", ".join(_fmt(x, digits) for x in v)
  if isinstance(v, float) and not np.isfinite(v):
    return "-"
  return f"{v:.{digits}g}" if isinstance(v, float) else str(v)


def _pct(v):
  if v is None:
    return "-"
  if isinstance(v, (list, tuple)):
    return ", ".join(_pct(x) for x in v)
  return f"{100 * v:+.1f} %"


def figure_table(figures) -> str:
  lines = ["| id | quantity | units | paper | sim | rel. diff |", "|---|---|---|---|---|---|"]
  for f in figures:
    if f["id"].endswith(".bode"):
      continue
    lines.append(f"| {f['id']} | {f['quantity']} | {f['units']} | {_fmt(f['paper'])} | {_fmt(f['sim'])} | {_pct(f['rel_diff'])} |")
  return "\n".join(lines)


def tensegrity_section(figures, raw, set_name) -> str:
  t1, t2 = raw["T1"], raw["T2"]
  k = np.array(t1["stiffness"]) / 1e3
  k0 = np.array(t1["stiffness_frictionless"]) / 1e3
  sens = t1["sensitivity_3N"]
  sens_line = ", ".join(f"`{n}` {100 * v:+.1f} %" for n, v in sorted(sens.items(), key=lambda kv: -abs(kv[1])))
  out = [f"## Tensegrity joint ({set_name} parameters)", "", figure_table(figures), ""]
  out += ["### T1 load-deflection", "",
          f"Stiffness {k[0]:.4f} -> {k[-1]:.4f} N/mm over 3 -> 12 N (paper 0.2873 -> 0.3554): "
          f"{100 * (k[0] / 0.2873 - 1):+.1f} % at 3 N and {100 * (k[-1] / 0.3554 - 1):+.1f} % at 12 N. "
          f"The simulated stiffness rises by {100 * (k[-1] / k[0] - 1):.1f} % over the range, the paper's by "
          f"{100 * (0.3554 / 0.2873 - 1):.1f} %.",
          "",
          f"Regression used by the controller (paper §3.1): tension = {t1['tension_of_K'][0]:.3f} + "
          f"{t1['tension_of_K'][1]:.3f} K (N, K in N/mm); K = {t1['K_of_tension'][0]:.4f} + "
          f"{t1['K_of_tension'][1]:.5f} T.",
          "",
          f"Largest equilibrium residual over all pushes: {t1['residual']:.2e} N; smallest actuation tension "
          f"along the pushes: {', '.join(f'{v:.2f}' for v in t1['min_tension'])} N; bend at 5 mm: "
          f"{', '.join(f'{v:.2f}' for v in t1['bend_deg'])} deg.",
          "",
          "Why the gap: the design set's numbers are argued from hardware, not fitted (calibration is the "
          "system-identification issue). Moving each parameter by +10 % changes K(3 N) by: " + sens_line + ". "
          f"Without sheath and hole friction the same set gives {k0[0]:.4f} -> {k0[-1]:.4f} N/mm "
          f"({100 * (k0[-1] / k0[0] - 1):.1f} % rise): friction adds {100 * (k[0] / k0[0] - 1):+.1f} % at 3 N and "
          f"{100 * (k[-1] / k0[-1] - 1):+.1f} % at 12 N, since the capstan band grows with tension. The elastic "
          "part (springs in series with the line, fixation radius) sets the level, the geometric stiffness of "
          "tendons fixed below the apex (`d_fix`) and the friction set the rise with tension. Friction also gives "
          "each curve a knee in its first millimetre, where the friction is being mobilised; the fit spans "
          "1-5 mm as in the paper.",
          ""]
  bw = t2["bandwidth"]
  out += ["### T2 frequency response", "",
          (f"-3 dB bandwidth {bw:.2f} Hz (paper about 11 Hz, {100 * (bw / 11 - 1):+.1f} %). " if np.isfinite(bw)
           else "No -3 dB crossing below 15 Hz (paper about 11 Hz). ")
          + f"Resonant peak {t2['peak_db']:+.2f} dB at {t2['peak_hz']:g} Hz; smallest actuation tension during "
          f"the runs {min(t2['min_tension']):.2f} N (no slack).",
          "",
          "Why the gap: the bandwidth comes from the motor servo (`motor_bandwidth`, "
          f"{raw['motor_bandwidth_hz']:g} Hz in this set) in series with the mode of the distal frame and the "
          "100 mm extension on the modulator springs; the paper gives neither the servo's bandwidth nor the "
          "extension's mass. "
          + (f"The simulated curve peaks by {t2['peak_db']:.1f} dB at {t2['peak_hz']:g} Hz before it rolls off; the "
             "paper reports only the -3 dB point, so its text does not say whether the real joint is this lightly "
             "damped (`tendon_damping`, friction)." if t2["peak_db"] > 1.0 else
             "The simulated curve has no resonant peak above 1 dB."),
          ""]
  return "\n".join(out)


def report(meta, sections) -> str:
  head = ["# tendonsim reproduce", "",
          f"- version {meta['version']}, commit {meta['git_commit']}",
          f"- parameter set `{meta['params']['name']}` (hash {meta['params']['hash']}), seed {meta['seed']}",
          f"- JAX {meta['jax']} on {meta['device']}, float64: {meta['x64']}",
          "- wall time: " + ", ".join(f"{k} {v:.1f} s" for k, v in meta["wall_time_s"].items()),
          ""]
  return "\n".join(head + sections) + "\n"
