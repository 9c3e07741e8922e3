"""Shared, mechanism-independent pieces of tendonsim.

The mechanism packages (`jaxtensegrity`, `jaxgripper`) import from here; this
package imports none of them. It holds what both need once:
  pytree_io  - the pytree <-> JSON helpers with validation
  smooth     - the smooth one-sided functions used by the force laws
  errors     - the error types the command line turns into one-line messages
  mechanism  - the interface both mechanisms implement, and the options of the studies
  registry   - the mechanisms by name
  sweep      - chunked, resumable, sharded sweeps (`SweepStudy`, `run`)
  tuning     - the tuner core: a robust gradient mean (optax), descent, an evolution strategy
  targets    - the documents' reported figures
  stats      - spreads and paired differences over per-scenario values
  progress   - the progress-bar protocol of long calls
  bench      - benchmark timing: batched world-steps/s, `mujoco.rollout` baselines
"""

__version__ = "0.1.0"
