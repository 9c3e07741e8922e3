"""Parameters of the underactuated two-finger gripper: one typed pytree, SI units.

Table I of the gripper thesis gives the geometry (actuator and joint radii
7.5 mm, base 40 mm, phalanges 47.5 mm, widths 10 mm); §V gives the cam
spring (c = 1 N, a = 2 N/cm^2, spring 3 with (2a, 2b, 2c); b is zero for the
cam design, Eq. 23 has no linear term); §VI the routing (four bearing pulleys
per tendon in the wrist, 0.25 pi each; bushing pulleys in the phalanges).
Every other number is a named parameter whose default is argued in its
comment; these are what system identification fits. None is tuned to the
thesis's figures.

Plane: x across the palm (finger A at x = -L0/2, B at +L0/2), y along the
fingers, which point down (-y); joint angles q > 0 close a finger.
"""

import math
import os

import numpy as np
from flax import struct

from tendonsim import pytree_io
from tendonsim.errors import InputError
from tendonsim.pytree_io import param


@struct.dataclass
class GripperParams:
  """Gripper parameters (see the module docstring for the plane and signs)."""

  # --- geometry (thesis Table I) ---
  r_a: np.ndarray = param("m", 0.0, lo_open=True, limit=0.1)  # actuator pulley radius, 7.5 mm; <= 0.1 m: a pulley in a 10 mm wide finger; 0.1 m is a hand
  r1: np.ndarray = param("m", 0.0, lo_open=True, limit=0.1)  # joint-1 pulley radius, 7.5 mm; <= 0.1 m: a pulley in a 10 mm wide finger
  r2: np.ndarray = param("m", 0.0, lo_open=True, limit=0.1)  # joint-2 pulley radius, 7.5 mm; <= 0.1 m: a pulley in a 10 mm wide finger
  r4: np.ndarray = param("m", 0.0, lo_open=True, limit=0.1)  # differential pulley radius (Eq. 12-13 assume r4 = r1 = r2); <= 0.1 m: a pulley in a 10 mm wide finger
  L0: np.ndarray = param("m", 0.0, lo_open=True, limit=0.5)  # base length between the joints 1, 40 mm; <= 0.5 m: a hand-sized gripper
  L1: np.ndarray = param("m", 0.0, lo_open=True, limit=0.5)  # proximal phalanx, 47.5 mm; <= 0.5 m: a hand-sized gripper
  L2: np.ndarray = param("m", 0.0, lo_open=True, limit=0.5)  # middle phalanx, 47.5 mm (the distal quarter circle follows); <= 0.5 m: a hand-sized gripper
  width: np.ndarray = param("m", 0.0, lo_open=True, limit=0.1)  # phalanx width W1 = W2 = W3, 10 mm; radius of the distal quarter circle; <= 0.1 m: a finger
  q_min: np.ndarray = param("rad", shape=(2,), limit=(-math.pi, math.pi))  # joint limits (opening) of joints 1, 2; within half a turn
  q_max: np.ndarray = param("rad", shape=(2,), limit=(-math.pi, math.pi))  # joint limits (closing): 90 deg each; within half a turn
  limit_k: np.ndarray = param("N m/rad", 0.0, lo_open=True, limit=1e4)  # stiffness of the smooth joint stops (printed end stops); <= 1e4 N m/rad: a steel stop; the explicit step cannot hold stiffer
  limit_width: np.ndarray = param("rad", 0.0, lo_open=True, limit=1.0)  # smoothing width of the joint stops; <= 1 rad, wider than the joints' range is no stop
  phalanx_mass: np.ndarray = param("kg", 0.0, lo_open=True, shape=(2,), limit=10.0)  # PLA 10x10x47.5 mm at 100 % infill ~6 g, plus rods and pulleys; <= 10 kg: a finger
  joint_damping: np.ndarray = param("N m s/rad", 0.0, shape=(2,), limit=100.0)  # bushing viscous drag of joints 1, 2; <= 100 N m s/rad: the motor could not move the finger
  joint_friction: np.ndarray = param("N m", 0.0, shape=(2,), limit=100.0)  # load-free Coulomb torque of the bushings of joints 1, 2 (G1 ignores it); <= 100 N m: 100x the largest actuation torque
  joint_mu: np.ndarray = param("1", 0.0, limit=2.0)  # bushing friction growing with load (§VIII-B): torque mu r_j (tensions over the joint pulley); <= 2: rubber on rough surfaces is the highest dry friction
  joint_stick_k: np.ndarray = param("N m/rad", 0.0, lo_open=True, limit=1e4)  # bristle stiffness of the bushing friction (stick before slip); <= 1e4 N m/rad: a steel stop; the explicit step cannot hold stiffer
  gravity: np.ndarray = param("m/s^2", shape=(2,), limit=(-100.0, 100.0))  # in the gripper plane; fingers point down; within 10 g per axis: any pose on Earth, with margin for a robot arm's < 2 g

  # --- non-linear springs (thesis Eq. 7, §V) ---
  spring_a: np.ndarray = param("N/m^2", 0.0, limit=1e9)  # a = 2 N/cm^2 (springs 1, 2; spring 3 has 2a); <= 1e9 N/m^2: 1e5x the cam's 2 N/cm^2
  spring_b: np.ndarray = param("N/m", 0.0, limit=1e6)  # b = 0: Eq. (23) designs the cam for a x^2 + c; <= 1e6 N/m: a steel bar, no longer a spring
  spring_c: np.ndarray = param("N", 0.0, limit=1e4)  # c = 1 N; <= 10 kN: the fishing line breaks two orders earlier
  spring_x0: np.ndarray = param("m", limit=(-1.0, 1.0))  # deflection offset of Eq. (7); 0 for the cam design; within 1 m, beyond the 8 cm travel
  spring_travel: np.ndarray = param("m", 0.0, lo_open=True, limit=1.0)  # cam contour length: the linear springs reach 8 cm at most (thesis §4.1); <= 1 m: 12x the 8 cm the linear springs reach
  tendon_k: np.ndarray = param("N/m", 0.0, lo_open=True, limit=1e9)  # multi-strand PE fishing line, ~0.5 m per route (thesis §VIII: it stretches); <= 1e9 N/m: 1 mm steel wire 20 mm long; a 0.5 m line is softer

  # --- friction along each tendon (thesis Eq. 14-15, Exp. 2) ---
  wrist_wrap: np.ndarray = param("rad", 0.0, shape=(4,), limit=20 * math.pi)  # the four bearing pulleys in the wrist: 0.25 pi each; double winding adds 2 pi on the last two; <= 10 turns
  bearing_fd: np.ndarray = param("1", 0.0, limit=1.0)  # rolling-bearing friction-moment coefficient f_d, deep-groove ball bearing ~0.0015; <= 1: 600x a deep-groove bearing's f_d
  bearing_d: np.ndarray = param("m", 0.0, lo_open=True, limit=0.1)  # bearing diameter d (3 x 10 mm bearings: mean 6.5 mm); <= 0.1 m: a bearing in a hand-sized wrist
  pulley_r: np.ndarray = param("m", 0.0, lo_open=True, limit=0.1)  # radius r_p of the wrist pulleys, 7.5 mm; <= 0.1 m: a pulley in a hand-sized wrist
  bushing_mu: np.ndarray = param("1", 0.0, limit=2.0)  # Igus plastic bushing on a 2 mm aluminium rod, mu ~0.15; <= 2: rubber on rough surfaces is the highest dry friction
  bushing_rj: np.ndarray = param("m", 0.0, lo_open=True, limit=0.05)  # journal radius r_j: the 2 mm rods, 1 mm; <= 50 mm: a journal in a 10 mm finger
  pin_mu: np.ndarray = param("1", 0.0, limit=2.0)  # line slipping over a printed routing pin (Eq. 14), ~0.15; <= 2: rubber on rough surfaces is the highest dry friction
  pin_wrap: np.ndarray = param("rad", 0.0, limit=2 * math.pi)  # wrap at each routing pin in the phalanges: 30 deg (alternating pins); <= one turn at one pin
  constant_loss: np.ndarray = param("N", 0.0, shape=(8,), limit=1e3)  # Coulomb-like loss per route element (friction.route_etas order); the thesis's model has none (Exp. 2 shows one); <= 1 kN: the fishing line breaks an order earlier
  route_slip: np.ndarray = param("m", 0.0, lo_open=True, limit=0.01)  # line travel over which the routing friction reverses (bristle width); <= 10 mm, beyond the travel of a sliding line within one reversal
  relax_fraction: np.ndarray = param("1", 0.0, 1.0)  # viscoelastic relaxation of line tension at a pause (Exp. 2), fraction
  relax_time: np.ndarray = param("s", 0.0, lo_open=True, limit=1e4)  # its time constant; <= 1e4 s: slower relaxation is no relaxation within a grasp

  # --- differential and remote sensing (thesis §III-D, §VIII-C) ---
  outlet_angle: np.ndarray = param("rad", -0.5, 0.5)  # non-parallel differential outlet: about 7 deg in the prototype
  encoder_resolution: np.ndarray = param("rad", 0.0, limit=1.0)  # AMS AS5048A, 14 bit; <= 1 rad: 2 bits per turn
  plate_k: np.ndarray = param("N/m", 0.0, lo_open=True, limit=1e9)  # Delrin plates carrying the differential: ~5 mm over ~80 mm, bent by the line tension; <= 1e9 N/m: a steel plate; a Delrin plate is softer
  knot_slip: np.ndarray = param("m", 0.0, limit=0.01)  # the improved clinch knot tightening after the calibration at rest (§VIII-A); <= 10 mm: a knot that slips more has come undone
  diff_mu: np.ndarray = param("1", 0.0, limit=2.0)  # plastic bushing of the differential's floating pulley (journal bushing_rj); <= 2: rubber on rough surfaces is the highest dry friction

  # --- motors and control (thesis §IV, §VIII-C) ---
  motor_speed_max: np.ndarray = param("rad/s", 0.0, lo_open=True, limit=1e3)  # Dynamixel MX-64 no-load speed, 63 rpm; <= 1e3 rad/s: 10 krpm at the output of a geared servo
  motor_tau: np.ndarray = param("s", 0.0, lo_open=True, limit=10.0)  # low-level velocity loop lag; <= 10 s: 300 controller cycles
  kp1: np.ndarray = param("rad/(m s)", 0.0, limit=1e6)  # inner loop on spring deflection: 0.2 s time constant; <= 1e6 rad/(m s): 1e3x the 0.2 s design loop
  kp2: np.ndarray = param("1/s", 0.0, limit=1e4)  # outer loop on q2, kept below the inner loop (K1 e1 > K2 e2); <= 1e4 1/s: 1e4x the design outer loop

  # --- object (thesis §III-F, Exp. 4-5) ---
  object_radius: np.ndarray = param("m", 0.0125, 0.0325)  # 25-65 mm across
  object_mass: np.ndarray = param("kg", 0.0, lo_open=True, limit=100.0)  # 100-400 g; <= 100 kg, 250x the heaviest object
  object_a: np.ndarray = param("N/m^2", 0.0, limit=1e9)  # contact spring F = a d^2 + b d (thesis §6); <= 1e9 N/m^2: a hard object, beyond the soft-contact model
  object_b: np.ndarray = param("N/m", 0.0, limit=1e7)  # ECOFLEX 20 cylinder: about 120 N/m; <= 1e7 N/m: a hard object, beyond the soft-contact model
  object_damping: np.ndarray = param("N s/m", 0.0, limit=1e5)  # contact damping of the soft object; <= 1e5 N s/m, far beyond critical for the object
  contact_width: np.ndarray = param("m", 0.0, lo_open=True, limit=0.01)  # smoothing width of contact onset; <= 10 mm, the object's smallest radius
  contact_mu: np.ndarray = param("1", 0.0, limit=10.0)  # tangential friction at the contacts; not in the thesis's model (0 = its model); silicone on PLA ~0.8; <= 10: adhesive tape; silicone on PLA is 0.8
  contact_kt: np.ndarray = param("N/m", 0.0, lo_open=True, limit=1e6)  # tangential (bristle) stiffness: 0.2 mm of pre-sliding shear at 2 N; stable at the 0.6 ms step up to ~3e4; <= 1e6 N/m: 30x the stable limit of the explicit step
  contact_ct: np.ndarray = param("N s/m", 0.0, limit=1e3)  # bristle damping (LuGre sigma_1), only while sticking; <= 1e3 N s/m, far beyond critical for a 10 g phalanx
  stick_width: np.ndarray = param("1", 0.0, 0.5, lo_open=True)  # smoothing of every bristle's stick-to-slip corner, fraction of capacity

  control_period: float = pytree_io.static_param(0.0324, "s", 1e-3, 1.0)  # the thesis's controller cycle; <= 1 s: the motor closes the fingers in ~0.3 s, a slower loop drops the object; >= 1 ms, the servo bus's fastest cycle
  timestep: float = pytree_io.static_param(6e-4, "s", 1e-5, 2e-3)  # 54 steps per controller cycle; <= 2 ms: the explicit step on the 2e4 N/m tendon and 10 g phalanx (2/omega ~ 1.4 ms); >= 10 us: seconds of grasp are then 1e5+ steps, beyond a reverse-mode tape's memory


def design() -> GripperParams:
  f = lambda x: np.asarray(x, dtype=np.float64)
  p = GripperParams(
      r_a=f(0.0075), r1=f(0.0075), r2=f(0.0075), r4=f(0.0075), L0=f(0.040), L1=f(0.0475), L2=f(0.0475),
      width=f(0.010), q_min=f([-0.2, 0.0]), q_max=f([np.pi / 2, np.pi / 2]), limit_k=f(2.0), limit_width=f(0.01),
      phalanx_mass=f([0.010, 0.012]), joint_damping=f([2e-3, 2e-3]), joint_friction=f([0.0, 0.0]),
      joint_mu=f(0.15), joint_stick_k=f(5.0),
      gravity=f([0.0, -9.81]),
      spring_a=f(2e4), spring_b=f(0.0), spring_c=f(1.0), spring_x0=f(0.0), spring_travel=f(0.08),
      tendon_k=f(2e4),
      wrist_wrap=f([0.25 * np.pi, 0.25 * np.pi, 0.25 * np.pi + 2 * np.pi, 0.25 * np.pi + 2 * np.pi]),
      bearing_fd=f(0.0015), bearing_d=f(0.0065), pulley_r=f(0.0075), bushing_mu=f(0.15), bushing_rj=f(0.001),
      pin_mu=f(0.15), pin_wrap=f(np.deg2rad(30.0)), constant_loss=np.zeros(8), route_slip=f(1e-4),
      relax_fraction=f(0.05), relax_time=f(1.0),
      outlet_angle=f(np.deg2rad(7.0)), encoder_resolution=f(2 * np.pi / 2**14),
      plate_k=f(1e5), knot_slip=f(3e-4), diff_mu=f(0.15),
      motor_speed_max=f(63 * 2 * np.pi / 60), motor_tau=f(0.01), kp1=f(1.0 / (0.2 * 0.0075)), kp2=f(2.0),
      object_radius=f(0.025), object_mass=f(0.2), object_a=f(0.0), object_b=f(120.0), object_damping=f(0.5),
      contact_width=f(2e-4), contact_mu=f(0.8), contact_kt=f(1e4), contact_ct=f(1.0),
      stick_width=f(0.02),
  )
  return validate(p)


def validate(p: GripperParams) -> GripperParams:
  for fld in pytree_io.array_fields(GripperParams) + pytree_io.static_fields(GripperParams):
    pytree_io.check_field(fld.name, getattr(p, fld.name), fld.metadata)
  if np.any(np.asarray(p.q_min) >= np.asarray(p.q_max)):
    raise InputError(f"parameter 'q_min': {np.asarray(p.q_min).tolist()} must lie below q_max {np.asarray(p.q_max).tolist()}")
  opening = max_opening(p)
  if 2 * float(p.object_radius) >= opening:
    raise InputError(f"parameter 'object_radius': a {2e3 * float(p.object_radius):.0f} mm object is wider than the "
                     f"{1e3 * opening:.0f} mm opening of the fully opened fingers")
  if not p.timestep <= p.control_period:
    raise InputError(f"parameter 'timestep': {p.timestep!r} s must not exceed control_period {p.control_period!r} s")
  return p


def max_opening(p: GripperParams) -> float:
  """Gap between the fingertips' inner faces with both joints 1 at q_min (m)."""
  return float(p.L0) - float(p.width) + 2 * (float(p.L1) + float(p.L2)) * np.sin(-float(p.q_min[0]))


def load(path: str) -> GripperParams:
  """Reads and validates a parameter file written by `save`."""
  return validate(pytree_io.load_file(GripperParams, path, "gripper", bases=BASES))


def calibrated() -> GripperParams:
  """The set `tendonsim sysid --target paper` fitted to the thesis's figures (shipped in data/)."""
  return load(os.path.join(os.path.dirname(__file__), "data", "calibrated.json"))


BASES = {"design": design, "calibrated": calibrated}  # the sets a parameter file may name as its "base"


def to_json(p: GripperParams) -> str:
  return pytree_io.file_text("gripper", GripperParams, p)


def save(p: GripperParams, path: str, overwrite: bool = False) -> None:
  pytree_io.write_atomic(path, to_json(validate(p)), overwrite=overwrite)
