"""Shared, mechanism-independent pieces of tendonsim.

The mechanism packages (`jaxtensegrity`, `jaxgripper`) import from here; this
package imports none of them. It holds what both need once:
  pytree_io  - the pytree <-> JSON helpers with validation
  smooth     - the smooth one-sided functions used by the force laws
  errors     - the error types the command line turns into one-line messages
  sweep      - chunked, resumable, sharded sweeps (`SweepStudy`, `run`)
  tuning     - the tuner core: a robust gradient mean (optax), descent, an evolution strategy
  targets    - the documents' reported figures
  stats      - spreads and paired differences over per-scenario values
  progress   - the progress-bar protocol of long calls
  bench      - benchmark timing: batched world-steps/s, `mujoco.rollout` baselines
"""

import os as _os

__version__ = "0.1.0"

# The folders learn/, sysid/ and scripts/ sit beside this package in a source checkout and install as
# tendonsim.learn, tendonsim.sysid and tendonsim.scripts (pyproject.toml's package-dir). Run from a checkout
# (python -m pytest, python -m tendonsim.scripts.cli), this package's own folder is found first, so the
# checkout's root joins its search path for those three subpackages.
_ROOT = _os.path.dirname(_os.path.dirname(_os.path.abspath(__file__)))
if (not _os.path.isdir(_os.path.join(_os.path.dirname(__file__), "learn"))
    and _os.path.isfile(_os.path.join(_ROOT, "pyproject.toml"))
    and _os.path.isfile(_os.path.join(_ROOT, "learn", "__init__.py"))):
  __path__.append(_ROOT)
