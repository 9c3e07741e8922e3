"""Atomic, resumable checkpoints of an `MLP`: weights, normalisation, config and optimiser state.

Layout: `directory/step_00000012/` holds `state/` (the whole nnx.state, by
orbax), `opt_state/` (optional), `config.json` (NetConfig and `extra`) and the
marker `COMPLETE`, written last. A checkpoint is built in a temporary sibling
`directory/.tmp-step_00000012-<pid>`, synced, and renamed into place, so a
crash mid-save leaves the earlier checkpoints as they were; a step directory
without the marker is never loaded. Single-process (not for multi-host runs).
"""

import dataclasses
import os
import re
import shutil
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp
from flax import nnx

from tendonsim.learn import nets
from tendonsim import pytree_io
from tendonsim.errors import InputError

FORMAT = 1
MARKER = "COMPLETE"
_STEP = re.compile(r"^step_(\d{8,})$")
NPZ_BYTES = 1 << 30  # an export of two networks: the paper's 10 x 100 pair is under 1 MiB


def step_dir(directory: str, step: int) -> str:
  return os.path.join(directory, f"step_{step:08d}")


def save(directory: str, step: int, model: nets.MLP, config: nets.NetConfig,
         extra: dict | None = None, keep: int = 3, opt_state: Any = None) -> str:
  """Writes checkpoint `step` atomically, then keeps only the newest `keep` complete ones; returns its path.

  extra: JSON-able (metrics, seeds, epochs done); opt_state: any pytree of
  arrays, restored as its leaves by `restore_opt_state`. Saving a step that
  exists replaces it.
  """
  if not isinstance(step, (int, np.integer)) or step < 0:
    raise InputError(f"checkpoint step: expected an integer >= 0, got {step!r}")
  if not isinstance(keep, int) or keep < 1:
    raise InputError(f"checkpoint keep: expected an integer >= 1, got {keep!r}")
  if config != model.config:
    raise InputError(f"checkpoint: config '{config.name}' is not the model's config")
  step = int(step)
  directory = os.path.abspath(directory)
  os.makedirs(directory, exist_ok=True)
  final = step_dir(directory, step)
  tmp = os.path.join(directory, f".tmp-{os.path.basename(final)}-{os.getpid()}")
  shutil.rmtree(tmp, ignore_errors=True)  # our own leftover from an earlier failure
  os.makedirs(tmp)
  try:
    with ocp.StandardCheckpointer() as ckptr:
      ckptr.save(os.path.join(tmp, "state"), nnx.state(model))
      if opt_state is not None:
        leaves = _leaves(opt_state)
        ckptr.save(os.path.join(tmp, "opt_state"), {f"{i:05d}": a for i, a in enumerate(leaves)})
      ckptr.wait_until_finished()
    meta = dict(format=FORMAT, step=step, config=config.to_dict(), extra=extra or {},
                opt_state=None if opt_state is None else len(leaves))
    _write(os.path.join(tmp, "config.json"), pytree_io.dumps(meta))
    _sync_tree(tmp)
    _write(os.path.join(tmp, MARKER), f"{step}\n")  # last: its presence means everything above is on disk
    _sync_dir(tmp)
    old = None
    if os.path.exists(final):
      old = os.path.join(directory, f".old-{os.path.basename(final)}-{os.getpid()}")
      shutil.rmtree(old, ignore_errors=True)
      os.rename(final, old)
    os.rename(tmp, final)
    _sync_dir(directory)
  except BaseException:
    shutil.rmtree(tmp, ignore_errors=True)
    raise
  if old is not None:
    shutil.rmtree(old, ignore_errors=True)
  for s in steps(directory)[:-keep]:
    shutil.rmtree(step_dir(directory, s), ignore_errors=True)
  return final


def steps(directory: str) -> list[int]:
  """The complete checkpoints in `directory`, oldest first ([] if there is no such directory)."""
  if not os.path.isdir(directory):
    return []
  out = []
  for name in os.listdir(directory):
    m = _STEP.match(name)
    path = os.path.join(directory, name)
    if m and os.path.isfile(os.path.join(path, MARKER)) and os.path.isfile(os.path.join(path, "config.json")):
      out.append(int(m.group(1)))
  return sorted(out)


def latest(directory: str) -> int | None:
  """The newest complete step, or None (no such directory, or nothing complete in it)."""
  s = steps(directory)
  return s[-1] if s else None


def newest_readable(directory: str) -> tuple[int | None, list[str]]:
  """(the newest complete checkpoint whose config, weights and optimiser state all read back, or None; one line
  per newer one skipped, saying why). A checkpoint can be marked complete and still be damaged afterwards (a
  file truncated or altered on disk); resuming then falls back to the one before it."""
  skipped = []
  for step in reversed(steps(directory)):
    try:
      restore(directory, step)
      restore_opt_state(directory, step)
      return step, skipped
    except Exception as e:  # any failure to read it back (orbax, tensorstore, JSON) makes it unusable
      skipped.append(f"checkpoint '{step_dir(directory, step)}' is damaged ({type(e).__name__}); "
                     f"{'falling back to the one before it' if step != steps(directory)[0] else 'none is older'}")
  return None, skipped


def restore(directory: str, step: int | None = None, dtype: str | None = None) -> tuple[nets.MLP, nets.NetConfig, dict]:
  """(model, config, extra) of checkpoint `step` (default: the newest complete one); predictions bit-identical.

  dtype: restore into another precision ("float32" for a float32 sweep of float64-trained weights).
  """
  path = _find(directory, step)
  meta = _meta(path)
  config = nets.NetConfig.from_dict(meta.get("config"))
  if dtype is not None and dtype != config.dtype:
    config = dataclasses.replace(config, dtype=dtype)
  graphdef, target = nnx.split(nets.abstract(config))
  try:
    with ocp.StandardCheckpointer() as ckptr:
      state = ckptr.restore(os.path.join(path, "state"), target)
  except (ValueError, KeyError, FileNotFoundError) as e:
    raise InputError(f"checkpoint '{path}': weights do not match config.json ({type(e).__name__})") from None
  return nnx.merge(graphdef, state), config, meta.get("extra") or {}


def describe(directory: str, step: int | None = None) -> tuple[nets.NetConfig, dict]:
  """(config, extra) of checkpoint `step` (default: the newest complete one), from its config.json alone."""
  meta = _meta(_find(directory, step))
  return nets.NetConfig.from_dict(meta.get("config")), meta.get("extra") or {}


def export_npz(path: str, models: dict[str, nets.MLP]) -> None:
  """Writes named networks (config and state leaves) to one .npz, atomically: readable back by `import_npz`
  without orbax, for machines with another orbax version."""
  import json

  arrays = {}
  for name, model in models.items():
    arrays[f"{name}.config"] = np.frombuffer(json.dumps(model.config.to_dict()).encode(), dtype=np.uint8)
    for i, x in enumerate(jax.tree.leaves(nnx.state(model))):
      arrays[f"{name}.{i:04d}"] = np.asarray(x)

  def write(tmp):
    with open(tmp, "wb") as fh:
      np.savez(fh, **arrays)
  pytree_io.replace_via(path, write)


def import_npz(path: str, names: tuple[str, ...], dtype: str | None = None) -> list[nets.MLP]:
  """The networks `names` back from `export_npz` (in `dtype`, default as saved), bit-identical."""
  import json
  import zipfile

  if not os.path.isfile(path):
    raise InputError(f"network file '{path}': not a regular file")
  if os.path.getsize(path) > NPZ_BYTES:
    raise InputError(f"network file '{path}': larger than the {NPZ_BYTES >> 20} MiB read")
  try:
    z = np.load(path, allow_pickle=False)
    out = []
    for name in names:
      cfg = nets.NetConfig.from_dict(json.loads(bytes(z[f"{name}.config"]).decode()))
      if dtype is not None:
        cfg = dataclasses.replace(cfg, dtype=dtype)
      graphdef, state = nnx.split(nets.abstract(cfg))
      leaves, treedef = jax.tree.flatten(state)
      vals = [np.asarray(z[f"{name}.{i:04d}"]).astype(cfg.dtype) for i in range(len(leaves))]
      out.append(nnx.merge(graphdef, jax.tree.unflatten(treedef, vals)))
  except (OSError, ValueError, KeyError, zipfile.BadZipFile) as e:
    raise InputError(f"network file '{path}': not an export with {', '.join(names)} ({type(e).__name__}: {e})") from None
  return out


def restore_opt_state(directory: str, step: int | None = None) -> list[np.ndarray] | None:
  """The optimiser state's leaves saved with checkpoint `step` (None if it has none); `train.fit` takes them."""
  path = _find(directory, step)
  if _meta(path).get("opt_state") is None:
    return None
  with ocp.StandardCheckpointer() as ckptr:
    raw = ckptr.restore(os.path.join(path, "opt_state"))
  return [np.asarray(raw[k]) for k in sorted(raw)]


def _find(directory: str, step: int | None) -> str:
  if not os.path.isdir(directory):
    raise InputError(f"checkpoint directory '{directory}': does not exist")
  done = steps(directory)
  if step is None:
    if not done:
      raise InputError(f"checkpoint directory '{directory}': no complete checkpoint")
    step = done[-1]
  elif step not in done:
    raise InputError(f"checkpoint directory '{directory}': no complete checkpoint at step {step} "
                     f"(complete: {done or 'none'})")
  return step_dir(os.path.abspath(directory), step)


def _meta(path: str) -> dict:
  meta = pytree_io.read_json(os.path.join(path, "config.json"), "checkpoint config", pytree_io.STATE_BYTES)
  if not isinstance(meta, dict) or meta.get("format") != FORMAT:
    raise InputError(f"checkpoint '{path}': config.json is not checkpoint format {FORMAT}")
  return meta


def _leaves(tree) -> list[np.ndarray]:
  return [np.asarray(a) for a in jax.tree.leaves(tree)]


def _write(path: str, text: str) -> None:
  with open(path, "w", encoding="utf-8") as fh:
    fh.write(text)
    fh.flush()
    os.fsync(fh.fileno())


def _sync_dir(path: str) -> None:
  fd = os.open(path, os.O_RDONLY)
  try:
    os.fsync(fd)
  finally:
    os.close(fd)


def _sync_tree(root: str) -> None:
  """fsyncs every file and directory under root (orbax does not), deepest first."""
  for here, _, files in os.walk(root, topdown=False):
    for f in files:
      fd = os.open(os.path.join(here, f), os.O_RDONLY)
      try:
        os.fsync(fd)
      finally:
        os.close(fd)
    _sync_dir(here)
