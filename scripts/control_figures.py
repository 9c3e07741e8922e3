"""T3-T5 for `tendonsim reproduce`: train the two maps, run the stiffness controller, assemble figures."""

import os
import time

import jax
import numpy as np

from jaxtensegrity import model, protocols, stiffness_tests as st
from jaxtensegrity.params import JointParams
from learn import checkpoint
from learn import tensegrity as lt

PAPER = {
    "T3.mode1": 0.0337,  # N/mm RMSE, paper Fig. 7
    "T3.mode2": 0.0156,  # N/mm RMSE, paper Fig. 8
    "T3.reduction": 0.537,  # paper §3.2
    "T3.mode1_range": (0.2510, 0.3021),  # N/mm achieved, paper §3.2
    "T4": 6.0,  # N, upper bound the paper keeps
    "T5.rigid_over_joint": 0.435,  # paper §3.3
    "T5.joint": 7.24,  # N, paper §3.3
}


def _rel(sim, paper):
  return None if paper is None else (sim - paper) / paper


def train_maps(p: JointParams, seed: int, settings: lt.TrainSettings, out_dir: str | None, progress,
               pose_inputs: str = "imu"):
  """Pose map, then compensator (whose data need the pose map); checkpoints under out_dir/models.
  pose_inputs: "imu" (the paper's z = g(R)) or "imu+tension" (`learn.tensegrity.train_pose_map`)."""
  bar = progress(total=settings.epochs, desc="pose map g(R)" if pose_inputs == "imu" else "pose map g(R, F_t)",
                 unit="epoch")
  pose, pose_rep = lt.train_pose_map(p, seed, settings, inputs=pose_inputs, progress=lambda e, tl, vl: (
      bar.set_postfix(loss=f"{tl:.3g}"), bar.update(1)))
  bar.close()
  bar = progress(total=settings.epochs, desc="compensator h(L, F_t, F^)", unit="epoch")
  comp, comp_rep = lt.train_compensator(p, p, pose, seed, settings, progress=lambda e, tl, vl: (
      bar.set_postfix(loss=f"{tl:.3g}"), bar.update(1)))
  bar.close()
  if out_dir is not None:
    checkpoint.save(os.path.join(out_dir, "pose_map"), settings.epochs, pose, pose.config, {"report": pose_rep})
    checkpoint.save(os.path.join(out_dir, "compensator"), settings.epochs, comp, comp.config, {"report": comp_rep})
  return pose, comp, pose_rep, comp_rep


def run(p: JointParams, seed: int, progress, out_dir: str | None = None,
        settings: lt.TrainSettings = lt.TrainSettings(), pose_inputs: str = "imu"):
  """Returns (figures, raw, timings). pose_inputs: see `train_maps`."""
  timings, raw, figures = {}, {}, []
  t0 = time.perf_counter()
  pose, comp, pose_rep, comp_rep = train_maps(p, seed, settings, out_dir, progress, pose_inputs)
  timings["T3.training"] = time.perf_counter() - t0
  raw["pose_map"], raw["compensator"] = pose_rep, comp_rep

  t0 = time.perf_counter()
  nets, pose_fn, comp_fn = lt.estimator_fns(pose, comp)
  m = model.put_model(p)
  t1 = protocols.t1(p)  # the controller's stiffness model comes from T1 on the same joint, as in the paper
  sm = st.stiffness_model(p, t1.stiffness, t1.tensions)
  bar = progress(total=2, desc="T3 closed loop, modes 1 and 2", unit="mode")
  r = jax.jit(lambda key, n: st.t3(p, p, m, sm, key, n, pose_fn, comp_fn))(jax.random.PRNGKey(seed), nets)
  bar.update(2)
  bar.close()
  rmse = np.asarray(r.rmse) / 1e3
  per_target = np.asarray(r.target_stiffness) / 1e3
  cycles = np.asarray(r.cycle_stiffness) / 1e3
  rec = jax.tree.map(np.asarray, r.record)
  reduction = float(1.0 - rmse[1] / rmse[0])
  raw["T3"] = {"targets": [t / 1e3 for t in st.T3_TARGETS], "rmse": rmse.tolist(), "per_target": per_target.tolist(),
               "cycles": cycles.tolist(), "cycle_target": (np.asarray(r.cycle_target) / 1e3).tolist(),
               "reduction": reduction, "diverged": np.asarray(r.diverged).tolist(),
               "max_force": np.asarray(r.max_force).tolist(),
               "stiffness_model": {"a_N": float(sm.a), "b_N_per_N_per_mm": float(sm.b) * 1e3},
               "tension_limits_N": [float(sm.t_min), float(sm.t_max)],
               "t": rec.t[0].tolist(), "push_mm": (rec.push[0] * 1e3).tolist(),
               "force": rec.force.tolist(), "k_hat": (rec.k_hat / 1e3).tolist(), "trust": rec.trust.tolist(),
               "tension_cmd": rec.tension_cmd.tolist(), "tension": rec.tension[:, :, :3].mean(axis=2).tolist(),
               "pose_error_max_mm": (rec.z_err.max(axis=1) * 1e3).tolist(),
               "k_hat_mean_last_half": [float(np.mean(rec.k_hat[i, len(rec.t[0]) // 2:]) / 1e3) for i in range(2)]}
  timings["T3"] = time.perf_counter() - t0
  params = {"disturbance": "0-8 mm at 0.25 Hz along T1's push direction, bilateral arm coupling 2e4 N/m",
            "targets_N_per_mm": raw["T3"]["targets"], "segment_s": st.T3_SEGMENT, "preload_N": st.T3_PRELOAD,
            "control": "20 Hz sensing, 2 s window for Eq. (1), 2 Hz command bandwidth, integral gain 0.03 N/(N/m)/s",
            "ground_truth": "least-squares slope of the arm's force over displacement in each cycle's first half"}
  for i, name in enumerate(("mode1", "mode2")):
    figures.append({"id": f"T3.{name}", "quantity": f"stiffness-control RMSE over the 12 cycles, feedback mode {i + 1}",
                    "units": "N/mm", "paper": PAPER[f"T3.{name}"], "sim": float(rmse[i]),
                    "rel_diff": _rel(float(rmse[i]), PAPER[f"T3.{name}"]), "params": params,
                    "note": "achieved per target: " + ", ".join(f"{v:.4f}" for v in per_target[i])})
  figures.append({"id": "T3.reduction", "quantity": "RMSE reduction of mode 2 over mode 1", "units": "1",
                  "paper": PAPER["T3.reduction"], "sim": reduction, "rel_diff": _rel(reduction, PAPER["T3.reduction"]),
                  "params": {}, "note": ""})
  fmax = float(np.max(r.max_force))
  figures.append({"id": "T4", "quantity": "largest contact force over the T3 run (both modes)", "units": "N",
                  "paper": PAPER["T4"], "sim": fmax, "rel_diff": _rel(fmax, PAPER["T4"]), "params": {},
                  "note": "paper: stays below 6 N; " + ("met" if fmax < PAPER["T4"] else "NOT met")})

  t0 = time.perf_counter()
  setup = st.impulse_setup()
  joint, rigid, rec5 = jax.jit(lambda key, n: st.t5(p, p, m, sm, key, n, pose_fn, comp_fn, setup))(
      jax.random.PRNGKey(seed + 1), nets)
  joint, rigid = float(joint), float(rigid)
  raw["T5"] = {"joint_peak_N": joint, "rigid_peak_N": rigid, "t": np.asarray(rec5.t).tolist(),
               "force": np.asarray(rec5.force).tolist(),
               "setup": {k: float(getattr(setup, k)) for k in ("tissue_k", "tissue_c", "height", "width", "time",
                                                              "arm_mass", "arm_damping")}}
  ratio = rigid / joint - 1.0
  figures.append({"id": "T5", "quantity": "rigid free-drive peak contact force over the joint's", "units": "1",
                  "paper": PAPER["T5.rigid_over_joint"], "sim": ratio, "rel_diff": _rel(ratio, PAPER["T5.rigid_over_joint"]),
                  "params": raw["T5"]["setup"],
                  "note": f"peaks: joint {joint:.2f} N, rigid {rigid:.2f} N (paper: joint 7.24 N, with a scanning preload "
                          "the paper does not give; here the pulse force alone)"})
  timings["T5"] = time.perf_counter() - t0
  return figures, raw, timings
