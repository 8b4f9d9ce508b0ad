"""argparse for every bodycast command line: commands found by module name, usage errors in one line.

``bodycast NAME`` and ``bodycast bench NAME`` build their parsers with :class:`Parser`, so a bad
flag or value is answered like any other bad input (a missing file, a malformed recording): one
line ``PROG: error: MESSAGE (see PROG --help)`` on stderr and exit status 2 — never a usage block
or a traceback. ``--help`` is unchanged.
"""
from __future__ import annotations

import argparse
import importlib
from types import ModuleType


class Parser(argparse.ArgumentParser):
    """ArgumentParser with raw (pre-formatted) descriptions and one-line usage errors (exit 2)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def command(prog: str, module: str, description: str) -> tuple[Parser, ModuleType]:
    """Import a command module by name and build its parser -> (parser, module).

    A command module has ``add_arguments(parser)`` and ``run(args) -> int``; its ``DESCRIPTION``
    (when it has one) is the ``--help`` text, else ``description`` (the dispatch table's line).
    Used by ``bodycast NAME`` and ``bodycast bench NAME``, which know their commands only by name.
    """
    mod = importlib.import_module(module)
    p = Parser(prog=prog, description=getattr(mod, "DESCRIPTION", description))
    mod.add_arguments(p)
    return p, mod


def words(values) -> list[str]:
    """Items given apart (``--topics a b``) or several in one argument split by spaces or commas
    (``--topics "a b"``, ``--topics a,b``: compose passes one variable as one argument)."""
    return [w for v in values or () for w in v.replace(",", " ").split()]
