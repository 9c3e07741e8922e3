"""Chunked, resumable, sharded sweeps of a per-scenario metric function over a scenario batch.

A sweep is `fn(scenario) -> {name: scalar}` mapped over a scenario batch (a
pytree with a leading axis N plus an `in_axes` pytree, as `jax.vmap` takes them). `run`
vmaps and jits `fn` once, feeds it fixed-size chunks sharded over every
device, saves each finished chunk atomically so that an interrupted sweep
resumes where it stopped, and returns the rows as NumPy arrays. Rows are
independent (vmap has no cross-row data flow), so a scenario that diverges
cannot change another's numbers; `flag_bad` marks it and `summary` reduces
over the healthy rows only.

Mechanism-agnostic: this module imports no mechanism package.
"""

import dataclasses
import functools
import glob
import hashlib
import json
import os
import time
import zipfile
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from tendonsim import pytree_io
from tendonsim.errors import InputError, OutputExists

AXIS = "scenarios"  # name of the mesh axis the batch is split over
MANIFEST = "manifest.json"
CHUNKS = "chunks"
FORMAT = "tendonsim.sweep/1"
MIN_ROWS_PER_DEVICE = 2  # XLA compiles a batch axis of size 1 to different code (results differ in the last bits);
# from 2 rows per device on a row does not depend on the chunk size or the device count (tests/test_sweep.py)


def flag_bad(metrics: dict, state: Any, bound: float = 1e6) -> dict:
  """Adds `diverged` (bool) to one scenario's metrics: a state leaf non-finite or beyond `bound`, or a metric NaN.

  Call it inside `fn` on the trajectory (or final state) the metrics came
  from. Infinite metrics are allowed (e.g. "time to loss: never"); NaN ones
  are not. The row keeps its raw numbers; `summary` leaves flagged rows out.
  """
  bad = jnp.asarray(False)
  for leaf in jax.tree_util.tree_leaves(state):
    leaf = jnp.asarray(leaf)
    if jnp.issubdtype(leaf.dtype, jnp.inexact):
      bad = bad | ~jnp.all(jnp.isfinite(leaf)) | jnp.any(jnp.abs(leaf) > bound)
  for v in metrics.values():
    v = jnp.asarray(v)
    if jnp.issubdtype(v.dtype, jnp.inexact):
      bad = bad | jnp.any(jnp.isnan(v))
  return dict(metrics, diverged=bad)


def _batched_flags(scenarios, in_axes) -> list[bool]:
  """Per flat leaf of `scenarios`: True if it carries the batch axis (in_axes 0), False if shared (None)."""
  def expand(ax, sub):
    if ax not in (0, None):
      raise ValueError(f"sweep in_axes: only 0 (batched) or None (shared) are supported, got {ax!r}")
    return jax.tree_util.tree_map(lambda _: ax == 0, sub)
  return jax.tree_util.tree_leaves(jax.tree_util.tree_map(expand, in_axes, scenarios, is_leaf=lambda x: x is None))


class _Batched:
  """fn vmapped over the batched leaves and jitted once; remembers fn's metric names in their order."""

  def __init__(self, fn, treedef, flags):
    self.names: list[str] | None = None

    def flat(*leaves):
      out = fn(jax.tree_util.tree_unflatten(treedef, leaves))
      for k, v in out.items():
        if jnp.ndim(v) != 0:
          raise ValueError(f"sweep: metric '{k}' of one scenario has shape {jnp.shape(v)}, expected a scalar")
      self.names = list(out)  # at trace time: a jitted dict output would come back with sorted keys
      return tuple(jnp.asarray(out[k]) for k in self.names)

    self.call = jax.jit(jax.vmap(flat, in_axes=tuple(0 if b else None for b in flags)))


@functools.lru_cache(maxsize=8)
def _batched(fn, treedef, flags) -> _Batched:
  return _Batched(fn, treedef, flags)


def _hash(obj) -> str:
  return hashlib.sha256(json.dumps(obj, sort_keys=True, default=repr).encode()).hexdigest()[:16]


def _scenarios_hash(leaves) -> str:
  h = hashlib.sha256()
  for leaf in leaves:
    a = np.ascontiguousarray(leaf)
    h.update(f"{a.dtype.str}{a.shape}".encode())
    h.update(a.tobytes())
  return h.hexdigest()[:16]


def _chunk_path(out_dir: str, k: int) -> str:
  return os.path.join(out_dir, CHUNKS, f"chunk_{k:05d}.npz")


def _open_store(out_dir: str, manifest: dict, overwrite: bool) -> None:
  """Keeps out_dir's finished chunks if its manifest matches this sweep's; else refuses (overwrite: starts afresh)."""
  path = os.path.join(out_dir, MANIFEST)
  old_chunks = glob.glob(os.path.join(out_dir, CHUNKS, "chunk_*.npz"))
  old = None
  if os.path.exists(path):
    try:
      old = pytree_io.read_json(path, "sweep manifest", pytree_io.STATE_BYTES)
    except InputError:
      old = {"format": "unreadable"}
  keys = ("format", "config_hash", "n", "chunk", "scenarios_hash")
  same = isinstance(old, dict) and all(old.get(k) == manifest[k] for k in keys)
  if same and not overwrite:
    return
  if not overwrite and (old is not None or old_chunks):
    what = ("chunks but no manifest" if old is None else
            "; ".join(f"{k} {old.get(k)!r} there, {manifest[k]!r} now" for k in keys if old.get(k) != manifest[k]))
    raise OutputExists(f"sweep directory '{out_dir}' holds a different sweep ({what})", "discard it")
  for f in old_chunks + glob.glob(os.path.join(out_dir, CHUNKS, ".tmp-*")):
    os.unlink(f)
  os.makedirs(os.path.join(out_dir, CHUNKS), exist_ok=True)
  pytree_io.write_atomic(path, pytree_io.dumps(manifest), overwrite=True)


CONTENT = "__content_hash__"  # the npz entry binding a chunk's numbers to its sweep and its index


def _content_hash(res: dict[str, np.ndarray], binding: str) -> str:
  """sha256 over the binding (the sweep's config and scenario hashes, the chunk index) and every metric array."""
  h = hashlib.sha256(binding.encode())
  for k in sorted(res):
    a = np.ascontiguousarray(res[k])
    h.update(f"{k}|{a.dtype.str}|{a.shape}|".encode())
    h.update(a.tobytes())
  return h.hexdigest()


def _load_chunk(path: str, rows: int, binding: str) -> tuple[dict[str, np.ndarray] | None, bool]:
  """(a finished chunk, or None if absent, unreadable or not this sweep's; whether a file was there but refused)."""
  if not os.path.exists(path):
    return None, False
  try:
    with np.load(path, allow_pickle=False) as z:
      out = {k: z[k] for k in z.files}
  except (OSError, ValueError, KeyError, zipfile.BadZipFile):
    return None, True
  stamp = out.pop(CONTENT, None)
  if not out or any(v.shape != (rows,) for v in out.values()):
    return None, True
  if stamp is None or str(stamp) != _content_hash(out, binding):
    return None, True
  return out, False


def _save_chunk(path: str, res: dict[str, np.ndarray], binding: str) -> None:
  """np.savez, with its content hash, through a temporary file and os.replace: a chunk file is whole or absent."""
  def write(tmp):
    with open(tmp, "wb") as fh:
      np.savez(fh, **res, **{CONTENT: np.array(_content_hash(res, binding))})
  pytree_io.replace_via(path, write)


def _put(host: np.ndarray, sharding: NamedSharding) -> jax.Array:
  """A global array from host data; with several processes each passes only the rows its devices hold."""
  if jax.process_count() == 1:
    return jax.device_put(host, sharding)
  if host.ndim == 0 or sharding.is_fully_replicated:
    return jax.make_array_from_process_local_data(sharding, host, host.shape)
  rows = [ix[0] for ix in sharding.addressable_devices_indices_map(host.shape).values()]
  lo = min(r.start or 0 for r in rows)
  hi = max(host.shape[0] if r.stop is None else r.stop for r in rows)
  return jax.make_array_from_process_local_data(sharding, host[lo:hi], host.shape)


def _fetch(x: jax.Array) -> np.ndarray:
  if jax.process_count() == 1:
    return np.asarray(x)
  from jax.experimental import multihost_utils
  return np.asarray(multihost_utils.process_allgather(x, tiled=True))


def _agree(mask: np.ndarray) -> np.ndarray:
  """Process 0's view of which chunks are finished, on every process (they must run the same chunks)."""
  if jax.process_count() == 1:
    return mask
  from jax.experimental import multihost_utils
  return np.asarray(multihost_utils.broadcast_one_to_all(mask))


@dataclasses.dataclass
class Stats:
  """How a sweep ran: its devices, the chunk as run, rows loaded from finished chunks and computed, the first
  chunk's seconds (compilation included), the steady rows per second after it, the chunks recomputed because
  their files were refused."""

  devices: list
  chunk: int
  loaded: int = 0
  computed: int = 0
  first_chunk_s: float | None = None
  steady_rows_per_s: float | None = None
  recomputed_chunks: list = dataclasses.field(default_factory=list)


@dataclasses.dataclass(frozen=True)
class _Plan:
  """A sweep's batch laid out for `execute`: host leaves, which are batched, N, the chunk, the shardings."""

  host: list
  flags: list
  treedef: Any
  n: int
  chunk: int
  rows_sharding: NamedSharding
  shared: NamedSharding

  @property
  def n_chunks(self) -> int:
    return -(-self.n // self.chunk)

  def rows(self, k: int) -> int:
    return min(self.n, (k + 1) * self.chunk) - k * self.chunk


def _plan(scenarios, in_axes, chunk: int) -> _Plan:
  if chunk < 1:
    raise InputError(f"sweep chunk: must be >= 1, got {chunk}")
  flags = _batched_flags(scenarios, in_axes)
  leaves, treedef = jax.tree_util.tree_flatten(scenarios)
  if not any(flags):
    raise ValueError("sweep: no scenario leaf is batched (in_axes 0)")
  sizes = {np.shape(leaf)[0] if np.ndim(leaf) else None for leaf, b in zip(leaves, flags) if b}
  if len(sizes) != 1 or None in sizes:
    raise ValueError(f"sweep: batched scenario leaves must share one leading axis, got sizes {sorted(map(str, sizes))}")
  n = sizes.pop()
  if n == 0:
    raise InputError("sweep: no scenarios (N = 0)")
  devices = jax.devices()
  chunk = max(-(-chunk // len(devices)), MIN_ROWS_PER_DEVICE) * len(devices)
  mesh = Mesh(np.asarray(devices), (AXIS,))
  return _Plan([np.asarray(leaf) for leaf in leaves], flags, treedef, n, chunk,
               NamedSharding(mesh, PartitionSpec(AXIS)), NamedSharding(mesh, PartitionSpec()))


def _load_finished(plan: _Plan, out_dir, binding: str, writer: bool) -> tuple[list, list]:
  """(per chunk its finished rows or None, the chunks whose files were refused); every process agrees."""
  results: list[dict | None] = [None] * plan.n_chunks
  refused = []
  if writer:
    for k in range(plan.n_chunks):
      results[k], bad = _load_chunk(_chunk_path(out_dir, k), plan.rows(k), f"{binding}|{k}")
      if bad:
        refused.append(k)
  done_mask = _agree(np.array([r is not None for r in results]))
  if out_dir is not None and not writer:
    for k in map(int, np.flatnonzero(done_mask)):
      results[k], _ = _load_chunk(_chunk_path(out_dir, k), plan.rows(k), f"{binding}|{k}")
  return results, refused


def _compute_chunk(plan: _Plan, batched: _Batched, k: int) -> dict:
  """Chunk k's rows, the last chunk padded by repeating its last row and the padding dropped."""
  lo, hi = k * plan.chunk, min(plan.n, (k + 1) * plan.chunk)
  idx = np.minimum(np.arange(lo, lo + plan.chunk), hi - 1)
  args = [_put(h[idx], plan.rows_sharding) if b else _put(h, plan.shared) for h, b in zip(plan.host, plan.flags)]
  out = batched.call(*args)
  return {name: _fetch(v)[: hi - lo] for name, v in zip(batched.names, out)}


def execute(fn: Callable[[Any], dict], scenarios: Any, *, chunk: int, out_dir: str | None, config: dict,
            progress: Callable[[int, int, float], None] | None = None, in_axes: Any = 0,
            overwrite: bool = False) -> tuple[dict[str, np.ndarray], Stats]:
  """Evaluates fn on every scenario; returns ({metric: (N,) array} in fn's key order, `Stats`).

  scenarios: a pytree whose batched leaves (in_axes 0) share a leading axis N;
  leaves with in_axes None are passed whole to every call. chunk: scenarios
  per compiled call, rounded up to a multiple of the device count with at
  least MIN_ROWS_PER_DEVICE rows per device; the last chunk is padded by
  repeating its last row and the padding dropped. Each chunk is sharded along
  its leading axis over `jax.devices()` (a 1-D mesh); one device works the
  same way. A row's numbers do not depend on the chunk size or device count
  (bit-identical in tests/test_sweep.py), only on fn, the row and the dtype.

  out_dir: if given, each finished chunk is written atomically to
  out_dir/chunks/chunk_00003.npz beside a manifest.json holding a hash of
  `config` (what determines the results besides the scenarios: parameter set,
  horizon, dtype, code version), N, the chunk size and a hash of the scenario
  arrays. Each chunk file carries a sha256 of its numbers bound to that
  manifest and its index; a rerun with the same manifest loads the finished
  chunks whose hash matches instead of computing them, and recomputes any
  other (unreadable, truncated, altered or another sweep's), listing them in
  `Stats.recomputed_chunks`; a different manifest is an InputError. `overwrite` discards
  whatever out_dir holds and starts afresh. out_dir None keeps nothing.

  progress(done, total, elapsed_s) is called once after finished chunks are
  loaded (if any) and after each computed chunk; an exception it raises
  (KeyboardInterrupt) stops the sweep with every finished chunk kept.
  `execute` returns the rows with the run's `Stats`; `run` returns the rows.

  Several hosts: start every process with `jax.distributed.initialize()`
  before this call; `jax.devices()` then spans all hosts, each process hands
  only its devices' rows to `jax.make_array_from_process_local_data`, the
  results are gathered with `multihost_utils.process_allgather`, process 0
  alone checks the manifest and writes files (out_dir must be on a filesystem
  all hosts share) and broadcasts which chunks are finished so that every
  process runs the same chunks; an InputError on process 0 leaves the others
  waiting, so check inputs before the call. Checked with two processes on one
  machine (2 CPU devices each, `jax_cpu_collectives_implementation="gloo"`):
  same rows, one writer, resume on both; not run on separate hosts.
  """
  plan = _plan(scenarios, in_axes, chunk)
  writer = out_dir is not None and jax.process_index() == 0
  binding = f"{_hash(config)}|{_scenarios_hash(plan.host)}|{plan.n}|{plan.chunk}"
  if writer:
    _open_store(out_dir, {"format": FORMAT, "config_hash": _hash(config), "n": plan.n, "chunk": plan.chunk,
                          "scenarios_hash": _scenarios_hash(plan.host), "config": config}, overwrite)
  t0 = time.perf_counter()
  results, refused = _load_finished(plan, out_dir, binding, writer)
  stats = Stats(devices=[str(d) for d in jax.devices()], chunk=plan.chunk, recomputed_chunks=refused,
                loaded=int(sum(len(next(iter(r.values()))) for r in results if r is not None)))
  if progress is not None and stats.loaded:
    progress(stats.loaded, plan.n, time.perf_counter() - t0)
  batched = _batched(fn, plan.treedef, tuple(plan.flags))
  steady_rows, steady_s = 0, 0.0
  for k in [k for k, r in enumerate(results) if r is None]:
    tc = time.perf_counter()
    results[k] = _compute_chunk(plan, batched, k)
    dt = time.perf_counter() - tc
    if stats.first_chunk_s is None:
      stats.first_chunk_s = dt
    else:
      steady_rows, steady_s = steady_rows + plan.rows(k), steady_s + dt
    if writer:
      _save_chunk(_chunk_path(out_dir, k), results[k], f"{binding}|{k}")
    stats.computed += plan.rows(k)
    stats.steady_rows_per_s = steady_rows / steady_s if steady_s else None
    if progress is not None:
      progress(stats.loaded + stats.computed, plan.n, time.perf_counter() - t0)
  names = list(results[0])
  if any(list(r) != names for r in results):
    raise OutputExists(f"sweep directory '{out_dir}': its chunks hold other metrics than this sweep's "
                       f"({sorted(names)})", "discard them")
  return {name: np.concatenate([r[name] for r in results]) for name in names}, stats


def run(fn: Callable[[Any], dict], scenarios: Any, *, chunk: int, out_dir: str | None, config: dict,
        progress: Callable[[int, int, float], None] | None = None, in_axes: Any = 0,
        overwrite: bool = False) -> dict[str, np.ndarray]:
  """`execute`'s rows: {metric: (N,) array} in fn's key order."""
  return execute(fn, scenarios, chunk=chunk, out_dir=out_dir, config=config, progress=progress, in_axes=in_axes,
                 overwrite=overwrite)[0]


def _cell(v) -> str:
  if isinstance(v, (bool, np.bool_)):
    return "1" if v else "0"
  if isinstance(v, (int, np.integer)):
    return str(int(v))
  return str(v)  # NumPy's shortest round-trip form for its float type: 0.1, 1e-05, nan, inf


def write_table(path: str, rows: dict[str, np.ndarray], overwrite: bool = False) -> None:
  """CSV of equal-length 1-D columns in dict order (bools as 0/1), written atomically; refuses to overwrite."""
  cols = {k: np.asarray(v) for k, v in rows.items()}
  lengths = {v.shape for v in cols.values()}
  if len(lengths) != 1 or len(next(iter(lengths))) != 1:
    raise ValueError(f"write_table: columns must be 1-D and of one length, got shapes {sorted(map(str, lengths))}")
  for k in cols:
    if "," in k or "\n" in k:
      raise ValueError(f"write_table: column name {k!r} holds a comma or newline")
  lines = [",".join(cols)]
  for i in range(next(iter(lengths))[0]):
    lines.append(",".join(_cell(v[i]) for v in cols.values()))
  pytree_io.write_atomic(path, "\n".join(lines) + "\n", overwrite=overwrite)


def summary(rows: dict[str, np.ndarray], flag: str = "diverged") -> dict:
  """Counts and per-metric min / median / p95 / max over the rows not flagged `flag` and finite in that metric.

  Boolean columns are counted (how many rows are True, flagged rows included);
  numeric columns are summarised. Nothing from a flagged or non-finite row
  enters a statistic.
  """
  cols = {k: np.asarray(v) for k, v in rows.items()}
  n = len(next(iter(cols.values()))) if cols else 0
  ok = ~cols[flag].astype(bool) if flag in cols else np.ones(n, bool)
  out = {"count": n, flag: int(n - ok.sum()), "flags": {}, "metrics": {}}
  for k, v in cols.items():
    if k == flag:
      continue
    if v.dtype == bool:
      out["flags"][k] = int(v.sum())
      continue
    good = v[ok & np.isfinite(v)].astype(np.float64)
    stat = {"n": int(good.size)}
    if good.size:
      stat.update(min=float(good.min()), median=float(np.median(good)), p95=float(np.percentile(good, 95)),
                  max=float(good.max()))
    out["metrics"][k] = stat
  return out


@dataclasses.dataclass(frozen=True)
class SweepStudy:
  """One mechanism's robustness sweep, ready for `run`: what to map, over which scenarios, and how to read the rows.

  A mechanism builds it (`jaxgripper.scenarios.sweep_study`, `jaxtensegrity.scenarios.sweep_study`); a front end
  runs it with `run` and writes `table`, `summary` and plots from its fields without knowing the mechanism.
  """

  fn: Callable[[Any], dict]  # one scenario -> {metric: scalar}
  scenarios: Any  # the batch, leading axis N
  in_axes: Any  # `run`'s in_axes for the batch
  config: dict  # what determines the rows besides the scenarios (the resume check, `run`)
  columns: dict  # scenario parameters as (N,) NumPy columns for the table, beyond those fn echoes
  units: dict  # column -> SI unit
  histograms: tuple  # metrics to histogram
  scatter: dict  # tendonsim.plots.scatter_map's x, y, c specs, title, file and optional mark
  flag: tuple  # (row flag counted in the headline, its words), e.g. ("grasp_lost", "lost")
  title: str  # one line describing the sweep (plot titles)
  meta: dict  # the mechanism's part of summary.json's meta
  worst: Callable[[dict], int | None]  # rows -> the healthy row that failed worst (None: all diverged)
  trace: Callable[[int], tuple]  # row index -> (plot kind, its arguments) of the worst case's record
  bool_rows: tuple = ()  # row columns read back as booleans
  causes: dict = dataclasses.field(default_factory=dict)  # code -> name of the rows' `cause` column, if any


def table(study: SweepStudy, rows: dict) -> dict:
  """The sweep's table: the scenario index, the scenario columns, then the rows."""
  n = len(next(iter(rows.values())))
  return {"scenario": np.arange(n), **study.columns, **as_read(study, rows)}


def as_read(study: SweepStudy, rows: dict) -> dict:
  """rows with the study's boolean columns as NumPy booleans."""
  return {k: (np.asarray(v).astype(bool) if k in study.bool_rows else v) for k, v in rows.items()}


def chunked(fn: Callable[[Any], Any], batch: Any, chunk: int, *, pad: bool = False) -> Any:
  """fn over a pytree batch (leading axis n on every leaf) in chunks of `chunk` rows, in one process and without
  saving (`run` is the resumable, sharded form). pad: fill the last chunk by repeating its last row, so that every
  call has one shape (one compilation), and drop the padding. Returns fn's output pytree with NumPy leaves
  concatenated in row order. The chunk size can change a row's last bits (XLA compiles each batch shape apart)."""
  n = jax.tree.leaves(batch)[0].shape[0]
  parts = []
  for i in range(0, n, chunk):
    m = min(chunk, n - i)
    idx = np.minimum(np.arange(i, i + chunk), n - 1) if pad else np.arange(i, i + m)
    out = fn(jax.tree.map(lambda x: x[idx], batch))
    parts.append(jax.tree.map(lambda v: np.asarray(v)[:m], out))
  return jax.tree.map(lambda *xs: np.concatenate(xs), *parts)


def labelled_ranges(ranges: dict, units: dict) -> dict:
  """{name: {"lo", "hi", "unit"}}: each scenario range with the unit it is drawn in."""
  return {k: {"lo": float(lo), "hi": float(hi), "unit": units[k]} for k, (lo, hi) in ranges.items()}
