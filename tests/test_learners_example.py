"""The PbD example runs without the LASA data (synthetic fallback) and writes its outputs."""

import argparse
import importlib.util
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "pbd_gmr_lasa.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("pbd_gmr_lasa", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_example_runs_on_synthetic_demos(example, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = example.main(["--out", str(tmp_path), "--synthetic", "--components", "4",
                            "--shapes", "Angle", "--seeds", "2",
                            "--json", str(tmp_path / "gmr.json")])
    assert res["source"] == "synthetic"
    row = res["shapes"]["Angle"]["4"]
    assert np.isfinite(row["ours"])
    # the plain mixture from our start is scikit-learn's EM from the same start
    assert abs(row["ours_plain"] - row["sklearn_same_init"]) < 1e-3
    assert row["spread_aligned"] < row["spread_raw"]  # DTW brings the demos together
    assert {"ours_kmeans", "ours_kmeans_n5", "ours_kmeanspp_n5", "ours_plain",
            "ours_median_seeds", "sklearn_own_median_seeds"} <= set(row)
    assert (tmp_path / "lasa_gmr_K4.png").stat().st_size > 0
    assert (tmp_path / "gp_heading_field.png").stat().st_size > 0
    assert json.loads((tmp_path / "results.json").read_text())["gp_field"]["n_train"] > 0
    doc = json.loads((tmp_path / "gmr.json").read_text())
    assert doc["command"].startswith("python examples/pbd_gmr_lasa.py --out")
    (flat,) = doc["rows"]  # one row per (shape, K), scalars only
    assert flat["shape"] == "Angle" and flat["K"] == 4
    assert all(isinstance(v, (int, float, str)) for v in flat.values())


def _run_protocol(example, tmp_path, flag: str) -> dict:
    """A protocol of the example on two synthetic shapes, K = 3, one seed."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return example.main(["--out", str(tmp_path), "--synthetic", "--components", "3",
                             "--shapes", "Angle", "Sine", "--seeds", "1", flag,
                             "--json", str(tmp_path / "cv.json")])


def test_cv_protocol_writes_summary(example, tmp_path):
    res = _run_protocol(example, tmp_path, "--cv")
    options = {r["option"] for r in res["cv"]}
    assert options == {*example.START_OPTIONS, "sklearn_own_init"}
    assert res["summary"]["ours"]["mean_diff"] == 0.0
    doc = json.loads((tmp_path / "cv.json").read_text())
    assert len(doc["rows"]) == 2 * len(options) and doc["summary"]


def test_joint_start_and_reg_time_protocol(example, tmp_path):
    res = _run_protocol(example, tmp_path, "--cv-reg-time")
    grid = {(st, c) for st in example.REG_TIME_STARTS for c in example.REG_TIME_CANDIDATES}
    assert {(r["start"], r["reg_time"]) for r in res["cv"]} == grid
    assert res["chosen"] in grid
    # the chosen pair is the lowest mean held-out MSE over the rows
    mean = {(st, c): np.mean([r["heldout_mse"] for r in res["cv"]
                              if (r["start"], r["reg_time"]) == (st, c)]) for st, c in grid}
    assert mean[res["chosen"]] == min(mean.values())
    assert res["summary"]["kmeans reg_time=0"]["mean_diff"] == 0.0
    assert {r["left_out"] for r in res["leave_one_shape_out"]} == {"Angle", "Sine"}
    doc = json.loads((tmp_path / "cv.json").read_text())
    assert (doc["chosen_start"], doc["chosen"]) == res["chosen"]


def test_synthetic_shapes_of_equal_name_length_differ(example):
    a, b = example.synthetic_demos("Sshape"), example.synthetic_demos("GShape")
    assert len("Sshape") == len("GShape")
    assert not np.allclose(a[0][:100], b[0][:100])
    again = example.synthetic_demos("Sshape")  # stable: the same name gives the same demos
    assert all(np.array_equal(x, y) for x, y in zip(a, again, strict=True))


def test_every_option_has_help_and_the_parser_a_description(example):
    parser = example.build_parser()
    assert parser.description and "GMR" in parser.description
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        assert action.help and len(action.help) > 10, action.dest
