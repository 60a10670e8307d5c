"""The PbD example runs without the LASA data (synthetic fallback) and writes its outputs."""

import importlib.util
import json
import warnings
from pathlib import Path

import numpy as np

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "pbd_gmr_lasa.py"


def test_example_runs_on_synthetic_demos(tmp_path):
    spec = importlib.util.spec_from_file_location("pbd_gmr_lasa", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = module.main(["--out", str(tmp_path), "--synthetic", "--components", "4",
                           "--shapes", "Angle"])
    assert res["source"] == "synthetic"
    row = res["shapes"]["Angle"]["4"]
    assert np.isfinite(row["ours"]) and row["ours"] <= row["sklearn_same_init"] + 1e-3
    assert row["spread_aligned"] < row["spread_raw"]  # DTW brings the demos together
    assert (tmp_path / "lasa_gmr_K4.png").stat().st_size > 0
    assert (tmp_path / "gp_heading_field.png").stat().st_size > 0
    assert json.loads((tmp_path / "results.json").read_text())["gp_field"]["n_train"] > 0
