"""`tendonsim reproduce` for any registered mechanisms: their documents' figures judged against the criteria
files, each calibration's hold-out run, and report.md, written once against `tendonsim.mechanism.Mechanism`."""

import dataclasses
import os
import time

import jax

from tendonsim import __version__, pytree_io, registry, report
from tendonsim.mechanism import ReproduceOptions


@dataclasses.dataclass(frozen=True)
class Reproduction:
  """What a reproduction writes: figures.json's and crossval.json's documents and report.md's text."""

  figures: dict
  crossval: dict
  report: str


def _figures(sets: dict, seed: int, options: ReproduceOptions, out_dir: str, progress) -> tuple:
  """Every mechanism's parts: (judged rows, report sections, wall times), the plots written under out_dir."""
  figures, sections, timings = [], [], {}
  for name, (p, set_name) in sets.items():
    mech = registry.get(name)
    for part in mech.reproduce(p, seed, options, progress):
      sections.append(mech.report_part(out_dir, part, set_name))
      figures += part.figures
      timings.update(part.timings)
  figures = [report.judged(f) for f in figures]  # each with its tolerance, verdict and basis
  undeclared = [f["id"] for f in figures if f["basis"] is None]
  if undeclared:
    raise RuntimeError(f"figures without a row in the criteria files (tendonsim/data): {', '.join(undeclared)}")
  return figures, sections, timings


def run(sets: dict, seed: int, options: ReproduceOptions, out_dir: str, commit: str, progress=None) -> Reproduction:
  """sets: {mechanism: (p, the set's name)}. Plots go under out_dir (the caller's working directory, renamed into
  place when all is written); commit: the source's git commit, recorded in the meta."""
  figures, sections, timings = _figures(sets, seed, options, out_dir, progress)
  by_mechanism = {m: {"name": name, "hash": pytree_io.content_hash(p)} for m, (p, name) in sets.items()}
  meta = {"version": __version__, "git_commit": commit,
          "params": dict(next(iter(by_mechanism.values())), by_mechanism=by_mechanism), "seed": seed,
          "mechanisms": list(sets), "wall_time_s": timings, "jax": jax.__version__,
          "device": str(jax.devices()[0].device_kind), "x64": bool(jax.config.jax_enable_x64),
          "basis": report.basis_counts(figures), "basis_line": report.basis_line(figures)}
  cv = {}
  for m in sets:
    t0 = time.perf_counter()
    cv[m] = registry.get(m).crossval(sets[m][1], figures, seed, options, progress)
    timings[f"crossval.{m}"] = time.perf_counter() - t0
  meta["calibration_lines"] = report.calibration_lines(cv)
  sections.append(report.crossval_section(cv))
  cv_meta = {k: meta[k] for k in ("version", "git_commit", "jax", "device", "x64")}
  cv_meta["wall_time_s"] = {k: v for k, v in timings.items() if k.startswith("crossval.")}
  cv_meta["note"] = ("in-sample errors at the shipped calibrated sets; figures.json's rows are at "
                     + ", ".join(f"{m} `{v['name']}`" for m, v in by_mechanism.items()))
  return Reproduction({"meta": meta, "figures": figures}, {"meta": cv_meta, **cv}, report.report(meta, sections))


def write(work_dir: str, r: Reproduction) -> None:
  """crossval.json, figures.json and report.md into work_dir, each atomically."""
  pytree_io.write_atomic(os.path.join(work_dir, "crossval.json"), pytree_io.dumps(r.crossval))
  pytree_io.write_atomic(os.path.join(work_dir, "figures.json"), pytree_io.dumps(r.figures))
  pytree_io.write_atomic(os.path.join(work_dir, "report.md"), r.report)
