"""The joint paper's closed-loop figures T3-T5 (`tendonsim reproduce`): train the two maps, run the stiffness
controller (`jaxtensegrity.experiments`), assemble the figures against the paper's values."""

import time

from jaxtensegrity import experiments
from jaxtensegrity.params import JointParams
from tendonsim.learn import setup as learn_setup
from tendonsim.learn import tensegrity as learn_tensegrity
from tendonsim import targets

PAPER = targets.TENSEGRITY


def t3_run(p: JointParams, seed: int, settings: learn_tensegrity.TrainSettings = learn_tensegrity.TrainSettings(), pose_inputs: str = "imu",
           progress=None, out_dir: str | None = None):
  """The two maps trained on p, then T3 in both feedback modes and T4. Returns (figures, raw, timings, the loop's
  setup). The maps' checkpoints go under out_dir (None: not saved)."""
  timings, raw = {}, {}
  t0 = time.perf_counter()
  pose, comp, pose_rep, comp_rep = learn_setup.train_maps(p, seed, settings, pose_inputs=pose_inputs, progress=progress)
  if out_dir is not None:
    learn_setup.save_maps(out_dir, settings.epochs, pose, comp, pose_rep, comp_rep)
  timings["T3.training"] = time.perf_counter() - t0
  raw["pose_map"], raw["compensator"] = pose_rep, comp_rep

  t0 = time.perf_counter()
  # the controller's stiffness model comes from T1 on the same joint, as in the paper
  setup = learn_setup.control_setup(p, pose, comp)
  raw["T3"] = {**experiments.run_t3(setup, seed), "r_distal_m": float(p.r_distal)}
  timings["T3"] = time.perf_counter() - t0
  return _t3_figures(raw["T3"], float(setup.gains.ki)), raw, timings, setup


def t3_seeds(p: JointParams, seeds, settings: learn_tensegrity.TrainSettings = learn_tensegrity.TrainSettings(), pose_inputs: str = "imu",
             progress=None) -> dict:
  """T3 over several seeds, each training its own pair of maps and drawing its own sensor noise (`t3_run`): per
  seed both modes' RMSE (N/mm) and the reduction; per figure the median, quartiles and range over the seeds; the
  process CPU seconds and the wall seconds."""
  cpu, wall, per = time.process_time(), time.perf_counter(), []
  for s in seeds:
    rows, _, _, _ = t3_run(p, int(s), settings, pose_inputs, progress)
    per.append({"seed": int(s), **{f["id"]: f["sim"] for f in rows if f["id"] in ("T3.mode1", "T3.mode2", "T3.reduction")}})
  return {"seeds": per, "stats": seed_stats(per), "cpu_s": time.process_time() - cpu,
          "wall_s": time.perf_counter() - wall, "r_distal_m": float(p.r_distal)}


def seed_stats(per: list) -> dict:
  """Per T3 figure (T3.mode1, T3.mode2, T3.reduction) over the seeds' rows ([{figure id: value}]): median,
  quartiles (linear interpolation), range and the number of seeds."""
  import numpy as np
  stats = {}
  for k in ("T3.mode1", "T3.mode2", "T3.reduction"):
    v = np.asarray([r[k] for r in per], dtype=float)
    q25, q50, q75 = np.percentile(v, [25, 50, 75])
    stats[k] = {"median": float(q50), "q25": float(q25), "q75": float(q75), "min": float(v.min()),
                "max": float(v.max()), "n": int(v.size)}
  return stats


def run(p: JointParams, seed: int, out_dir: str | None = None, settings: learn_tensegrity.TrainSettings = learn_tensegrity.TrainSettings(),
        pose_inputs: str = "imu", progress=None):
  """Returns (figures, raw, timings). The maps' checkpoints go under out_dir (None: not saved).
  pose_inputs, progress: see `learn.setup.train_maps`."""
  figures, raw, timings, setup = t3_run(p, seed, settings, pose_inputs, progress, out_dir)

  t0 = time.perf_counter()
  raw["T5"] = experiments.run_t5(setup, seed + 1)
  figures += t5_figures(raw["T5"])
  timings["T5"] = time.perf_counter() - t0

  t0 = time.perf_counter()
  raw["Fig9"] = experiments.run_fig9(setup, seed + 2)
  figures += _fig9_figures(raw["Fig9"])
  timings["Fig9"] = time.perf_counter() - t0
  return figures, raw, timings


def _t3_figures(t3: dict, ki: float) -> list:
  """T3's rows (both modes' RMSE, the reduction, time at a limit, the rise, the estimate's bias) and T4's."""
  rmse, per_target, reduction = t3["rmse"], t3["per_target"], t3["reduction"]
  figures = []
  params = {"disturbance": "0-8 mm at 0.25 Hz along T1's push direction, bilateral arm coupling 2e4 N/m",
            "targets_N_per_mm": t3["targets"], "segment_s": experiments.T3_SEGMENT, "preload_N": experiments.T3_PRELOAD,
            "control": "20 Hz sensing, 4 s (one-breath) window for Eq. (1), 2 Hz command bandwidth, integral gain "
                       f"{ki:g} N/(N/m)/s",
            "ground_truth": "least-squares slope of the arm's force over displacement in each cycle's first half"}
  for i, name in enumerate(("mode1", "mode2")):
    figures.append({"id": f"T3.{name}", "quantity": f"stiffness-control RMSE over the 12 cycles, feedback mode {i + 1}",
                    "units": "N/mm", "paper": PAPER[f"T3.{name}"], "sim": float(rmse[i]),
                    "rel_diff": targets.rel_diff(float(rmse[i]), PAPER[f"T3.{name}"]), "params": params,
                    "note": "achieved per target: " + ", ".join(f"{v:.4f}" for v in per_target[i])})
  figures.append({"id": "T3.reduction", "quantity": "RMSE reduction of mode 2 over mode 1", "units": "1",
                  "paper": PAPER["T3.reduction"], "sim": reduction, "rel_diff": targets.rel_diff(reduction, PAPER["T3.reduction"]),
                  "params": {}, "note": ""})
  fn = experiments.t3_function(t3)
  lo1, hi1 = PAPER["T3.mode1_range"]
  for i in range(2):
    figures.append({"id": f"T3.limit.mode{i + 1}", "quantity": f"time at a tension limit, T3's second half, mode {i + 1}",
                    "units": "1", "paper": None, "sim": fn["at_limit"][i], "rel_diff": None, "params": {},
                    "note": f"within 0.3 N of {t3['tension_limits_N'][0]:g} or {t3['tension_limits_N'][1]:.3g} N"})
    figures.append({"id": f"T3.rise.mode{i + 1}", "quantity": f"achieved stiffness's slope over the targets, mode {i + 1}",
                    "units": "1", "paper": None, "sim": fn["rise"][i], "rel_diff": None, "params": {},
                    "note": "least squares over the four targets' achieved stiffness (1: rises as the target does); "
                            f"the paper's mode 1: {lo1:.4f} -> {hi1:.4f} N/mm over the targets, "
                            f"{(hi1 - lo1) / (t3['targets'][-1] - t3['targets'][0]):.2f}"})
    figures.append({"id": f"T3.estimate.mode{i + 1}", "quantity": f"|K^ / K_true - 1|, T3's second half, mode {i + 1}",
                    "units": "1", "paper": None, "sim": abs(fn["k_hat_rel"][i]), "rel_diff": None, "params": {},
                    "note": f"K^ {t3['k_hat_mean_last_half'][i]:.4f} against the window's true "
                            f"{t3['k_true_mean_last_half'][i]:.4f} N/mm ({100 * fn['k_hat_rel'][i]:+.1f} %)"})
  fmax = float(max(t3["max_force"]))
  figures.append({"id": "T4", "quantity": "largest contact force over the T3 run (both modes)", "units": "N",
                  "paper": PAPER["T4"], "sim": fmax, "rel_diff": targets.rel_diff(fmax, PAPER["T4"]), "params": {},
                  "note": "paper: stays below 6 N; " + ("met" if fmax < PAPER["T4"] else "NOT met")})

  return figures


def t5_figures(t5: dict) -> list:
  """T5's rows: the rigid peak over the joint's, and each peak."""
  figures = []
  joint, rigid = t5["joint_peak_N"], t5["rigid_peak_N"]
  ratio = rigid / joint - 1.0
  figures.append({"id": "T5", "quantity": "rigid free-drive peak contact force over the joint's", "units": "1",
                  "paper": PAPER["T5.rigid_over_joint"], "sim": ratio, "rel_diff": targets.rel_diff(ratio, PAPER["T5.rigid_over_joint"]),
                  "params": t5["setup"],
                  "note": f"peaks at the physics rate: joint {joint:.2f} N, rigid {rigid:.2f} N (paper: joint 7.24 N, "
                          "rigid 10.39 N, with a scanning preload the paper does not give; here the pulse force alone); "
                          f"the free-drive arm's apparent mass fitted ({t5['setup']['arm_mass']:g} kg, damping "
                          f"{t5['setup']['arm_damping']:g} N s/m)"})
  rigid_paper = PAPER["T5.joint"] * (1.0 + PAPER["T5.rigid_over_joint"])  # paper §3.3: 43.5 % above 7.24 N
  for fid, what, sim, paper in (("T5.joint_peak", "through the joint (closed loop at 0.30 N/mm)", joint, PAPER["T5.joint"]),
                                ("T5.rigid_peak", "rigid probe on the free-drive arm", rigid, rigid_paper)):
    figures.append({"id": fid, "quantity": f"peak contact force of the balloon pulse, {what}", "units": "N",
                    "paper": paper, "sim": sim, "rel_diff": targets.rel_diff(sim, paper), "params": {},
                    "note": "read at the physics rate; the paper's peaks include a scanning preload it does not give, "
                            "here the pulse force alone"})
  return figures


def _fig9_figures(f9: dict) -> list:
  """Fig. 9's rows: the scan's peak contact force held rigid, open loop and closed loop."""
  figures = []
  scan = {k: f9["setup"][k] for k in ("tissue_k", "tissue_c", "contact_force", "rise", "frequency")}
  for key, name, paper, what in (("rc", "RC", PAPER["Fig9.rc"], "probe rigidly held (the rise is fitted to it)"),
                                 ("ol", "OL", PAPER["Fig9.joint"], "joint, open loop at 0.30 N/mm"),
                                 ("cl", "CL", PAPER["Fig9.joint"], "joint, closed loop at 0.30 N/mm")):
    v = f9[f"{key}_peak_N"]
    figures.append({"id": f"Fig9.{key}", "quantity": f"peak contact force over the 0.25 Hz scan, {what}",
                    "units": "N", "paper": paper, "sim": v, "rel_diff": targets.rel_diff(v, paper), "params": scan,
                    "note": (f"paper {name} max 4.45 N" if key == "rc" else f"paper: {name} below 3.20 N; "
                             + ("met" if v < paper and v < f9["rc_peak_N"] else "NOT met"))})
  return figures
