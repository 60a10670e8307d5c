#!/bin/sh
# Build the documentation site: warnings are errors, every warning reported (--keep-going),
# nothing in examples/ executed; then check the Markdown pages' relative links and images.
# Usage: docs/build.sh [extra sphinx-build options]   (from any directory)
# Needs the docs extra: pip install -e ".[docs]" (plus the extras the API imports: robot,
# lsl, app; "all" has them).
set -eu
cd "$(dirname "$0")/.."
python -m sphinx -W --keep-going -b html -q docs docs/_build/html "$@"
python docs/check_links.py
echo "docs built: docs/_build/html/index.html"
