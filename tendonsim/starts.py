"""Starting points for local tuners: a Latin hypercube in log-gain space.

A gradient tuner finds the basin its start lies in. Where the loss has more
than one (the gripper's Kp2, see `jaxgripper.tune`), a few starts screened on
one minibatch before the descent let it pick the basin by value, at the price
of one minibatch evaluation each. A Latin hypercube puts exactly one start in
each of `n` equal slices of every axis, so with n starts each gain's range is
covered whatever the draw.
"""

import numpy as np


def latin_hypercube(rng: np.random.Generator, n: int, center: np.ndarray, half_width: float) -> np.ndarray:
  """(n, d) points in the box center +- half_width (per axis), one in each of n equal slices of every axis.

  center: (d,) the box's centre (log-gains); half_width: > 0, in the same units (log(10) = a factor 10 each way).
  """
  center = np.asarray(center, float)
  if n < 1:
    raise ValueError(f"n: must be >= 1 start, got {n}")
  if not half_width > 0:
    raise ValueError(f"half_width: must be > 0, got {half_width}")
  d = center.shape[0]
  u = (np.stack([rng.permutation(n) for _ in range(d)], axis=1) + rng.random((n, d))) / n  # (n, d) in [0, 1)
  return center + half_width * (2.0 * u - 1.0)
