"""PNG plots of a robustness sweep (matplotlib, headless): metric histograms, a parameter map, a trace."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tendonsim.scripts.plots import _save  # noqa: E402


def _healthy(rows, flag="diverged"):
  n = len(next(iter(rows.values())))
  return ~np.asarray(rows[flag], bool) if flag in rows else np.ones(n, bool)


def histograms(path, rows, names, units, title):
  """One histogram per metric over the healthy (not diverged), finite rows."""
  ok = _healthy(rows)
  cols = 3
  nrow = -(-len(names) // cols)
  fig, axes = plt.subplots(nrow, cols, figsize=(3.6 * cols, 2.8 * nrow), squeeze=False)
  for ax, name in zip(axes.flat, names):
    v = np.asarray(rows[name], np.float64)
    v = v[ok & np.isfinite(v)]
    if v.size:
      ax.hist(v, bins=min(40, max(5, v.size // 8)), color="C0", alpha=0.8)
    ax.set_xlabel(f"{name} ({units.get(name, '')})", fontsize=8)
    ax.set_title(f"n = {v.size}", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)
  for ax in list(axes.flat)[len(names):]:
    ax.axis("off")
  fig.suptitle(title, fontsize=9)
  fig.tight_layout()
  _save(fig, path)


def scatter_map(path, rows, x, y, c, title, mark="grasp_lost"):
  """Metric c (colour, scale clipped at its 99th percentile) over parameters x, y; rows with `mark` True as
  crosses, diverged rows as red pluses.

  x, y, c: (column, scale, axis label), e.g. ("diameter", 1e3, "object diameter (mm)").
  """
  ok = _healthy(rows)
  xs, ys, cv = (s * np.asarray(rows[k], np.float64) for k, s, _ in (x, y, c))
  fig, ax = plt.subplots(figsize=(6.4, 4.8))
  flagged = np.asarray(rows[mark], bool) if mark in rows else np.zeros(len(xs), bool)
  good = ok & np.isfinite(cv)
  vmin, vmax = (np.min(cv[good]), np.percentile(cv[good], 99)) if good.any() else (0.0, 1.0)  # outliers: extend
  sc = None
  for sel, marker, label in ((good & ~flagged, "o", "kept"), (good & flagged, "x", mark)):
    if sel.any():
      sc = ax.scatter(xs[sel], ys[sel], c=cv[sel], marker=marker, s=14, cmap="viridis", vmin=vmin, vmax=vmax,
                      label=f"{label} ({int(sel.sum())})")
  if (~ok).any():
    ax.scatter(xs[~ok], ys[~ok], marker="+", color="red", s=40, label=f"diverged ({int((~ok).sum())})")
  if sc is not None:
    fig.colorbar(sc, ax=ax, label=c[2] + " (top 1 % clipped)", extend="max")
  ax.set_xlabel(x[2])
  ax.set_ylabel(y[2])
  ax.set_title(title, fontsize=9)
  ax.legend(fontsize=7)
  ax.grid(alpha=0.3)
  _save(fig, path)


def trace(path, tr, release_t, setpoint, pulse, title):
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
  _save(fig, path)


def tensegrity_trace(path, rec, title):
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
  _save(fig, path)
