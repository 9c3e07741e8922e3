"""A short run of the gripper to watch: the G5 fingertip pinch of the 50 mm cylinder, then its release."""

import jax.numpy as jnp

from jaxgripper import protocols
from jaxgripper.params import GripperParams


def grasp_and_release(p: GripperParams, m, mass: float = 0.1, grasp_time: float = 3.0, hold_time: float = 3.0):
  """qpos (n, 7) (finger A q1 q2, finger B q1 q2, object x y and rotation), one row per control cycle
  (p.control_period s).

  m: `model.put_model(p)`. The object's slide coordinates are its centre in the palm frame, so draw the rows on
  `model.mj_model(p, object_y=0.0)`.
  """
  *_, (tr1, tr2) = protocols.g5_hold(p, m, protocols.g5_case(p, jnp.asarray(mass)), grasp_time, hold_time)
  cat = lambda a, b: jnp.concatenate([a, b], axis=0)
  return jnp.concatenate([cat(tr1.qA, tr2.qA), cat(tr1.qB, tr2.qB), cat(tr1.obj, tr2.obj),
                          cat(tr1.rot, tr2.rot)[:, None]], axis=1)
