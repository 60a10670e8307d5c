"""Sphinx configuration of the bcicore documentation site.

Build (warnings are errors; nothing in ``examples/`` is executed)::

    docs/build.sh            # = sphinx-build -W --keep-going -b html docs docs/_build/html

Pages: every ``docs/*.md`` (MyST Markdown) through a glob in ``index.md``; the gallery:
``examples/*.py`` staged by ``gallery_stage.py`` and rendered by sphinx-gallery with
``plot_gallery`` off (figures: the committed PNGs of ``docs/images/``); the API reference:
autosummary over every public module of ``bcicore`` and ``bcicore_robot`` with numpydoc.
"""

from __future__ import annotations

import sys
import types
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "src"))  # document this checkout, not an installed copy
sys.path.insert(0, str(HERE))

import gallery_stage  # noqa: E402

import bcicore  # noqa: E402

# autosummary imports every submodule to list it, ``__main__`` included: importing
# ``bcicore.app.__main__`` would run ``python -m bcicore.app`` on sphinx-build's argv.
# An empty stand-in keeps any package's __main__ (private, not documented) unexecuted.
for _main in (ROOT / "src").glob("**/__main__.py"):
    _name = ".".join(_main.relative_to(ROOT / "src").with_suffix("").parts)
    sys.modules.setdefault(_name, types.ModuleType(_name))

project = "bcicore"
author = "bcicore developers"
copyright = "bcicore developers"
release = version = bcicore.__version__

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "sphinx_gallery.gen_gallery",
    "sphinxcontrib.mermaid",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
templates_path = ["_templates"]
exclude_patterns = [
    "_build",
    "images/**",  # PNGs and the table1.md the studies print next to their figures
    "auto_examples/*.ipynb",
    "auto_examples/*.py",
    "auto_examples/*.zip",
]
# a reference that does not resolve, a missing image, a page outside every toctree:
# each one is a warning, and the build treats warnings as errors
suppress_warnings: list[str] = []

# --- MyST: the pages are GitHub Markdown with $$ math and HTML comments (render.py's
# table markers); headings get anchors so "page.md#section" links resolve
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_fence_as_directive = ["mermaid"]  # ```mermaid blocks (as GitHub renders them)
myst_heading_anchors = 4

# --- API: autosummary (recursive, one page per module) + autodoc + numpydoc
autosummary_generate = True
autosummary_ignore_module_all = True
autodoc_default_options = {
    "members": True,
    "show-inheritance": True,
    "ignore-module-all": True,  # a package re-exporting names documents them once
}
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_preserve_defaults = True
numpydoc_show_class_members = False  # autodoc lists members; no second table
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False


def _skip_member(app, what, name, obj, skip, options):
    """Leave out scikit-learn's generated ``set_*_request`` methods (metadata routing).

    scikit-learn adds them to every estimator subclass; their docstrings point into
    scikit-learn's own docs (``:ref:`metadata_routing```), which this site cannot resolve.
    """
    if name.startswith("set_") and name.endswith("_request"):
        return True
    return None


def setup(app):
    app.connect("autodoc-skip-member", _skip_member)

# --- the gallery: staged copies of examples/, never executed
GALLERY_SRC = HERE / "_build" / "gallery_src"
gallery_stage.stage(ROOT / "examples", GALLERY_SRC, HERE)
sphinx_gallery_conf = {
    "examples_dirs": str(GALLERY_SRC.relative_to(HERE)),
    "gallery_dirs": "auto_examples",
    "plot_gallery": "False",
    "filename_pattern": r"^$",  # even with plot_gallery on, nothing runs
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "show_memory": False,
    "show_signature": False,
    "line_numbers": False,
    "min_reported_time": 10**9,
}

# --- HTML
html_theme = "pydata_sphinx_theme"
html_title = f"bcicore {version}"
html_theme_options = {
    "navigation_depth": 2,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
}
html_show_sourcelink = False
html_static_path: list[str] = []
