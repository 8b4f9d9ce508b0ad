"""The house rule: imports only point down, with no exemption.

schemas <- the floor (``bodycast``, its CLI included) <- services <- benchmarks. The CLI reaches the
services and the benchmarks only through module names (``COMMANDS``; ``BENCHES`` names
``benchmarks.<name>``), which must be real command modules. Checked statically (every ``import``, ``from ... import``, relative ones
resolved, and ``importlib.import_module`` / ``__import__`` with a constant name), so nothing has
to be imported to find a violation.
"""
from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest

from helpers_imports import imports

ROOT = Path(__file__).resolve().parent.parent
SERVICES = sorted(p.name for p in (ROOT / "services").iterdir() if p.is_dir() and (p / "__init__.py").exists())


def _under(m: str, top: str) -> bool:
    return m == top or m.startswith(top + ".")


def _files(folder: str) -> list[Path]:
    files = sorted((ROOT / folder).rglob("*.py"))
    assert files, f"no python files under {folder}/"
    return files


def test_the_floor_never_imports_services_or_benchmarks():
    """All of bodycast/, the CLI included."""
    for p in _files("bodycast"):
        for m in imports(p):
            assert not _under(m, "services"), f"{p.relative_to(ROOT)}: imports {m}"
            assert not _under(m, "benchmarks"), f"{p.relative_to(ROOT)}: imports {m}"
            if "cli" not in p.relative_to(ROOT / "bodycast").parts:
                assert not _under(m, "bodycast.cli"), f"{p.relative_to(ROOT)}: imports {m}"


@pytest.mark.parametrize("service", SERVICES)
def test_a_service_never_imports_another_service_the_cli_or_benchmarks(service):
    for p in _files(f"services/{service}"):
        for m in imports(p):
            where = f"{p.relative_to(ROOT)}: imports {m}"
            assert not _under(m, "bodycast.cli"), where
            assert not _under(m, "benchmarks"), where
            if _under(m, "services") and m != "services":
                assert m.split(".")[1] == service, where


def test_benchmarks_never_import_the_cli():
    for p in _files("benchmarks"):
        for m in imports(p):
            assert not _under(m, "bodycast.cli"), f"{p.relative_to(ROOT)}: imports {m}"


def test_the_checks_see_relative_and_dynamic_imports(tmp_path, monkeypatch):
    import helpers_imports
    monkeypatch.setattr(helpers_imports, "ROOT", tmp_path)
    f = tmp_path / "services" / "rigger" / "x.py"
    f.parent.mkdir(parents=True)
    f.write_text("from ..viewer import app\nfrom . import build\nimport importlib\n"
                 "importlib.import_module('benchmarks.rigger')\nfrom bodycast import cli\n")
    assert {"services.viewer.app", "services.rigger.build", "benchmarks.rigger", "bodycast.cli"} <= imports(f)


def _defines(path: Path) -> set[str]:
    """Top-level names a module binds (functions, classes, assignments, imports)."""
    names = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, ast.Assign):
            names |= {t.id for t in node.targets if isinstance(t, ast.Name)}
    return names


def _dispatch_tables():
    from benchmarks import BENCHES, module_of
    from bodycast.cli import COMMANDS
    return [("bodycast", n, m) for n, (m, _) in COMMANDS.items()] + [("bench", n, module_of(n)) for n in BENCHES]


@pytest.mark.parametrize("table,name,module", _dispatch_tables())
def test_every_dispatched_name_is_a_command_module(table, name, module):
    spec = importlib.util.find_spec(module)
    assert spec is not None and spec.origin, f"{table} {name}: no module {module}"
    missing = {"add_arguments", "run"} - _defines(Path(spec.origin))
    assert not missing, f"{table} {name}: {module} lacks {', '.join(sorted(missing))}"
