"""The P300, menu and SSVEP seed examples run end to end on their synthetic fallbacks."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize("script, extra", [
    ("menu_simulated_users.py", ["--runs", "20"]),
    ("p300_evaluation.py", []),
    ("p300_calibration_size.py", []),
    ("ssvep_calibration_seeds.py", ["--subjects", "1", "2", "--seeds", "0", "1"]),
])
def test_example_runs_without_data_and_writes_pngs(script, extra, tmp_path):
    empty = tmp_path / "no-data"
    empty.mkdir()
    env = {**os.environ, "BCICORE_DATA": str(empty), "MPLBACKEND": "Agg",
           "OMP_NUM_THREADS": "1"}
    out = tmp_path / "figs"
    run = subprocess.run([sys.executable, str(EXAMPLES / script), "--out", str(out), *extra],
                         env=env, capture_output=True, text=True, timeout=900, check=True)
    pngs = list(out.glob("*.png"))
    assert pngs and all(p.stat().st_size > 5_000 for p in pngs)
    # the example says where its figures went
    assert f"figures written to {out}" in run.stdout


def test_marker_timing_example_finds_the_late_markers_of_its_synthetic_subject(tmp_path):
    """The synthetic fallback makes subject 2's markers 2 s late: the example must flag
    it (and only it) by about -2 s, and say which figures and records it wrote."""
    import json

    empty = tmp_path / "no-data"
    empty.mkdir()
    env = {**os.environ, "BCICORE_DATA": str(empty), "MPLBACKEND": "Agg",
           "OMP_NUM_THREADS": "1"}
    out, record = tmp_path / "figs", tmp_path / "timing.json"
    run = subprocess.run([sys.executable, str(EXAMPLES / "ssvep_marker_timing.py"),
                          "--subjects", "1", "2", "3", "--out", str(out), "--json",
                          str(record)], env=env, capture_output=True, text=True,
                         timeout=900, check=True)
    assert f"figures written to {out}" in run.stdout
    assert all(p.stat().st_size > 5_000 for p in out.glob("*.png")) and list(out.glob("*.png"))
    d = json.loads(record.read_text())
    assert d["source"] == "synthetic"
    assert list(d["flagged"]) == ["2"]
    assert abs(d["flagged"]["2"]["lag"] + 2.0) <= 0.25
    # moved back by the estimate, its trials are right as the others' are
    best = d["flagged"]["2"]["moved"][f"{d['flagged']['2']['shift']:+.2f}"]
    assert best is not None and best["4"] >= 0.8
