"""PNG plots of the reproduced figures (matplotlib, headless)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tendonsim import pytree_io  # noqa: E402


def _save(fig, path):
  try:
    pytree_io.replace_via(path, lambda tmp: fig.savefig(tmp, dpi=130, bbox_inches="tight"))
  finally:
    plt.close(fig)


def t1_curves(path, t1, paper_k):
  """Force-deflection at each tension with its least-squares line (paper Fig. 6b)."""
  fig, ax = plt.subplots(figsize=(6, 4.2))
  defl = 1e3 * np.asarray(t1["deflection"])
  for i, tension in enumerate(t1["tensions"]):
    force = np.asarray(t1["force"][i])
    line, = ax.plot(defl, force, "o", ms=3, label=f"{tension:g} N: K = {t1['stiffness'][i] / 1e3:.4f} N/mm")
    ax.plot(defl, t1["intercept"][i] + t1["stiffness"][i] / 1e3 * defl, "-", color=line.get_color(), lw=1)
  for tension, k in paper_k.items():
    ax.plot(defl, k * defl, "k--", lw=0.8)
    ax.annotate(f"paper {tension:g} N: {k} N/mm", (defl[-1], k * defl[-1]), fontsize=7, ha="right", va="bottom")
  ax.set_xlabel("deflection of the end effector (mm)")
  ax.set_ylabel("pusher force (N)")
  ax.set_title("T1 load-deflection (simulated, design set)" if t1.get("set") == "design" else "T1 load-deflection")
  ax.legend(fontsize=7)
  ax.grid(alpha=0.3)
  _save(fig, path)


def t2_bode(path, t2, paper_bw):
  """Tip-position magnitude over frequency with the -3 dB line (paper Fig. 5)."""
  fig, ax = plt.subplots(figsize=(6, 4))
  ax.semilogx(t2["freqs"], t2["magnitude_db"], "o-", ms=3, label="simulation")
  ax.axhline(-3.0, color="gray", ls=":", lw=1, label="-3 dB")
  if np.isfinite(t2["bandwidth"]):
    ax.axvline(t2["bandwidth"], color="C0", ls="--", lw=1, label=f"sim bandwidth {t2['bandwidth']:.1f} Hz")
  ax.axvline(paper_bw, color="k", ls="--", lw=1, label=f"paper {paper_bw:g} Hz")
  ax.set_xlabel("frequency (Hz)")
  ax.set_ylabel("tip position magnitude (dB re 0.1 Hz)")
  ax.set_title("T2 frequency response")
  ax.legend(fontsize=7)
  ax.grid(alpha=0.3, which="both")
  _save(fig, path)


def cam(path, cams):
  """Cam contours (Eq. 23) and their recovered force curves against the desired quadratic."""
  fig, axes = plt.subplots(1, 2, figsize=(10, 4))
  for a, branches in cams.items():
    for i, b in enumerate(branches):
      ls = "-" if i == 0 else "--"
      axes[0].plot(1e2 * np.asarray(b["x_c"]), 1e2 * np.asarray(b["y_c"]), ls, label=f"a = {a:g} N/cm^2, branch {i + 1}")
      axes[1].plot(1e2 * np.asarray(b["x_r"]), b["force"], ls, label=f"a = {a:g}, branch {i + 1}")
    axes[1].plot(1e2 * np.asarray(branches[0]["x_r"]), branches[0]["desired"], "k:", lw=1)
  axes[0].set_xlabel("x_c (cm)"); axes[0].set_ylabel("contour y_c (cm)"); axes[0].set_title("cam contour, Eq. (23)")
  axes[1].set_xlabel("deflection x_r (cm)"); axes[1].set_ylabel("force (N)")
  axes[1].set_title("recovered force (lines) vs desired a x^2 + c (dotted)")
  for ax in axes:
    ax.grid(alpha=0.3); ax.legend(fontsize=7)
  _save(fig, path)


def g1_family(path, g1, paper=None):
  """Torque-deflection per co-contraction force, and the stiffness over force beside the thesis's ranges.

  paper: {"G1.k1": (min, max), "G1.k2": (min, max)} in N m/rad, drawn as bands.
  """
  fig, axes = plt.subplots(1, 3, figsize=(14, 4), layout="constrained")
  dq = np.asarray(g1["dq"])
  for i, f in enumerate(g1["forces"]):
    axes[0].plot(dq, -np.asarray(g1["tau1"][i]), label=f"{f:g} N: k1 = {g1['k1'][i]:.3f}")
    axes[1].plot(dq, -np.asarray(g1["tau2"][i]), label=f"{f:g} N: k2 = {g1['k2'][i]:.3f}")
  for ax, j in zip(axes, (1, 2)):
    ax.set_xlabel(f"deflection q{j} (rad)"); ax.set_ylabel(f"restoring torque -tau{j} (N m)")
    ax.set_title(f"G1 joint {j} torque-deflection", fontsize=10); ax.grid(alpha=0.3); ax.legend(fontsize=7)
  forces = np.asarray(g1["forces"])
  for j, col in ((1, "C0"), (2, "C1")):
    axes[2].plot(forces, g1[f"k{j}"], "o-", color=col, label=f"sim k{j}")
    if paper is not None:
      lo, hi = paper[f"G1.k{j}"]
      axes[2].axhspan(lo, hi, color=col, alpha=0.15, label=f"thesis k{j} range {lo:g}-{hi:g}")
  axes[2].set_xlabel("co-contraction tendon force (N)"); axes[2].set_ylabel("stiffness (N m/rad)")
  axes[2].set_title("G1 stiffness: simulation and thesis §VI", fontsize=10)
  axes[2].grid(alpha=0.3); axes[2].legend(fontsize=7)
  _save(fig, path)


def g3_route(path, g3, paper):
  """Tension along tendon 1 over the spring's, simulated and measured (thesis Exp. 2), at 20 N and 90 N.

  Where the simulated curves coincide (a proportional loss gives the same ratio at both tensions) the 20 N one
  is drawn wide and light under the 90 N one, so both stay visible.
  """
  fig, ax = plt.subplots(figsize=(6.5, 4.2))
  style = {20.0: dict(color="C0", lw=5, ms=10, alpha=0.45, zorder=2), 90.0: dict(color="C1", lw=1.5, ms=4, zorder=3)}
  for t in (20.0, 90.0):
    along = [t] + list(g3["along"][t])
    ax.plot(range(len(along)), np.asarray(along) / t, "o-", label=f"sim, spring at {t:g} N", **style[t])
    ax.plot([0, 2, 4, 8], [1.0] + list(paper[t]), "s--", color=style[t]["color"], mfc="none", zorder=4,
            label=f"thesis Exp. 2, {t:g} N")
  ax.set_xticks(range(9))
  ax.set_xticklabels(["spring", "wp1", "wp2", "wp3", "wp4", "diff", "pin", "J1", "pin"], fontsize=7)
  ax.set_xlabel("routing element along tendon 1 (thesis positions 2, 3, 4 at wp2, wp4 and the last pin)")
  ax.set_ylabel("tension / spring tension"); ax.set_title("G3 tension along tendon 1"); ax.grid(alpha=0.3)
  ax.legend(fontsize=7)
  _save(fig, path)


def g3_pause(path, pause):
  """Exp. 2's pause (thesis Fig. 17): the spring's force (what the encoders read) and the line tension at the
  joint (the rig's force sensor) while one motor ramps its spring and then stops."""
  fig, ax = plt.subplots(figsize=(6.5, 3.6))
  ax.plot(pause["t"], pause["spring"], label="spring (encoders)")
  ax.plot(pause["t"], pause["line"], label="line at the joint (sensor)")
  ax.set_xlabel("time (s)"); ax.set_ylabel("tension (N)"); ax.set_title("G3: tension relaxes while the motor pauses")
  ax.grid(alpha=0.3); ax.legend(fontsize=8)
  _save(fig, path)


def g4_traces(path, g4, start=15.0, end=25.0, change=0.10, q2_dev=0.025, factor=3.0):
  """Contact force, q2 and k2 through the pinch, with the thesis's limits while stiffening (start-end s):
  force within +-change of its value at start, q2 within +-q2_dev rad, k2 reaching factor x its start value."""
  fig, axes = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True, layout="constrained")
  t = np.asarray(g4["t"])
  i0 = int(np.argmin(np.abs(t - start)))
  f0 = np.asarray(g4["contact"])[i0]
  axes[0].plot(t, g4["contact"], label="sim")
  axes[0].axhline(10.0, color="k", ls=":", lw=1, label="setpoint 10 N")
  axes[0].fill_between([start, t[-1]], (1 - change) * f0, (1 + change) * f0, color="C2", alpha=0.2,
                       label=f"thesis: change < {100 * change:g} %")
  axes[0].set_ylabel("contact force (N)")
  axes[1].plot(t, np.asarray(g4["q2"]) - np.asarray(g4["q2"])[i0], label="sim")
  axes[1].fill_between([start, t[-1]], -q2_dev, q2_dev, color="C2", alpha=0.2, label=f"thesis: < {q2_dev:g} rad")
  axes[1].set_ylabel(f"q2 - q2({start:g} s) (rad)")
  k2 = np.asarray(g4["k2"])
  axes[2].plot(t, k2, label="sim")
  axes[2].axhline(factor * k2[i0], color="C2", ls="--", lw=1.2, label=f"thesis: x{factor:g} = {factor * k2[i0]:.3f}")
  axes[2].set_ylabel("k2, Eq. (11) (N m/rad)"); axes[2].set_xlabel("time (s)")
  for ax in axes:
    ax.axvspan(start, end, color="gray", alpha=0.12); ax.grid(alpha=0.3); ax.legend(fontsize=7, loc="lower right")
  axes[0].set_title(f"G4 pinch at 10 N, co-contraction ramp {start:g}-{end:g} s (grey)")
  _save(fig, path)


def g5_grasp(path, g5, paper_mass=0.4, hold_time=3.0):
  """The grasp before release, and per mass tried whether it was held and after how long it was lost."""
  fig, axes = plt.subplots(1, 2, figsize=(10, 4.8), layout="constrained", gridspec_kw={"width_ratios": [1, 1.6]})
  ax = axes[0]
  for line in g5["outlines"]:
    line = 1e3 * np.asarray(line)
    ax.plot(line[:, 0], line[:, 1], "-", color="C0", lw=6, solid_capstyle="round")
  ax.add_patch(plt.Circle(1e3 * np.asarray(g5["obj"]), 1e3 * g5["radius"], color="C1", alpha=0.5))
  ax.axhline(0.0, color="gray", lw=3)
  ax.set_aspect("equal"); ax.set_xlabel("x (mm)"); ax.set_ylabel("y (mm)"); ax.grid(alpha=0.3)
  ax.set_title(f"pinch at 2 N before release\n(contact force {g5['grasp_force']:.2f} N)", fontsize=9)
  masses = 1e3 * np.asarray(g5["masses"])
  held = np.asarray(g5["held"], bool)
  lost = np.asarray([v if v is not None and np.isfinite(v) else np.nan for v in g5["lost_after_s"]], float)
  ax = axes[1]
  width = 0.6 * np.min(np.diff(masses)) if len(masses) > 1 else 50.0
  if held.any():
    ax.bar(masses[held], np.full(held.sum(), hold_time), width=width, color="C2",
           label=f"held for the {hold_time:g} s after release")
  if (~held).any():
    ax.bar(masses[~held], np.nan_to_num(lost[~held], nan=0.0), width=width, color="C3",
           label="dropped: time to loss after release")
  ax.axvline(1e3 * paper_mass, color="k", ls="--", lw=1, label=f"thesis: heaviest held {1e3 * paper_mass:g} g")
  ax.set_xlabel("object mass (g)"); ax.set_ylabel("time held after release (s)"); ax.set_ylim(0, 1.15 * hold_time)
  heaviest = g5["heaviest"]
  ax.set_title("G5: 50 mm, 120 N/m cylinder; heaviest held: "
               + (f"{1e3 * heaviest:g} g" if heaviest is not None else "none"), fontsize=9)
  ax.grid(alpha=0.3); ax.legend(fontsize=7, loc="upper right")
  _save(fig, path)


def t3_control(path, t3, paper_rmse=None, paper_range=(0.2510, 0.3021)):
  """Paper Fig. 7-8: the arm's displacement and force, and the controlled stiffness per cycle, both modes;
  every trace in full (the stiffness axis spans K^ wherever it goes), one colour per mode."""
  fig, axes = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True)
  t = np.asarray(t3["t"])
  colours = ("C0", "C1")
  axes[0].plot(t, t3["push_mm"], color="k", lw=1, label="displacement")
  axes[0].set_ylabel("displacement (mm)")
  ax = axes[0].twinx()
  for i in range(2):
    ax.plot(t, t3["force"][i], lw=0.8, color=colours[i], label=f"arm force, mode {i + 1}")
  ax.set_ylabel("arm force (N)")
  ax.legend(fontsize=7, loc="upper right")
  axes[0].set_title("T3: 0.25 Hz, 0-8 mm disturbance; targets 0.28-0.34 N/mm, 12 s each")
  period = 4.0
  centres = period * (np.arange(len(t3["cycle_target"])) + 0.25)
  axes[1].axhspan(paper_range[0], paper_range[1], color="0.85", label=f"paper mode 1 achieved {paper_range[0]:g}-{paper_range[1]:g}")
  for i in range(2):
    doc = "" if paper_rmse is None else f" (paper {paper_rmse[i]:g})"
    axes[1].plot(t, t3["k_hat"][i], lw=0.6, alpha=0.5, color=colours[i], label=f"estimate K^, mode {i + 1}")
    axes[1].plot(centres, t3["cycles"][i], "o-", ms=4, color=colours[i], label=f"achieved, mode {i + 1}: RMSE {t3['rmse'][i]:.4f} N/mm{doc}")
  axes[1].step(centres, t3["cycle_target"], where="mid", color="k", lw=1.2, label="target")
  everything = np.concatenate([np.ravel(t3["k_hat"]), np.ravel(t3["cycles"]), np.ravel(t3["cycle_target"])])
  lo, hi = float(np.nanmin(everything)), float(np.nanmax(everything))
  pad = 0.05 * (hi - lo + 1e-9)
  axes[1].set_ylim(min(0.0, lo - pad), hi + pad)
  axes[1].set_ylabel("stiffness (N/mm)")
  axes[1].legend(fontsize=7, ncol=2)
  lim = t3.get("tension_limits_N")
  for i in range(2):
    axes[2].plot(t, t3["tension_cmd"][i], lw=1, color=colours[i], label=f"command, mode {i + 1}")
    axes[2].plot(t, t3["tension"][i], lw=0.6, ls="--", color=colours[i], label=f"mean actuation tension, mode {i + 1}")
  if lim:
    for v in lim:
      axes[2].axhline(v, color="0.5", lw=0.8, ls=":")
  axes[2].set_xlabel("time (s)")
  axes[2].set_ylabel("tension (N)")
  axes[2].legend(fontsize=7, ncol=2)
  for a in axes:
    a.grid(alpha=0.3)
  _save(fig, path)


def t5_impulse(path, t5, paper_ratio=None, paper_joint=None):
  """Paper Fig. 10: contact force under the impulsive disturbance through the joint, at the physics rate (the
  largest of each control period) and per control period; the rigid peak; the paper's peaks."""
  fig, ax = plt.subplots(figsize=(6.5, 4))
  if "force_peak" in t5:
    ax.plot(t5["t"], t5["force_peak"], color="C0", label=f"joint at 0.30 N/mm, physics rate: peak {t5['joint_peak_N']:.2f} N")
  ax.plot(t5["t"], t5["force"], color="C0", lw=0.6, ls="--", label="joint, control-period samples")
  ax.axhline(t5["rigid_peak_N"], color="C3", ls="-", lw=1, label=f"rigid, free-drive arm: peak {t5['rigid_peak_N']:.2f} N")
  if paper_ratio is not None:
    want = (1 + paper_ratio) * t5["joint_peak_N"]
    ax.axhline(want, color="C3", ls=":", label=f"rigid at the paper's +{100 * paper_ratio:.1f} % of this joint: {want:.2f} N")
  if paper_joint is not None:
    ax.axhline(paper_joint, color="k", ls="--", lw=0.8, label=f"paper: joint {paper_joint:g} N")
    if paper_ratio is not None:
      ax.axhline((1 + paper_ratio) * paper_joint, color="k", ls=":", lw=0.8,
                 label=f"paper: rigid {(1 + paper_ratio) * paper_joint:.2f} N")
  ax.set_xlabel("time (s)")
  ax.set_ylabel("contact force (N)")
  ax.set_title("T5 impulsive disturbance (one-sided tissue contact)")
  ax.legend(fontsize=7)
  ax.grid(alpha=0.3)
  _save(fig, path)


def fig9_scan(path, f9, paper_rc=None, paper_joint=None):
  """Paper Fig. 9c: contact force over the 0.25 Hz scan, rigidly held probe vs the joint open and closed loop."""
  fig, ax = plt.subplots(figsize=(6.5, 4))
  t = np.asarray(f9["t"])
  s = f9["setup"]
  w = 2 * np.pi * s["frequency"]
  rc = s["contact_force"] + s["tissue_k"] * s["rise"] * 0.5 * (1 - np.cos(w * t)) + s["tissue_c"] * s["rise"] * 0.5 * w * np.sin(w * t)
  ax.plot(t, np.maximum(rc, 0.0), color="C3", label=f"RC, probe rigidly held: peak {f9['rc_peak_N']:.2f} N")
  ax.plot(t, f9["force_peak"][0], color="C0", label=f"OL, joint open loop at 0.30 N/mm: peak {f9['ol_peak_N']:.2f} N")
  ax.plot(t, f9["force_peak"][1], color="C2", label=f"CL, joint closed loop at 0.30 N/mm: peak {f9['cl_peak_N']:.2f} N")
  if paper_rc is not None:
    ax.axhline(paper_rc, color="C3", ls=":", lw=0.8, label=f"paper: RC max {paper_rc:g} N")
  if paper_joint is not None:
    ax.axhline(paper_joint, color="k", ls="--", lw=0.8, label=f"paper: OL and CL below {paper_joint:g} N")
  ax.set_xlabel("time (s)")
  ax.set_ylabel("contact force (N)")
  ax.set_title("Fig. 9 scan: balloon under pork belly, 0.25 Hz")
  ax.legend(fontsize=7)
  ax.grid(alpha=0.3)
  _save(fig, path)


def tune_curves(path, doc):
  """Minibatch loss over closed-loop evaluations for both tuners, and the held-out result per gain set."""
  fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), layout="constrained")
  for key, label in (("gradient", "gradient (Adam, log-gains)"), ("random_search", "random search"),
                     ("cmaes", "CMA-ES: each candidate")):
    if key not in doc["history"]:
      continue
    h = doc["history"][key]
    axes[0].plot(h["evaluations"], h["loss"], "o-", ms=3, label=label)
  axes[0].set_xlabel("closed-loop scenario evaluations")
  axes[0].set_ylabel("minibatch loss")
  axes[0].legend(fontsize=7)
  names = list(doc["held_out"])
  nan = lambda v: float("nan") if v is None else v  # no measurable held-out scenario: an empty bar
  means = [nan(doc["held_out"][k]["stiffness_rel_rmse"]["mean"]) for k in names]
  stds = [nan(doc["held_out"][k]["stiffness_rel_rmse"]["std"]) for k in names]
  colours = ["gray", "C0", "C1", "C2", "C3", "C4", "C5"]
  axes[1].barh(range(len(names)), means, xerr=stds, capsize=4, color=[colours[i % len(colours)] for i in range(len(names))])
  axes[1].set_yticks(range(len(names)), [n.replace("_", " ") for n in names], fontsize=8)
  axes[1].invert_yaxis()
  axes[1].set_xlabel("held-out relative stiffness RMSE (mean +- std)")
  for a in axes:
    a.grid(alpha=0.3)
  _save(fig, path)


def end_to_end_curves(path, report, before, after):
  """Training loss and validation error over the end-to-end steps; held-out errors, supervised against end to end."""
  fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
  h = report["history"]
  axes[0].plot(h["step"], h["loss"], ".-", ms=3, color="0.6", label="minibatch loss")
  axes[0].set_xlabel("end-to-end step")
  axes[0].set_ylabel("loss")
  if h["val_step"]:
    ax = axes[0].twinx()
    ax.plot(h["val_step"], h["val_rel_rmse"], "o-", ms=3, color="C0", label="validation rel. RMSE")
    ax.axvline(h["best_step"], color="C0", ls=":", lw=1)
    ax.set_ylabel("validation relative stiffness RMSE", color="C0")
  axes[0].legend(fontsize=7, loc="upper left")
  b, a = before["stiffness_rel_rmse"], after["stiffness_rel_rmse"]
  ok = np.isfinite(b) & np.isfinite(a)
  axes[1].scatter(b[ok], a[ok], s=6)
  hi = float(max(b[ok].max(), a[ok].max())) if ok.any() else 1.0
  axes[1].plot([0, hi], [0, hi], "k--", lw=0.8)
  axes[1].set_xlabel("supervised compensator")
  axes[1].set_ylabel("end-to-end compensator")
  axes[1].set_title(f"held-out relative stiffness RMSE (n = {int(ok.sum())})", fontsize=9)
  for ax_ in axes:
    ax_.grid(alpha=0.3)
  _save(fig, path)


def g2_loops(path, g2, paper_range, paper_err):
  """G2: joint-2 torque-deflection loops per co-contraction force, beside the thesis's k2 numbers."""
  fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4.2))
  for f, q, tau in zip(g2["forces"], g2["q2"], g2["tau"]):
    ax.plot(np.asarray(q), np.asarray(tau), lw=1, label=f"F_st {f:g} N")
  ax.set_xlabel("q2 (rad)"); ax.set_ylabel("applied torque (N m)"); ax.grid(alpha=0.3); ax.legend(fontsize=7)
  ax.set_title("G2: joint-2 torque-deflection, joint 1 fixed (sim)", fontsize=9)
  f = np.asarray(g2["forces"])
  bx.plot(f, g2["k2"], "o-", label="sim: slope of the loop")
  bx.plot(f, g2["k2_eq11"], "s--", label="Eq. (11), no friction")
  bx.plot(f, np.asarray(g2["k2_eq11"]) * (1 - paper_err), "k:", label=f"Eq. (11) less the thesis's mean error ({100 * paper_err:.1f} %)")
  bx.axhspan(*paper_range, color="gray", alpha=0.15, label="prototype range 0.02-0.48 N m/rad")
  bx2 = bx.twinx(); bx2.plot(f, 1e3 * np.asarray(g2["hysteresis"]), "^-", color="C3", label="hysteresis (sim)")
  bx2.set_ylabel("hysteresis, equivalent Coulomb torque (mN m)", color="C3")
  bx.set_xlabel("co-contraction force (N)"); bx.set_ylabel("k2 (N m/rad)"); bx.grid(alpha=0.3); bx.legend(fontsize=7, loc="upper left")
  _save(fig, path)


def g5_fig21(path, fig21):
  """Thesis Fig. 21's off-centre pinch and envelope grasp: the fingers and the object at the grasp (light) and 5 s
  after release (solid), with both fingers' joint angles; the object's height and rotation over time."""
  fig, axes = plt.subplots(1, 3, figsize=(13, 4.6), layout="constrained")
  titles = {"off_centre": "off-centre pinch", "envelope": "envelope grasp"}
  for ax, (name, c) in zip(axes[:2], fig21.items()):
    r = 0.5 * c["case"]["diameter"]
    for when, alpha, ls in (("grasp", 0.35, "--"), ("end", 1.0, "-")):
      for line in c["outlines_" + when]:
        line = 1e3 * np.asarray(line)
        ax.plot(line[:, 0], line[:, 1], ls, color="C0", lw=5 if when == "end" else 3, alpha=alpha,
                solid_capstyle="round")
      ax.add_patch(plt.Circle(1e3 * np.asarray(c["obj_" + when]), 1e3 * r, color="C1", alpha=0.45 * alpha,
                              fill=when == "end", ls=ls))
    ax.axhline(0.0, color="gray", lw=3)
    q = lambda k: ", ".join("%.2f" % v for v in c[k])
    ax.set_title(f"{titles.get(name, name)}: {'held' if c['held'] else 'lost'} (drop {1e3 * c['drop']:.1f} mm)\n"
                 f"q (A1, A2 | B1, B2) grasp {q('qA_grasp')} | {q('qB_grasp')}\nend {q('qA_end')} | {q('qB_end')} rad",
                 fontsize=8)
    ax.set_aspect("equal"); ax.set_xlabel("x (mm)"); ax.set_ylabel("y (mm)"); ax.grid(alpha=0.3)
  ax = axes[2]
  for i, (name, c) in enumerate(fig21.items()):
    t = np.asarray(c["t"])
    ax.plot(t, 1e3 * (np.asarray(c["y_trace"]) - c["y_trace"][0]), color=f"C{i}", label=f"{titles.get(name, name)}: height")
    ax.plot(t, np.degrees(c["rot_trace"]), ":", color=f"C{i}", label=f"{titles.get(name, name)}: rotation (deg)")
  ax.set_xlabel("time (s)"); ax.set_ylabel("object height change (mm), rotation (deg)"); ax.grid(alpha=0.3)
  ax.legend(fontsize=7); ax.set_title("the set-up lets go at the end of the grasp phase", fontsize=8)
  _save(fig, path)


def g5_map(path, g5):
  """G5: held (o) or lost (x) over object mass and diameter, with the drop 5 s after release."""
  fig, ax = plt.subplots(figsize=(6, 4.2))
  mp = g5["map"]
  held = np.asarray(mp["held"], bool)
  drop = np.asarray(mp["drop"])
  for i, m in enumerate(mp["masses"]):
    for j, d in enumerate(mp["diameters"]):
      ax.plot(1e3 * d, 1e3 * m, "o" if held[i, j] else "x", color="C2" if held[i, j] else "C3", ms=9)
      txt = f"{1e3 * drop[i, j]:.1f}" if np.isfinite(drop[i, j]) and abs(drop[i, j]) < 1 else ">1 m"
      ax.annotate(txt, (1e3 * d, 1e3 * m), textcoords="offset points", xytext=(6, 4), fontsize=6)
  ax.set_xlabel("object diameter (mm)"); ax.set_ylabel("object mass (g)"); ax.grid(alpha=0.3)
  ax.set_title(f"G5: held {g5['hold_s']:g} s after release (o) or lost (x); drop in mm", fontsize=9)
  _save(fig, path)
