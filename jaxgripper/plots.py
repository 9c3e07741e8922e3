"""PNG plots of the gripper's studies (matplotlib, headless): the thesis's protocols (cam, G1-G5), the sweep's
worst-case trace and the tuning curves."""

import numpy as np

from tendonsim.plots import plt, save  # plt with the headless backend set

TUNE_SETS = ("initial", "gradient", "random", "cmaes")  # the gain sets of a tune.json, jaxgripper.tune.GAIN_SETS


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
  save(fig, path)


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
  save(fig, path)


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
  save(fig, path)


def g3_pause(path, pause):
  """Exp. 2's pause (thesis Fig. 17): the spring's force (what the encoders read) and the line tension at the
  joint (the rig's force sensor) while one motor ramps its spring and then stops."""
  fig, ax = plt.subplots(figsize=(6.5, 3.6))
  ax.plot(pause["t"], pause["spring"], label="spring (encoders)")
  ax.plot(pause["t"], pause["line"], label="line at the joint (sensor)")
  ax.set_xlabel("time (s)"); ax.set_ylabel("tension (N)"); ax.set_title("G3: tension relaxes while the motor pauses")
  ax.grid(alpha=0.3); ax.legend(fontsize=8)
  save(fig, path)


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
  save(fig, path)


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
  save(fig, path)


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
  save(fig, path)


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
  save(fig, path)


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
  save(fig, path)

def sweep_trace(path, tr, release_t, setpoint, pulse, title):
  """Contact forces, object displacement and joint angles of one re-run scenario.

  tr: dict of NumPy arrays t (n,), contact (n, 2), obj (n, 2), qA, qB (n, 2);
  pulse: (start, end) s; setpoint: N.
  """
  t = tr["t"]
  fig, axes = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
  axes[0].plot(t, tr["contact"][:, 0], label="finger A")
  axes[0].plot(t, tr["contact"][:, 1], "--", label="finger B")
  axes[0].axhline(setpoint, color="k", ls=":", lw=1, label=f"setpoint {setpoint:.2f} N")
  axes[0].set_ylabel("contact force (N)")
  i0 = int(np.argmin(np.abs(t - release_t)))
  d = 1e3 * (tr["obj"] - tr["obj"][i0])
  axes[1].plot(t, d[:, 0], label="x")
  axes[1].plot(t, d[:, 1], label="y")
  axes[1].set_ylabel("object - at release (mm)")
  lim = max(5.0, min(50.0, float(np.nanmax(np.abs(d))) if np.isfinite(d).any() else 5.0))
  axes[1].set_ylim(-lim, lim)
  for key, ls in (("qA", "-"), ("qB", "--")):
    axes[2].plot(t, tr[key][:, 0], ls, color="C0", label=f"{key[1]} q1")
    axes[2].plot(t, tr[key][:, 1], ls, color="C1", label=f"{key[1]} q2")
  axes[2].set_ylabel("joint angle (rad)")
  axes[2].set_xlabel("time (s)")
  for ax in axes:
    ax.axvline(release_t, color="gray", lw=1)
    ax.axvspan(pulse[0], pulse[1], color="red", alpha=0.12)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
  axes[0].set_title(title, fontsize=8)
  save(fig, path)

def gripper_curves(path, hist_grad, hist_rand, held, title, hist_cma=None) -> None:
  """Minibatch loss over closed-loop evaluations for the tuners; held-out loss terms per gain set."""
  import matplotlib.pyplot as plt

  from jaxgripper import tune
  fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [1.4, 1]})
  sc = hist_grad.get("screen")
  if sc:  # the screened starts, one minibatch each, before the first Adam step
    a.plot(sc["evaluations"], sc["loss"], "s", color="C0", mfc="none", ms=5,
           label="gradient: screened starts (the best starts the descent)")
  a.plot(hist_grad["evaluations"], hist_grad["loss"], "o-", ms=3, label="gradient (Adam): minibatch loss at the step")
  rl = np.asarray(hist_rand["loss"], float)
  a.plot(hist_rand["evaluations"], np.where(np.isfinite(rl), rl, np.nan), "x", color="C1", ms=4,
         label="random search: each candidate")
  a.step(hist_rand["incumbent_evaluations"], hist_rand["incumbent_loss"], where="post", color="C1",
         label="random search: incumbent")
  if hist_cma is not None:
    cl = np.asarray(hist_cma["loss"], float)
    a.plot(hist_cma["evaluations"], np.where(np.isfinite(cl), cl, np.nan), "+", color="C2", ms=5,
           label="CMA-ES: each candidate")
  a.set_xlabel("closed-loop scenario evaluations")
  a.set_ylabel("training loss (minibatch mean)")
  a.grid(alpha=0.3)
  a.legend(fontsize=7)
  terms = (("loss_force", 1.0, "force"), ("loss_q2", tune.W_Q2, "q2 drift"), ("loss_stiffen", tune.W_ST, "stiffening"),
           ("loss_lost", tune.W_LOST, "letting go"), ("loss_slip", tune.W_SLIP, "sliding out"))
  names = [n for n in TUNE_SETS if n in held]
  x = np.arange(len(names))
  bottom = np.zeros(len(names))
  for k, w, label in terms:
    v = np.array([w * held[n][k]["mean"] for n in names])
    b.bar(x, v, bottom=bottom, label=label)
    bottom += v
  b.errorbar(x, [held[n]["loss"]["mean"] for n in names],
             yerr=[held[n]["loss"]["std"] / np.sqrt(held[n]["n"] - held[n]["diverged"]) for n in names],
             fmt="none", color="k", capsize=4, label="mean +- s.e.")
  b.set_xticks(x, names)
  b.set_ylabel("held-out loss (mean, by term)")
  b.legend(fontsize=7)
  b.grid(alpha=0.3, axis="y")
  fig.suptitle(title, fontsize=9)
  fig.tight_layout()
  save(fig, path)


def tune_summary(path, doc) -> str:
  m, held = doc["meta"], doc["held_out"]
  budget = doc["evaluations"]["budget"]
  gripper_curves(path, doc["history"]["gradient"], doc["history"]["random"], held,
                 f"gripper gain tuning: {budget} training evaluations each, {m['held_out']} held-out scenarios, "
                 f"{m['horizon_s']:g} s, object " + ("let go after the grasp" if m.get("release") else
                                                     "held by the set-up"), doc["history"].get("cmaes"))
  L = {n: held[n]["loss"]["mean"] for n in TUNE_SETS if n in held}
  w = m["wall_time_s"]
  return (f"held-out loss (mean over {m['held_out']}) initial {L['initial']:.4g}, gradient {L['gradient']:.4g}, "
          f"random search {L['random']:.4g}" + (f", CMA-ES {L['cmaes']:.4g}" if "cmaes" in L else "") +
          f"; {budget} evaluations each; {w['gradient_s']:.0f} s gradient, {w['random_s']:.0f} s random search, "
          + (f"{w['cmaes_s']:.0f} s CMA-ES, " if "cmaes_s" in w else "") + f"{w['held_out_s']:.0f} s held-out")

