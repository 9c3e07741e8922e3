"""What one machine can hold: its memory, and a one-line refusal of a run that would not fit in half of it.

Size options have hard caps (`tendonsim.cliargs.INT_MAX`, `FLOAT_MAX`, stated in
--help); a run whose options are each within their cap may still ask for more
memory together (a sweep's chunk times its horizon). `check_memory` compares an
estimate of the bytes a run holds at once with the machine's physical memory
(os.sysconf), before any work, so that XLA never aborts on an allocation.
"""

import os

from tendonsim.errors import InputError

FRACTION = 0.5  # of physical memory one run may plan to hold (the rest: the OS, XLA's own buffers, other jobs)
FALLBACK_BYTES = 8 * 2**30  # where os.sysconf cannot say


def memory_bytes() -> int:
  """The machine's physical memory in bytes (FALLBACK_BYTES where the OS does not say)."""
  try:
    return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
  except (ValueError, OSError, AttributeError):
    return FALLBACK_BYTES


def gib(n: float) -> str:
  return f"{n / 2**30:.3g} GiB"


def check_memory(what: str, need: float, lower: str) -> None:
  """A one-line InputError if `need` bytes exceed FRACTION of this machine's memory. what: the options and
  values the estimate comes from; lower: which option to lower."""
  have = memory_bytes()
  if need > FRACTION * have:
    raise InputError(f"{what}: about {gib(need)} of memory at once, more than {FRACTION:.0%} of this machine's "
                     f"{gib(have)}; lower {lower}")


SWEEP_ROW_BYTES = 1 << 10  # a sweep scenario's row: its draws and metrics, the table, its CSV line
SWEEP_TRACE_BYTES_PER_S = 16 << 10  # a scenario's records in a compiled chunk: ~4 KB per simulated second on both
# mechanisms (one record per 20-30 Hz controller cycle), times 4 for XLA's working copies


def sweep_chunk(n: int, chunk: int) -> int:
  """The chunk a sweep of n scenarios runs in: n and chunk each at least 1 (a one-line InputError), the chunk cut
  to n (no chunk larger than the sweep; `tendonsim.sweep` then rounds it up to the device count)."""
  for name, v in (("--n", n), ("--chunk", chunk)):
    if v < 1:
      raise InputError(f"{name}: must be >= 1, got {v}")
  return min(chunk, n)


def check_sweep(n: int, chunk: int, horizon_s: float) -> None:
  """A sweep's table (n rows) and one chunk's records (chunk x horizon) each fit `check_memory`."""
  check_memory(f"--n {n}", n * SWEEP_ROW_BYTES, "--n")
  check_memory(f"--chunk {chunk} x --horizon {horizon_s:g} s", chunk * horizon_s * SWEEP_TRACE_BYTES_PER_S,
               "--chunk or --horizon")
