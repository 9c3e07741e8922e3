"""jaxtensegrity: the 2-DoF tensegrity robot joint of the joint paper, on JAX and MJX.

Modules, one stage each:
  params     - the parameter pytree, defaults, JSON load/save, validation
  geometry   - sites, poses, tendon vectors, mass properties
  forces     - smooth tendon, modulator, friction and central-tendon force laws
  model      - the MJCF/MJX model and its step and rollout
  statics    - the equilibrium solver (implicit gradients), Eq. (1) and Eq. (3)
  sensors    - tension hinges, IMU, EM tracker, encoders
  protocols  - the paper's experiments T1, T2
  estimator  - the model-based force and stiffness estimator (Eq. 1, 3, 4)
  datasets   - the networks' training samples
  control    - the hybrid stiffness controller's closed loop (`ControlSetup`, `LoopState`, `closed_loop`)
  experiments - the closed-loop experiments T3-T5 and the loop's setup recipe
  scenarios  - disturbance scenarios, one scenario's run and metrics, the sweep
  tune       - gain tuning through the closed loop; landscape - the tuner's held-out landscape
  figures    - the paper's T1-T2 figures for `tendonsim reproduce`
"""

from jaxtensegrity.params import JointParams, design, ideal, load, validate

__all__ = ["JointParams", "design", "ideal", "load", "validate"]
