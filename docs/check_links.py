"""Check that every relative link and image in README.md and docs/**/*.md hits a file.

``python docs/check_links.py`` prints each broken one (``file:line: target``) and exits
with status 1 if there is any. A target must exist and, inside a git checkout, be
tracked by git: a PNG that only exists because a command wrote it here (``*.png`` is
ignored outside ``docs/images/``) would be missing from a fresh clone. URLs
(``https:``, ``mailto:``, ...) and pure ``#anchors`` are not checked here; anchors inside
the site are checked by sphinx (``myst_heading_anchors``), whose warnings fail the build.

It also checks that every example that draws figures (``savefig``) shows them: its first
Markdown cell names ``--out docs/images/<folder>`` (what ``gallery_stage`` puts on its
gallery page), that folder holds committed PNGs, and a page of docs/ embeds one of them.
"""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import gallery_stage  # noqa: E402  (docs/ is not a package)

ROOT = Path(__file__).resolve().parent.parent
#: generated or build output: not pages of the repository
SKIP_DIRS = {"_build", "auto_examples", "generated"}

_FENCE = re.compile(r"^\s*(```|~~~)")
_CODE_SPAN = re.compile(r"(`+)(?:.+?)\1")
_MATH_SPAN = re.compile(r"\$\$.*?\$\$|(?<![\\$])\$[^$\s](?:[^$]*[^$\s])?\$")
# [text](target "title") and ![alt](target); the text may hold one level of brackets
_INLINE = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+[\"'][^)]*)?\)")
_REFDEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)")
_HTML = re.compile(r"<(?:img|a|source)\b[^>]*?\b(?:src|href)\s*=\s*[\"']([^\"']+)[\"']", re.I)
_SCHEME = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:")


def documents(root: Path = ROOT) -> list[Path]:
    """README.md and every Markdown file under docs/ (build output excluded)."""
    docs = [p for p in sorted((root / "docs").rglob("*.md"))
            if not SKIP_DIRS.intersection(p.relative_to(root).parts)]
    readme = root / "README.md"
    return ([readme] if readme.exists() else []) + docs


def targets(text: str) -> Iterable[tuple[int, str]]:
    """(line number, target) of every link and image outside code and math."""
    fenced = math = False
    for lineno, line in enumerate(text.splitlines(), start=1):
        if _FENCE.match(line) and not math:
            fenced = not fenced
            continue
        if fenced:
            continue
        line = _MATH_SPAN.sub("", _CODE_SPAN.sub("", line))
        if line.count("$$") % 2:  # a $$ block opens or closes on this line
            math = not math
            continue
        if math:
            continue
        for pattern in (_INLINE, _REFDEF, _HTML):
            for m in pattern.finditer(line):
                yield lineno, m.group(1)


def tracked_files(root: Path = ROOT) -> set[str] | None:
    """Paths git tracks under ``root`` (relative, POSIX); None outside a git checkout."""
    try:
        out = subprocess.run(["git", "-C", str(root), "ls-files", "-z"], check=True,
                             capture_output=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    return {p for p in out.decode("utf-8", "surrogateescape").split("\0") if p}


def broken(root: Path = ROOT, files: Iterable[Path] | None = None,
           tracked: set[str] | None = None) -> list[str]:
    """``"file:line: target (why)"`` for every relative target that is not a file here.

    ``tracked`` (repository-relative POSIX paths; :func:`tracked_files`) also requires
    each target to be tracked; a directory counts when a tracked file lies under it.
    """
    root = root.resolve()
    out = []
    for doc in files if files is not None else documents(root):
        for lineno, target in targets(doc.read_text(encoding="utf-8")):
            if _SCHEME.match(target) or target.startswith("#"):
                continue
            rel = target.split("#", 1)[0].split("?", 1)[0]
            if not rel:
                continue
            path = (root / rel.lstrip("/")) if rel.startswith("/") else (doc.parent / rel)
            path = path.resolve()
            where = f"{doc.relative_to(root).as_posix()}:{lineno}: {target}"
            if not path.is_relative_to(root):
                out.append(f"{where} (outside the repository)")
            elif not path.exists():
                out.append(f"{where} (no such file)")
            elif tracked is not None:
                name = path.relative_to(root).as_posix()
                if not (name in tracked or (path.is_dir()
                                            and any(t.startswith(name + "/") for t in tracked))):
                    out.append(f"{where} (not tracked by git)")
    return out


def unshown_figures(root: Path = ROOT, tracked: set[str] | None = None) -> list[str]:
    """``"examples/NAME.py: why"`` for every example that draws figures the docs do not
    show (see the module docstring); ``tracked`` as in :func:`broken`."""
    root = root.resolve()
    embedded = set()
    for doc in documents(root):
        for _, target in targets(doc.read_text(encoding="utf-8")):
            if target.endswith(".png") and not _SCHEME.match(target):
                path = (root / target.lstrip("/")) if target.startswith("/") \
                    else (doc.parent / target)
                embedded.add(path.resolve())
    out = []
    for example in sorted((root / "examples").glob("*.py")):
        if "savefig(" not in example.read_text(encoding="utf-8"):
            continue
        name = example.relative_to(root).as_posix()
        folders = gallery_stage.figure_folders(example)
        if not folders:
            out.append(f"{name}: draws figures, but its first cell names no "
                       "--out docs/images/<folder>")
        for folder in folders:
            images = (root / "docs" / "images" / folder).resolve()
            pngs = [p for p in sorted(images.glob("*.png")) if tracked is None
                    or p.relative_to(root).as_posix() in tracked]
            if not pngs:
                out.append(f"{name}: no committed PNG in docs/images/{folder}")
            elif not any(p.parent == images for p in embedded):
                out.append(f"{name}: no page of docs/ (or README.md) shows "
                           f"docs/images/{folder}")
    return out


def main() -> int:
    tracked = tracked_files(ROOT)
    problems = broken(ROOT, tracked=tracked) + unshown_figures(ROOT, tracked)
    for line in problems:
        print(line)
    n = len(documents(ROOT))
    print(f"checked the relative links and images of {n} Markdown files: "
          f"{len(problems)} broken", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
