"""What every benchmark prints: one result dict, as aligned ``key value`` lines or one JSON object.

Each benchmark's ``add_arguments`` calls :func:`add_json_flag` and its ``run`` ends with
``return emit(result, args.json)``, which adds how busy the machine was
(:func:`benchmarks.lib.machine.load`) unless the result holds it already; latency benchmarks
summarise their samples with :func:`percentiles`, and several runs' figures with :func:`median` /
:func:`medians`.
"""
from __future__ import annotations

import json

import numpy as np

from .machine import load


def add_json_flag(p) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object")


def emit(result: dict, as_json: bool) -> int:
    """Print ``result`` (JSON-serialisable values) and :func:`~benchmarks.lib.machine.load` to
    stdout; 0 (the benchmark's exit status)."""
    result = {**result, **{k: v for k, v in load().items() if k not in result}}
    if as_json:
        print(json.dumps(result))
    else:
        w = max(map(len, result), default=0)
        for k, v in result.items():
            print(f"{k.ljust(w)}  {v}")
    return 0


def percentiles(lat_ms: list[float]) -> dict:
    """Samples in ms -> {p50_ms, p99_ms, max_ms} rounded to 1 us (None each when there are none)."""
    a = np.asarray(lat_ms, np.float64)
    if a.size == 0:
        return {"p50_ms": None, "p99_ms": None, "max_ms": None}
    return {"p50_ms": round(float(np.percentile(a, 50)), 3), "p99_ms": round(float(np.percentile(a, 99)), 3),
            "max_ms": round(float(a.max()), 3)}


def median(values: list):
    """The median of the values that are not None, rounded to 1 us (None when there are none):
    the headline of several runs."""
    values = [v for v in values if v is not None]
    return round(float(np.median(values)), 3) if values else None


def medians(runs: list[dict], keys) -> dict:
    """{key: :func:`median` of that figure over ``runs``} for each of ``keys``; a figure that is a
    dict (per hop, per part) is taken key by key the same way."""
    out = {}
    for k in keys:
        vals = [r[k] for r in runs]
        out[k] = medians(vals, vals[0]) if isinstance(vals[0], dict) else median(vals)
    return out
