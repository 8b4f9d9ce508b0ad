"""Message schemas: loadable, valid specs, JSON Schema export, add-only discipline."""
import json

import numpy as np
import pytest

from bodycast import schema as schemas
from bodycast import schemalock
from bodycast.paths import schemas_dir

TYPES = {"int", "float", "str", "bool", "bytes", "ndarray", "list", "map", "ref"}


def _walk(fields):
    for k, spec in fields.items():
        yield k, spec
        if spec["type"] == "map":
            yield from _walk(spec["fields"])
        if spec["type"] == "list":
            yield from _walk({k + "[]": spec["items"]})


@pytest.mark.parametrize("name", sorted(schemas.load_all()))
def test_schema_is_well_formed(name):
    s = schemas.get(name)
    assert s.version >= 1 and s.path.stem == name
    for k, spec in _walk(s.fields):
        assert spec["type"] in TYPES, (name, k)
        if spec["type"] == "ref":
            schemas.get(spec["schema"])
        if spec["type"] == "ndarray":
            assert spec["dtype"] and "shape" in spec, (name, k)
    js = json.loads(schemas.to_json_schema(name))
    assert js["title"] == name and "header" in js["required"]


def test_units_are_in_field_names():
    # quantities with units carry them in the name (position_m, depth_mm, fx_px ...)
    for s in schemas.load_all().values():
        for k, spec in _walk(s.fields):
            if spec["type"] == "float" and k not in ("sharpness",):
                assert k.rsplit("_", 1)[-1] in ("m", "mm", "px", "s", "ns", "hz"), (s.name, k)


def test_schemas_are_add_only_against_the_lock():
    lock = json.loads((schemas_dir() / "lock.json").read_text())
    assert schemalock.violations(lock, schemalock.current()) == []


def test_lock_check_catches_a_removed_and_a_required_new_field():
    lock = schemalock.current()
    now = json.loads(json.dumps(lock))
    del now["bodies"]["fields"]["bodies"]
    now["calibration"]["fields"]["new_thing"] = {"type": "int", "optional": False}
    bad = schemalock.violations(lock, now)
    assert any("bodies.bodies removed" in b for b in bad)
    assert any("calibration.new_thing added as required" in b for b in bad)


def test_validate_reports_reasons():
    body = {"tracking_id": 1, "body_number": 0, "position_m": np.zeros((25, 3), np.float32),
            "orientation_xyzw": np.zeros((25, 4), np.float32), "tracking_state": np.full(25, 2, np.uint8),
            "has_orientation": True}
    schemas.validate("bodies", {"bodies": [body]})
    bad = dict(body, position_m=np.full((25, 3), np.nan, np.float32))
    with pytest.raises(schemas.Invalid) as e:
        schemas.validate("bodies", {"bodies": [bad]})
    assert e.value.reason == "non_finite"
    with pytest.raises(schemas.Invalid) as e:
        schemas.validate("bodies", {"bodies": [dict(body, position_m=np.zeros((24, 3), np.float32))]})
    assert e.value.reason == "bad_array"
    with pytest.raises(schemas.Invalid) as e:
        schemas.validate("bodies", {"bodies": [dict(body, tracking_state=np.full(25, 7, np.uint8))]})
    assert e.value.reason == "out_of_range"
    with pytest.raises(schemas.Invalid) as e:
        schemas.validate("bodies", {})
    assert e.value.reason == "missing_field"
    with pytest.raises(schemas.Invalid) as e:
        schemas.get("nope")
    assert e.value.reason == "unknown_schema"
