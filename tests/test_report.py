"""``bodycast bench report --quick``: the outputs exist and have the right shape (sections,
JSON keys, PNGs that decode), not the figures in them; the written files hold no path of this
machine; the report says what it runs and why it leaves the others out."""
import json
import re
import subprocess
import sys

import cv2
import pytest

from benchmarks import BENCHES
from benchmarks.report import LEFT_OUT, RUNS
from benchmarks.report.markdown import markdown
from benchmarks.report.runner import SECTIONS as RUNNER_SECTIONS
from benchmarks.report.tables import FRAMES_N, THESIS, reduction_pct, reductions
from benchmarks.report.writer import portable_path, write
from bodycast import paths

SECTIONS = ("## 1. Bandwidth per stage", "## 2. Baselines", "## 3. Reduction", "## 4. Processing and transmission times",
            "## 5. Fidelity")
# The quick report takes 2-3 minutes on 2 idle cores and several times that beside other work: the
# limits below only catch a hang (its speed is not under test).
REPORT_TIMEOUT_S = 1200
pytestmark = pytest.mark.timeout(REPORT_TIMEOUT_S + 60)
KEYS = ("quick", "date", "machine", "commit", "bandwidth", "scan", "baselines", "latency", "fidelity", "reduction",
        "times", "plots", "elapsed_s", "thesis")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    d = tmp_path_factory.mktemp("report")
    r = subprocess.run([sys.executable, "-m", "bodycast.cli", "bench", "report", "--quick", "--out", str(d)],
                       capture_output=True, text=True, timeout=REPORT_TIMEOUT_S)
    assert r.returncode == 0, r.stderr[-4000:]
    return d, json.loads((d / "report.json").read_text()), (d / "report.md").read_text()


def test_markdown_has_every_section(report):
    _, _, md = report
    for s in SECTIONS:
        assert s in md, s
    assert "**Not measured" not in md and "failed**" not in md


def test_json_keys(report):
    _, j, _ = report
    assert set(KEYS) <= set(j)
    assert j["quick"] is True and j["machine"]["cpus"] >= 1 and j["machine"]["cpu_model"]
    assert j["machine"]["load_avg_1m"] >= 0 and "numpy" in j["machine"]["versions"]
    assert "commit" in j["commit"] and "dirty" in j["commit"]
    assert set(j["bandwidth"]["topics"]) >= {"sensor.color", "sensor.depth", "scan.view", "scan.body", "net.scan",
                                              "net.skeleton"}
    want = {"processing_s", "scan_transmission_s"} | (set() if "gap" in j["latency"] else {"skeleton_frame_ms"})
    assert set(j["times"]) == want  # the latency benchmark replays the Kinect recording (third-party data)
    for t in j["times"].values():
        assert {"min", "max", "mean", "runs"} <= set(t)
    assert set(j["reduction"]["bodycast"]["kinect"]) == {str(n) for n in FRAMES_N}
    assert "rows" in j["fidelity"] or "gap" in j["fidelity"]


def test_plots_decode(report):
    d, j, md = report
    assert {"bandwidth.png", "reduction.png", "times.png"} <= set(j["plots"])
    for name in j["plots"] + j["fidelity"].get("renders", []):
        img = cv2.imread(str(d / name))
        assert img is not None and img.shape[0] > 100 and img.shape[1] > 100, name
        assert f"({name})" in md


def test_thesis_tables_recomputed_from_its_own_figures():
    r = reductions(THESIS["scan_bytes"], THESIS["frame_bytes"])
    for n in FRAMES_N:  # the published tables, to their rounding (Table 9.2 row 2 reads 69.1 for 69.19)
        assert r["kinect"][n] == pytest.approx(THESIS["table_9_2"][n], abs=0.1)
        assert r["mekuria"][n] == pytest.approx(THESIS["table_9_3"][n], abs=0.2)
    assert reduction_pct(10, 1, 10, 2) == pytest.approx(0.0)


def test_markdown_marks_missing_sections_as_gaps():
    out = {"quick": True, "date": "2020-01-01", "elapsed_s": 1.0, "commit": {"commit": "abc", "dirty": False},
           "machine": {"cpus": 2, "cpu_model": "x", "memory_gib": 1, "os": "y", "python": "3"},
           "bandwidth": {"error": "RuntimeError: boom"}, "fidelity": {"gap": "not there"}}
    md = markdown(out)
    for s in SECTIONS:
        assert s in md
    assert "boom" in md and "**Gap:** not there" in md


def test_the_written_files_hold_no_path_of_this_machine(tmp_path):
    data = paths.shared_data_dir()
    inside, elsewhere = paths.ROOT / "out" / "cache" / "report" / "persons" / "rigify-tall.glb", tmp_path / "x" / "rec.json"
    out = {"quick": False, "date": "2020-01-01", "elapsed_s": 1.0, "commit": {"commit": "abc", "dirty": False},
           "machine": {"cpus": 2, "cpu_model": "x", "memory_gib": 1, "os": "y", "python": "3"},
           "bandwidth": {"recording": str(inside), "error": f"FileNotFoundError: {elsewhere}: not found"},
           "baselines": {"gap": f"no recording ({data / 'kinect2-skeleton' / 'recorded_skeleton.json'})"},
           "fidelity": {"rows": [{"person": "p", "method": "skin", "skinning": "dqs", "imperfections": False,
                                    "person_file": inside, "error": "x"}], "renders": []},
           "latency": {"gap": f"see {elsewhere.parent}/ and {paths.ROOT}"}}
    write(out, tmp_path)
    for name in ("report.json", "report.md"):
        text = (tmp_path / name).read_text()
        for root in {str(paths.ROOT), str(paths.ROOT.resolve()), str(data), str(tmp_path), str(tmp_path.resolve())}:
            assert root not in text, (name, root)
        assert not re.search(r"(?<![\w.~/-])/[\w.+@-]+/", text), name  # no absolute path at all
    j = json.loads((tmp_path / "report.json").read_text())
    assert j["bandwidth"]["recording"] == "out/cache/report/persons/rigify-tall.glb"
    assert j["fidelity"]["rows"][0]["person_file"] == "out/cache/report/persons/rigify-tall.glb"
    assert "../shared/data/kinect2-skeleton/recorded_skeleton.json" in j["baselines"]["gap"]
    assert j["bandwidth"]["error"] == "FileNotFoundError: rec.json: not found"
    assert portable_path(str(paths.ROOT)) == "."


def test_the_report_says_what_it_runs_and_what_it_leaves_out():
    assert not set(RUNS) & set(LEFT_OUT)
    assert set(RUNS) | set(LEFT_OUT) == set(BENCHES) - {"report"}  # a new benchmark is placed in one
    # what it says it runs is what its runner runs (the bus bandwidth is no command; the baselines
    # section runs the skeleton benchmark's measurement)
    assert {name for name, _ in RUNNER_SECTIONS} - {"bandwidth"} == set(RUNS) - {"skeleton"}
    r = subprocess.run([sys.executable, "-m", "bodycast.cli", "bench", "report", "--help"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    for name in (*RUNS, *LEFT_OUT):
        assert name in r.stdout, name


def test_the_committed_report_holds_no_machine_path():
    for name in ("report.md", "report.json"):
        text = (paths.ROOT / "docs" / "report" / name).read_text()
        assert not re.search(r"(?<![\w.~/-])/[\w.+@-]+/", text), name
