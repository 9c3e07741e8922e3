"""Parameter files: round trip, and one-line errors naming the field for bad input."""

import json
import os

import numpy as np
import pytest

from command import tendonsim
from jaxtensegrity import params
from tendonsim import pytree_io
from tendonsim.errors import InputError


def _write(tmp_path, name, text):
  path = tmp_path / name
  path.write_text(text)
  return str(path)


def _design_dict():
  return json.loads(params.to_json(params.design()))


def test_round_trip(tmp_path, design):
  path = _write(tmp_path, "p.json", params.to_json(design))
  back = params.load(path)
  assert pytree_io.content_hash(back) == pytree_io.content_hash(design), "JSON round trip changed the values"


def test_design_numbers_from_paper(design):
  assert float(design.outer_diameter) == 0.070 and abs(float(design.outer_length) - 0.074) < 1e-12, "70 mm OD, 74 mm long"
  np.testing.assert_allclose(np.diff(np.degrees(design.tendon_angles)), [120.0, 120.0], err_msg="tendons 120 deg apart")
  from jaxtensegrity import geometry
  m, _, _ = geometry.mass_properties(design)
  assert abs((float(m) + 0.180 - float(design.distal_mass)) * 9.81 - 3.5) < 0.5, "probe + joint weigh about 3.5 N"


def _cases():
  d = _design_dict()
  missing = dict(d, params={k: v for k, v in d["params"].items() if k != "spring_k"})
  negative = json.loads(json.dumps(d)); negative["params"]["spring_k"] = [800.0, -5.0, 800.0]
  collide = json.loads(json.dumps(d)); collide["params"]["d_fix"] = 0.071
  shape = json.loads(json.dumps(d)); shape["params"]["mu_hole"] = [0.1, 0.1]
  unknown = json.loads(json.dumps(d)); unknown["params"]["spring_kk"] = 1.0
  return [
      ("missing", json.dumps(missing), "spring_k"),
      ("negative", json.dumps(negative), "spring_k"),
      ("collide", json.dumps(collide), "d_fix"),
      ("nan", json.dumps(d).replace('"central_k": 100000.0', '"central_k": NaN'), "central_k"),
      ("shape", json.dumps(shape), "mu_hole"),
      ("unknown", json.dumps(unknown), "spring_kk"),
      ("notjson", "{this is not json", "not valid JSON"),
  ]


@pytest.mark.parametrize("case,text,needle", _cases(), ids=[c[0] for c in _cases()])
def test_bad_file_gives_one_line_error(tmp_path, capsys, case, text, needle):
  path = _write(tmp_path, f"{case}.json", text)
  with pytest.raises(InputError, match=needle):
    params.load(path)
  out = tmp_path / "out.xml"
  rc = tendonsim(["export-mjcf", "--params", path, "--out", str(out)])
  err = capsys.readouterr().err.strip()
  assert rc == 2, f"exit status for a {case} parameter file"
  assert err.startswith("error: ") and "\n" not in err and needle in err, f"one-line error naming '{needle}': {err!r}"
  assert not out.exists(), "nothing is written for a bad parameter file"


def test_existing_output_not_overwritten(tmp_path, capsys):
  out = tmp_path / "keep"
  out.mkdir()
  (out / "mine.txt").write_text("user data")
  rc = tendonsim(["reproduce", "--mechanism", "tensegrity", "--out", str(out)])
  assert rc == 2 and "--force" in capsys.readouterr().err, "an existing output directory needs --force"
  assert (out / "mine.txt").read_text() == "user data", "the user's file must be untouched"
  xml = tmp_path / "joint.xml"
  xml.write_text("mine")
  assert tendonsim(["export-mjcf", "--out", str(xml)]) == 2 and xml.read_text() == "mine", "export-mjcf needs --force"


def test_atomic_writes_get_a_new_files_mode_and_leave_nothing_when_they_fail(tmp_path):
  mask = os.umask(0o027)
  try:
    path = str(tmp_path / "out.json")
    pytree_io.write_atomic(path, "{}\n")
    assert os.stat(path).st_mode & 0o777 == 0o640, "mode 0666 less the umask 027, as open() would give"

    def fail(tmp):
      open(tmp, "w").write("half")
      raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
      pytree_io.replace_via(path, fail)
  finally:
    os.umask(mask)
  assert open(path).read() == "{}\n", "an interrupted write leaves the old file whole"
  assert sorted(os.listdir(tmp_path)) == ["out.json"], "and no temporary file beside it"


def test_export_mjcf_loads_in_mujoco(tmp_path):
  import mujoco
  out = tmp_path / "joint.xml"
  assert tendonsim(["export-mjcf", "--out", str(out)]) == 0
  m = mujoco.MjModel.from_xml_path(str(out))
  assert (m.nbody, m.ntendon, m.nu, m.nsite) == (2, 4, 3, 9), "bodies, tendons, motors, sites of the exported joint"
  assert not any(f.startswith(".tmp-") for f in os.listdir(tmp_path)), "no temporary file left behind"


def test_calibrated_set_is_shipped(tmp_path):
  assert tendonsim(["export-mjcf", "--params", "calibrated", "--out", str(tmp_path / "x.xml")]) == 0
  assert tendonsim(["export-mjcf", "--mechanism", "gripper", "--params", "calibrated", "--out", str(tmp_path / "g.xml")]) == 0
