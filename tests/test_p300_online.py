"""Streaming P300 detector: same scores and selections as the offline path."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from bcicore.errors import NotFittedError, ValidationError
from bcicore.p300 import P300Classifier
from bcicore.p300.online import P300StreamDetector
from bcicore.p300.speller import SpellerDecoder
from bcicore.protocols import StreamDetector, StreamEvent
from bcicore.simulate.p300 import p300_session


@pytest.fixture(scope="module")
def trained():
    train = p300_session(6, n_repetitions=5, amplitude=0.8, random_state=0)
    test = p300_session(4, n_repetitions=5, amplitude=0.8, random_state=5)
    X, y = train.epochs()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        clf = P300Classifier(train.sfreq, cv=5).fit(X, y)
    return clf, test


@pytest.mark.parametrize("chunk", [1, 32, 500])
def test_stream_matches_offline(trained, chunk):
    clf, test = trained
    det = P300StreamDetector(clf, test.grid, test.sfreq, n_repetitions=5)
    assert isinstance(det, StreamDetector)
    decisions = []
    pending = list(zip(test.onsets.tolist(), test.codes.tolist(), strict=True))
    for start in range(0, test.data.shape[1], chunk):
        stop = min(start + chunk, test.data.shape[1])
        events = []
        while pending and pending[0][0] < stop:  # markers arrive with their samples
            events.append(StreamEvent(*pending.pop(0)))
        decisions += det.update(test.data[:, start:stop], events)
    # offline: same classifier on the same epochs, same accumulation
    Xt, _ = test.epochs()
    scores = clf.decision_function(Xt)
    offline = []
    for ci in range(len(test.target_text)):
        idx = np.flatnonzero(test.groups == ci)
        dec = SpellerDecoder(test.grid)
        dec.update(test.codes[idx], scores[idx])
        offline.append((dec.select()[0], dec.posterior().ravel()))
    assert [d.label for d in decisions] == [lab for lab, _ in offline]
    assert all(d.label in det.classes_ for d in decisions)
    for d, (_, post) in zip(decisions, offline, strict=True):
        np.testing.assert_allclose(d.scores, post, rtol=1e-9, atol=1e-12)
        assert d.confident
    assert [d.label for d in decisions] == test.target_text
    # memory stays bounded: an epoch waits for the quality check's lookahead to be scored
    assert det._buf.shape[1] <= chunk + det.n_times + det._monitor.lookahead + 1


def test_dynamic_stopping_stream(trained):
    clf, test = trained
    det = P300StreamDetector(clf, test.grid, test.sfreq, n_repetitions=5, threshold=0.9)
    events = list(zip(test.onsets.tolist(), test.codes.tolist(), strict=True))
    first = det.update(test.data[:, : test.onsets[39] + 200], events)  # 5 reps of char 1
    assert len(first) >= 1
    assert first[0].time <= (test.onsets[39] + 200) / test.sfreq


def test_bad_input(trained):
    clf, test = trained
    with pytest.raises(NotFittedError):
        P300StreamDetector(P300Classifier())
    det = P300StreamDetector(clf, test.grid, test.sfreq)
    with pytest.raises(ValidationError, match="events"):
        det.update(np.zeros((8, 10)), [(1.5, 1)])
    with pytest.raises(ValidationError, match="channels"):
        det.update(np.zeros((3, 10)))
    with pytest.raises(ValidationError, match="finite"):
        det.update(np.full((8, 10), np.nan))
    with pytest.raises(ValidationError, match="n_repetitions"):
        P300StreamDetector(clf, test.grid, test.sfreq, n_repetitions=0)


def test_unknown_marker_codes_are_logged_and_ignored(trained, caplog):
    clf, test = trained
    det = P300StreamDetector(clf, test.grid, test.sfreq, n_repetitions=5)
    n = test.onsets[39] + 200
    events = list(zip(test.onsets.tolist(), test.codes.tolist(), strict=True))
    with caplog.at_level("WARNING", logger="bcicore.p300.online"):
        out = det.update(test.data[:, :n], events + [(10, 99), (20, 0)])
    assert det.n_ignored_events == 2
    assert "99" in caplog.text
    assert [d.label for d in out][:1] == test.target_text[:1]


def test_bad_samples_skipped_never_scored(trained):
    clf, test = trained
    det = P300StreamDetector(clf, test.grid, test.sfreq, n_repetitions=5, on_bad="skip")
    data = test.data.copy()
    a = int(test.onsets[0]) + 50
    data[:, a:a + 10] = np.nan  # inside the epochs of the first flashes
    events = [(s, c) for s, c in zip(test.onsets.tolist(), test.codes.tolist(), strict=True)]
    out = det.update(data[:, : test.onsets[80] + 200], events)
    hit = sum(1 for s in test.onsets[:81] if s <= a + 9 and s + det.n_times > a)
    assert hit > 0 and det.n_bad_epochs == hit
    assert all(np.isfinite(d.scores).all() for d in out)



def _by_repetition(det, test, n_reps, chunk=16):
    """Character 1's repetitions one after the other, each cut from its first flash to
    its last epoch's end (plus the quality lookahead): a schedule per repetition, as a
    page flashes again after a decision; fed in chunks with their markers."""
    idx = np.flatnonzero(test.groups == 0)
    per = len(idx) // 5
    decisions, fed = [], 0
    for r in range(n_reps):
        sel = idx[r * per:(r + 1) * per]
        a, b = int(test.onsets[sel[0]]), int(test.onsets[sel[-1]]) + det.n_times + 64
        pending = [(int(o) - a + fed, int(c)) for o, c in zip(test.onsets[sel],
                                                                 test.codes[sel],
                                                                 strict=True)]
        for start in range(a, b, chunk):
            stop = min(start + chunk, b)
            events = []
            while pending and pending[0][0] < fed + stop - a:
                events.append(StreamEvent(*pending.pop(0)))
            decisions += det.update(test.data[:, start:stop], events)
        fed += b - a
    return decisions, idx, per


def _posterior(clf, test, sel):
    Xt, _ = test.epochs()
    dec = SpellerDecoder(test.grid)
    dec.update(test.codes[sel], clf.decision_function(Xt[sel]))
    return dec.posterior().ravel()


def test_carry_builds_on_unconfident_decisions_and_the_last_needs_only_a_decisive_one(
        trained):
    clf, test = trained
    # threshold 1: no decision passes it, so every one is unconfident unless it ends
    # a carry; one repetition per decision, two carried: 3 repetitions per selection
    det = P300StreamDetector(clf, test.grid, test.sfreq, n_repetitions=1, threshold=1.0,
                             carry=2)
    decisions, idx, per = _by_repetition(det, test, 5)
    assert len(decisions) == 5
    assert [d.confident for d in decisions] == [False, False, True, False, False]
    for k, d in enumerate(decisions):  # 1, 2, 3 repetitions summed, then afresh: 1, 2
        first = 0 if k < 3 else 3
        np.testing.assert_allclose(d.scores, _posterior(clf, test, idx[first * per:
                                                                       (k + 1) * per]),
                                   rtol=1e-9, atol=1e-12)
    assert decisions[2].label == test.target_text[0]
    assert decisions[2].scores.max() > 0.5  # decisive: what made it confident


def test_without_carry_an_undecided_user_never_gets_a_confident_decision(trained):
    clf, test = trained
    det = P300StreamDetector(clf, test.grid, test.sfreq, n_repetitions=1, threshold=1.0)
    assert det.carry == 0
    decisions, idx, per = _by_repetition(det, test, 5)
    assert len(decisions) == 5 and not any(d.confident for d in decisions)
    for k, d in enumerate(decisions):  # each repetition on its own
        np.testing.assert_allclose(d.scores, _posterior(clf, test, idx[k * per:(k + 1) * per]),
                                   rtol=1e-9, atol=1e-12)
    with pytest.raises(ValidationError) as err:
        P300StreamDetector(clf, test.grid, test.sfreq, carry=-1)
    assert err.value.argument == "carry"


def test_reset_keeps_the_carried_evidence_only_when_asked(trained):
    clf, test = trained
    det = P300StreamDetector(clf, test.grid, test.sfreq, n_repetitions=1, threshold=1.0,
                             carry=2)
    assert [d.confident for d in _by_repetition(det, test, 1)[0]] == [False]
    kept = det.decoder.sums.copy()
    assert np.abs(kept).sum() > 0
    det.reset(keep_carried=True)
    np.testing.assert_array_equal(det.decoder.sums, kept)
    det.reset()
    assert not det.decoder.sums.any() and not det.decoder.counts.any()
