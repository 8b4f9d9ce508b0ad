"""Process replay of ``--method template`` (as tests/test_rigger_replay.py does for skin and cages):
the build of each recorded capture (tests/recordings/rigger-quick*.mcap; both views, front only,
imperfections) gives the figures stored in tests/recordings/rigger-quick-template.json, within the
replay test's tolerances. A failure lists every figure that moved. When the change is meant,
re-record and commit the JSON, saying what moved::

    PYTHONPATH=$PWD .venv/bin/python tests/test_rigger_template_replay.py

Needs the template's targets (``scripts/fetch-person.sh``; skipped without them).
"""
import json
from pathlib import Path

import pytest

import rigger_data

EXPECTED = rigger_data.RECORDINGS / "rigger-quick-template.json"
CASES = {"both": (False, False), "front_only": (False, True), "imperfections": (True, False)}  # (imperfections, front only)


def figures(imperfections: bool, front_only: bool) -> dict:
    """The replay figures (:func:`rigger_data.figures`' set) of one template build, plus the
    compact wire form's size."""
    from bodycast import scancodec
    from bodycast.model import BodyModel
    from bodycast.surface_distance import surface_error
    from services.rigger.build import Params, build_model

    cap, gv, gf = rigger_data.capture(imperfections)
    if front_only:
        cap = {k: v for k, v in cap.items() if k != "back"}
    m, rep = build_model(cap, Params(method="template"))
    out = {k: v for k, v in rep.as_dict().items() if k != "timings_s"}
    out.update(volume_m3=round(rigger_data.volume_m3(m.vertices_m, m.faces), 6), texture_bytes=len(m.texture_jpeg),
               model_boundary_length_m=round(float(m.boundary_length_m), 6),
               own_part_fraction=round(rigger_data.own_part_fraction(m, imperfections), 5),
               wire_bytes=len(scancodec.encode(BodyModel.from_msg(m.to_msg()))[1]),
               **surface_error(m.vertices_m, m.faces, gv, gf))
    return out


def _tolerances() -> dict:
    from test_rigger_replay import TOLERANCES
    return {**TOLERANCES, "wire_bytes": ("rel", 0.03)}


@pytest.mark.parametrize("case", sorted(CASES))
def test_template_build_of_each_recorded_capture_gives_the_stored_figures(case):
    from test_rigger_replay import _moved
    tol = _tolerances()
    want = json.loads(EXPECTED.read_text())["expected"][case]
    got = figures(*CASES[case])
    assert set(got) == set(want), f"figures added or gone: {sorted(set(got) ^ set(want))} (re-record)"
    assert set(got) <= set(tol), f"figures without a tolerance: {sorted(set(got) - set(tol))}"
    moved = {k: (want[k], got[k]) for k in sorted(want) if _moved(want[k], got[k], tol[k])}
    assert not moved, (f"the template build ({case}) changed: "
                       + "; ".join(f"{k}: stored {w}, now {g} (tolerance {tol[k]})" for k, (w, g) in moved.items())
                       + f". If that is meant, re-record {EXPECTED.name} (see the module docstring).")


if __name__ == "__main__":  # re-record the expectations
    out = {"doc": "figures of services.rigger.build (method template) on the recorded captures; "
                  "written by tests/test_rigger_template_replay.py",
           "expected": {c: figures(*a) for c, a in sorted(CASES.items())}}
    Path(EXPECTED).write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(f"wrote {EXPECTED}")
