"""The SSVEP example runs end to end (synthetic fallback) and writes its figures."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "ssvep_exo_evaluation.py"


def test_ssvep_example_runs_without_data_and_writes_figures(tmp_path):
    env = {**os.environ, "BCICORE_DATA": str(tmp_path), "MPLBACKEND": "Agg",
           "OMP_NUM_THREADS": "1"}
    out = tmp_path / "figs"
    result = subprocess.run(
        [sys.executable, str(EXAMPLE), "--subjects", "1", "--out", str(out),
         "--json", str(tmp_path / "r.json")],
        env=env, capture_output=True, text=True, timeout=600, check=True)
    assert "synthetic" in result.stdout and "sylvchev" in result.stdout
    for name in ("spectrum.png", "confusion.png", "accuracy_per_subject.png"):
        assert (out / name).stat().st_size > 10_000
    results = json.loads((tmp_path / "r.json").read_text())
    assert results["source"] == "synthetic"
    tdcca = results["detectors"]["TD-CCA"]
    assert 0.0 <= tdcca["acc4_mean"] <= 1.0 and tdcca["acc3_mean"] > 0.5
