"""PNG plots shared by both mechanisms' studies (matplotlib, headless): the atomic save, the tuners' curves, the
end-to-end training curves, and a sweep's histograms and scatter map."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tendonsim import pytree_io  # noqa: E402


def save(fig, path):
  try:
    pytree_io.replace_via(path, lambda tmp: fig.savefig(tmp, dpi=130, bbox_inches="tight"))
  finally:
    plt.close(fig)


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
  save(fig, path)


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
  save(fig, path)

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
  save(fig, path)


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
  save(fig, path)

