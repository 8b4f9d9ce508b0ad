"""What a module imports, read from its source (no import runs): the layering test and the
container images' test (each image holds what its services import) share it."""
from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OURS = ("bodycast", "services", "benchmarks", "schemas")


def package(path: Path) -> list[str]:
    """Dotted package of a module file, as a list (``services/rigger/align.py`` -> services.rigger)."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return parts[:-1]


def imports(path: Path) -> set[str]:
    """Every module name a file imports: ``from a import b`` gives ``a`` and ``a.b`` (b may be a module)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the file's package
                pkg = package(path)
                base = pkg[:len(pkg) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            out.add(mod)
            out |= {f"{mod}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str) \
                and (getattr(node.func, "attr", None) == "import_module" or getattr(node.func, "id", None)
                     in ("import_module", "__import__")):
            out.add(node.args[0].value)
    return out


def module_files(module: str) -> list[Path]:
    """The source file of one of our modules (a package's __init__.py), or [] for none."""
    p = ROOT / Path(*module.split("."))
    for f in (p / "__init__.py", p.with_suffix(".py")):
        if f.exists():
            return [f]
    return []


def third_party(starts: list[str]) -> set[str]:
    """Top-level names of the non-stdlib packages that ``starts`` (our modules, dotted) import,
    following our own imports transitively (every import in a file, lazy ones included)."""
    seen, found, todo = set(), set(), list(starts)
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        top = m.split(".")[0]
        if top not in OURS:
            if top not in sys.stdlib_module_names and top != "__future__":
                found.add(top)
            continue
        parts = m.split(".")
        todo += [".".join(parts[:i]) for i in range(1, len(parts))]  # the packages' __init__ run too
        for f in module_files(m):
            todo += imports(f)
    return found
