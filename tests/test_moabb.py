"""bcicore's SSVEP decoders as scikit-learn classifiers and MOABB pipelines.

The adapter (``bcicore.integrations.moabb``) imports without MOABB; the tests that run
MOABB itself skip, saying so, when it is not installed (the ``moabb`` extra).
"""

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from sklearn.base import clone, is_classifier
from sklearn.model_selection import StratifiedKFold, cross_val_score
from sklearn.pipeline import make_pipeline
from sklearn.utils import estimator_checks as checks

from bcicore.errors import NotFittedError, ValidationError
from bcicore.integrations.moabb import (
    SSVEPClassifier,
    label_frequency,
    moabb_pipelines,
    with_cue_channel,
)
from bcicore.simulate import ssvep_eeg

ROOT = Path(__file__).resolve().parent.parent
FREQS = (13.0, 17.0, 21.0)
LABELS = {13.0: "13", 17.0: "17", 21.0: "21", None: "rest"}

try:
    import moabb  # noqa: F401

    HAVE_MOABB = True
except ImportError:
    HAVE_MOABB = False
needs_moabb = pytest.mark.skipif(not HAVE_MOABB, reason="MOABB is not installed (the "
                                 "'moabb' extra: pip install -e '.[moabb]')")


def epochs(n_per_class=8, duration=2.0, rest=True, snr=0.4, seed=0):
    """Synthetic 2 s SSVEP epochs of 513 samples (MOABB's cue + 2-4 s at 256 Hz) and their
    labels as MOABB names them."""
    classes = [*FREQS, None] if rest else list(FREQS)
    X, y = [], []
    for i in range(n_per_class):
        for f in classes:
            x = ssvep_eeg(f, duration + 1 / 256 + 1.0, snr=snr,
                          random_state=seed * 1000 + 10 * i + classes.index(f))
            X.append(x[:, -513:])  # the stimulation settled, as at cue + 2 s
            y.append(LABELS[f])
    return np.asarray(X), np.asarray(y)


X4, Y4 = epochs()
X3, Y3 = epochs(rest=False)


# ---- the adapter as a scikit-learn estimator ---------------------------------------------

@pytest.mark.parametrize("check", [
    checks.check_no_attributes_set_in_init, checks.check_parameters_default_constructible,
    checks.check_get_params_invariance, checks.check_set_params,
    checks.check_estimator_cloneable, checks.check_estimator_repr,
    checks.check_estimator_tags_renamed, checks.check_valid_tag_types,
    checks.check_do_not_raise_errors_in_init_or_set_params, checks.check_estimators_unfitted,
], ids=lambda c: c.__name__)
def test_sklearn_checks_that_apply_to_an_epoch_classifier(check):
    # scikit-learn's generic fitting checks feed 2-D arrays of a few columns, which are
    # no SSVEP epochs; the checks on parameters, cloning and tags apply as they are
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check(type(SSVEPClassifier()).__name__, SSVEPClassifier())


def test_fit_keeps_parameters_and_learns_in_trailing_underscore_attributes():
    est = SSVEPClassifier("ssvep-tdcca", sfreq=256.0, params={"window": 2.0})
    before = {k: (dict(v) if isinstance(v, dict) else v) for k, v in est.get_params().items()}
    est.fit(X4, Y4)
    assert est.get_params() == before
    assert est.classes_.tolist() == ["13", "17", "21", "rest"]
    assert est.freqs_.tolist() == [13.0, 17.0, 21.0, 0.0]
    assert est.n_features_in_ == 8 and est.sfreq_ == 256.0 and est.fitted_detector_
    assert est.__sklearn_tags__().input_tags.three_d_array
    assert is_classifier(est)


def test_unfitted_predict_raises_sklearns_not_fitted_error():
    from sklearn.exceptions import NotFittedError as SkNotFitted

    with pytest.raises(SkNotFitted):
        SSVEPClassifier(sfreq=256.0).predict(X4)
    assert issubclass(NotFittedError, SkNotFitted)


@pytest.mark.parametrize("detector, params, floor", [
    ("ssvep-cca-lr", {"window": [1.0, 1.25, 1.5]}, 0.8),
    ("ssvep-tdcca", {"window": [1.5, 2.0]}, 0.8),
    ("ssvep-welch", {"window": 1.0, "hop": 0.5, "n_average": 3}, 0.5),
])
def test_each_decoder_classifies_two_second_epochs_in_cross_validation(detector, params,
                                                                       floor):
    # 4 classes (chance 0.25), 32 synthetic epochs of 513 samples, 4-fold
    est = make_pipeline(SSVEPClassifier(detector, sfreq=256.0, params=params))
    cv = StratifiedKFold(4, shuffle=True, random_state=0)
    scores = cross_val_score(est, X4, Y4, cv=cv)
    assert scores.mean() >= floor, scores


def test_training_free_detector_on_targets_only_is_not_fitted():
    est = SSVEPClassifier("ssvep-tdcca", sfreq=256.0, params={"window": 2.0}).fit(X3, Y3)
    assert not est.fitted_detector_
    assert np.mean(est.predict(X3) == Y3) >= 0.9


def test_labels_as_class_indices_with_freqs_and_clone_gives_the_same_predictions():
    y_index = np.searchsorted(np.unique(Y4), Y4)  # what MOABB's LabelEncoder hands over
    est = SSVEPClassifier(freqs=[13.0, 17.0, 21.0, 0.0], sfreq=256.0,
                          params={"window": [1.0, 1.5]})
    a = est.fit(X4[:16], y_index[:16]).predict(X4[16:])
    b = clone(est).fit(X4[:16], y_index[:16]).predict(X4[16:])
    assert a.dtype == y_index.dtype and set(a.tolist()) <= {0, 1, 2, 3}
    np.testing.assert_array_equal(a, b)
    named = SSVEPClassifier(sfreq=256.0, params={"window": [1.0, 1.5]})
    np.testing.assert_array_equal(np.unique(Y4)[a],
                                  named.fit(X4[:16], Y4[:16]).predict(X4[16:]))
    mapped = SSVEPClassifier(freqs={"13": 13, "17": 17, "21": 21, "rest": 0}, sfreq=256.0,
                             params={"window": [1.0, 1.5]}).fit(X4[:16], Y4[:16])
    np.testing.assert_array_equal(mapped.predict(X4[16:]), np.unique(Y4)[a])


def test_predict_proba_of_the_calibrated_decoder_is_in_classes_order():
    est = SSVEPClassifier(sfreq=256.0, params={"window": [1.0, 1.5]}).fit(X4, Y4)
    proba = est.predict_proba(X4)
    assert proba.shape == (len(X4), 4)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, atol=1e-9)
    np.testing.assert_array_equal(est.classes_[proba.argmax(axis=1)], est.predict(X4))
    assert not hasattr(SSVEPClassifier("ssvep-tdcca"), "predict_proba")


@pytest.mark.parametrize("make, match", [
    (lambda: SSVEPClassifier(sfreq=256.0).fit(X4[:, 0], Y4), "^X"),
    (lambda: SSVEPClassifier().fit(X4, Y4), "^sfreq"),
    (lambda: SSVEPClassifier(sfreq=256.0).fit(X4, np.searchsorted(np.unique(Y4), Y4)),
     "LabelEncoder"),
    (lambda: SSVEPClassifier(freqs=[13.0, 17.0], sfreq=256.0).fit(X4, Y4), "^freqs"),
    (lambda: SSVEPClassifier(freqs={"13": 13.0}, sfreq=256.0).fit(X4, Y4), "^freqs"),
    (lambda: SSVEPClassifier(sfreq=256.0).fit(X4, np.where(Y4 == "rest", "x", Y4)), "^y"),
    (lambda: SSVEPClassifier(sfreq=256.0, params={"sfreq": 100}).fit(X4, Y4), "^params"),
    (lambda: SSVEPClassifier("ssvep-tdcca", sfreq=256.0, params={"window": 3.0}).fit(X4, Y4),
     "^X: expected epochs of at least 768 samples"),
    (lambda: SSVEPClassifier("ssvep-tdcca", sfreq=256.0, params={"window": 2.0})
     .fit(X3, Y3).predict(X3[:, :4]), "^X: expected 8 channels"),
])
def test_bad_input_raises_a_validation_error_naming_the_argument(make, match):
    with pytest.raises(ValidationError, match=match):
        make()


def test_label_frequency_reads_moabb_class_names():
    assert [label_frequency(v) for v in ("13", "13.5 Hz", "21Hz", "Rest", 17, 0)] == \
        [13.0, 13.5, 21.0, 0.0, 17.0, 0.0]
    with pytest.raises(ValidationError, match="^y"):
        label_frequency(True)


def test_the_adapter_imports_without_moabb():
    # in a fresh interpreter where "import moabb" fails, as on an install without the extra
    code = ("import sys; sys.modules['moabb'] = None; sys.path.insert(0, sys.argv[1]); "
            "import bcicore.integrations.moabb as m; "
            "print(sorted(m.moabb_pipelines()), 'moabb' in sys.modules and "
            "sys.modules['moabb'] is not None)")
    out = subprocess.run([sys.executable, "-c", code, str(ROOT / "src")],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("]")[0] + "]" == str(["bcicore ssvep-cca-lr",
                                                  "bcicore ssvep-tdcca",
                                                  "bcicore ssvep-welch"])
    assert out.stdout.strip().endswith("False")


# ---- inside MOABB ---------------------------------------------------------------------------

def _synthetic_dataset():
    """A MOABB dataset of synthetic ssvep-exo-like sessions (no file, no download)."""
    from moabb.datasets.base import BaseDataset

    from bcicore.simulate import ssvep_session

    class SyntheticExo(BaseDataset):
        def __init__(self):
            super().__init__(subjects=[1], sessions_per_subject=1,
                             events={"13": 2, "17": 4, "21": 3, "rest": 1},
                             code="SyntheticExo", interval=[2, 4], paradigm="ssvep")

        def _get_single_subject_data(self, subject):
            runs = {}
            for k in (1, 2):
                s = ssvep_session(FREQS, n_per_class=5, snr=0.4, session=k, random_state=k)
                runs[str(k - 1)] = with_cue_channel(s)
            return {"0": runs}

        def data_path(self, subject, path=None, force_update=False, update_path=None,
                      verbose=None):
            return []

    return SyntheticExo()


@needs_moabb
def test_pipeline_files_run_in_moabbs_within_session_evaluation(tmp_path):
    from moabb.evaluations import WithinSessionEvaluation
    from moabb.paradigms import SSVEP
    from moabb.pipelines.utils import parse_pipelines_from_directory

    files = tmp_path / "pipelines"  # MOABB's parser leaves .lock files beside the YAML
    files.mkdir()
    for path in (ROOT / "pipelines").glob("*.yml"):
        (files / path.name).write_text(path.read_text())
    pipelines = {p["name"]: p["pipeline"]
                 for p in parse_pipelines_from_directory(str(files))}
    assert set(pipelines) == {"bcicore SSVEP CCA-LR", "bcicore SSVEP TDCCA",
                              "bcicore SSVEP Welch"}
    # the files and the example's moabb_pipelines() run the same detectors and windows
    in_files = {p[-1].detector: p[-1].params for p in pipelines.values()}
    in_code = {p[-1].detector: p[-1].params for p in moabb_pipelines().values()}
    assert in_files == in_code
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        evaluation = WithinSessionEvaluation(
            paradigm=SSVEP(n_classes=4), datasets=[_synthetic_dataset()], overwrite=True,
            random_state=42, hdf5_path=str(tmp_path), save_model=False)
        table = evaluation.process(pipelines)
    scores = dict(zip(table["pipeline"], table["score"]))
    assert set(scores) == set(pipelines)
    # 40 synthetic 2 s epochs, 4 classes (chance 0.25): the CCA decoders well above it
    assert scores["bcicore SSVEP CCA-LR"] >= 0.75, scores
    assert scores["bcicore SSVEP TDCCA"] >= 0.75, scores
    assert 0.0 <= scores["bcicore SSVEP Welch"] <= 1.0


@needs_moabb
@pytest.mark.data
def test_local_kalunga2016_is_read_by_moabb_from_the_mne_data_layout(tmp_path, monkeypatch):
    from bcicore.errors import DataNotFoundError
    from bcicore.integrations.moabb import local_kalunga2016, prepare_kalunga2016

    monkeypatch.setenv("MNE_DATA", str(tmp_path))
    monkeypatch.setenv("MNE_DATASETS_SSVEPEXO_PATH", str(tmp_path))
    try:
        runs = prepare_kalunga2016(tmp_path, [1])
    except DataNotFoundError as exc:
        pytest.skip(f"ssvep-exo recordings not found: {exc}")
    assert [p.name for p in runs[1]] == ["subject01_run1_raw.fif", "subject01_run2_raw.fif"]
    from moabb.paradigms import SSVEP

    dataset = local_kalunga2016(tmp_path, [1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        X, y, meta = SSVEP(n_classes=4).get_data(dataset, [1])
    assert X.shape == (64, 8, 513)  # cue + 2-4 s, both runs, 8 trials per class per run
    assert sorted(set(y)) == ["13", "17", "21", "rest"] and (y == "rest").sum() == 16
    assert not list(tmp_path.glob("**/NEMAR"))  # nothing fetched


def test_the_example_explains_every_option_in_its_help():
    # --help is answered before MOABB is imported: it works without the extra
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "moabb_ssvep_exo.py"),
                          "--help"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    for option in ("--data", "--mne-data", "--subjects", "--out", "--json", "--n-boot",
                   "--replot"):
        assert option in out.stdout
    assert "holds ssvep-exo/" in out.stdout and "MNE_DATA" in out.stdout
    assert out.stdout.count("(default:") >= 4


def test_the_example_redraws_its_figure_from_the_committed_results(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "moabb_ssvep_exo.py"),
                          "--replot", str(ROOT / "docs" / "results" / "moabb.json"),
                          "--out", str(tmp_path)], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    figure = tmp_path / "moabb_ssvep_exo.png"
    assert f"figure written to {figure}" in out.stdout
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
