"""Pseudo-online evaluation protocol and the ssvep-exo loader."""

from __future__ import annotations

import numpy as np
import pytest

import bcicore.plugins as plugins
from bcicore.errors import DataNotFoundError, ValidationError
from bcicore.evaluation.trials import (
    TrialResult,
    concatenate_trials,
    confusion_matrix,
    evaluate_trials,
    stream_session,
)
from bcicore.io.datasets import EXO_EVENT_FREQS, load_ssvep_exo
from bcicore.simulate import ssvep_session

FREQS = (13.0, 17.0, 21.0)


def test_concatenate_trials_shuffles_and_places_cues():
    data = np.arange(2 * 1000, dtype=float).reshape(2, 1000)
    onsets = np.array([100, 300, 500, 700])
    stream, cues, labels, order = concatenate_trials(data, onsets, np.array([1., 2., 3., 4.]),
                                                     sfreq=100.0, tmin=-0.5, tmax=1.0, rng=3)
    assert stream.shape == (2, 4 * 150)
    np.testing.assert_allclose(cues, [0.5, 2.0, 3.5, 5.0])
    assert sorted(order.tolist()) == [0, 1, 2, 3] and order.tolist() != [0, 1, 2, 3]
    for k, i in enumerate(order):  # each cue lands on its own trial's onset sample
        assert stream[0, int(round(cues[k] * 100))] == data[0, onsets[i]]
        assert labels[k] == i + 1
    with pytest.raises(ValidationError, match="onsets"):
        concatenate_trials(data, np.array([10]), np.array([1.0]), 100.0, tmin=-0.5)


def test_stream_session_scores_the_last_decision_before_cue_plus_4s():
    session = ssvep_session(FREQS, n_per_class=3, snr=0.8, random_state=5)
    det = plugins.create("detector", "ssvep-tdcca", sfreq=256.0, freqs=FREQS)
    trials = stream_session(det, session, random_state=0)
    assert len(trials) == len(session.onsets)
    targets = [t for t in trials if t.true != 0.0]
    assert np.mean([t.predicted == t.true for t in targets]) >= 0.9
    delays = [t.first_delay for t in targets if t.first_delay is not None]
    assert delays and all(0.0 <= d <= 5.0 for d in delays)


def test_leave_one_session_out_on_synthetic_sessions():
    sessions = [ssvep_session(FREQS, n_per_class=4, snr=0.7, session=k, random_state=k)
                for k in (1, 2)]
    result = evaluate_trials(
        lambda: plugins.create("detector", "ssvep-cca-lr", sfreq=256.0, freqs=FREQS),
        sessions)
    assert len(result.trials) == 32
    assert result.accuracy() >= 0.85
    cm = confusion_matrix(result.trials, (0.0, *FREQS))
    assert cm.sum() == 32 and np.trace(cm) == round(result.accuracy() * 32)
    with pytest.raises(ValidationError, match="classes"):
        confusion_matrix(result.trials, FREQS)  # rest missing
    with pytest.raises(ValidationError, match="sessions"):
        evaluate_trials(lambda: None, sessions[:1])


def test_missing_data_folder_says_where_to_get_it(tmp_path):
    with pytest.raises(DataNotFoundError, match="sylvchev/dataset-ssvep-exoskeleton"):
        load_ssvep_exo(1, path=tmp_path / "nowhere")
    with pytest.raises(DataNotFoundError, match="subject09"):
        load_ssvep_exo(9, path=tmp_path)
    with pytest.raises(ValidationError, match="subject"):
        load_ssvep_exo(0, path=tmp_path)


def test_ssvep_exo_loader_maps_event_codes_and_excludes_the_bad_session(ssvep_exo_path):
    assert EXO_EVENT_FREQS == {1: 0.0, 2: 13.0, 3: 21.0, 4: 17.0}
    sessions = load_ssvep_exo(8)
    assert [s.session for s in sessions] == [2, 3]  # session 1 excluded by the authors
    assert len(load_ssvep_exo(8, include_excluded=True)) == 3
    s = load_ssvep_exo(1, session=1)
    assert s.sfreq == 256.0 and s.data.shape[0] == 8
    assert s.raw.ch_names[0] == "Oz"
    X, y = s.epochs(0.0, 5.0)
    assert X.shape == (32, 8, 1280)
    assert sorted(np.unique(y).tolist()) == [0.0, 13.0, 17.0, 21.0]
    assert all(np.sum(y == f) == 8 for f in (0.0, 13.0, 17.0, 21.0))
    # a real 21 Hz trial has more power at 21 Hz than at 17 Hz at Oz (code 3 = 21 Hz)
    f = np.fft.rfftfreq(1280, 1 / 256.0)
    p = np.abs(np.fft.rfft(X[:, 0], axis=-1)) ** 2
    ratio21 = p[y == 21.0][:, f == 21.0].mean() / p[y == 17.0][:, f == 21.0].mean()
    assert ratio21 > 1.0
    with pytest.raises(ValidationError, match="session"):
        load_ssvep_exo(1, session=7)


def test_one_stream_is_scored_at_several_times():
    session = ssvep_session(FREQS, n_per_class=3, snr=0.8, random_state=6)
    det = plugins.create("detector", "ssvep-tdcca", sfreq=256.0, freqs=FREQS)
    trials = stream_session(det, session, score_at=(0.25, 4.0), random_state=0)
    single = stream_session(det, session, score_at=4.0, random_state=0)
    assert [t.predicted_at(4.0) for t in trials] == [t.predicted for t in single]
    assert all(t.at == (0.25, 4.0) and t.predicted == t.predicted_at(0.25) for t in trials)
    targets = [t for t in trials if t.true != 0.0]
    # 0.25 s after the cue the windows still hold the pause and the previous trial
    assert np.mean([t.predicted_at(0.25) == t.true for t in targets]) < \
        np.mean([t.predicted_at(4.0) == t.true for t in targets]) - 0.3
    with pytest.raises(ValidationError, match="^at"):
        trials[0].predicted_at(2.0)
    with pytest.raises(ValidationError, match="^score_at"):
        stream_session(det, session, score_at=(np.nan,))


def test_accuracy_at_a_scoring_time():
    sessions = [ssvep_session(FREQS, n_per_class=2, snr=0.8, session=k, random_state=10 + k)
                for k in (1, 2)]
    result = evaluate_trials(
        lambda: plugins.create("detector", "ssvep-tdcca", sfreq=256.0, freqs=FREQS),
        sessions, score_at=(2.0, 4.0))
    assert result.accuracy() == result.accuracy(at=2.0)
    assert 0.0 <= result.accuracy(at=2.0) <= result.accuracy(at=4.0) <= 1.0


def test_seconds_per_decision_times_one_decision_per_call():
    from bcicore.evaluation.trials import seconds_per_decision

    det = plugins.create("detector", "ssvep-tdcca", sfreq=256.0, freqs=FREQS)
    data = np.random.default_rng(0).standard_normal((8, 4 * 256))
    seconds = seconds_per_decision(det, data, repeat=3, number=2)
    # a wall time: positive and finite here; how small it is is benchmarks/' claim
    assert seconds > 0.0 and np.isfinite(seconds)
    with pytest.raises(ValidationError, match="^data"):
        seconds_per_decision(det, data[:, :100])
    with pytest.raises(ValidationError, match="^data"):  # too short to fill the windows
        seconds_per_decision(det, data[:, :400])


def test_the_confusion_matrix_counts_the_label_of_the_scoring_time_asked():
    """Trials scored at several times: each matrix counts the label at its own time."""
    trials = [TrialResult(1, 1, 13.0, 0.0, None, None, (1.0, 4.0), (0.0, 13.0)),
              TrialResult(1, 1, 17.0, 13.0, None, None, (1.0, 4.0), (13.0, 17.0)),
              TrialResult(1, 1, 0.0, 0.0, None, None, (1.0, 4.0), (0.0, 21.0))]
    classes = (0.0, 13.0, 17.0, 21.0)
    first = confusion_matrix(trials, classes)
    assert np.array_equal(first, confusion_matrix(trials, classes, at=1.0))
    assert first[1, 0] == 1 and first[2, 1] == 1 and first[0, 0] == 1
    late = confusion_matrix(trials, classes, at=4.0)
    assert late[1, 1] == 1 and late[2, 2] == 1 and late[0, 3] == 1 and late.sum() == 3
    with pytest.raises(ValidationError, match="at"):
        confusion_matrix(trials, classes, at=2.0)  # not one of the scoring times
    # every true label is a class, but a label scored at 4 s is not: named as predicted
    with pytest.raises(ValidationError, match=r"trials \(predicted\)"):
        confusion_matrix(trials, (0.0, 13.0, 17.0), at=4.0)
    with pytest.raises(ValidationError, match=r"trials \(true\)"):
        confusion_matrix(trials, (0.0, 13.0, 21.0))
