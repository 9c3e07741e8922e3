"""The report's tolerances and verdicts, and the plots that show the documents' values beside the simulator's."""

import numpy as np
import pytest

from jaxgripper import plots
from jaxtensegrity import report as joint_report
from tendonsim import report


def _fig(fid, paper, sim):
  rel = lambda s, q: None if q is None or s is None else (s - q) / q
  rd = [rel(s, q) for s, q in zip(sim, paper)] if isinstance(paper, list) else rel(sim, paper)
  return {"id": fid, "quantity": "q", "units": "u", "paper": paper, "sim": sim, "rel_diff": rd, "params": {},
          "note": ""}


@pytest.mark.parametrize("sim, verdict", [(3.8, "met"), (6.2, "missed"), (None, "missed"), (float("nan"), "missed")])
def test_bound_is_a_bound(sim, verdict):
  g = report.judged(_fig("T4", 6.0, sim))
  assert g["document"] == "< 6" and g["rel_diff"] is None, "T4 shown as the paper's bound, not a relative difference"
  assert g["tolerance"]["kind"] == "max" and g["verdict"] == verdict, (sim, g["verdict"])


def test_relative_tolerance_on_every_given_element():
  inside = report.judged(_fig("T1", [0.2873, None, None, 0.3554], [0.30, 9.0, 9.0, 0.38]))
  assert inside["verdict"] == "met", "elements the paper does not give are not judged"
  outside = report.judged(_fig("T1", [0.2873, None, None, 0.3554], [0.30, 0.4, 0.5, 0.40]))
  assert outside["verdict"] == "missed", "0.40 is 12.5 % above 0.3554, beyond +-10 %"
  assert inside["tolerance"]["text"] == "+-10 %"


def test_absolute_tolerance_and_ranges():
  assert report.judged(_fig("G3.90N", [0.95, 0.92, 0.90], [0.93, 0.90, 0.86]))["verdict"] == "met"
  assert report.judged(_fig("G3.90N", [0.95, 0.92, 0.90], [0.93, 0.90, 0.84]))["verdict"] == "missed"
  assert report.judged(_fig("G1.k2", [0.25, 0.72], [0.26, 0.70]))["verdict"] == "met"
  assert report.judged(_fig("G5.mass", 0.4, None))["verdict"] == "missed", "nothing held misses the 400 g"


def test_table_has_tolerance_and_verdict_columns():
  figs = [_fig("T4", 6.0, 3.8), _fig("T2", 11.0, 14.0), _fig("NEW", 1.0, 1.0)]
  table = report.figure_table(figs)
  head = table.splitlines()[0]
  assert "tolerance" in head and "verdict" in head
  rows = {line.split("|")[1].strip(): line for line in table.splitlines()[2:5]}
  assert "| < 6 |" in rows["T4"] and "| met |" in rows["T4"]
  assert "| +27.3 % |" in rows["T2"] and "| missed |" in rows["T2"], "14 Hz is 27 % above 11 Hz, beyond +-20 %"
  assert "not judged" in rows["NEW"]
  assert "1 met, 1 missed." in table


def test_g5_plot_and_g3_plot(tmp_path):
  g5 = {"outlines": [[[-0.02, 0.0], [-0.025, -0.047], [-0.02, -0.1]], [[0.02, 0.0], [0.025, -0.047], [0.02, -0.1]]],
        "obj": [0.0, -0.095], "radius": 0.025, "grasp_force": 2.5, "masses": [0.1, 0.2, 0.4],
        "held": [True, True, False], "lost_after_s": [float("inf"), float("inf"), 0.2], "heaviest": 0.2}
  plots.g5_grasp(tmp_path / "g5.png", g5)
  along = {t: list(np.linspace(t, 0.85 * t, 8)) for t in (20.0, 90.0)}
  plots.g3_route(tmp_path / "g3.png", {"along": along}, {20.0: (0.72, 0.61, 0.54), 90.0: (0.95, 0.92, 0.90)})
  for name in ("g5.png", "g3.png"):
    assert (tmp_path / name).stat().st_size > 10_000, name


def test_control_text_prints_what_the_run_measured():
  """The T3 and Fig. 9 sentences carry the run's numbers: two runs that differ give different text."""
  def t3(k_hat, cmd):
    return {"tension_limits_N": [1.0, 12.0], "tension_cmd": [[cmd] * 8, [5.0] * 8],
            "per_target": [[0.30, 0.30, 0.32, 0.32], [0.3] * 4], "k_hat_mean_last_half": [k_hat, 0.3],
            "targets": [0.28, 0.30, 0.32, 0.34], "k_true_mean_last_half": [0.3, 0.3]}
  tracking, pinned = joint_report._t3_mode1(t3(0.25, 5.0)), joint_report._t3_mode1(t3(0.40, 12.0))
  assert "K^ 0.250 N/mm against an achieved 0.320 N/mm (-22 %)" in tracking and "limit 0 %" in tracking, tracking
  assert "K^ 0.400" in pinned and "limit 100 %" in pinned and "pinned" in pinned, pinned
  f9 = {"setup": {"tissue_k": 1000.0, "tissue_c": 5.0, "contact_force": 1.0, "rise": 0.00345, "frequency": 0.25},
        "rc_peak_N": 4.45, "ol_peak_N": 2.725, "cl_peak_N": 3.0}
  text = joint_report._fig9_text(f9)[0]
  assert "RC 3.45 N, OL 1.73 N (-50 %), CL 2.00 N (-42 %)" in text, text


def test_the_held_out_table_shows_both_errors_and_the_entries_without_a_value():
  """report.held_out_table and the summary line on crossval.dynamic's entries: a run row with its fitted and held-out
  error under its criterion, the value's source, and an entry with no held-out value with its reason."""
  from tendonsim import report
  from tendonsim.sysid import crossval
  fitted = [{"id": "T5", "paper": 0.435, "sim": 0.438}]
  runs = {"arm_mass": {"figures": [{"id": "T5", "paper": 0.435, "sim": 0.866}], "seconds": 2.0}}
  cv = {"tensegrity": {"held_out": crossval.dynamic("tensegrity", {"figures": fitted, "runs": runs, "not_run": None})}}
  text = "\n".join(report.held_out_table(cv))
  assert "| tensegrity | impulse_setup.arm_mass | T5 | +-30 % | 0.7 % (met) | 99.1 % (missed) | arm_mass 6, arm_damping 30 |" in text
  assert "884eedd" in text and "no held-out value" in text and "Not run" in text, "sources, reasons, the absent run"
  line = report._held_out_line("tensegrity", cv["tensegrity"]["held_out"])
  assert "0 of 1 rows met, missed: T5" in line, line
