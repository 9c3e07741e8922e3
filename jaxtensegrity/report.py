"""The joint's sections of report.md: T1-T2 (`figures`) and T3-T5 with Fig. 9 (`learn.control_figures`)."""

import numpy as np

from tendonsim import targets
from tendonsim.report import figure_table

T = targets.TENSEGRITY
K3, K12 = T["T1"][3.0], T["T1"][12.0]  # N/mm, the paper's T1 end points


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

