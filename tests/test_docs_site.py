"""Every image and relative link of README.md and docs/**/*.md points at a tracked file,
and every example that draws figures has them committed and shown on a page.

The checker is ``docs/check_links.py`` (``docs/build.sh`` runs it after sphinx). These tests
run it on the repository and on small trees with a broken link or an unshown figure, so it
can fail.
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def check():
    spec = importlib.util.spec_from_file_location("docs_check_links",
                                                  ROOT / "docs" / "check_links.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_link_and_image_of_the_docs_is_a_tracked_file(check):
    docs = check.documents(ROOT)
    assert ROOT / "README.md" in docs and ROOT / "docs" / "robot.md" in docs
    images = [t for d in docs for _, t in check.targets(d.read_text()) if t.endswith(".png")]
    assert len(images) >= 8  # docs/robot.md and docs/app.md show pictures
    assert check.broken(ROOT, docs, tracked=check.tracked_files(ROOT)) == []


def _tree(tmp_path: Path, page: str) -> Path:
    (tmp_path / "docs" / "images").mkdir(parents=True)
    (tmp_path / "docs" / "images" / "ok.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    (tmp_path / "docs" / "other.md").write_text("# other\n\n## A section\n")
    (tmp_path / "README.md").write_text("[docs](docs/page.md)\n")
    (tmp_path / "docs" / "page.md").write_text(page)
    return tmp_path


def test_a_missing_image_or_page_is_reported(check, tmp_path):
    root = _tree(tmp_path, "# page\n\n![ok](images/ok.png) [other](other.md#a-section)\n"
                           "![gone](images/gone.png)\n\nsee [the missing page](missing.md)\n"
                           '<img src="images/absent.png">\n[ref]: ../nowhere.txt\n')
    problems = check.broken(root)
    assert problems == ["docs/page.md:4: images/gone.png (no such file)",
                        "docs/page.md:6: missing.md (no such file)",
                        "docs/page.md:7: images/absent.png (no such file)",
                        "docs/page.md:8: ../nowhere.txt (no such file)"]


def test_urls_anchors_code_and_math_are_not_links(check, tmp_path):
    page = ("# page\n\n[site](https://example.org/x.png) [top](#page) `[x](no.md)`\n\n"
            "```text\n![fenced](no.png)\n```\n\n$$F[x](f_k)$$ and $g[y](z)$\n")
    assert check.broken(_tree(tmp_path, page)) == []


def test_an_untracked_file_is_reported(check, tmp_path):
    """A picture that exists here but is not in git would be missing from a fresh clone."""
    if shutil.which("git") is None:
        pytest.skip("needs the git program")
    root = _tree(tmp_path, "# page\n\n![ok](images/ok.png) [other](other.md)\n")
    subprocess.run(["git", "init", "-q", str(root)], check=True)
    subprocess.run(["git", "-C", str(root), "add", "README.md", "docs/page.md",
                    "docs/other.md"], check=True)
    assert check.broken(root, tracked=check.tracked_files(root)) == [
        "docs/page.md:3: images/ok.png (not tracked by git)"]
    subprocess.run(["git", "-C", str(root), "add", "docs/images/ok.png"], check=True)
    assert check.broken(root, tracked=check.tracked_files(root)) == []


def test_the_command_exits_non_zero_on_a_broken_link(tmp_path):
    root = _tree(tmp_path, "# page\n\n![gone](images/gone.png)\n")
    for name in ("check_links.py", "gallery_stage.py"):
        (root / "docs" / name).write_text((ROOT / "docs" / name).read_text())
    run = subprocess.run(["python", str(root / "docs" / "check_links.py")],
                         capture_output=True, text=True)
    assert run.returncode == 1
    assert "docs/page.md:3: images/gone.png (no such file)" in run.stdout


def test_every_example_that_draws_figures_shows_them_in_the_docs(check):
    """The examples write PNGs; each names its docs/images folder, whose committed
    pictures a page of docs/ shows (and the gallery page of the example)."""
    drawing = [p for p in sorted((ROOT / "examples").glob("*.py"))
               if "savefig(" in p.read_text()]
    assert len(drawing) >= 12
    assert check.unshown_figures(ROOT, tracked=check.tracked_files(ROOT)) == []


EXAMPLE = """# %% [markdown]
# # An example
#
# Run: `python examples/draw.py --out {out}`

# %%
import matplotlib.pyplot as plt
plt.figure().savefig("x.png")
"""


def test_an_example_whose_figures_are_not_shown_is_reported(check, tmp_path):
    root = _tree(tmp_path, "# page\n")
    (root / "examples").mkdir()
    example = root / "examples" / "draw.py"
    example.write_text(EXAMPLE.format(out="figures/draw"))
    (root / "examples" / "quiet.py").write_text("# %% [markdown]\n# # Draws nothing\n")
    assert check.unshown_figures(root) == [
        "examples/draw.py: draws figures, but its first cell names no "
        "--out docs/images/<folder>"]
    example.write_text(EXAMPLE.format(out="docs/images/draw"))
    assert check.unshown_figures(root) == [
        "examples/draw.py: no committed PNG in docs/images/draw"]
    (root / "docs" / "images" / "draw").mkdir()
    (root / "docs" / "images" / "draw" / "a.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    assert check.unshown_figures(root) == [
        "examples/draw.py: no page of docs/ (or README.md) shows docs/images/draw"]
    (root / "docs" / "page.md").write_text("# page\n\n![a](images/draw/a.png)\n")
    assert check.unshown_figures(root) == []
    if shutil.which("git") is not None:  # a picture only on this disk is not committed
        subprocess.run(["git", "init", "-q", str(root)], check=True)
        subprocess.run(["git", "-C", str(root), "add", "docs/page.md"], check=True)
        assert check.unshown_figures(root, tracked=check.tracked_files(root)) == [
            "examples/draw.py: no committed PNG in docs/images/draw"]
