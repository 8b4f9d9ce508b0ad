"""The report's run: which benchmarks it runs, in what order, with what sizes (:class:`Plan`),
each a section whose failure is a marked gap while the others still run (:func:`build`).

The sections, in order: ``bandwidth`` (:mod:`.bandwidth`, Table 9.1), ``scan``
(:mod:`benchmarks.scan`: processing and scan transmission, Table 9.4; first, because its model is
the one ``baselines`` measures), ``baselines`` (:mod:`benchmarks.baselines`, which runs
:mod:`benchmarks.skeleton`'s measurement), ``latency`` (:mod:`benchmarks.latency`, the skeleton
frame of Table 9.4) and ``fidelity`` (:mod:`benchmarks.fidelity`, last: the longest). Their results
are report.json's keys of the same names; :func:`benchmarks.report.tables.derive` then computes the
tables from them.
"""
from __future__ import annotations

import datetime as dt
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from bodycast import paths

from .. import baselines as bl
from ..lib.machine import commit, machine
from .plots import plots
from .tables import THESIS, derive


@dataclass(frozen=True)
class Plan:
    """How much each section measures."""
    scan_runs: int
    latency_frames: int
    persons: tuple[str, ...]  # "makehuman" (the default person) or a benchmarks.lib.persons recipe
    configs: tuple[tuple[str, str, bool], ...]  # (method, skinning, imperfections)
    fidelity_frames: int | None  # None: every frame of the motion phase
    worst_renders: int  # how many configurations get their worst frame rendered


FULL = Plan(10, 600, ("makehuman", "rigify-tall"),
            tuple((m, s, i) for m, s in (("skin", "dqs"), ("skin", "lbs"), ("cages", "dqs")) for i in (False, True)),
            90, 99)
QUICK = Plan(3, 150, ("makehuman",), (("skin", "dqs", False), ("cages", "dqs", False)), 12, 1)


@dataclass
class Run:
    """What the sections of one report share: the plan, the folder the renders go to, and the
    models the scan section's rigger built (the baselines measure the last)."""
    plan: Plan
    out_dir: Path
    models: list = field(default_factory=list)


class Steps:
    """Progress bars (rich) on stderr: one task per section, advanced by its steps."""

    def __init__(self, progress):
        self.p = progress
        self.task = None

    def section(self, name: str, total: int):
        self.task, self.total = self.p.add_task(name, total=total), total

    def step(self, text: str | None = None, advance: float = 1):
        if text:
            self.p.update(self.task, description=text)
        self.p.advance(self.task, advance)

    def done(self):
        self.p.update(self.task, completed=self.total)


def section_bandwidth(steps: Steps, out: dict, run: Run) -> None:
    from . import bandwidth

    steps.section("bandwidth: recording the synthetic session", 3)
    rec = bandwidth.recording()
    steps.step("bandwidth: replay -> segmenter -> rigger -> streamer")
    out["bandwidth"] = bandwidth.measure(rec, progress=lambda s: steps.step(f"bandwidth: {s}", 0))
    steps.step()


def section_scan(steps: Steps, out: dict, run: Run) -> None:
    from .. import scan

    plan = run.plan
    steps.section(f"scan: {plan.scan_runs} captures to first pose", plan.scan_runs + 1)
    steps.step("scan: making the synthetic capture")
    out["scan"] = scan.measure(plan.scan_runs, progress=lambda k, n: steps.step(f"scan: run {k}/{n}"),
                               on_model=run.models.append)


def section_baselines(steps: Steps, out: dict, run: Run) -> None:
    from bodycast.skeleton_file import load_recording

    from ..lib.options import kinectron_recording

    steps.section("baselines", 2)
    try:
        path = kinectron_recording()
        frames = load_recording(path)
    except FileNotFoundError as e:  # a clone without the third-party data: the synthetic session's skeleton
        from services.sensor.synthetic import SyntheticSource
        src = SyntheticSource(session="quick", color=False)
        frames = [(f.stamp_ns, f.bodies) for f in src.frames()]
        path = f"synthetic quick session ({e})"
    model = run.models[-1] if run.models else bl.synthetic_model()
    steps.step("baselines: model")
    out["baselines"] = bl.measure(model, frames, str(path))
    steps.step()


def section_latency(steps: Steps, out: dict, run: Run) -> None:
    from .. import latency

    from ..lib.options import kinectron_recording

    plan = run.plan
    steps.section(f"latency: {plan.latency_frames} skeleton frames", 1)
    try:
        rec = kinectron_recording()  # the real Kinect v2 recording the latency benchmark replays
    except FileNotFoundError as e:  # a clone without the third-party data
        out["latency"] = {"gap": f"no skeleton recording to replay ({e})"}
        return
    out["latency"] = latency.measure_once(plan.latency_frames, str(rec))  # one run: every frame's latency
    steps.step()


def _fidelity_people(plan: Plan) -> list[tuple[str, str | None, str | None]]:
    from ..lib import persons

    d = paths.ROOT / "out" / "cache" / "report" / "persons"
    people = []
    for name in plan.persons:
        if name == "makehuman":
            people.append((name, None, None))
        else:
            glb, jm = persons.make_person(name, d)
            people.append((name, str(glb), str(jm)))
    return people


def section_fidelity(steps: Steps, out: dict, run: Run) -> None:
    from .. import fidelity

    plan = run.plan
    runs = len(plan.persons) * len(plan.configs)
    steps.section("fidelity", runs)
    rows, renders = [], []
    for person, glb, jm in _fidelity_people(plan):
        for method, skinning, imperfect in plan.configs:
            how = method if method == "cages" else f"{method} {skinning}"  # cages are always rigid LBS
            label = f"{person} {how} imperfections {'on' if imperfect else 'off'}"
            steps.step(f"fidelity: {label}", 0)
            kw = {"person": glb, "joint_map": jm, "imperfections": imperfect, "method": method, "skinning": skinning,
                  "progress": lambda done, total, what, label=label: steps.step(f"fidelity: {label}: {what} {done}/{total}", 0)}
            if plan.fidelity_frames:
                kw["frames"] = plan.fidelity_frames
            row = {"person": person, "method": method, "skinning": skinning, "imperfections": imperfect, "label": label}
            try:
                r = fidelity.measure(**kw)
                row.update({k: v for k, v in fidelity.public(r).items() if k not in ("method", "skinning", "imperfections", "person")})
                row["person_name"] = r.get("person")
                if len(renders) < plan.worst_renders:
                    png = run.out_dir / f"worst-{person}-{how.replace(' ', '-')}-{'imperfect' if imperfect else 'clean'}.png"
                    fidelity.render_worst(r, png)
                    renders.append(png.name)
                    row["worst_png"] = png.name
            except Exception as e:  # noqa: BLE001 - one configuration failing must not lose the others
                row["error"] = f"{type(e).__name__}: {e}"
            rows.append(row)
            steps.step()
    out["fidelity"] = {"rows": rows, "renders": renders, "frames": plan.fidelity_frames}


#: (report.json key, section) in the order they run
SECTIONS = (("bandwidth", section_bandwidth), ("scan", section_scan), ("baselines", section_baselines),
            ("latency", section_latency), ("fidelity", section_fidelity))


def build(out_dir: Path, plan: Plan, quick: bool) -> dict:
    """Run every section of :data:`SECTIONS` (renders into ``out_dir``) -> the results report.json
    holds: the sections' (``{"error": ...}`` for one that raised), the derived tables, the plots'
    file names, the machine (its load as the report starts), commit, date and ``elapsed_s``."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    t0 = time.monotonic()
    out: dict = {"quick": quick, "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
                 "machine": machine(), "commit": commit(), "plan": plan.__dict__, "thesis": THESIS}
    run = Run(plan, out_dir)
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=Console(stderr=True)) as prog:
        steps = Steps(prog)
        for name, section in SECTIONS:
            try:
                section(steps, out, run)
            except Exception as e:  # noqa: BLE001 - a failed section is a marked gap, the rest still runs
                out[name] = {"error": f"{type(e).__name__}: {e}"}
                print(f"bench report: section {name} failed:\n{traceback.format_exc()}", file=sys.stderr)
            if steps.task is not None:
                steps.done()
    derive(out)
    out["plots"] = plots(out, out_dir)
    out["elapsed_s"] = round(time.monotonic() - t0, 1)
    return out


def failed(out: dict) -> list[str]:
    """The sections of ``out`` that raised."""
    return [name for name, _ in SECTIONS if "error" in (out.get(name) or {})]
