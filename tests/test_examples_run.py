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
