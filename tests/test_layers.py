"""The house rule: imports only point down (schemas <- bodycast floor <- services <- CLI)."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "import_module" and node.args \
                and isinstance(node.args[0], ast.Constant):
            out.add(node.args[0].value)
    return out


def test_floor_never_imports_services_or_the_cli():
    for p in (ROOT / "bodycast").rglob("*.py"):
        if "cli" in p.relative_to(ROOT / "bodycast").parts:
            continue
        for m in _imports(p):
            assert not m.startswith("services"), f"{p}: imports {m}"
            assert not m.startswith("bodycast.cli"), f"{p}: imports {m}"


def test_a_service_never_imports_another_service_or_the_cli():
    for svc in (ROOT / "services").iterdir():
        if not svc.is_dir() or svc.name.startswith("__"):
            continue
        for p in svc.rglob("*.py"):
            for m in _imports(p):
                assert not m.startswith("bodycast.cli"), f"{p}: imports {m}"
                if m.startswith("services."):
                    assert m.split(".")[1] == svc.name, f"{p}: imports {m}"
