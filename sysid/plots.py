"""PNG plots of a fit to bench logs: measured against predicted, and the residuals in noise units, one file per log.

Matplotlib's object interface (no pyplot, no backend switch): safe to call
from any program that has already chosen its own backend.
"""

import os

import numpy as np
from matplotlib.figure import Figure

from tendonsim.sysid import experiments
from tendonsim.sysid import logs as logmod
from tendonsim import pytree_io


def axis(log):
  """(name, values, group name, group values or None): what a log's columns are plotted over.

  Time if the log has it; else its one input; else, of two inputs, the one
  with more distinct values, one curve per value of the other; else (three or
  more inputs, as the static loads) the sample index.
  """
  ins = logmod.INPUTS[log.protocol]
  cols = log.columns
  if "time" in cols:
    return "time", cols["time"], None, None
  if len(ins) == 1:
    return ins[0], cols[ins[0]], None, None
  if len(ins) == 2:
    a, b = sorted(ins, key=lambda c: -len(np.unique(cols[c])))
    return a, cols[a], b, cols[b]
  return "sample", np.arange(len(cols[ins[0]]), dtype=np.float64), None, None


def residual_table(log, r_log: dict) -> dict:
  """column -> (measured, predicted, (measured - predicted) / noise), each (rows,).

  r_log: this log's part of a fit's residual vector, from
  `experiments.split_residual` (those are (predicted - measured) / noise).
  """
  out = {}
  for c in experiments.measured_columns(log):
    meas = np.asarray(log.columns[c], np.float64)
    r = np.asarray(r_log[c], np.float64)
    out[c] = (meas, meas + r * log.noise(c), -r)
  return out


def figure(log, r_log: dict, r_initial: dict | None = None) -> Figure:
  """One log: a column of two panels per unit, measured (dots) and predicted (lines) above, residuals below.

  r_log, r_initial: this log's residuals at the fit and (optional) at the start.
  """
  layout = logmod.LAYOUTS[(log.mechanism, log.protocol)]
  table = residual_table(log, r_log)
  before = residual_table(log, r_initial) if r_initial is not None else None
  xname, x, gname, g = axis(log)
  by_unit = {}
  for c in table:
    by_unit.setdefault(layout[c], []).append(c)
  groups = [None] if g is None else list(np.unique(g))
  swept = xname != "sample"  # a swept input: predictions as lines; else as markers
  fig = Figure(figsize=(max(6.0, 4.4 * len(by_unit)), 5.8))
  axes = fig.subplots(2, len(by_unit), sharex="col", squeeze=False)
  for j, (unit, cols) in enumerate(by_unit.items()):
    top, bot = axes[0, j], axes[1, j]
    colour = 0
    for c in cols:
      meas, pred, res = table[c]
      for gv in groups:
        sel = np.ones(len(x), bool) if gv is None else (g == gv)
        o = np.argsort(x[sel], kind="stable")
        xs = x[sel][o]
        col = f"C{colour % 10}"
        colour += 1
        label = c if gv is None else f"{c}, {gname} = {gv:g} {layout.get(gname, '')}".rstrip()
        top.plot(xs, meas[sel][o], "o", ms=3, color=col, label=label)
        top.plot(xs, pred[sel][o], "-" if swept else "x", color=col, lw=1.2)
        if before is not None:
          top.plot(xs, before[c][1][sel][o], ":" if swept else "+", color=col, lw=1.0, alpha=0.7)
        bot.plot(xs, res[sel][o], "o", ms=3, color=col)
    bot.axhspan(-2.0, 2.0, color="gray", alpha=0.15, lw=0)
    bot.axhline(0.0, color="k", lw=0.8)
    top.set_ylabel(f"{', '.join(cols)} ({unit})")
    bot.set_ylabel("(measured - predicted) / noise")
    bot.set_xlabel(f"{xname} ({layout[xname]})" if xname in layout else xname)
    top.legend(fontsize=6)
    for ax in (top, bot):
      ax.grid(alpha=0.3)
  rms = np.sqrt(np.mean(np.concatenate([r for _, _, r in table.values()]) ** 2))
  fig.suptitle(f"{os.path.basename(log.path)} ({log.mechanism} {log.protocol}): rms residual {rms:.2f} sigma\n"
               f"dots measured, {'lines' if swept else 'crosses'} fitted"
               + (f", {'dotted' if swept else 'pluses'} initial" if before is not None else ""), fontsize=9)
  fig.tight_layout()
  return fig


def residual_plots(prefix: str, logs, residuals, initial=None) -> list[str]:
  """Writes `{prefix}.residuals-{k}-{log name}.png` for the k-th log; returns the paths.

  residuals: the fit's residual vector over all the logs, as
  `experiments.log_residual` stacks it (e.g. `fit.statistics(...)["r"]`), so
  plotting evaluates and compiles nothing; initial (optional): the same at the
  start, drawn dotted. Each file is written through a temporary file and a
  rename.
  """
  parts = experiments.split_residual(logs, residuals)
  before = experiments.split_residual(logs, initial) if initial is not None else [None] * len(logs)
  paths = residual_paths(prefix, [lg.path for lg in logs], [lg.protocol for lg in logs])
  for lg, r, r0, path in zip(logs, parts, before, paths):
    _save(figure(lg, r, r0), path)
  return paths


def residual_paths(prefix: str, log_paths, protocols=None) -> list[str]:
  """The files `residual_plots` writes for these logs (known before the fit, so they can be checked first)."""
  protocols = protocols or ["log"] * len(log_paths)
  return [f"{prefix}.residuals-{k}-{os.path.splitext(os.path.basename(p))[0].strip('<>') or pr}.png"
          for k, (p, pr) in enumerate(zip(log_paths, protocols))]


def _save(fig, path):
  pytree_io.replace_via(path, lambda tmp: fig.savefig(tmp, dpi=120))
