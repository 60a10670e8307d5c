"""The issue's figures on the real recordings (skipped without ../shared/data)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from bcicore.errors import DataNotFoundError, ValidationError
from bcicore.io.datasets import load_bci2000, load_p300_unicorn
from bcicore.p300 import (
    CalibratedP300,
    P300Classifier,
    P300EnsembleClassifier,
    itr_optimal_threshold,
)
from bcicore.p300.evaluation import (
    anchor_epochs,
    anchor_pipeline,
    dynamic_stopping,
    grouped_cv_auc,
    spelling_accuracy,
)
from bcicore.p300.speller import CommandGrid

pytestmark = pytest.mark.data


def test_unicorn_loader(p300_unicorn_path):
    s = load_p300_unicorn(1, p300_unicorn_path)
    assert s.data.shape[0] == 8 and s.sfreq == 250.0
    assert s.is_target.sum() == 150 and (~s.is_target).sum() == 1050
    np.testing.assert_array_equal(np.bincount(s.groups), [240] * 5)  # 5 characters
    X, y = s.epochs()
    assert X.shape == (1200, 8, 150)
    with pytest.raises(DataNotFoundError):
        load_p300_unicorn(9, p300_unicorn_path)
    with pytest.raises(ValidationError):
        load_p300_unicorn(0, p300_unicorn_path)


def test_information_is_after_150_ms(p300_unicorn_path):
    """Sanity check against leakage: 0-150 ms epochs carry (almost) nothing."""
    s = load_p300_unicorn(1, p300_unicorn_path)
    X, y = s.epochs(0.0, 0.15)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        auc = grouped_cv_auc(P300Classifier(s.sfreq, decim=1, h_freq=12.0), X, y,
                             s.groups).mean()
    assert auc < 0.65


@pytest.mark.slow
def test_auc_vs_anchor_on_s1_s3(p300_unicorn_path):
    """Mean AUC (character-grouped 5-fold): ensemble >= 0.95 and above the anchor; the
    seed within 0.01 of the anchor."""
    pytest.importorskip("pyriemann")
    ens, seed, anchor = [], [], []
    for subject in (1, 2, 3):
        s = load_p300_unicorn(subject, p300_unicorn_path)
        X, y = s.epochs()  # raw epochs 0-600 ms
        Xa, _ = anchor_epochs(s)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ens.append(grouped_cv_auc(P300EnsembleClassifier(s.sfreq), X, y,
                                      s.groups).mean())
            seed.append(grouped_cv_auc(P300Classifier(s.sfreq), X, y, s.groups).mean())
            anchor.append(grouped_cv_auc(anchor_pipeline(), Xa, y, s.groups).mean())
    print(f"\nAUC ensemble {np.round(ens, 4)} seed {np.round(seed, 4)} "
          f"anchor {np.round(anchor, 4)}")
    assert np.mean(ens) >= 0.95  # measured 0.9533
    assert np.mean(ens) >= np.mean(anchor) + 0.015  # measured +0.028
    assert np.mean(seed) >= np.mean(anchor) - 0.01


def test_bci2000_calibrated_dynamic_stopping(p300_bci2000_path):
    """eeg3_2 (trained on eeg3_1): every character right with <= 3.0 repetitions on
    average, stopping on the calibrated posterior at the threshold learned on eeg3_1."""
    train = load_bci2000(p300_bci2000_path / "eeg3_1.dat")
    test = load_bci2000(p300_bci2000_path / "eeg3_2.dat")
    grid = CommandGrid.from_flat(test.grid, test.n_rows, test.n_cols)
    X, y = train.epochs()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cal = CalibratedP300(P300EnsembleClassifier(train.sfreq)).fit(X, y)
    # BCI2000 parameters of the runs: 125 ms flash + 125 ms ISI, 3.5 + 5 s between
    threshold, _ = itr_optimal_threshold(cal, grid, 0.25, 8.5)
    assert 0.7 <= threshold <= 0.95  # measured 0.85-0.9 over simulation seeds
    Xt, _ = test.epochs()
    llr = cal.log_likelihood_ratio(Xt)
    res = dynamic_stopping(llr, test.codes, test.groups, grid, threshold)
    assert [r["selected"] for r in res] == test.target_text == list("6MK?")
    assert np.mean([r["repetitions"] for r in res]) <= 3.0  # measured 2.5-2.75
    # the fixed, conservative threshold is right too, later (measured 6, 3, 4, 3)
    safe = dynamic_stopping(llr, test.codes, test.groups, grid, 0.99)
    assert "".join(r["selected"] for r in safe) == "6MK?"
    assert all(r["posterior"] >= 0.99 for r in safe)


def test_bci2000_spelling_within_three_repetitions(p300_bci2000_path):
    train = load_bci2000(p300_bci2000_path / "eeg3_1.dat")
    test = load_bci2000(p300_bci2000_path / "eeg3_2.dat")
    assert train.target_text == list("T3OF") and test.target_text == list("6MK?")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        acc, picks = spelling_accuracy(P300Classifier(train.sfreq), train, test, 15)
    assert acc[2] == 1.0, picks[2]  # every character right after 3 repetitions
    assert np.all(acc[2:] == 1.0)


def test_the_example_evaluates_other_subjects_under_their_own_names(
        p300_unicorn_path, p300_bci2000_path, tmp_path):
    # a folder laid out as the public set's: subject 5 (here a copy of S2's file by a
    # symbolic link) is evaluated and reported as S5, the BCI2000 runs found beside it
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    data = tmp_path / "data"
    (data / "p300-unicorn").mkdir(parents=True)
    (data / "p300-unicorn" / "S5.mat").symlink_to(Path(p300_unicorn_path) / "S2.mat")
    (data / "p300-bci2000").symlink_to(Path(p300_bci2000_path), target_is_directory=True)
    example = Path(__file__).resolve().parents[1] / "examples" / "p300_evaluation.py"
    env = {**os.environ, "BCICORE_DATA": str(tmp_path / "none"), "MPLBACKEND": "Agg",
           "OMP_NUM_THREADS": "1"}
    subprocess.run([sys.executable, str(example), "--data", str(data), "--subjects", "5",
                    "--mappings", "2", "--json", str(tmp_path / "r.json"), "--out",
                    str(tmp_path / "figs")], env=env, capture_output=True, text=True,
                   timeout=900, check=True)
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["real_unicorn"] and r["real_bci2000"]
    assert r["subjects"] == ["S5"] and r["loso"]["subjects"] == ["S5", "eeg3"]
    assert [row["subject"] for row in r["unicorn_stopping"]] == [5]
    assert "--subjects 5" in r["command"]
    # the same recording as S2: the same single-flash AUC as the committed S2 figure
    committed = json.loads((example.parents[1] / "docs" / "results" / "p300.json")
                           .read_text())
    assert abs(r["auc"]["p300-ensemble"][0] - committed["auc"]["p300-ensemble"][1]) < 1e-9
