"""jaxgripper: the underactuated tendon-driven two-finger gripper of the gripper thesis, on JAX and MJX.

Modules, one stage each:
  params      - the parameter pytree, defaults, JSON load/save, validation
  kinematics  - finger kinematics, the joint stiffness of Eq. (11)
  springs     - the cam springs (Eq. 7, 21-23)
  friction    - tension losses along the tendon routes
  contact     - smooth finger-object and palm contact forces
  control     - the two-loop pinch controller and its setpoints (Eq. 20)
  model       - the MJCF/MJX model and its step
  protocols   - the thesis's experiments (G1-G6) and the closed loop
  scenarios   - the robustness sweep's scenarios and metrics
  tune        - gain tuning through the closed loop
  figures     - the thesis's figures for `tendonsim reproduce`
"""

from jaxgripper.params import GripperParams, design, load, validate

__all__ = ["GripperParams", "design", "load", "validate"]
