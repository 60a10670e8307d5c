"""Imports of the package's own modules sit at module top: an import inside a function
hides a dependency from import-linter's layers (``lint-imports``) and from the reader.

Allowed below, one by one, are the in-function imports that remain in files other
engineers own this round (issue 20 lists them as debt): the CLI entry points keep
``bcicore --help`` from importing every subcommand's stack, and the live
commands' handlers need the ``app`` and ``lsl`` extras.
"""

from __future__ import annotations

import ast
from collections import Counter
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "bcicore"

#: (file relative to src/bcicore, imported module as written) -> how many times
ALLOWED = Counter({
    # the app extra (aiohttp: .probe, .measure, .server) loads only with the handler that
    # serves; .screens brings bcicore.p300's numba kernels, paid only by a page that is served
    ("app/cli.py", ".screens"): 1, ("app/cli.py", ".probe"): 1, ("app/cli.py", ".measure"): 1,
    ("app/cli.py", ".server"): 1,
    # `bcicore --help` without extras and without seconds of numba/scikit-learn imports
    ("cli.py", ".app.cli"): 1, ("cli.py", ".replay"): 2, ("cli.py", ".p300.speller"): 1,
    ("cli.py", ".stream.runner"): 1, ("cli.py", ".stream.sources"): 1,
    # the live commands' handlers: their parsers are part of `bcicore --help` (core only)
    # (calibrate: one module, bcicore.live.calibrate_command, imports the rest at its top)
    ("live/commands.py", ".calibrate_command"): 1,
    ("live/commands.py", "..persistence"): 1, ("live/commands.py", "..stream.recorder"): 1,
    ("live/commands.py", "..stream.sources"): 1, ("live/commands.py", ".virtual_subject"): 1,
    ("live/commands.py", ".virtual_p300"): 1, ("live/commands.py", ".session"): 2,
    ("live/commands.py", ".session_p300_command"): 1, ("live/commands.py", ".session_cli"): 1,
})


def _in_function_imports() -> Counter:
    found: Counter = Counter()
    for path in sorted(SRC.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            for sub in node.body:
                for inner in ast.walk(sub):
                    if isinstance(inner, ast.ImportFrom) and (
                            inner.level or (inner.module or "").startswith("bcicore")):
                        name = "." * inner.level + (inner.module or "")
                        found[(path.relative_to(SRC).as_posix(), name)] += 1
                    elif isinstance(inner, ast.Import):
                        for alias in inner.names:
                            if alias.name.split(".")[0] == "bcicore":
                                found[(path.relative_to(SRC).as_posix(), alias.name)] += 1
    return found


def test_no_new_in_function_import_of_our_own_modules():
    found = _in_function_imports()
    new = {k: v for k, v in found.items() if v > ALLOWED.get(k, 0)}
    assert not new, f"in-function imports of bcicore modules (move them to the top): {new}"


def test_the_allowance_shrinks_when_an_import_moves_up():
    found = _in_function_imports()
    stale = {k: v for k, v in ALLOWED.items() if found.get(k, 0) < v}
    assert not stale, f"no longer in a function, drop from ALLOWED: {stale}"


def _private_imports() -> list[tuple[str, str, str]]:
    found = []
    for root in (SRC, SRC.parent / "bcicore_robot"):
        for path in sorted(root.rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.ImportFrom) and (
                        node.level or (node.module or "").startswith("bcicore")):
                    found += [(path.relative_to(SRC.parent).as_posix(), node.module or ".",
                               a.name) for a in node.names
                              if a.name.startswith("_") and not a.name.startswith("__")]
    return found


def test_no_module_imports_another_modules_private_names():
    # a private name is the defining module's own: a module that needs it gets it public
    # (a private module such as _validation may hold public names for the package)
    assert _private_imports() == []
