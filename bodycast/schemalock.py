"""Add-only schema discipline (cereal style), checked against schemas/lock.json.

The lock records, per schema, its version and each field's type (nested maps flattened with
dots). Rules a test enforces: a locked field never disappears or changes type within a version;
a field added without a version bump must be optional; a retired name is never in use.
``python -m bodycast.schemalock`` rewrites the lock after an intended, add-only change.
"""
from __future__ import annotations

import json
import sys

from . import schema as schemas
from .paths import schemas_dir


def flatten(fields: dict, prefix: str = "") -> dict[str, dict]:
    out = {}
    for k, spec in fields.items():
        name = prefix + k
        t = spec["type"]
        desc = {"type": t + (f":{spec['schema']}" if t == "ref" else ""), "optional": bool(spec.get("optional"))}
        if t == "ndarray":
            desc["dtype"] = spec["dtype"]
        out[name] = desc
        if t == "map":
            out.update(flatten(spec["fields"], name + "."))
        if t == "list" and spec["items"]["type"] == "map":
            out.update(flatten(spec["items"]["fields"], name + "[]."))
    return out


def current() -> dict:
    return {n: {"version": s.version, "fields": flatten(s.fields)} for n, s in sorted(schemas.load_all().items())}


def violations(lock: dict, now: dict) -> list[str]:
    bad = []
    for name, old in lock.items():
        if name not in now:
            bad.append(f"schema {name} was removed")
            continue
        new = now[name]
        if new["version"] < old["version"]:
            bad.append(f"{name}: version went down")
        if new["version"] == old["version"]:
            for f, d in old["fields"].items():
                if f not in new["fields"]:
                    bad.append(f"{name}.{f} removed without a version bump (rename it and list it in 'retired')")
                elif new["fields"][f]["type"] != d["type"] or new["fields"][f].get("dtype") != d.get("dtype"):
                    bad.append(f"{name}.{f} changed type without a version bump")
            for f, d in new["fields"].items():
                if f not in old["fields"] and not d["optional"] and _parent_locked(f, old["fields"]):
                    bad.append(f"{name}.{f} added as required without a version bump (make it optional)")
    for name, s in schemas.load_all().items():
        for r in s.retired:
            if r in s.fields:
                bad.append(f"{name}: retired field {r} is in use again")
    return bad


def _parent_locked(field: str, locked: dict) -> bool:
    """True when the field's enclosing map was already in the lock (or it is top-level)."""
    cut = max(field.rfind("."), 0)
    parent = field[:cut].removesuffix("[]")
    return parent == "" or parent in locked


def main() -> int:
    p = schemas_dir() / "lock.json"
    if p.exists():
        bad = violations(json.loads(p.read_text()), current())
        if bad and "--force" not in sys.argv:
            print("refusing to rewrite the lock:\n  " + "\n  ".join(bad))
            return 1
    p.write_text(json.dumps(current(), indent=1, sort_keys=True) + "\n")
    print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
