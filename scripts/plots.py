"""PNG plots of the reproduced figures (matplotlib, headless)."""

import os
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _save(fig, path):
  directory = os.path.dirname(os.path.abspath(path))
  fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=".png")
  os.close(fd)
  fig.savefig(tmp, dpi=130, bbox_inches="tight")
  plt.close(fig)
  os.replace(tmp, path)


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
