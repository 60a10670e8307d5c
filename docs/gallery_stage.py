"""Stage ``examples/*.py`` for sphinx-gallery without executing them.

The examples are ``# %%`` scripts whose text cells are Markdown (``# %% [markdown]``),
and their first cell is a comment, not a module docstring. sphinx-gallery wants a
docstring holding an reStructuredText title and reads every text cell as rST, so
:func:`stage` writes a copy of each example into a build folder with

- the first Markdown cell turned into the rST module docstring (the page's title and
  introduction),
- the other Markdown cells converted to rST, still ``# %%`` text cells,
- the figures the example wrote into ``docs/images/<folder>`` (the folder its ``--out
  docs/images/...`` names in its text) shown under "Figures" and the first one used as
  the gallery thumbnail: the pictures are the committed PNGs, never the output of a run
  in the docs build.

The code itself is copied unchanged. The Markdown subset handled is what the examples
use: ``#`` headings, inline code, bold/italic, ``-``/``*``/``1.`` lists, links.
"""

from __future__ import annotations

import re
from pathlib import Path

HEADER = """\
Examples
========

Notebooks-as-scripts (``# %%`` cells) in ``examples/`` of the repository: each one runs
with ``python examples/NAME.py --help`` for its options and writes its figures (PNG) and,
with ``--json``, the measured figures of ``docs/results/``. They are **not executed** when
this site is built (several take minutes to an hour on real recordings); the figures shown
are the committed ones in ``docs/images/`` written by the command each page names.
"""

_MARKDOWN_CELL = re.compile(r"^# ?%% \[markdown\]\s*$")
_CELL = re.compile(r"^# ?%%")
_IMAGES_OUT = re.compile(r"--out\s+(?:#\s*)?docs/images/([\w.-]+)")
_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
_BULLET = re.compile(r"^(\s*)([-*+]|\d+[.)])\s+")
_UNDERLINE = {1: "=", 2: "-", 3: "~", 4: "^", 5: '"', 6: "'"}


def _inline(text: str) -> str:
    """Markdown inline markup -> rST (code spans, links, stray ``*``/``_``/``|``)."""
    spans: list[str] = []

    def keep(rst: str) -> str:
        spans.append(rst)
        return f"\x00{len(spans) - 1}\x00"

    # ``code`` already rST-style, then `code`: literal spans, protected from escaping
    text = re.sub(r"``(.+?)``", lambda m: keep(f"``{m.group(1)}``"), text, flags=re.S)
    text = re.sub(r"`([^`]+?)`", lambda m: keep(f"``{m.group(1).strip()}``"), text,
                  flags=re.S)
    text = re.sub(r"\[([^\]]+)\]\(([^)\s]+)\)",
                  lambda m: keep(f"`{m.group(1)} <{m.group(2)}>`__"), text)
    text = re.sub(r"\*\*(\S(?:.*?\S)?)\*\*", lambda m: keep(f"**{m.group(1)}**"), text,
                  flags=re.S)
    text = re.sub(r"(?<![\w*])\*(\S(?:[^*]*?\S)?)\*(?![\w*])",
                  lambda m: keep(f"*{m.group(1)}*"), text, flags=re.S)
    # what is left would start rST markup: *WAVE (emphasis), name_ (a reference), |x|
    text = text.replace("\\", "\\\\").replace("*", r"\*").replace("|", r"\|")
    text = re.sub(r"(\w)_(?=\W|$)", r"\1\\_", text)
    return re.sub("\x00(\\d+)\x00", lambda m: spans[int(m.group(1))], text)


def markdown_to_rst(lines: list[str]) -> list[str]:
    """Convert one Markdown cell (lines without their ``# `` prefix) to rST lines.

    Paragraph and list-item continuation lines are re-indented (Markdown allows lazy
    continuation, rST reads any indent change as a block quote), each paragraph's inline
    markup is converted as one piece so code spans may cross line breaks.
    """
    blocks: list[tuple[str, list[str]]] = []  # ("heading"|"para"|"item", lines)
    for line in lines:
        if not line.strip():
            blocks.append(("blank", []))
            continue
        heading = _HEADING.match(line)
        bullet = _BULLET.match(line)
        if heading and not line.startswith(" "):
            blocks.append(("heading", [line]))
        elif bullet:
            blocks.append(("item", [line]))
        elif blocks and blocks[-1][0] in ("para", "item"):
            blocks[-1][1].append(line.strip())
        else:
            blocks.append(("para", [line.strip()]))
    out: list[str] = []
    for kind, block in blocks:
        if kind == "blank":
            if out and out[-1] != "":
                out.append("")
            continue
        if kind == "heading":
            m = _HEADING.match(block[0])
            assert m is not None
            title = _inline(m.group(2))
            if out and out[-1] != "":
                out.append("")
            out += [title, _UNDERLINE[len(m.group(1))] * len(title), ""]
            continue
        if kind == "item":
            m = _BULLET.match(block[0])
            assert m is not None
            lead = m.group(1) + m.group(2) + " "
            body = _inline(" ".join([block[0][m.end():].strip(), *block[1:]]))
            if out and out[-1] != "" and not _BULLET.match(out[-1]) \
                    and not out[-1].startswith(" "):
                out.append("")  # rST needs a blank line between a paragraph and a list
            out.append(lead + body)
            continue
        out.append(_inline(" ".join(block)))
    while out and out[-1] == "":
        out.pop()
    return out


def _cells(source: list[str]) -> list[tuple[bool, list[str]]]:
    """Split a script into (is_markdown, lines) cells at ``# %%`` lines (kept in code)."""
    cells: list[tuple[bool, list[str]]] = []
    i = 0
    while i < len(source):
        if _MARKDOWN_CELL.match(source[i]):
            i += 1
            text = []
            while i < len(source) and source[i].startswith("#") and not _CELL.match(source[i]):
                text.append(source[i][2:] if source[i].startswith("# ") else source[i][1:])
                i += 1
            cells.append((True, text))
            continue
        if not cells or cells[-1][0]:
            cells.append((False, []))
        cells[-1][1].append(source[i])
        i += 1
    return cells


def figure_folders(path: Path) -> list[str]:
    """The ``docs/images/<folder>`` names that the example's first Markdown cell gives
    its ``--out`` (the folders whose committed PNGs its page shows)."""
    cells = _cells(path.read_text(encoding="utf-8").splitlines())
    if not cells or not cells[0][0]:
        return []
    return sorted({m.group(1) for m in _IMAGES_OUT.finditer("\n".join(cells[0][1]))})


def stage_example(path: Path, images: Path, srcdir: Path) -> str:
    """The staged text of one example (see the module docstring)."""
    source = path.read_text(encoding="utf-8").splitlines()
    cells = _cells(source)
    if not cells or not cells[0][0]:
        return path.read_text(encoding="utf-8")  # already a docstring-first script
    header = markdown_to_rst(cells[0][1])
    found = figure_folders(path)
    pngs = [p for name in found for p in sorted((images / name).glob("*.png"))]
    if pngs:
        header += ["", "Figures", "-------", "",
                   "Written by the command above (committed in ``docs/images/``; not "
                   "regenerated when the docs are built)."]
        for png in pngs:
            rel = png.relative_to(srcdir).as_posix()
            header += ["", f".. image:: /{rel}", f"   :alt: {png.stem}"]
    if '"""' in "\n".join(header):
        raise ValueError(f"{path}: triple quotes in the first Markdown cell")
    out = ['r"""', *header, '"""']
    if pngs:
        out.append(f"# sphinx_gallery_thumbnail_path = "
                   f"{pngs[0].relative_to(srcdir).as_posix()!r}")
    for is_markdown, lines in cells[1:]:
        if is_markdown:
            out += ["# %%"] + [f"# {x}" if x else "#" for x in markdown_to_rst(lines)]
        else:
            out += lines
    return "\n".join(out) + "\n"


def stage(examples: Path, target: Path, srcdir: Path) -> list[Path]:
    """Write the staged copy of every ``examples/*.py`` and the gallery header."""
    target.mkdir(parents=True, exist_ok=True)
    for old in target.glob("*.py"):
        old.unlink()
    (target / "GALLERY_HEADER.rst").write_text(HEADER, encoding="utf-8")
    written = []
    for path in sorted(examples.glob("*.py")):
        dest = target / path.name
        dest.write_text(stage_example(path, srcdir / "images", srcdir), encoding="utf-8")
        written.append(dest)
    return written
