"""Continuous P300 stream simulators: synthetic ERPs and a recording replayed."""

from __future__ import annotations

import numpy as np
import pytest

from bcicore.errors import ValidationError
from bcicore.p300.speller import CommandGrid
from bcicore.simulate.p300_stream import (
    SNR_ACCURACY_TABLE,
    ReplayP300Stream,
    SyntheticP300Stream,
    measure_selection_accuracy,
    record_calibration,
    snr_for_selection_accuracy,
)

GRID = CommandGrid()


def _stream_all(stream, sizes):
    chunks, events = [], []
    for n in sizes:
        x, ev = stream.read(n)
        chunks.append(x)
        events += ev
    return np.concatenate(chunks, axis=1), events


def test_synthetic_stream_is_the_same_however_chunked():
    def run(sizes):
        st = SyntheticP300Stream(1.0, random_state=3)
        st.attend("@FWRD")
        st.start_trial(2, random_state=5)
        return _stream_all(st, sizes)

    a, ea = run([25] * 40)
    b, eb = run([7, 300, 13, 680])
    assert a.shape == b.shape == (8, 1000)
    np.testing.assert_array_equal(a, b)
    assert ea == eb and len(ea) == 16


def test_synthetic_schedule_targets_and_markers():
    st = SyntheticP300Stream(1.0, random_state=0)
    st.attend("#GBYE")  # row 2 (code 2), column 4 (code 8)
    st.start_trial(3, random_state=1)
    x, events = _stream_all(st, [50] * 60)
    assert not st.trial_active
    assert [(f.sample, f.code) for f in st.flashes] == [tuple(e) for e in events]
    codes = np.array([f.code for f in st.flashes])
    assert len(codes) == 24
    for rep in codes.reshape(3, 8):  # every row and column once per repetition
        assert sorted(rep) == list(range(1, 9))
    onsets = np.array([f.sample for f in st.flashes])
    assert np.all(np.diff(onsets) == 50)  # 200 ms at 250 Hz
    assert [f.target for f in st.flashes] == [c in (2, 8) for c in codes]
    for c in range(1, 9):  # >= 600 ms between flashes of one row/column
        assert np.diff(onsets[codes == c]).min() >= 150


def test_synthetic_erp_has_the_users_p300():
    snr, noise = 2.0, 10e-6
    st = SyntheticP300Stream(snr, noise_std=noise, random_state=4)
    X, y = record_calibration(st, n_selections=12, n_repetitions=3, random_state=4)
    assert X.shape == (288, 8, 150) and y.mean() == pytest.approx(0.25)
    diff = X[y == 1].mean(axis=0) - X[y == 0].mean(axis=0)
    peak = np.unravel_index(np.argmax(diff), diff.shape)
    assert 3 <= peak[0] <= 5  # centro-parietal channels (P3 gain peaks at 60 % back)
    assert 0.25 <= peak[1] / 250 <= 0.40  # P3 latency 0.32 s
    # mean of a log-normal(0, 0.3) amplitude is 1.046; averaging leaves noise of ~0.1 snr
    assert diff.max() == pytest.approx(snr * noise * 1.046, rel=0.35)


def test_attention_and_arguments_are_checked():
    st = SyntheticP300Stream(1.0, random_state=0)
    with pytest.raises(ValidationError, match="label"):
        st.attend("@JUMP")
    with pytest.raises(ValidationError, match="snr"):
        SyntheticP300Stream(-1.0)
    with pytest.raises(ValidationError, match="n_samples"):
        st.read(0)
    with pytest.raises(ValidationError, match="n_repetitions"):
        st.start_trial(0)


def _fake_recording(n_flashes=800, ratio=8, seed=0):
    rng = np.random.default_rng(seed)
    sfreq = 250.0
    onsets = 100 + np.cumsum(rng.integers(40, 50, n_flashes))
    is_target = rng.random(n_flashes) < 1.0 / ratio
    data = rng.standard_normal((4, int(onsets[-1] + 500)))
    return data, sfreq, onsets, is_target


def test_replay_maps_recorded_flashes_to_consistent_groups():
    data, sfreq, onsets, is_target = _fake_recording()
    st = ReplayP300Stream(data, sfreq, onsets, is_target, GRID, random_state=0)
    st.attend("@TRHT")  # row 2, column 3 -> codes 2 and 7
    st.start_trial(4)
    x, events = _stream_all(st, [37] * 300)
    np.testing.assert_array_equal(x, data[:, :x.shape[1]])  # EEG unchanged
    flashes = st.flashes
    assert len(flashes) == 32 and not st.trial_active  # 4 repetitions x 8 codes
    codes = np.array([f.code for f in flashes])
    for rep in codes.reshape(4, 8):
        assert sorted(rep) == list(range(1, 9))
    for f in flashes:
        assert f.sample == onsets[f.recorded]  # a recorded flash, at its onset
        assert f.target == bool(is_target[f.recorded])  # real target ERPs ...
        assert f.target == (f.code in (2, 7))  # ... on the attended cell's row/column
    samples = np.array([f.sample for f in flashes])
    for c in range(1, 9):
        assert np.diff(samples[codes == c]).min() >= 150
    assert st.n_unmarked > 0  # the recording's 1-in-8 targets vs the grid's 2-in-8


def test_replay_without_attention_marks_no_target_flash():
    data, sfreq, onsets, is_target = _fake_recording(seed=1)
    st = ReplayP300Stream(data, sfreq, onsets, is_target, GRID, random_state=0)
    st.attend(None)
    st.start_trial(2)
    _stream_all(st, [100] * 100)
    assert len(st.flashes) == 16
    assert not any(f.target or is_target[f.recorded] for f in st.flashes)


def test_replay_range_segments_and_end():
    data, sfreq, onsets, is_target = _fake_recording(seed=2)
    start, cut = int(onsets[200]) - 10, int(onsets[300]) - 5
    st = ReplayP300Stream(data, sfreq, onsets, is_target, GRID, start=start,
                          segments=[cut], random_state=0)
    assert st.segment == 0
    st.attend("@FWRD")
    st.start_trial(50)  # longer than segment 0 holds
    while st.segment == 0:
        st.read(25)
    assert not st.trial_active  # a trial never spans two segments
    assert all(start <= onsets[f.recorded] < cut for f in st.flashes)
    assert all(f.sample == onsets[f.recorded] - start for f in st.flashes)
    while not st.exhausted:
        st.read(1000)
    x, ev = st.read(10)
    assert x.shape == (4, 0) and ev == []


def test_replay_bad_input():
    data, sfreq, onsets, is_target = _fake_recording(seed=3)
    with pytest.raises(ValidationError, match="onsets"):
        ReplayP300Stream(data, sfreq, onsets[::-1], is_target, GRID)
    with pytest.raises(ValidationError, match="onsets"):
        ReplayP300Stream(data, sfreq, onsets, is_target[:-1], GRID)
    bad = data.copy()
    bad[0, 5] = np.nan
    with pytest.raises(ValidationError, match="data"):
        ReplayP300Stream(bad, sfreq, onsets, is_target, GRID)
    with pytest.raises(ValidationError, match="start/stop"):
        ReplayP300Stream(data, sfreq, onsets, is_target, GRID, start=10, stop=5)


def test_snr_for_selection_accuracy_inverts_the_table():
    for snr, acc, _ in SNR_ACCURACY_TABLE:
        assert snr_for_selection_accuracy(acc) == pytest.approx(snr)
    assert 0.9 < snr_for_selection_accuracy(0.78) < 1.0
    for bad in (0.1, 0.99, float("nan"), True):  # outside the measured 16-94 %
        with pytest.raises(ValidationError, match="accuracy"):
            snr_for_selection_accuracy(bad)


def test_snr_for_078_gives_about_78_percent():
    """The SNR of 78 % measured afresh (other users than the table's): 240 selections,
    binomial SE 2.7 points; the margin is 3 SE."""
    r = measure_selection_accuracy(snr_for_selection_accuracy(0.78), n_users=12, n_trials=20,
                                   random_state=2024)
    assert r["n"] == 240
    assert 0.70 <= r["accuracy"] <= 0.86
    assert 2.5 <= r["repetitions_mean"] <= 4.5
