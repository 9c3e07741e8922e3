"""PNG plots of the joint's studies (matplotlib, headless): T1, T2, T3-T5 and Fig. 9 of the reproduction, the
sweep's worst-case trace and the tuning summary."""

import numpy as np

from tendonsim.plots import plt, save, tune_curves  # plt with the headless backend set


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
  save(fig, path)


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
  save(fig, path)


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
  save(fig, path)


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
  save(fig, path)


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
  save(fig, path)

def sweep_trace(path, rec, title):
  """One tensegrity scenario: displacement and force, estimated stiffness against target, tensions."""
  fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
  axes[0].plot(rec.t, 1e3 * rec.push, "k", lw=1, label="arm displacement (mm)")
  axes[0].plot(rec.t, rec.force, "C0", lw=0.8, label="arm force (N)")
  axes[0].legend(fontsize=7)
  axes[0].set_title(title)
  axes[1].plot(rec.t, rec.k_hat / 1e3, "C1", lw=0.8, label="estimate K^ (N/mm)")
  axes[1].plot(rec.t, rec.k_target / 1e3, "k", lw=1.2, label="target")
  axes[1].set_ylim(0.0, 0.8)
  axes[1].legend(fontsize=7)
  axes[2].plot(rec.t, rec.tension_cmd, "C2", lw=1, label="tension command (N)")
  axes[2].plot(rec.t, rec.tension[:, :3], lw=0.6)
  axes[2].set_xlabel("time (s)")
  axes[2].legend(fontsize=7)
  for a in axes:
    a.grid(alpha=0.3)
  save(fig, path)

def tune_summary(path, doc) -> str:
  tune_curves(path, doc)
  fmt = lambda d: "no measurable scenario" if d["mean"] is None else f"{d['mean']:.4f}"
  line = ", ".join(f"{k} {fmt(v['stiffness_rel_rmse'])}" for k, v in doc["held_out"].items())
  return f"held-out relative stiffness RMSE (mean over {doc['meta']['held_out']}): {line}"

