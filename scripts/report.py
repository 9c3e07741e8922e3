"""figures.json and report.md from the reproduced figures: each figure beside the document's, its tolerance and
verdict."""

import numpy as np

from tendonsim import targets, verdicts

T = targets.TENSEGRITY
K3, K12 = T["T1"][3.0], T["T1"][12.0]  # N/mm, the paper's T1 end points


_fmt = verdicts.fmt


def _pct(v):
  if v is None:
    return "-"
  if isinstance(v, (list, tuple)):
    return ", ".join(_pct(x) for x in v)
  return f"{100 * v:+.1f} %"


# The criteria and the verdicts live in the library (`tendonsim.verdicts`, from `tendonsim.criteria`'s files).
Criterion = verdicts.criteria.Criterion
CRITERIA = verdicts.CRITERIA
verdict, judged, basis_counts, basis_line = verdicts.verdict, verdicts.judged, verdicts.basis_counts, verdicts.basis_line
_pairs, _finite = verdicts.pairs, verdicts.finite


def _diff(g):
  c = CRITERIA.get(g["id"])
  if c is not None and c.kind == "abs":
    return ", ".join(f"{s - d:+.3g}" if _finite(s) else "-" for s, d in _pairs(g))
  return _pct(g["rel_diff"])


def _basis_cell(g) -> str:
  """predicted, construction, or fitted with the parameters fitted on the row's data."""
  if g.get("basis") == "fitted":
    return "fitted: " + "; ".join(", ".join(e["parameters"]) for e in g["fitted_on"])
  return g.get("basis") or "-"


def figure_table(figures) -> str:
  lines = ["| id | quantity | units | document | sim | difference | tolerance | verdict | basis | why this tolerance |",
           "|---|---|---|---|---|---|---|---|---|---|"]
  counts = {"met": 0, "missed": 0}
  for f in figures:
    if f["id"].endswith(".bode"):
      continue
    g = f if "verdict" in f else judged(f)
    tol = g["tolerance"]["text"] if g["tolerance"] else "-"
    if g["verdict"]:
      counts[g["verdict"]] += 1
    lines.append(f"| {g['id']} | {g['quantity']} | {g['units']} | {g['document']} | {_fmt(g['sim'])} | {_diff(g)} "
                 f"| {tol} | {g['verdict'] or 'not judged'} | {_basis_cell(g)} "
                 f"| {g['tolerance']['why'] if g['tolerance'] else '-'} |")
  lines += ["", f"{counts['met']} met, {counts['missed']} missed. By basis: {basis_line(figures)}"]
  return "\n".join(lines)


def tensegrity_section(figures, raw, set_name) -> str:
  t1, t2 = raw["T1"], raw["T2"]
  k = np.array(t1["stiffness"]) / 1e3
  k0 = np.array(t1["stiffness_frictionless"]) / 1e3
  sens = t1["sensitivity_3N"]
  sens_line = ", ".join(f"`{n}` {100 * v:+.1f} %" for n, v in sorted(sens.items(), key=lambda kv: -abs(kv[1])))
  out = [f"## Tensegrity joint ({set_name} parameters)", "", figure_table(figures), ""]
  out += ["### T1 load-deflection", "",
          f"Stiffness {k[0]:.4f} -> {k[-1]:.4f} N/mm over 3 -> 12 N (paper {K3} -> {K12}): "
          f"{100 * (k[0] / K3 - 1):+.1f} % at 3 N and {100 * (k[-1] / K12 - 1):+.1f} % at 12 N. "
          f"The simulated stiffness rises by {100 * (k[-1] / k[0] - 1):.1f} % over the range, the paper's by "
          f"{100 * (K12 / K3 - 1):.1f} %.",
          "",
          f"Regression used by the controller (paper §3.1): tension = {t1['tension_of_K'][0]:.3f} + "
          f"{t1['tension_of_K'][1]:.3f} K (N, K in N/mm); K = {t1['K_of_tension'][0]:.4f} + "
          f"{t1['K_of_tension'][1]:.5f} T.",
          "",
          f"Largest equilibrium residual over all pushes: {t1['residual']:.2e} N; smallest actuation tension "
          f"along the pushes: {', '.join(f'{v:.2f}' for v in t1['min_tension'])} N; bend at 5 mm: "
          f"{', '.join(f'{v:.2f}' for v in t1['bend_deg'])} deg.",
          "",
          ("Why the gap: the design set's numbers are argued from hardware, not fitted (the `calibrated` set is "
           "fitted to T1 by `tendonsim sysid --target paper`). " if set_name == "design" else
           f"The `{set_name}` set is used as given ({'fitted to T1 by `tendonsim sysid --target paper`' if set_name == 'calibrated' else 'a user file'}). ")
          + "Moving each parameter by +10 % changes K(3 N) by: " + sens_line + ". "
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
          ("Why the gap: " if set_name == "design" else "What sets it: ") + "the bandwidth comes from the motor servo (`motor_bandwidth`, "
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
          "- parameter sets: " + ", ".join(f"{m} `{v['name']}` (hash {v['hash']})" for m, v in meta["params"]["by_mechanism"].items())
          + f", seed {meta['seed']}",
          f"- JAX {meta['jax']} on {meta['device']}, float64: {meta['x64']}",
          "- wall time: " + ", ".join(f"{k} {v:.1f} s" for k, v in meta["wall_time_s"].items())]
  if "basis_line" in meta:
    head.append("- judged rows by basis (predicted: no parameter fitted on the figure's data; fitted: see the "
                "table's basis column; construction: true for any parameters): " + meta["basis_line"])
  head += meta.get("calibration_lines", [])
  head.append("")
  return "\n".join(head + sections) + "\n"


def _err(v, kind) -> str:
  return "-" if v is None else (f"{100 * v:.1f} %" if kind == "rel" else f"{v:.3f}")


def calibration_lines(crossval: dict) -> list[str]:
  """The summary's lines on each calibration: its chi^2 test (a rejection stated as one) and the held-out rows
  its hold-out run misses."""
  out = []
  for mech, cv in crossval.items():
    f = cv["full_fit"]
    test = (f"chi^2/dof {f['chi2'] / f['dof']:.2f} on {f['dof']} dof, p = {f['p_value']:.3g}"
            if f["dof"] else "no chi^2 test")
    rejected = f["p_value"] is not None and f["p_value"] < 0.05
    missed = sorted({r["row"] for r in cv["table"] if r["held_out_verdict"] == "missed"})
    out.append(f"- {mech} calibration on {', '.join(cv['bench'])}: {test}"
               + (" (the fit's own statistics reject its model at 5 %; chi^2 by bench figure: "
                  + ", ".join(f"{fig} {sum(f['misfit'][r]['chi2'] for r in rows):.1f}"
                              for fig, rows in cv["bench"].items()) + ")" if rejected else "")
               + f"; leave-one-figure-out, {len(missed)} of {len({r['row'] for r in cv['table']})} rows missed when held out"
               + (f" ({', '.join(missed)})" if missed else "") + " (crossval.json)")
  return out


def crossval_section(crossval: dict) -> str:
  """The hold-out table: per fold and held-out row, the error at the full calibration and at the refit without
  the fold's figure."""
  out = ["## Calibration hold-out (crossval.json)", "",
         "Each bench figure of a calibration held out in turn: the calibration refitted from the design set on the "
         "remaining bench data alone, and the held-out rows predicted. A parameter the remaining data do not "
         "determine keeps its design value (last column). Error: the row's criterion's quantity (relative "
         "rows: max |sim - doc| / |doc|; absolute rows: max |sim - doc|).", "",
         "| mechanism | held out | row | tolerance | fitted error | held-out error | at design values |",
         "|---|---|---|---|---|---|---|"]
  for mech, cv in crossval.items():
    for r in cv["table"]:
      kind = "rel" if "/ |doc|" in r["quantity"] else "abs"
      tol = f"+-{100 * r['tolerance']:g} %" if kind == "rel" else f"+-{r['tolerance']:g}"
      out.append(f"| {mech} | {r['held_out']} ({r['level']}) | {r['row']} | {tol} | "
                 f"{_err(r['fitted_error'], kind)} ({r['fitted_verdict']}) | "
                 f"{_err(r['held_out_error'], kind)} ({r['held_out_verdict']}) | "
                 f"{', '.join(r['undetermined']) or '-'} |")
  for mech, cv in crossval.items():
    if cv["open"]:
      out.append("")
      out.append(f"{mech}: " + ", ".join(f"{k} = {v:g}" for k, v in cv["open"].items())
                 + " is set before every fit (not from the bench data) and is not cross-validated.")
    out.append(f"{mech}: {cv['not_in_crossval']}.")
  return "\n".join(out + [""])


def gripper_section(figures, raw, set_name) -> str:
  g1, g3, g4, g5, g6 = raw["G1"], raw["G3"], raw["G4"], raw["G5"], raw["G6"]
  k1, k2 = np.array(g1["k1"]), np.array(g1["k2"])
  cam = raw["cam"]
  out = [f"## Gripper ({set_name} parameters)", "", figure_table(figures), ""]
  b = cam[2.0]
  out += ["### Cam-follower spring (Eq. 21-23)", "",
          f"Eq. (23) with the thesis's k, x0, F_p, R, c and a = 2 N/cm^2 has {len(b)} roots with positive slope at the "
          f"start (slopes {', '.join('%.3f' % br['start_slope'] for br in b)}); both branches were integrated. The force "
          "recovered from each contour by roller geometry and virtual work (not by re-using Eq. 21) deviates from "
          f"a x^2 + c by at most {100 * b[0]['max_rel_err']:.2f} % (branch 1) over 0.2-80 mm"
          + (f"; branch 2 deviates by {100 * b[1]['max_rel_err_beyond_2mm']:.2f} % beyond 2 mm, but its steep start "
             f"({100 * b[1]['max_rel_err']:.0f} % below 2 mm) is narrower than the 7.9 mm roller can follow." if len(b) > 1 else "."),
          ""]
  e11 = np.array(g1["eq11"])
  out += ["### G1 torque-deflection", "",
          f"With the stated a = 2 N/cm^2, b = 0, c = 1 N and radii of 7.5 mm, co-contraction at 10-110 N gives "
          f"k1 = {k1.min():.3f}-{k1.max():.3f} N m/rad and k2 = {k2.min():.3f}-{k2.max():.3f} N m/rad "
          f"(thesis 0.46-1.39 and 0.25-0.72). Eq. (11) gives the same numbers ({e11[0, 1]:.4f}-{e11[-1, 1]:.4f} for k2), "
          "so the gap is not numerical: with b = 0, k2 = 4 a r^2 x = 4 r^2 sqrt(a (F - c)), which at 110 N is "
          f"{k2.max():.3f} N m/rad. Reaching 0.72 N m/rad would need a about "
          f"{2e-4 * (0.72 / k2.max())**2 * 1e4:.1f} N/cm^2, or a linear term b; and the thesis's range ratio "
          f"0.72/0.25 = 2.88 is below this law's sqrt(109/9) = {np.sqrt(109 / 9):.2f}, which also points to b > 0. "
          f"The ratio k1/k2 is {np.mean(k1 / k2):.3f} (thesis 1.84-1.93): Eq. (11) gives exactly 2 at q1 = 0.",
          ""]
  eta = np.array(g3["eta"])
  out += ["### G3 tension efficiency", "",
          f"Design set, positions 2/3/4: {', '.join(f'{v:.3f}' for v in eta[0])} at 20 N and "
          f"{', '.join(f'{v:.3f}' for v in eta[1])} at 90 N (thesis 0.72/0.61/0.54 and 0.95/0.92/0.90). Eq. (15) "
          "with ball-bearing pulleys (f_d = 0.0015) loses almost nothing, and a proportional loss gives the same "
          "efficiency at both tensions; the thesis's losses are nearly constant in newtons (about 9 N at position 4). "
          "The model has a constant loss per element for that (`constant_loss`), zero in the design set because the "
          "thesis's model has none; system identification fits it.", ""]
  if "pause" in g3:
    ps = g3["pause"]
    i_stop = int(np.searchsorted(ps["t"], 2.0))
    out += [f"Pausing the motor for 3 s at {ps['spring'][-1]:.1f} N on the spring (Fig. 17's pauses), the line "
            f"tension at the joint falls from {ps['line'][i_stop]:.1f} to {ps['line'][-1]:.1f} N while the encoders "
            "read a constant spring force: the lines' viscoelastic relaxation (`relax_fraction`, `relax_time`), "
            "which the controller cannot see. The thesis shows the drop and gives no number; both are assumed.", ""]
  F_end = np.asarray(g4["F"][-1])
  out += ["### G4 stiffening while pinching", "",
          f"Contact force at 15 s: {g4['force_at_15s']:.2f} N at the 10 N setpoint with lines that do not relax, "
          "as in the thesis's simulation (which holds 10 N), and "
          f"{g4['force_relaxed']:.2f} N with the set's relaxation (the prototype: 7.08 N); every G4 row and the "
          "stiffening below are from the first run"
          + f". The controller is told the fixtured object's centre, so Eq. (20)'s J_c is taken where the ball "
          "touches. The co-contraction is set, from the "
          f"controller's force setpoint at 15 s, to what triples Eq. (11)'s k2 "
          f"(f_st = {g4['f_st_end']:.1f} N, ramped over 15-25 s). While co-contracting the force changes by at most "
          f"{g4['force_change']:.2f} N ({100 * g4['force_change_rel']:.1f} %), q2 by {g4['q2_deviation']:.4f} rad, and "
          f"k2 grows {g4['k2_factor']:.2f}x ({g4['k2_start']:.3f} -> {g4['k2_end']:.3f} N m/rad). The price of a "
          f"quadratic spring: k ~ sqrt(F), so x3 in stiffness costs ~x9 in tension; the springs end at "
          f"{', '.join('%.0f' % v for v in F_end)} N and {', '.join('%.1f' % (1e3 * v) for v in g4['x_end'])} mm of "
          f"the {1e3 * g4['travel']:.0f} mm travel.", ""]
  lost = [v for v in g5["lost_after_s"] if np.isfinite(v)]
  mp = g5["map"]
  out += ["### G5 grasp", "",
          f"Fingertip pinch of the 50 mm, 120 N/m cylinder (two 240 N/m contact springs in series), held by the set-up "
          f"for 3 s, then released and watched for {g5['hold_s']:g} s. The setpoint is the operator's rule "
          f"{g5['safety']:g} x m g / (2 mu) (mu = {g5['contact_mu']:g}, an addition: the thesis's contact model is "
          "frictionless), the friction held by bristle states (no creep below mu N). Held: "
          + ", ".join(f"{m:g} kg {'yes' if h else 'no'} ({1e3 * d:.1f} mm)" if abs(d) < 1 else f"{m:g} kg no"
                      for m, h, d in zip(g5["masses"], g5["held"], g5["drop"]))
          + f". Heaviest held: {g5['heaviest'] if g5['heaviest'] is not None else 'none of these'} "
          "(thesis prototype: 400 g, requirement >= 200 g). Over mass x diameter ("
          + ", ".join(f"{1e3 * d:.0f} mm: {sum(bool(r[j]) for r in mp['held'])}/{len(mp['masses'])} held"
                      for j, d in enumerate(mp["diameters"]))
          + "): the heavy masses need setpoints whose squeeze of the soft object reaches its radius.", ""]
  if "fig21" in g5:
    oc, en = g5["fig21"]["off_centre"], g5["fig21"]["envelope"]
    qs = lambda c, w: ", ".join("%.3f" % v for v in c["qA_" + w] + c["qB_" + w])
    out += ["### G5 off-centre and envelope grasps (thesis Fig. 21)", "",
            f"Off-centre pinch: a {1e3 * oc['case']['diameter']:.0f} mm, {1e3 * oc['case']['mass']:.0f} g object placed "
            f"{1e3 * oc['case']['offset']:.0f} mm towards finger B; q (A1, A2, B1, B2) at the grasp {qs(oc, 'grasp')} rad "
            f"(the differential's common mode: finger B stops at the object, A closes further), 5 s after release "
            f"{qs(oc, 'end')} rad; it moved {1e3 * oc['displacement'][0]:+.1f} mm across, dropped "
            f"{1e3 * oc['drop']:.1f} mm, turned {np.degrees(oc['rotation']):+.1f} deg: "
            f"{'held' if oc['held'] else 'lost'}. Envelope grasp: a {1e3 * en['case']['diameter']:.0f} mm firm "
            f"object (Exp. 4's foam) just below joint 2, desired force {en['case']['proximal_force']:.2f} N on both "
            f"phalanges, q2 setpoint {en['case']['q2']:g} rad; q at the grasp {qs(en, 'grasp')}, at the end "
            f"{qs(en, 'end')} rad; normal forces at the end (A prox, A tip, B prox, B tip) "
            + ", ".join("%.2f" % v for v in en["normals_end"])
            + f" N; drop {1e3 * en['drop']:.1f} mm (negative: drawn towards the palm), fingertips "
            f"{1e3 * en['tip_gap'][1]:.1f} mm apart: {'held' if en['held'] else 'lost'}. Held needs the "
            "fingertips clear of each other: the model has no finger-finger contact, and with a 40 mm base and "
            "47.5 mm phalanges an object narrower than the base lets the middle phalanges pass each other beneath "
            "it.", ""]
  if "G2" in raw:
    g2 = raw["G2"]
    out += ["### G2 joint-2 torque-deflection (Exp. 3)", "",
            f"Joint 1 on a rig spring, the actuators holding F_st = 10-110 N, a slow torque cycle on joint 2 around "
            f"0.5 rad: loop slopes {', '.join('%.3f' % v for v in g2['k2'])} N m/rad against Eq. (11)'s "
            f"{', '.join('%.3f' % v for v in g2['k2_eq11'])}; hysteresis (equivalent Coulomb torque) "
            f"{', '.join('%.1f' % (1e3 * v) for v in g2['hysteresis'])} mN m, growing with load from the bushing law "
            f"joint_friction + joint_mu r_j (tensions over the pulley), joint_mu = {g2['joint_mu']:g}. The thesis's "
            "prototype was 61.7 % below its simulation (0.02-0.48 N m/rad); the stuck bushing stiffens the loop "
            "here instead: the prototype's lower slope needs the routing losses and line stretch in the joint's "
            "path, which the dynamics carries only as the proportional efficiency.", ""]
  out += ["### G6 remote sensing of q2", "",
          f"Largest error {g6['slow']['max_deg']:.2f} deg slow, {g6['fast']['max_deg']:.2f} deg fast; mean "
          f"{g6['slow']['mean_deg']:.2f} deg (thesis prototype +-5, +-10, about 3). Sources: 7 deg outlet, "
          "one-cycle delay, encoder quantisation, line stretch and plate bending under the routing's "
          "direction-dependent tension, the differential pulley's bushing friction, and knot slip (each a "
          "parameter; see `protocols.g6`).", ""]
  return "\n".join(out)


def _t3_limits(t3) -> str:
  """Where each mode's tension command sat over the second half of T3, from the run."""
  from jaxtensegrity import experiments
  lo, hi = t3["tension_limits_N"]
  fn = experiments.t3_function(t3)
  at_lo, at_hi = np.asarray(fn["at_floor"]), np.asarray(fn["at_top"])
  parts = [f"mode {i + 1} {100 * at_lo[i]:.0f} % at the {lo:.1f} N floor and {100 * at_hi[i]:.0f} % at the {hi:.1f} N top"
           for i in range(2)]
  text = (f"Tension commands over T3's second half (limits {lo:.1f}-{hi:.1f} N, the top where the first modulator "
          "spring has used half its travel, or T1's highest tension if that is higher): " + "; ".join(parts) + ". "
          "The feedback waits one estimation window after each target step, until the window holds only the new "
          "operating point's samples.")
  pinned = np.maximum(at_lo, at_hi) >= 0.5
  if t3["reduction"] < 0.5 and pinned.any():
    text += (f" The reduction ({100 * t3['reduction']:.1f} %) misses the 50 % mark with mode(s) "
             f"{', '.join(str(i + 1) for i in np.flatnonzero(pinned))} pinned at a limit for most of the second half: "
             "a pinned mode no longer tracks, its error is the distance of that limit's stiffness from the targets, "
             "so the ratio of the two RMSEs compares tension limits more than estimators.")
  elif t3["reduction"] < 0.5:
    text += (f" The reduction ({100 * t3['reduction']:.1f} %) misses the 50 % mark with neither mode pinned: the "
             "estimates' bias (above) sets both errors.")
  return text


def _t3_mode1(t3) -> str:
  """Mode 1's mean estimate against its achieved stiffness and its time at a tension limit over T3's second
  half, from the run."""
  from jaxtensegrity import experiments
  at_limit = experiments.t3_function(t3)["at_limit"][0]
  per = np.asarray(t3["per_target"][0])
  k = float(np.mean(per[per.shape[0] // 2:]))
  k_hat = float(t3["k_hat_mean_last_half"][0])
  return (f"Mode 1 over T3's second half: mean estimate K^ {k_hat:.3f} N/mm against an achieved {k:.3f} N/mm "
          f"({100 * (k_hat / k - 1):+.0f} %), its command at a tension limit {100 * at_limit:.0f} % of the time: "
          + ("pinned, it no longer tracks, and the limit's stiffness sets its error." if at_limit >= 0.5 else
             "its estimate's bias, not the controller, sets its error.")
          + " The diagnosis of this loop, and the fixation radius tuned on it, are in docs/results.md "
          "(\"The fixation radius from T3\").")


def _fig9_text(f9) -> list[str]:
  if not f9:
    return []
  st = f9["setup"]
  c0 = st["contact_force"]
  return [f"Fig. 9 scan: pork belly over the balloon as a one-sided contact ({st['tissue_k'] / 1e3:.1f} N/mm, "
          f"{st['tissue_c']:g} N s/m) from a {st['contact_force']:g} N static contact, raised "
          f"{1e3 * st['rise']:.2f} mm peak to peak at {st['frequency']:g} Hz (the rise fitted so the rigidly held "
          f"probe peaks at the paper's {T['Fig9.rc']:.2f} N). Peaks: RC {f9['rc_peak_N']:.2f} N, OL "
          f"{f9['ol_peak_N']:.2f} N, CL {f9['cl_peak_N']:.2f} N (paper: RC {T['Fig9.rc']:.2f} N, OL and CL below "
          f"{T['Fig9.joint']:.2f} N). Peak over the static contact: RC {f9['rc_peak_N'] - c0:.2f} N, OL "
          f"{f9['ol_peak_N'] - c0:.2f} N ({100 * ((f9['ol_peak_N'] - c0) / (f9['rc_peak_N'] - c0) - 1):+.0f} %), CL "
          f"{f9['cl_peak_N'] - c0:.2f} N ({100 * ((f9['cl_peak_N'] - c0) / (f9['rc_peak_N'] - c0) - 1):+.0f} %); the "
          "paper's difference between OL and CL (image contact) is not a force figure.", ""]


def control_section(figures, raw) -> str:
  t3, pm, cp, t5 = raw["T3"], raw["pose_map"], raw["compensator"], raw["T5"]
  r1, r2 = t3["rmse"]
  loaded = pm.get("held_out_loaded_rmse_3d_m") if pm.get("inputs") == "imu+tension" else None
  s = pm["settings"]
  out = ["### T3-T5 closed-loop stiffness control", "", figure_table(figures), "",
         f"Networks: {s['layers']} hidden layers of {s['hidden']} ({s['activation']}), {s['epochs']} epochs "
         "(the paper's 10 x 100 is `tendonsim train ... --paper-size`). Pose map: "
         + (f"{pm['samples']} two-step samples with the modulators locked"
            if loaded is None else
            f"z = g(R, F_t) from the IMU and the tension readings (`--pose-inputs imu+tension`, beyond the paper), "
            f"{pm['samples']} samples: the locked two-step ones and the static loads")
         + f", held-out error against the true holder position {1e3 * pm['held_out_rmse_3d_m']:.3f} mm RMS "
         f"({1e3 * pm['held_out_max_3d_m']:.3f} mm max"
         + ("" if loaded is None else f"; {1e3 * loaded:.3f} mm RMS on the loaded samples") + "). "
         f"Compensator: {cp['samples']} static loads 0.5-5 N in 8 directions"
         + (f" at {', '.join(f'{t:g}' for t in cp['tensions_N'])} N (T1's tension settings: the paper names none "
            "for these loads)" if cp.get("tensions_N") else "") + "; held-out force error "
         f"{cp['eq3_force_error_rms_N']:.3f} N RMS with Eq. (3) alone (gravity included), "
         f"{cp['eq4_force_error_rms_N']:.3f} N with Eq. (4). The loop reads the tensions averaged over each 50 ms "
         "control period (a boxcar anti-alias filter; the last step alone aliases the capstan friction's "
         "stick-slip chatter into the force estimate).",
         "",
         f"Achieved stiffness per target (N/mm), mode 1: {', '.join(f'{v:.4f}' for v in t3['per_target'][0])}; "
         f"mode 2: {', '.join(f'{v:.4f}' for v in t3['per_target'][1])} (targets "
         f"{', '.join(f'{v:.2f}' for v in t3['targets'])}). RMSE {r1:.4f} -> {r2:.4f} N/mm "
         f"({100 * t3['reduction']:.1f} % reduction; paper {T['T3.mode1']} -> {T['T3.mode2']}, "
         f"{100 * T['T3.reduction']:.1f} %). Mean estimate K^ over the "
         f"second half: mode 1 {t3['k_hat_mean_last_half'][0]:.3f}, mode 2 {t3['k_hat_mean_last_half'][1]:.3f} N/mm; "
         f"largest pose-map error during the run {t3['pose_error_max_mm'][0]:.2f} / {t3['pose_error_max_mm'][1]:.2f} mm."
         + (" Both modes track closer than the prototype did, below the 35 % band: the simulated estimates err "
            "less than the bench's, and which of the bench's error sources the model lacks is not identified."
            if r1 < (1 - 0.35) * T["T3.mode1"] and r2 < (1 - 0.35) * T["T3.mode2"] else ""),
         "",
         ("Why mode 1 misses the paper's figure: " if r1 > 2 * T["T3.mode1"] else "What limits mode 1: ")
         + "Eq. (3) sums the four tendon forces along directions "
         "computed from the pose map, and the central tendon (8 mm long, carrying about three times an actuation "
         "tension) turns a pose error dz into a force error of roughly T4 dz / l4: at 0.5 mm and 20 N that is "
         "1.2 N, as large as the load itself. "
         + ("The pose map is trained (as in the paper) on unloaded, locked poses. Under the arm's push the distal "
            "frame tilts about P and also translates as the rope swings. Fixations inside the holes' radius "
            "incline the actuation tendons, which turns a transverse push into tilt that R shows; fixations as "
            "wide as the holes (the design's 30 mm) leave it a translation R does not show (there g(R) erred by "
            "2.5-3.6 mm in T3 and mode 1 read a negative stiffness). This joint's fixations are at "
            f"{1e3 * t3['r_distal_m']:.1f} mm (the calibrated set's radius was chosen by scanning this "
            "figure, a tuning: docs/results.md) and g(R) errs by at most "
            f"{max(t3['pose_error_max_mm']):.2f} mm during the run. "
            if loaded is None else
            "The pose map reads the tensions too, which show the rope's swing under the push that R does not. ")
         + "The compensator, trained on static loads, removes most of the remaining force error; mode 2's mean "
         f"estimate over the second half is "
         f"{100 * (t3['k_hat_mean_last_half'][1] / float(np.mean(t3['per_target'][1])) - 1):+.0f} % off its "
         "achieved stiffness.",
         "",
         _t3_limits(t3),
         "",
         _t3_mode1(t3),
         "",
         f"T5: the pulse (a {1e3 * t5['setup']['height']:.0f} mm tissue rise, Gaussian width "
         f"{1e3 * t5['setup']['width']:.0f} ms, tissue {t5['setup']['tissue_k'] / 1e3:.1f} N/mm, a one-sided contact) "
         f"gives a peak of {t5['joint_peak_N']:.2f} N through the joint and {t5['rigid_peak_N']:.2f} N against the "
         f"rigid probe on a free-drive arm ({t5['setup']['arm_mass']:g} kg apparent, {t5['setup']['arm_damping']:g} "
         f"N s/m), both read at the 0.5 ms physics step: {100 * (t5['rigid_peak_N'] / t5['joint_peak_N'] - 1):+.1f} % "
         f"(paper {100 * T['T5.rigid_over_joint']:+.1f} %). The arm's apparent mass is fitted to the paper's ratio "
         "(the documents give no number for a UR5e in free-drive); the tissue is assumed (`experiments.TISSUE_K`, "
         "`TISSUE_C`).",
         "",
         *_fig9_text(raw.get("Fig9"))]
  return "\n".join(out)
