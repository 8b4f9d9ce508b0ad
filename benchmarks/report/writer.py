"""report.json and report.md into a folder, with no path of the machine that made them.

The results name files by where this machine keeps them (the recording replayed, a test person's
glTF, a missing file in an error). Committed, such a path says nothing on another machine and
leaks this one's layout, so every string is written :func:`portable`: a path inside the checkout
relative to it (``out/cache/report/persons/rigify-tall.glb``), one in the third-party data folder
under its default place beside the checkout (``../shared/data/kinect2-skeleton/...``, wherever
``BODYCAST_DATA`` points), any other absolute path by its file name.
"""
from __future__ import annotations

import json
import re
from pathlib import Path, PurePath, PurePosixPath

from bodycast import paths

from .markdown import markdown

#: an absolute POSIX path of two or more parts inside any text (not "Mbit/s": a word before "/")
ABSOLUTE = re.compile(r"(?<![\w.~/-])/[\w.+@-]+(?:/[\w.+@-]*)+")
DATA_SHOWN_AS = PurePosixPath("..", "shared", "data")


def portable_path(path: str) -> str:
    """One absolute path as the report shows it (see the module's docstring)."""
    p = PurePosixPath(path)
    for base, shown in ((paths.shared_data_dir(), DATA_SHOWN_AS), (paths.ROOT, PurePosixPath())):
        for b in {PurePosixPath(base), PurePosixPath(Path(base).resolve())}:  # as named, and through links
            if p == b or b in p.parents:
                return str(shown / p.relative_to(b))
    return p.name


def portable(value):
    """``value`` (a report's results: dicts, lists, strings, paths, numbers) with every absolute
    path in its strings made :func:`portable_path`; keys are left as they are (the tables' keys
    are frame counts)."""
    if isinstance(value, PurePath):
        value = str(value)
    if isinstance(value, str):
        return ABSOLUTE.sub(lambda m: portable_path(m.group(0)), value)
    if isinstance(value, dict):
        return {k: portable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [portable(v) for v in value]
    return value


def write(out: dict, out_dir: Path) -> Path:
    """``out_dir``/report.json (every result) and report.md (:func:`markdown`), both
    :func:`portable` -> the path of report.md."""
    out = portable(out)
    (out_dir / "report.json").write_text(json.dumps(out, indent=1, default=lambda o: portable(str(o))) + "\n")
    md = out_dir / "report.md"
    md.write_text(markdown(out))
    return md
