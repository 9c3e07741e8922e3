"""A corpus of bad inputs to the command line: parameter files, logs, arguments, output paths.

Each case must end with exit status 2 and exactly one line on stderr, `error: ...`, of at most 300 characters,
no traceback, and leave every file that existed before it unchanged (by hash) and no new file behind. The
cases run in-process through the installed `tendonsim` entry point (tests/command.py: the console script's
`main`, which the script ends with as `sys.exit(main())`); a few run as real subprocesses of the `tendonsim` command
to prove the exit status there.
"""

import hashlib
import json
import os
import subprocess

import pytest

from command import COMMAND, tendonsim
from tendonsim.sysid import logs

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GOOD_LOG = "deflection,force\n" + "".join(f"{0.005 * k:.3f},{2e4 * (0.005 * k) ** 2 + 1:.5f}\n" for k in range(1, 9))
SIDE = {"format": logs.FORMAT, "mechanism": "gripper", "protocol": "spring_force_deflection",
        "units": {"deflection": "m", "force": "N"}, "noise": {"force": 0.02}, "sample_rate_hz": None,
        "sensors": [], "metadata": {}}


def _pfile(mech="tensegrity", **params):
  return json.dumps({"mechanism": mech, "base": "design", "params": params})


# name -> file contents (str or bytes) of a bad parameter file
PARAM_FILES = {
    "empty": "", "null": "null", "list": "[]", "string": '"design"', "truncated": '{"mechanism": "tensegrity", "par',
    "binary": bytes(range(256)) * 8, "utf16": _pfile(central_k=1e5).encode("utf-16"),
    "latin1": '{"mechanism": "tensegrity", "base": "design", "params": {"central_k": 1e5}, "x": "\xe9"}'.encode("latin-1"),
    "deep": "[" * 100000 + "]" * 100000, "deep_obj": '{"a":' * 50000 + "1" + "}" * 50000,
    "nan": _pfile(central_k=float("nan")), "inf": _pfile(central_k=float("inf")), "-inf": _pfile(spring_k=[1, 1, -float("inf")]),
    "str_number": _pfile(central_k="100000.0"), "bool": _pfile(central_k=True), "null_value": _pfile(central_k=None),
    "huge_int": '{"mechanism": "tensegrity", "base": "design", "params": {"central_k": 1' + "0" * 400 + "}}",
    "list_for_scalar": _pfile(central_k=[1e5]), "short_vector": _pfile(spring_k=[800, 800]),
    "nested_vector": _pfile(spring_k=[[800], [800], [800]]), "object_value": _pfile(central_k={"value": 1e5}),
    "huge_array": _pfile(spring_k=[0.5] * 1_000_000),
    "typo": _pfile(centrl_k=1e5), "top_level_typo": json.dumps({"mechanism": "tensegrity", "base": "design", "parms": {}}),
    "empty_key": _pfile(**{"": 1.0}), "wrong_mechanism": _pfile("gripper", spring_a=2e4),
    "mechanism_number": json.dumps({"mechanism": 5, "base": "design", "params": {}}),
    "base_unknown": json.dumps({"mechanism": "tensegrity", "base": "nominal", "params": {}}),
    "base_list": json.dumps({"mechanism": "tensegrity", "base": ["design"], "params": {}}),
    "unit_wrong": json.dumps({"mechanism": "tensegrity", "base": "design", "units": {"central_k": "lbf/in"},
                              "params": {"central_k": 500}}),
    "unit_dimension": json.dumps({"mechanism": "tensegrity", "base": "design", "units": {"central_k": "mm"},
                                  "params": {"central_k": 500}}),
    "unit_number": json.dumps({"mechanism": "tensegrity", "base": "design", "units": {"central_k": 1000},
                               "params": {"central_k": 500}}),
    "unit_unknown_field": json.dumps({"mechanism": "tensegrity", "base": "design", "units": {"centrl_k": "N/m"},
                                      "params": {}}),
    "units_list": json.dumps({"mechanism": "tensegrity", "base": "design", "units": ["N/m"], "params": {}}),
    "params_list": json.dumps({"mechanism": "tensegrity", "base": "design", "params": [1, 2]}),
    "params_null": json.dumps({"mechanism": "tensegrity", "params": None}),
    "no_base_partial": json.dumps({"mechanism": "tensegrity", "params": {"central_k": 1e5}}),
    "duplicate_key": '{"mechanism": "tensegrity", "base": "design", "params": {"central_k": 1, "central_k": 2}}',
    "negative": _pfile(spring_k=[800, -800, 800]), "zero_open": _pfile(central_length=0.0),
    "timestep_zero": _pfile(timestep=0.0), "timestep_tiny": _pfile(timestep=1e-12), "timestep_big": _pfile(timestep=1.0),
    "gravity_huge": _pfile(gravity=[0, 0, 1e30]), "mass_huge": _pfile(probe_mass=1e6),
    "angle_huge": _pfile(tendon_angles=[0, 1, 1e9]), "rim": _pfile(r_proximal=0.05),
    "control_period_huge": _pfile("gripper", control_period=1e30),
    "control_period_inf": _pfile("gripper", control_period=float("inf")),
    "control_period_tiny": _pfile("gripper", control_period=1e-9),
    "timestep_above_period": _pfile("gripper", timestep=0.002, control_period=0.001),
    "object_too_wide": _pfile("gripper", object_radius=0.032, q_min=[0.0, 0.0]),
    "gripper_gravity": _pfile("gripper", gravity=[0, -1e30]),
    "int_5001_digits": '{"mechanism": "tensegrity", "base": "design", "params": {"central_k": 1' + "0" * 5000 + "}}",
    "oversized": _pfile(central_k=1e5)[:-1] + " " * (5 * 2**20) + "}",  # 5 MiB: past the 4 MiB a JSON file may be
}
GRIPPER_FILES = {k for k, v in PARAM_FILES.items() if isinstance(v, str) and '"mechanism": "gripper"' in v} - {"wrong_mechanism"}

# name -> (csv text or bytes, sidecar object or text or bytes) of a bad log
LOGS = {
    "no_sidecar": (GOOD_LOG, None), "sidecar_not_json": (GOOD_LOG, "{noise: 1}"), "sidecar_binary": (GOOD_LOG, b"\x00\xff" * 64),
    "sidecar_list": (GOOD_LOG, [SIDE]), "sidecar_format": (GOOD_LOG, dict(SIDE, format="csv")),
    "sidecar_no_format": (GOOD_LOG, {k: v for k, v in SIDE.items() if k != "format"}),
    "noise_zero": (GOOD_LOG, dict(SIDE, noise={"force": 0})), "noise_negative": (GOOD_LOG, dict(SIDE, noise={"force": -1})),
    "noise_nan": (GOOD_LOG, json.dumps(dict(SIDE, noise={"force": float("nan")}))),
    "noise_inf": (GOOD_LOG, json.dumps(dict(SIDE, noise={"force": float("inf")}))),
    "noise_string": (GOOD_LOG, dict(SIDE, noise={"force": "0.02"})), "noise_bool": (GOOD_LOG, dict(SIDE, noise={"force": True})),
    "noise_list": (GOOD_LOG, dict(SIDE, noise=[0.02])), "noise_number": (GOOD_LOG, dict(SIDE, noise=0.02)),
    "noise_missing": (GOOD_LOG, dict(SIDE, noise={})), "noise_unknown": (GOOD_LOG, dict(SIDE, noise={"force": 0.02, "torque": 1})),
    "noise_of_input": (GOOD_LOG, dict(SIDE, noise={"force": 0.02, "deflection": 1e-4})),
    "units_list": (GOOD_LOG, dict(SIDE, units=["m", "N"])), "units_wrong": (GOOD_LOG, dict(SIDE, units={"deflection": "mm", "force": "N"})),
    "units_missing": (GOOD_LOG, dict(SIDE, units={"force": "N"})), "units_number": (GOOD_LOG, dict(SIDE, units={"deflection": 1, "force": "N"})),
    "protocol_unknown": (GOOD_LOG, dict(SIDE, protocol="juggling")),
    "protocol_unfittable": ("time,contact,q2\n0,1,0\n", dict(SIDE, protocol="stiffening_grasp", units={"time": "s", "contact": "N", "q2": "rad"},
                                                              noise={"contact": 0.1, "q2": 0.01})),
    "mechanism_other": (GOOD_LOG, dict(SIDE, mechanism="tensegrity")),
    "csv_latin1": ("deflection,force\n0.01,1.0\n# caf\xe9\n".encode("latin-1"), SIDE), "csv_binary": (b"\x00\x01\x02" * 100, SIDE),
    "csv_empty": ("", SIDE), "csv_header_only": ("deflection,force\n", SIDE), "csv_missing_column": ("deflection\n0.01\n", SIDE),
    "csv_text": ("deflection,force\n0.01,abc\n", SIDE), "csv_nan": ("deflection,force\n0.01,nan\n", SIDE),
    "csv_inf": ("deflection,force\n0.01,inf\n", SIDE), "csv_ragged": ("deflection,force\n0.01\n", SIDE),
    "csv_hex": ("deflection,force\n0x1,1.0\n", SIDE), "csv_blank_cell": ("deflection,force\n0.01,\n", SIDE),
    "valid_not_binary": ("deflection,force,valid\n0.01,1.0,2\n", dict(SIDE, units=dict(SIDE["units"], valid="1"))),
    "all_invalid": ("deflection,force,valid\n0.01,1.0,0\n0.02,2.0,0\n", dict(SIDE, units=dict(SIDE["units"], valid="1"))),
    "duplicate_column": ("deflection,force,force\n0.01,1,2\n0.02,2,3\n0.03,3,4\n", SIDE),
    "underscore": ("deflection,force\n0.01,1_4\n0.02,2\n0.03,3\n", SIDE),
    "force_1e300": ("deflection,force\n0.01,1e300\n0.02,2\n0.03,3\n", SIDE),
    "deflection_1e6": ("deflection,force\n1e6,1\n0.02,2\n0.03,3\n", SIDE),
    "deflection_negative": ("deflection,force\n-0.5,1\n0.02,2\n0.03,3\n", SIDE),
    "one_row": ("deflection,force\n0.01,1.0\n", SIDE),  # one value for one parameter: dof 0
}


def _hashes(root):
  out = {}
  for d, dirs, files in os.walk(root):
    for name in dirs + files:
      path = os.path.join(d, name)
      if os.path.islink(path) or os.path.isdir(path):
        out[path] = "link:" + os.readlink(path) if os.path.islink(path) else "dir"
      else:
        with open(path, "rb") as fh:
          out[path] = hashlib.sha256(fh.read()).hexdigest()
  return out


def _write(path, content):
  os.makedirs(os.path.dirname(path), exist_ok=True)
  with open(path, "wb") as fh:
    fh.write(content if isinstance(content, bytes) else
             (content if isinstance(content, str) else json.dumps(content)).encode())


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
  root = str(tmp_path_factory.mktemp("corpus"))
  for name, content in PARAM_FILES.items():
    _write(os.path.join(root, "params", f"{name}.json"), content)
  for name, (csv_text, side) in LOGS.items():
    _write(os.path.join(root, "logs", f"{name}.csv"), csv_text)
    if side is not None:
      _write(os.path.join(root, "logs", f"{name}.csv.json"), side)
  _write(os.path.join(root, "good", "log.csv"), GOOD_LOG)
  _write(os.path.join(root, "good", "log.csv.json"), SIDE)
  _write(os.path.join(root, "afile"), "not a directory\n")
  _write(os.path.join(root, "existing", "new.csv.json"), "{}\n")  # a companion that exists without its CSV
  _write(os.path.join(root, "existing", "F.fit.json"), "{}\n")  # a fit's summary without its parameter file
  _write(os.path.join(root, "existing2", "G.residuals-0-log.png"), "png\n")  # a fit's residual plot alone
  _write(os.path.join(root, "existing", "p.json"), "{}\n")
  _write(os.path.join(root, "runs", "real", "notes.txt"), "mine, not train's\n")
  os.symlink(os.path.join(root, "runs", "real"), os.path.join(root, "runs", "link"))
  os.makedirs(os.path.join(root, "adir"))
  _write(os.path.join(root, "good", "copy.csv"), GOOD_LOG)  # the same data under another name
  _write(os.path.join(root, "good", "copy.csv.json"), SIDE)
  _write(os.path.join(root, "good", "p.json"), _pfile("gripper"))
  _write(os.path.join(root, "incomplete", "H"), _pfile("gripper"))  # a fit's kept parameters without H.fit.json
  return root


def _param_cases():
  out = []
  for name in PARAM_FILES:
    mech = "gripper" if name in GRIPPER_FILES else "tensegrity"
    out.append((f"params-file-{name}", ["params", "--mechanism", mech, "--params", "{root}/params/" + name + ".json"]))
  out += [(f"export-{n}", ["export-mjcf", "--mechanism", "tensegrity", "--params", "{root}/params/" + n + ".json",
                           "--out", "{root}/new.xml"]) for n in ("typo", "unit_wrong", "bool")]
  out += [(f"simulate-{n}", ["simulate", "--mechanism", "gripper", "--protocol", "tension_route", "--params",
                             "{root}/params/" + n + ".json", "--out", "{root}/new.csv"])
          for n in ("control_period_huge", "gripper_gravity")]
  out += [("params-missing-file", ["params", "--mechanism", "tensegrity", "--params", "{root}/nope.json"]),
          ("params-dir", ["params", "--mechanism", "tensegrity", "--params", "{root}/adir"])]
  for i, s in enumerate(("spring_k=abc", "spring_k=[1,2]", "nosuch=1", "spring_kk=600", "spring_k", "spring_k=NaN",
                         'spring_k="600"', "spring_k=true", "spring_k=null", "timestep=1e-12", "spring_k=-1",
                         "central_k=1e400", "spring_k={}", "=1", "spring_k=" + "[" * 5000 + "]" * 5000)):
    out.append((f"set-{i}", ["params", "--mechanism", "tensegrity", "--set", s]))
  return out


def _log_cases():
  fit = ["--mechanism", "gripper", "--fit", "spring_a", "--out", "{root}/fitted.json", "--no-progress"]
  out = [(f"log-{n}", ["sysid", "{root}/logs/" + n + ".csv", *fit]) for n in LOGS]
  good = "{root}/good/log.csv"
  out += [("log-dir", ["sysid", "{root}/adir", *fit]), ("log-missing", ["sysid", "{root}/nope.csv", *fit])]
  for name, spec in (("comma", ","), ("empty", ""), ("dup", "spring_a,spring_a"), ("overlap", "constant_loss,constant_loss[1]"),
                     ("unknown", "spring_aa"), ("index-scalar", "spring_a[0]"), ("index-range", "constant_loss[9]"),
                     ("slice-backwards", "constant_loss[3:1]"), ("spaces", " , ,")):
    out.append((f"fit-{name}", ["sysid", good, "--mechanism", "gripper", "--fit", spec, "--out", "{root}/fitted.json"]))
  out += [("fit-missing", ["sysid", good, "--mechanism", "gripper", "--out", "{root}/fitted.json"]),
          ("fit-no-mechanism", ["sysid", good, "--fit", "spring_a", "--out", "{root}/fitted.json"]),
          ("fit-no-logs", ["sysid", "--mechanism", "gripper", "--fit", "spring_a"]),
          ("fit-mechanism-mismatch", ["sysid", good, "--mechanism", "tensegrity", "--fit", "spring_k", "--out", "{root}/f.json"]),
          ("fit-bad-init", ["sysid", good, "--mechanism", "gripper", "--fit", "spring_a", "--init", "{root}/params/typo.json",
                            "--out", "{root}/fitted.json"])]
  return out


def _argument_cases():
  tr = ["train", "pose-map", "--out", "{root}/runs/new"]
  return [
      ("seed-2^63", ["params", "--mechanism", "tensegrity", "--seed", str(2**63)]),
      ("seed-text", ["simulate", "--mechanism", "gripper", "--protocol", "tension_route", "--out", "{root}/n.csv", "--seed", "abc"]),
      ("seed-float", ["export-mjcf", "--seed", "1.5", "--out", "{root}/n.xml"]),
      ("seed-huge", ["reproduce", "--seed", "9" * 400, "--out", "{root}/rep"]),
      ("horizon-nan", tr + ["--horizon", "nan"]), ("horizon-inf", tr + ["--horizon", "inf"]),
      ("horizon-negative", tr + ["--horizon", "-1"]), ("horizon-text", tr + ["--horizon", "long"]),
      ("save-every-0", tr + ["--save-every", "0"]), ("epochs-0", tr + ["--epochs", "0"]), ("lr-nan", tr + ["--lr", "nan"]),
      ("batch-negative", tr + ["--batch", "-3"]), ("steps-float", tr + ["--steps", "2.5"]),
      ("sweep-n-0", ["sweep", "--mechanism", "gripper", "--n", "0", "--out", "{root}/sw"]),
      ("sweep-chunk-negative", ["sweep", "--mechanism", "gripper", "--chunk", "-1", "--out", "{root}/sw"]),
      ("sweep-horizon-inf", ["sweep", "--mechanism", "tensegrity", "--horizon", "inf", "--out", "{root}/sw"]),
      ("tune-sigma-nan", ["tune", "--mechanism", "gripper", "--sigma", "nan", "--out", "{root}/tu"]),
      ("unknown-command", ["frobnicate"]), ("no-command", []), ("unknown-option", ["params", "--mechanism", "gripper", "--bogus"]),
      ("mechanism-unknown", ["params", "--mechanism", "octopus"]),
      ("protocol-unknown", ["simulate", "--mechanism", "gripper", "--protocol", "juggling", "--out", "{root}/n.csv"]),
      ("protocol-other-mechanism", ["simulate", "--mechanism", "tensegrity", "--protocol", "tension_route", "--out", "{root}/n.csv"]),
      ("reproduce-path-two-mechanisms", ["reproduce", "--params", "{root}/good/log.csv", "--out", "{root}/rep"]),
  ]


def _path_cases():
  sim = ["simulate", "--mechanism", "gripper", "--protocol", "tension_route"]
  sysid = ["sysid", "{root}/good/log.csv", "--mechanism", "gripper", "--fit", "spring_a", "--no-progress"]
  return [
      ("sim-under-file", sim + ["--out", "{root}/afile/x.csv"]), ("sim-under-proc", sim + ["--out", "/proc/x.csv"]),
      ("sim-dir-force", sim + ["--out", "{root}/adir", "--force"]), ("sim-companion", sim + ["--out", "{root}/existing/new.csv"]),
      ("sim-existing", sim + ["--out", "{root}/good/log.csv"]), ("sim-deep-under-file", sim + ["--out", "{root}/afile/a/b/c.csv"]),
      ("sysid-fit-json", sysid + ["--out", "{root}/existing/F"]), ("sysid-residual-png", sysid + ["--out", "{root}/existing2/G"]),
      ("sysid-under-file", sysid + ["--out", "{root}/afile/f.json"]), ("sysid-dir", sysid + ["--out", "{root}/adir", "--force"]),
      ("sysid-paper-file", ["sysid", "--target", "paper", "--out", "{root}/afile", "--force"]),
      ("params-existing", ["params", "--mechanism", "gripper", "--out", "{root}/existing/p.json"]),
      ("params-out-dir", ["params", "--mechanism", "gripper", "--out", "{root}/adir", "--force"]),
      ("params-proc", ["params", "--mechanism", "gripper", "--out", "/proc/self/p.json"]),
      ("export-under-file", ["export-mjcf", "--out", "{root}/afile/t.xml"]), ("export-sys", ["export-mjcf", "--out", "/sys/t.xml"]),
      ("train-force-symlink", ["train", "pose-map", "--out", "{root}/runs/link", "--force"]),
      ("train-resume-file", ["train", "pose-map", "--out", "{root}/afile", "--resume"]),
      ("train-file", ["train", "pose-map", "--out", "{root}/afile", "--force"]),
      ("train-exists", ["train", "pose-map", "--out", "{root}/runs/real"]),
      ("reproduce-file", ["reproduce", "--out", "{root}/afile", "--force"]), ("reproduce-proc", ["reproduce", "--out", "/proc/rep"]),
      ("reproduce-exists", ["reproduce", "--out", "{root}/adir"]),
      ("reproduce-force-foreign", ["reproduce", "--out", "{root}/runs/real", "--force"]),
      ("sysid-paper-force-foreign", ["sysid", "--target", "paper", "--out", "{root}/runs/real", "--force"]),
  ]


def _issue29_cases():
  """The last bad inputs of issue 29: devices as files, sizes past the machine, options that do not apply,
  repeated or absurd data, outputs that are inputs."""
  good, copy, p = "{root}/good/log.csv", "{root}/good/copy.csv", "{root}/good/p.json"
  fit = ["--mechanism", "gripper", "--fit", "spring_a", "--no-progress"]
  sim = ["simulate", "--mechanism", "gripper", "--protocol", "tension_route"]
  sw = ["sweep", "--out", "{root}/sw", "--no-progress"]
  return [
      ("simulate-int-5001", sim + ["--params", "{root}/params/int_5001_digits.json", "--out", "{root}/n.csv"]),
      ("params-dev-zero", ["params", "--mechanism", "tensegrity", "--params", "/dev/zero"]),
      ("params-dev-urandom", ["params", "--mechanism", "tensegrity", "--params", "/dev/urandom"]),
      ("simulate-dev-zero", sim + ["--params", "/dev/zero", "--out", "{root}/n.csv"]),
      ("sysid-init-dev-zero", ["sysid", good, *fit, "--init", "/dev/zero", "--out", "{root}/f.json"]),
      ("sweep-n-1e12", sw + ["--mechanism", "gripper", "--n", "1000000000000"]),
      ("sweep-chunk-1e9", sw + ["--mechanism", "gripper", "--n", "8", "--chunk", "1000000000"]),
      ("sweep-horizon-1e9", sw + ["--mechanism", "gripper", "--horizon", "1e9"]),
      ("sweep-chunk-x-horizon", sw + ["--mechanism", "gripper", "--n", "65536", "--chunk", "65536", "--horizon", "600"]),
      ("train-epochs-1e9", ["train", "pose-map", "--out", "{root}/runs/new", "--epochs", "1000000000"]),
      ("tune-batch-1e6", ["tune", "--mechanism", "gripper", "--batch", "1000000", "--out", "{root}/tu"]),
      ("design-budget-1e9", ["design", "--mechanism", "gripper", "--budget", "1000000000", "--out", "{root}/de"]),
      ("replay-seconds-1e6", ["replay", "--seconds", "1e6", "--out", "{root}/r.gif"]),
      ("log-twice", ["sysid", good, good, *fit, "--out", "{root}/f.json"]),
      ("log-same-content", ["sysid", good, copy, *fit, "--out", "{root}/f.json"]),
      ("log-one-row-two-params", ["sysid", "{root}/logs/one_row.csv", "--mechanism", "gripper", "--fit",
                                  "spring_a,spring_b", "--out", "{root}/f.json"]),
      ("paper-with-log", ["sysid", "--target", "paper", good, "--out", "{root}/pp"]),
      ("paper-with-fit", ["sysid", "--target", "paper", "--fit", "spring_a", "--out", "{root}/pp"]),
      ("paper-with-mechanism", ["sysid", "--target", "paper", "--mechanism", "gripper", "--out", "{root}/pp"]),
      ("params-out-empty", ["params", "--mechanism", "gripper", "--out", ""]),
      ("export-out-empty", ["export-mjcf", "--out", ""]),
      ("sweep-gripper-models", sw + ["--mechanism", "gripper", "--models", "/nonexistent"]),
      ("sweep-tensegrity-supported", sw + ["--mechanism", "tensegrity", "--supported"]),
      ("sweep-gripper-mode", sw + ["--mechanism", "gripper", "--mode", "1"]),
      ("sweep-gripper-pose-inputs", sw + ["--mechanism", "gripper", "--pose-inputs", "imu"]),
      ("sweep-models-pose-inputs", sw + ["--mechanism", "tensegrity", "--models", "{root}/adir", "--pose-inputs", "imu"]),
      ("tune-gripper-models", ["tune", "--mechanism", "gripper", "--models", "{root}/adir", "--out", "{root}/tu"]),
      ("train-resume-force", ["train", "pose-map", "--out", "{root}/runs/real", "--resume", "--force"]),
      ("train-pose-map-steps", ["train", "pose-map", "--out", "{root}/runs/new", "--steps", "3"]),
      ("train-e2e-epochs", ["train", "compensator", "--pose-map", "{root}/adir", "--out", "{root}/runs/new",
                            "--end-to-end", "--epochs", "3"]),
      ("train-pose-map-pose-map", ["train", "pose-map", "--out", "{root}/runs/new", "--pose-map", "{root}/adir"]),
      ("reproduce-gripper-paper-size", ["reproduce", "--mechanism", "gripper", "--paper-size", "--out", "{root}/rep"]),
      ("replay-viewer-out", ["replay", "--viewer", "--out", "{root}/r.gif"]),
      ("sysid-out-is-log", ["sysid", good, *fit, "--out", good, "--force"]),
      ("sysid-out-is-sidecar", ["sysid", good, *fit, "--out", good + ".json", "--force"]),
      ("simulate-out-is-params", sim + ["--params", p, "--out", p, "--force"]),
      ("params-out-is-params", ["params", "--mechanism", "gripper", "--params", p, "--out", p, "--force"]),
      ("export-out-is-params", ["export-mjcf", "--mechanism", "gripper", "--params", p, "--out", p, "--force"]),
      ("sweep-out-holds-params", sw[:1] + ["--mechanism", "gripper", "--params", p, "--out", "{root}/good", "--force"]),
      ("train-out-holds-pose-map", ["train", "compensator", "--pose-map", "{root}/runs/real/pm", "--out",
                                    "{root}/runs/real", "--force"]),
      ("sysid-incomplete-set", ["sysid", good, *fit, "--out", "{root}/incomplete/H"]),
  ]


# case -> what its one line must say: the option or field, and the value
NEEDLES = {
    "params-file-int_5001_digits": "key 'central_k': an integer of 5001 digits",
    "simulate-int-5001": "an integer of 5001 digits", "params-file-oversized": "larger than the 4 MiB read",
    "params-dev-zero": "'/dev/zero': not a regular file", "params-dev-urandom": "'/dev/urandom': not a regular file",
    "sweep-n-1e12": "--n: must be <= 16777216, got 1000000000000",
    "sweep-chunk-1e9": "--chunk: must be <= 65536, got 1000000000", "sweep-horizon-1e9": "--horizon: must be <= 600, got 1e9",
    "sweep-chunk-x-horizon": "--chunk 65536 x --horizon 600 s: about", "train-epochs-1e9": "--epochs: must be <= 100000",
    "tune-batch-1e6": "--batch: must be <= 4096", "design-budget-1e9": "--budget: must be <= 100000",
    "replay-seconds-1e6": "--seconds: must be <= 60",
    "log-duplicate_column": "column 'force' appears twice", "log-underscore": "'1_4' is not a plain decimal number",
    "log-force_1e300": "line 2, column 'force': 1e+300 N is outside", "log-deflection_1e6": "column 'deflection': 1000000.0 m",
    "log-deflection_negative": "column 'deflection': -0.5 m is outside [0.005, 0.075]",
    "log-one_row": "(dof 0)", "log-one-row-two-params": "--fit spring_a,spring_b: 2 value(s) to fit from 1 measured",
    "log-twice": "given twice", "log-same-content": "copy.csv': the same data as",
    "paper-with-log": "does not apply with --target paper", "paper-with-fit": "--fit spring_a: does not apply with --target",
    "paper-with-mechanism": "--mechanism gripper: does not apply", "params-out-empty": "--out: an empty path",
    "export-out-empty": "--out: an empty path",
    "sweep-gripper-models": "--models /nonexistent: applies with --mechanism tensegrity only",
    "sweep-tensegrity-supported": "--supported: applies with --mechanism gripper only",
    "sweep-gripper-mode": "--mode 1: applies with --mechanism tensegrity only",
    "sweep-models-pose-inputs": "--pose-inputs imu: does not apply with --models",
    "tune-gripper-models": "--models", "train-resume-force": "--force: contradicts --resume",
    "train-pose-map-steps": "--steps 3: applies with --end-to-end only", "train-e2e-epochs": "--epochs 3: applies to supervised",
    "train-pose-map-pose-map": "--pose-map", "reproduce-gripper-paper-size": "--paper-size: applies to the tensegrity",
    "replay-viewer-out": "--out", "sysid-out-is-log": "is the input log", "sysid-out-is-sidecar": "is the input sidecar",
    "simulate-out-is-params": "is the input --params", "params-out-is-params": "is the input --params",
    "export-out-is-params": "is the input --params", "sweep-out-holds-params": "holds the input --params",
    "train-out-holds-pose-map": "holds the input --pose-map",
    "sysid-incomplete-set": "from an incomplete run (no", "fit-dup": "--fit: 'spring_a' overlaps",
}


CASES = _param_cases() + _log_cases() + _argument_cases() + _path_cases() + _issue29_cases()


def _check(root, err, rc, name):
  lines = [ln for ln in err.splitlines() if ln.strip()]
  assert rc == 2, f"{name}: exit status {rc}, stderr {err[-500:]!r}"
  assert "Traceback" not in err, f"{name}: traceback\n{err[-2000:]}"
  assert len(lines) == 1 and lines[0].startswith("error: "), f"{name}: not one error line: {err[-1000:]!r}"
  assert len(lines[0]) <= 300, f"{name}: {len(lines[0])} characters"


def test_corpus_size():
  assert set(NEEDLES) <= {n for n, _ in CASES}, set(NEEDLES) - {n for n, _ in CASES}
  assert len(CASES) >= 150 and len({n for n, _ in CASES}) == len(CASES)


@pytest.mark.parametrize("name,argv", CASES, ids=[n for n, _ in CASES])
def test_bad_input_is_one_line_and_changes_nothing(corpus, capsys, monkeypatch, name, argv):
  monkeypatch.chdir(corpus)
  before = _hashes(corpus)
  argv = [a.replace("{root}", corpus) for a in argv]
  rc = tendonsim(argv)  # argparse's own exits give their status too
  err = capsys.readouterr().err
  _check(corpus, err, rc, name)
  assert name not in NEEDLES or NEEDLES[name] in err, f"{name}: the line does not say {NEEDLES[name]!r}: {err!r}"
  assert "----" not in err, f"{name}: a doubled option prefix: {err!r}"
  assert _hashes(corpus) == before, f"{name}: files changed: " + ", ".join(
      sorted(set(_hashes(corpus).items()) ^ set(before.items()), key=str)[:3].__repr__())


@pytest.mark.parametrize("name", ["params-file-huge_int", "horizon-nan", "sweep-n-1e12", "params-dev-urandom"])
def test_real_process_exit_path(corpus, name):
  argv = dict(CASES)[name]
  before = _hashes(corpus)
  env = dict(os.environ, PYTHONPATH=REPO + os.pathsep + os.environ.get("PYTHONPATH", ""))
  out = subprocess.run([*COMMAND, *[a.replace("{root}", corpus) for a in argv]],
                       capture_output=True, text=True, cwd=corpus, env=env, timeout=120)
  err = "\n".join(ln for ln in out.stderr.splitlines() if "warp" not in ln)  # mujoco's optional-backend notice
  _check(corpus, err, out.returncode, name)
  assert _hashes(corpus) == before


def test_force_replaces_only_what_train_owns(tmp_path):
  from tendonsim import outputs
  from tendonsim.learn import supervised
  d = tmp_path / "run"
  (d / "step_00000050").mkdir(parents=True)
  (d / "step_00000050" / "COMPLETE").write_text("")
  (d / "report.json").write_text("{}")
  (d / "notes.txt").write_text("keep me")
  gone = outputs.clear_owned(str(d), supervised.OWNED)
  assert gone == ["report.json", "step_00000050"] and sorted(os.listdir(d)) == ["notes.txt"]
