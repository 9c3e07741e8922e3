"""The documents' reported figures, the one place they are written: what `reproduce` compares against and what
`sysid --target paper` fits to.

Tensegrity: the joint paper (§3.1-3.3, Figs. 5-8). Gripper: the gripper thesis (§VI, Exp. 1-5, Table 7.1).
"""

TENSEGRITY = {
    "T1": {3.0: 0.2873, 12.0: 0.3554},  # N/mm joint stiffness at tendon tension N, paper §3.1
    "T2": 11.0,  # Hz, -3 dB bandwidth, paper Fig. 5
    "T3.mode1": 0.0337,  # N/mm stiffness-control RMSE, feedback mode 1, paper Fig. 7
    "T3.mode2": 0.0156,  # N/mm, mode 2 (with the compensator), paper Fig. 8
    "T3.reduction": 0.537,  # RMSE reduction of mode 2 over mode 1, paper §3.2
    "T3.mode1_range": (0.2510, 0.3021),  # N/mm achieved in mode 1, paper §3.2
    "T4": 6.0,  # N, upper bound on the contact force the paper keeps, §3.2
    "T5.rigid_over_joint": 0.435,  # rigid free-drive peak force over the joint's, minus 1, paper §3.3
    "T5.joint": 7.24,  # N, the joint's peak contact force, paper §3.3
    "Fig9.rc": 4.45,  # N, peak contact force of the rigidly held probe over the scan, paper Fig. 9c
    "Fig9.joint": 3.20,  # N, upper bound of the joint's peaks, open and closed loop, paper §3.3
}

GRIPPER = {
    "G1.k1": (0.46, 1.39), "G1.k2": (0.25, 0.72),  # N m/rad joint stiffness at 10 and 110 N, thesis §VI
    "G1.ratio": (1.84, 1.93),  # k1/k2, thesis §VI
    "G3": {20.0: (0.72, 0.61, 0.54), 90.0: (0.95, 0.92, 0.90)},  # tension efficiency at positions 2-4, Exp. 2
    "G4.force": 10.0,  # N, pinch force the simulation holds, Exp. 4
    "G4.force_prototype": 7.08,  # N, the prototype's pinch force at the 10 N setpoint, Exp. 4
    "G4.change_rel": 0.092,  # prototype's contact-force change while stiffening (+-9.2 %), Exp. 4
    "G4.k_factor": 3.0,  # joint-2 stiffness factor over the co-contraction ramp, Exp. 4
    "G4.q2_dev": 0.025,  # rad, joint-2 deviation bound while stiffening, Exp. 4
    "G2.k2": (0.02, 0.48),  # N m/rad, the prototype's joint-2 stiffness range, Exp. 3
    "G2.k2_err": 0.617,  # mean simulation-vs-prototype error of k2 (0.284 N m/rad, 61.7 %), Exp. 3
    "G5.mass": 0.4,  # kg, heaviest object the prototype held, Exp. 5 / Table 7.1
    "G6.slow": 5.0, "G6.fast": 10.0, "G6.mean": 3.0,  # deg, q2 remote-sensing error, Exp. 1 (prototype)
}


def rel_diff(sim, paper):
  """(sim - paper) / paper, None where either is missing."""
  if paper is None or sim is None:
    return None
  return (sim - paper) / paper
