"""Parameters of the tensegrity joint: one typed pytree, SI units throughout.

The joint paper gives the outer diameter (70 mm), the length (74 mm), the
joint mass (180 g), the weight of probe plus joint (~3.5 N), three actuation
tendons 120 deg apart, a short 1.2 mm braided-steel central tendon and a
+-20 deg bending range. Every other number below is a named parameter whose
default is argued in its comment from the hardware the paper names; these are
what system identification fits. None is tuned to the paper's figures.

Frames: the base frame B has its origin at the centre of the proximal plate's
underside and its z axis along the joint, proximal -> distal. The distal frame
D has its origin at the centre of the distal top plate; at the reference pose
it is B shifted by `outer_length` along z.
"""

import math
import os

import numpy as np
from flax import struct

from tendonsim import pytree_io
from tendonsim.errors import InputError
from tendonsim.pytree_io import param


@struct.dataclass
class JointParams:
  """Tensegrity joint parameters (see the module docstring for the frames)."""

  # --- geometry (paper §2, Fig. 2-3) ---
  outer_diameter: np.ndarray = param("m", 0.0, lo_open=True, limit=0.5)  # paper: 70 mm; <= 0.5 m: a hand-held probe joint, not a limb
  r_proximal: np.ndarray = param("m", 0.0, lo_open=True, limit=0.25)  # radius of pathway holes Ap,Bp,Cp: 5 mm in from the 35 mm rim; <= 0.25 m, inside the largest rim
  z_holes: np.ndarray = param("m", 0.0, limit=0.5)  # height of the holes = top of the proximal plate (5 mm printed plate); <= 0.5 m, the joint's scale
  z_apex: np.ndarray = param("m", 0.0, lo_open=True, limit=0.5)  # height of the apex P on the proximal column; <= 0.5 m, the joint's scale
  column_radius: np.ndarray = param("m", 0.0, lo_open=True, limit=0.25)  # proximal column radius (12 mm printed post); <= 0.25 m, inside the largest rim
  r_distal: np.ndarray = param("m", 0.0, lo_open=True, limit=0.25)  # radius of fixations Ad,Bd,Cd (same rim inset as the holes); <= 0.25 m, inside the largest rim
  d_fix: np.ndarray = param("m", 0.0, lo_open=True, limit=0.5)  # fixations' depth below the distal top plate (legs reaching below P, so tension adds stiffness); <= 0.5 m, the joint's scale
  d_q: np.ndarray = param("m", 0.0, lo_open=True, limit=0.5)  # Q's depth below the distal top plate (chosen so base-to-top is the paper's 74 mm); <= 0.5 m, the joint's scale
  plate_thickness: np.ndarray = param("m", 0.0, lo_open=True, limit=0.1)  # distal top plate, 4 mm printed; <= 0.1 m: a plate, not a block
  tendon_angles: np.ndarray = param("rad", shape=(3,), limit=(-2 * math.pi, 2 * math.pi))  # azimuths of tendons 1..3: 120 deg apart (paper §2); within one turn either way
  holder_offset: np.ndarray = param("m", 0.0, limit=0.5)  # probe-holder point tracked by the EM sensor, above the top plate; <= 0.5 m, the joint's scale
  max_bend: np.ndarray = param("rad", 0.0, math.pi / 2, lo_open=True)  # paper §3.2: +-20 deg without collision

  # --- mass (paper §2: joint 180 g; probe + joint ~3.5 N) ---
  distal_mass: np.ndarray = param("kg", 0.0, lo_open=True, limit=10.0)  # distal plate + legs (25 g printed), IMU (5 g), 3 hinges and sensors (10 g); <= 10 kg: a printed frame a hand-held probe carries
  probe_mass: np.ndarray = param("kg", 0.0, limit=10.0)  # probe + holder: 3.5 N / g - 0.180 kg = 0.177 kg; <= 10 kg: a hand-held probe
  probe_com: np.ndarray = param("m", limit=(-1.0, 1.0))  # probe + holder COM above the top plate (holder 20 mm, probe half-length beyond); within 1 m: a hand-held probe
  probe_length: np.ndarray = param("m", 0.0, lo_open=True, limit=1.0)  # KOSMOS Torso-One ~150 mm, modelled as a rod for inertia; <= 1 m: a hand-held probe
  gravity: np.ndarray = param("m/s^2", shape=(3,), limit=(-100.0, 100.0))  # in the base frame; default probe pointing down (ultrasound pose); within 10 g per axis: any pose on Earth, with margin for a robot arm's < 2 g

  # --- stiffness modulators and actuation tendons (paper §2.1, Fig. 2b-c) ---
  spring_k: np.ndarray = param("N/m", 0.0, lo_open=True, shape=(3,), limit=1e6)  # compression spring reaching the paper's 12 N within 15 mm; <= 1e6 N/m: a steel bar, no longer a spring
  spring_travel: np.ndarray = param("m", 0.0, lo_open=True, shape=(3,), limit=0.5)  # compression before the spring goes solid (25 mm on the guide shaft); <= 0.5 m, the joint's scale
  spring_preload: np.ndarray = param("m", shape=(3,), limit=(-0.5, 0.5))  # take-up (spring compression + cable stretch) at slider 0 and reference tendon length: ~1.3 N; within 0.5 m, the joint's scale
  cable_k: np.ndarray = param("N/m", 0.0, lo_open=True, shape=(3,), limit=1e9)  # EA/l of ~0.5 m of 0.5 mm braided line through the sheath (EA ~2 kN); <= 1e9 N/m: 1 mm steel wire 20 mm long; a 0.5 m line is softer
  tendon_damping: np.ndarray = param("N s/m", 0.0, shape=(3,), limit=1e4)  # ~5 % of critical for the tendon-probe mode; <= 1e4 N s/m, ~1000x critical for the probe mode
  angular_damping: np.ndarray = param("N m s/rad", 0.0, limit=10.0)  # structural + air damping of the distal frame's rotation, ~10 % of critical on the yaw mode; <= 10 N m s/rad, ~1e4x critical on the yaw mode
  slack_width: np.ndarray = param("m", 0.0, lo_open=True, limit=0.01)  # smoothing width of slack and spring-solid onsets; <= 10 mm: wider smoothing than the 15 mm spring travel to 12 N blurs the law
  locked: np.ndarray = param("1", 0.0, 1.0, shape=(3,))  # clamping-plate lock: 1 bypasses the spring (paper Fig. 2c)
  lock_compression: np.ndarray = param("m", 0.0, shape=(3,), limit=0.5)  # spring compression frozen by the lock; <= 0.5 m, the joint's scale

  # --- central tendon P-Q (paper §2, §3.2) ---
  central_length: np.ndarray = param("m", 0.0, lo_open=True, limit=0.5)  # rest length: "short"; 8 mm; <= 0.5 m, the joint's scale
  central_k: np.ndarray = param("N/m", 0.0, lo_open=True, limit=1e9)  # crimp/anchor compliance of the 1.2 mm rope assembly; bare rope EA/l ~ 8e6; <= 1e9 N/m: the bare rope's EA/l is 8e6
  central_damping: np.ndarray = param("N s/m", 0.0, limit=1e5)  # ~5 % of critical for the axial mode; <= 1e5 N s/m, ~1000x critical for the axial mode
  central_bend: np.ndarray = param("N m/rad", 0.0, limit=100.0)  # 7x7 strand, 49 wires of 0.13 mm bending alone, EI/l ~ 0.02; 0 = ideal tendon; <= 100 N m/rad: a solid 12 mm steel rod 8 mm long, far above any rope
  central_slack_width: np.ndarray = param("m", 0.0, lo_open=True, limit=0.01)  # smoothing width of the central tendon's slack onset; <= 10 mm, the central tendon's length scale

  # --- friction in the sheaths and proximal holes (paper §2.1, §3.1) ---
  mu_sheath: np.ndarray = param("1", 0.0, shape=(3,), limit=2.0)  # PTFE-lined sheath on braided line, 0.05-0.15; <= 2: rubber on rough surfaces is the highest dry friction
  wrap_sheath: np.ndarray = param("rad", 0.0, shape=(3,), limit=20 * math.pi)  # total bend of the sheath route to the motor pack: 90 deg; <= 10 turns of sheath
  mu_hole: np.ndarray = param("1", 0.0, shape=(3,), limit=2.0)  # line over the edge of a printed hole, ~0.15; <= 2: rubber on rough surfaces is the highest dry friction
  stiction_ratio: np.ndarray = param("1", 1.0, limit=10.0)  # static/kinetic friction ratio (Stribeck peak); <= 10x the kinetic friction, beyond any measured Stribeck peak
  friction_velocity: np.ndarray = param("m/s", 0.0, lo_open=True, limit=1.0)  # width of the smooth sign of sliding velocity; <= 1 m/s, 10x the fastest tendon slide
  stribeck_velocity: np.ndarray = param("m/s", 0.0, lo_open=True, limit=1.0)  # decay velocity of the stiction excess; <= 1 m/s, 10x the fastest tendon slide
  hinge_friction: np.ndarray = param("1", 0.0, 1.0, shape=(4,))  # pressure-hinge pivot friction, relative to the reading
  hinge_rate: np.ndarray = param("N/s", 0.0, lo_open=True, limit=1e4)  # tension rate that saturates the hinge friction's sign; <= 1e4 N/s: 12 N in ~1 ms

  # --- motors (remote, position-servoed; paper §2.1) ---
  motor_bandwidth: np.ndarray = param("Hz", 0.0, lo_open=True, limit=1e3)  # small geared DC servo, ~20 Hz small-signal position bandwidth; <= 1 kHz: beyond it a servo is instantaneous at the 0.5 ms step's Nyquist rate
  motor_travel: np.ndarray = param("m", 0.0, lo_open=True, limit=0.5)  # slider stroke either side of zero; <= 0.5 m, the joint's scale

  # --- sensors (paper §2.1-2.2) ---
  lever_ratio: np.ndarray = param("1", 0.0, lo_open=True, shape=(4,), limit=100.0)  # pressure-hinge leverage: sensor force / tension; <= 100: a lever in a 70 mm joint
  tension_cal_error: np.ndarray = param("1", -0.5, 0.5, shape=(4,))  # one-off calibration error of the lever ratio
  tension_noise: np.ndarray = param("N", 0.0, limit=100.0)  # DYHW-108 load cell, ~0.03 % FS of 5 kg through the lever; <= 100 N, 8x the full 12 N range
  tension_resolution: np.ndarray = param("N", 0.0, limit=100.0)  # ADC step referred to the tendon; <= 100 N, 8x the full 12 N range
  imu_noise: np.ndarray = param("rad", 0.0, limit=1.0)  # HFI-A9 static attitude noise, ~0.05 deg; <= 1 rad, beyond the +-20 deg range
  imu_bias: np.ndarray = param("rad", shape=(3,), limit=(-math.pi, math.pi))  # attitude bias after mounting; within half a turn
  em_noise: np.ndarray = param("m", 0.0, limit=1.0)  # NDI Aurora 6-DoF sensor, 0.48 mm RMS; <= 1 m, beyond the joint's scale
  encoder_resolution: np.ndarray = param("m", 0.0, limit=0.1)  # 4096-count encoder on a 5 mm spool; <= 0.1 m: 3x the slider's travel

  # --- simulation (static: changing it recompiles) ---
  timestep: float = pytree_io.static_param(5e-4, "s", 1e-5, 0.004)  # Euler is stable with the 1e5 N/m central tendon to ~4 ms; >= 10 us: the protocols' seconds are then 1e5+ steps, beyond a reverse-mode tape's memory

  @property
  def outer_length(self):
    """Base to distal top plate at the reference pose (the paper's 74 mm)."""
    return self.z_apex - self.central_length + self.d_q


def design() -> JointParams:
  """The design set: the paper's numbers and the argued defaults above."""
  f = lambda x: np.asarray(x, dtype=np.float64)
  three = lambda x: np.full(3, x, dtype=np.float64)
  p = JointParams(
      outer_diameter=f(0.070), r_proximal=f(0.030), z_holes=f(0.005), z_apex=f(0.052),
      column_radius=f(0.006), r_distal=f(0.030), d_fix=f(0.036), d_q=f(0.030),
      plate_thickness=f(0.004), tendon_angles=np.deg2rad([90.0, 210.0, 330.0]),
      holder_offset=f(0.020), max_bend=f(np.deg2rad(20.0)),
      distal_mass=f(0.040), probe_mass=f(3.5 / 9.81 - 0.180), probe_com=f(0.060),
      probe_length=f(0.150), gravity=f([0.0, 0.0, 9.81]),
      spring_k=three(800.0), spring_travel=three(0.025), spring_preload=three(0.002),
      cable_k=three(4000.0), tendon_damping=three(1.0), angular_damping=f(5e-4), slack_width=f(1e-5),
      locked=three(0.0), lock_compression=three(0.0),
      central_length=f(0.008), central_k=f(1e5), central_damping=f(15.0),
      central_bend=f(0.02), central_slack_width=f(1e-6),
      mu_sheath=three(0.10), wrap_sheath=three(np.pi / 2), mu_hole=three(0.15),
      stiction_ratio=f(1.3), friction_velocity=f(1e-3), stribeck_velocity=f(2e-3),
      hinge_friction=np.full(4, 0.02), hinge_rate=f(1.0),
      motor_bandwidth=f(20.0), motor_travel=f(0.030),
      lever_ratio=np.full(4, 2.0), tension_cal_error=np.zeros(4), tension_noise=f(0.03),
      tension_resolution=f(0.005), imu_noise=f(np.deg2rad(0.05)), imu_bias=np.zeros(3),
      em_noise=f(0.00048), encoder_resolution=f(2 * np.pi * 0.005 / 4096),
  )
  validate(p)
  return p


def ideal(p: JointParams) -> JointParams:
  """The same joint with ideal sensors, no friction and an ideal central tendon."""
  z3, z4 = np.zeros(3), np.zeros(4)
  return p.replace(mu_sheath=z3, mu_hole=z3, hinge_friction=z4, central_bend=np.float64(0.0),
                   tension_cal_error=z4, tension_noise=np.float64(0.0), tension_resolution=np.float64(0.0),
                   imu_noise=np.float64(0.0), imu_bias=z3, em_noise=np.float64(0.0),
                   encoder_resolution=np.float64(0.0))


def validate(p: JointParams) -> JointParams:
  """Checks bounds (field by field) and that the frames never collide."""
  for f in pytree_io.array_fields(JointParams) + pytree_io.static_fields(JointParams):
    pytree_io.check_field(f.name, getattr(p, f.name), f.metadata)
  rim = 0.5 * float(p.outer_diameter)
  for name in ("r_proximal", "r_distal"):
    if float(getattr(p, name)) >= rim:
      raise InputError(f"parameter '{name}': {float(getattr(p, name))} m lies outside the {rim} m rim")
  if float(p.z_apex) <= float(p.z_holes):
    raise InputError(f"parameter 'z_apex': apex P at {float(p.z_apex)} m must stand above the holes at {float(p.z_holes)} m")
  if float(p.d_q) - float(p.central_length) - float(p.plate_thickness) <= 0.0:
    raise InputError(f"parameter 'd_q': {float(p.d_q)} m leaves no room for the apex P under the distal plate "
                     f"(needs > central_length + plate_thickness = {float(p.central_length + p.plate_thickness)} m)")
  gap = clearance(p)
  if gap["plate_gap"] <= 0.0:
    raise InputError(f"parameter 'd_fix': the distal fixations hit the proximal plate at {math.degrees(float(p.max_bend)):.0f} deg "
                     f"bending (gap {gap['plate_gap'] * 1e3:.2f} mm)")
  if gap["column_gap"] <= 0.0:
    raise InputError(f"parameter 'r_distal': the distal legs hit the proximal column at {math.degrees(float(p.max_bend)):.0f} deg "
                     f"bending (gap {gap['column_gap'] * 1e3:.2f} mm)")
  return p


def clearance(p: JointParams) -> dict[str, float]:
  """Smallest frame-to-frame gaps over bends of +-max_bend about P (rigid swing, paper §3.1)."""
  z_top = float(p.outer_length)
  apex = np.array([0.0, 0.0, float(p.z_apex)])
  plate_gap, column_gap = np.inf, np.inf
  for th in (-float(p.max_bend), float(p.max_bend)):
    for axis in (0, 1):
      c, s = math.cos(th), math.sin(th)
      rot = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) if axis == 0 else np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
      for a in np.asarray(p.tendon_angles):
        for depth in np.linspace(0.0, float(p.d_fix), 9):  # along each leg, top plate -> fixation
          x = np.array([float(p.r_distal) * math.cos(a), float(p.r_distal) * math.sin(a), z_top - depth])
          y = apex + rot @ (x - apex)
          plate_gap = min(plate_gap, y[2] - float(p.z_holes))
          if y[2] < float(p.z_apex):
            column_gap = min(column_gap, math.hypot(y[0], y[1]) - float(p.column_radius))
  return {"plate_gap": float(plate_gap), "column_gap": float(column_gap)}


def load(path: str) -> JointParams:
  """Reads and validates a parameter file written by `save`."""
  return validate(pytree_io.load_file(JointParams, path, "tensegrity", bases=BASES))


def calibrated() -> JointParams:
  """The set `tendonsim sysid --target paper` fitted to the paper's figures (shipped in data/)."""
  return load(os.path.join(os.path.dirname(__file__), "data", "calibrated.json"))


BASES = {"design": design, "calibrated": calibrated}  # the sets a parameter file may name as its "base"


def save(p: JointParams, path: str, overwrite: bool = False) -> None:
  """Writes p as JSON, atomically; an existing file is kept unless overwrite."""
  pytree_io.write_atomic(path, to_json(validate(p)), overwrite=overwrite)


def to_json(p: JointParams) -> str:
  return pytree_io.file_text("tensegrity", JointParams, p)
