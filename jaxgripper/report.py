"""The gripper's section of report.md: the thesis's protocols (`figures`)."""

import numpy as np

from tendonsim.report import figure_table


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

