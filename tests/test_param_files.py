"""Parameter files: strict types, declared units, a base set, bounds on every field, round trips."""

import dataclasses
import json

import numpy as np
import pytest

from jaxgripper import params as gparams
from jaxtensegrity import params as tparams
from tendonsim import pytree_io
from tendonsim.errors import InputError

MODS = {"tensegrity": tparams, "gripper": gparams}


def _write(tmp_path, doc, name="p.json"):
  path = tmp_path / name
  path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
  return str(path)


@pytest.mark.parametrize("mech", MODS)
@pytest.mark.parametrize("which", ["design", "calibrated"])
def test_written_files_reload_to_the_same_set(tmp_path, mech, which):
  mod = MODS[mech]
  p = getattr(mod, which)()
  path = str(tmp_path / "p.json")
  mod.save(p, path)
  q = mod.load(path)
  assert pytree_io.to_dict(q) == pytree_io.to_dict(p)
  assert pytree_io.content_hash(q) == pytree_io.content_hash(p)
  doc = json.loads(open(path).read())
  assert set(doc["units"]) == set(pytree_io.to_dict(p)), "the file names every field's unit, statics included"


@pytest.mark.parametrize("mech", MODS)
def test_every_field_has_both_bounds(mech):
  cls = type(MODS[mech].design())
  fields = pytree_io.array_fields(cls) + pytree_io.static_fields(cls)
  assert {f.name for f in fields} == {f.name for f in dataclasses.fields(cls)}
  for f in fields:
    lo, hi = pytree_io.bounds(f.metadata)
    assert lo is not None and hi is not None, f.name
    assert hi < 1e12, f"{f.name}: an upper bound that bounds nothing"


def test_units_block_converts_through_the_table(tmp_path):
  doc = {"mechanism": "tensegrity", "base": "design", "units": {"central_k": "N/mm", "max_bend": "deg"},
         "params": {"central_k": 100, "max_bend": 15}}
  p = tparams.load(_write(tmp_path, doc))
  assert float(p.central_k) == pytest.approx(1e5, rel=1e-15)
  assert float(p.max_bend) == pytest.approx(np.deg2rad(15.0), rel=1e-15)
  d = tparams.design()
  assert float(p.spring_k[0]) == float(d.spring_k[0]), "a base file keeps every other field of its base"


@pytest.mark.parametrize("params,units,needle", [
    ({"central_k": "100000.0"}, {}, r"'central_k': expected a number, got str"),
    ({"central_k": True}, {}, r"'central_k': expected a number, got bool"),
    ({"central_k": None}, {}, r"'central_k': expected a number, got NoneType"),
    ({"spring_k": [800, 800]}, {}, r"'spring_k': expected shape \[3\]"),
    ({"spring_k": 800}, {}, r"'spring_k': expected a list of 3"),
    ({"spring_k": [800, "800", 800]}, {}, r"'spring_k': expected a number, got str"),
    ({"centrl_k": 1e5}, {}, r"unknown key 'centrl_k' \(did you mean 'central_k'\?\)"),
    ({"central_k": 100}, {"central_k": "N/furlong"}, r"units of 'central_k': 'N/furlong' is not 'N/m'"),
    ({"central_k": 100}, {"central_k": 7}, r"units of 'central_k': expected a unit string"),
    ({"central_k": 100}, {"centrl_k": "N/m"}, r"unknown key 'centrl_k'"),
    ({"gravity": [0, 0, 1e30]}, {}, r"'gravity': must be <= 100.0"),
    ({"timestep": 1e-9}, {}, r"'timestep': must be > 1e-05"),
    ({"central_k": 10**400}, {}, r"'central_k': integer .* too large for a float"),
    ({"central_k": float("nan")}, {}, r"'central_k': must be finite"),
])
def test_strict_values(tmp_path, params, units, needle):
  doc = {"mechanism": "tensegrity", "base": "design", "units": units, "params": params}
  with pytest.raises(InputError, match=needle):
    tparams.load(_write(tmp_path, doc))


def test_gripper_periods_are_bounded(tmp_path):
  for key, v, needle in (("control_period", 1e30, "<= 1.0"), ("control_period", float("inf"), "finite"),
                         ("timestep", 1e-8, "> 1e-05"), ("timestep", 0.03, "<= 0.002")):
    doc = {"mechanism": "gripper", "base": "design", "params": {key: v}}
    with pytest.raises(InputError, match=f"'{key}'.*{needle}"):
      gparams.load(_write(tmp_path, doc))


@pytest.mark.parametrize("doc,needle", [
    ({"mechanism": "tensegrity", "params": {"central_k": 1e5}}, "missing parameter"),
    ({"mechanism": "tensegrity", "base": "designed", "params": {}}, "base 'designed' is not one of"),
    ({"mechanism": "tensegrity", "bass": "design", "params": {}}, r"unknown key 'bass' \(did you mean 'base'\?\)"),
    ({"mechanism": "gripper", "base": "design", "params": {}}, "mechanism is 'gripper'"),
    ({"mechanism": "tensegrity", "base": "design", "params": [1]}, "'params' must be a JSON object"),
    ({"mechanism": "tensegrity", "base": "design", "units": [], "params": {}}, "'units' must be a JSON object"),
    ([1, 2], "expected a JSON object"),
])
def test_file_structure(tmp_path, doc, needle):
  with pytest.raises(InputError, match=needle):
    tparams.load(_write(tmp_path, doc))


def test_set_broadcasts_a_scalar_and_stays_strict():
  d = pytree_io.to_dict(tparams.design())
  out = pytree_io.set_values(tparams.JointParams, d, ["spring_k=600", "central_k=2e5"])
  assert out["spring_k"] == [600.0] * 3 and out["central_k"] == 2e5
  p = pytree_io.from_dict(tparams.JointParams, out, "--set")
  assert np.all(np.asarray(p.spring_k) == 600.0)
  for bad, needle in (("spring_kk=1", r"did you mean 'spring_k'"), ("spring_k", "NAME=VALUE"),
                      ("spring_k=abc", "not a number"), ("spring_k=true", None)):
    if needle is None:
      with pytest.raises(InputError, match="expected a"):
        pytree_io.from_dict(tparams.JointParams, pytree_io.set_values(tparams.JointParams, d, [bad]), "--set")
    else:
      with pytest.raises(InputError, match=needle):
        pytree_io.set_values(tparams.JointParams, d, [bad])


def test_unreadable_files(tmp_path):
  deep = _write(tmp_path, "[" * 100000 + "]" * 100000, "deep.json")
  with pytest.raises(InputError, match="nested too deeply"):
    tparams.load(deep)
  binary = tmp_path / "bin.json"
  binary.write_bytes(b"\xff\xfe\x00\x81" * 100)
  with pytest.raises(InputError, match="not UTF-8"):
    tparams.load(str(binary))
  with pytest.raises(InputError, match="is a directory"):
    tparams.load(str(tmp_path))


def test_huge_values_give_short_messages(tmp_path):
  doc = {"mechanism": "tensegrity", "base": "design", "params": {"spring_k": [1.0] * 10**6}}
  with pytest.raises(InputError) as e:
    tparams.load(_write(tmp_path, doc))
  assert len(str(e.value)) <= 290 and "\n" not in str(e.value)
  with pytest.raises(InputError) as e:
    pytree_io.check_field("x", np.full(10**7, -1.0), {"units": "m", "lo": 0.0, "shape": (10**7,)})
  assert len(str(e.value)) <= 290
