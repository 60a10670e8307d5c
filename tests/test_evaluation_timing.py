"""The response-timing check of a recording's cue markers (bcicore.evaluation.timing)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bcicore.errors import ValidationError
from bcicore.evaluation.timing import ssvep_response_timing

SFREQ = 256.0
FREQS = (13.0, 17.0, 21.0)


def recording(lag: float, n_trials: int = 24, amplitude: float = 0.6, period: float = 9.0,
              seed: int = 0):
    """White noise on 8 channels with each target trial's sinusoid (random phase) from
    cue + ``lag`` for 5 s; a rest trial every fourth one."""
    rng = np.random.default_rng(seed)
    n = int((n_trials * period + 12.0) * SFREQ)
    data = rng.standard_normal((8, n))
    onsets = (np.arange(n_trials) * period + 5.0) * SFREQ
    onsets = onsets.astype(np.int64)
    freqs = np.array([0.0 if i % 4 == 3 else FREQS[i % 3] for i in range(n_trials)])
    t = np.arange(int(5.0 * SFREQ)) / SFREQ
    for o, f in zip(onsets, freqs, strict=True):
        if f:
            start = o + int(round(lag * SFREQ))
            data[:, start:start + t.size] += amplitude * np.sin(
                2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    return data, onsets, freqs


@pytest.mark.parametrize("lag", [0.75, -1.0, 2.0, 0.3])
def test_the_onset_follows_where_the_response_starts(lag):
    data, onsets, freqs = recording(lag)
    timing = ssvep_response_timing(data, SFREQ, onsets, freqs)
    # a 1 s window centred at t holds the response from t - 0.5 s on: its power is half
    # the plateau's when about 70 % of the window is filled, so the midpoint is crossed
    # about a quarter of a second after the start
    assert timing.onset == pytest.approx(lag + 0.25, abs=0.125)
    assert timing.plateau > 2 * timing.baseline
    assert 0.9 < timing.baseline < 1.2  # the noise floor: the SNR of white noise is ~1
    assert timing.n_trials == 18  # the rest trials are not counted
    assert not timing.censored


def test_late_markers_show_as_an_earlier_onset():
    """The situation of ssvep-exo subject 08: the markers 2 s after the stimulation."""
    data, onsets, freqs = recording(0.75)
    right = ssvep_response_timing(data, SFREQ, onsets, freqs)
    late = ssvep_response_timing(data, SFREQ, onsets + int(2.0 * SFREQ), freqs)
    assert late.onset == pytest.approx(right.onset - 2.0, abs=0.25)
    assert late.onset < 0


def test_a_response_that_starts_before_tmin_is_censored_not_timed():
    data, onsets, freqs = recording(-3.5)
    timing = ssvep_response_timing(data, SFREQ, onsets, freqs)  # tmin = -3
    assert timing.onset is None and timing.censored
    wider = ssvep_response_timing(data, SFREQ, onsets, freqs, tmin=-5.0)
    assert wider.onset == pytest.approx(-3.25, abs=0.125) and not wider.censored


@pytest.mark.parametrize("steps", range(-8, 9))
def test_moving_markers_and_range_by_whole_steps_relabels_the_same_course(steps):
    data, onsets, freqs = recording(0.75, n_trials=12)
    base = ssvep_response_timing(data, SFREQ, onsets, freqs, tmin=-5.0, tmax=8.0)
    moved = ssvep_response_timing(data, SFREQ, onsets + int(steps * 0.25 * SFREQ), freqs,
                                  tmin=-5.0 - steps * 0.25, tmax=8.0 - steps * 0.25)
    np.testing.assert_allclose(moved.snr, base.snr, rtol=1e-9)
    np.testing.assert_allclose(moved.times, base.times - steps * 0.25, atol=1e-9)
    assert moved.onset == pytest.approx(base.onset - steps * 0.25, abs=1e-9)


@pytest.mark.parametrize("shift", [-1.5, -0.5, 0.5, 1.0])
def test_moving_the_markers_alone_moves_the_onset_back(shift):
    data, onsets, freqs = recording(0.75)
    base = ssvep_response_timing(data, SFREQ, onsets, freqs)
    moved = ssvep_response_timing(data, SFREQ, onsets + int(shift * SFREQ), freqs)
    assert moved.onset == pytest.approx(base.onset - shift, abs=0.25)


def test_a_short_burst_before_the_response_needs_no_sustain_to_count():
    """0.5 s of strong flicker 2 s before every cue: only with ``sustain=0`` is it taken
    for the onset; the sustained response after the cue is found otherwise."""
    data, onsets, freqs = recording(0.75)
    t = np.arange(int(0.5 * SFREQ)) / SFREQ
    for o, f in zip(onsets, freqs, strict=True):
        if f:
            start = o - int(2.0 * SFREQ)
            data[:, start:start + t.size] += 2.4 * np.sin(2 * np.pi * f * t)
    assert ssvep_response_timing(data, SFREQ, onsets, freqs, sustain=1.0).onset == 1.0
    assert ssvep_response_timing(data, SFREQ, onsets, freqs, sustain=0.5).onset == 1.0
    assert ssvep_response_timing(data, SFREQ, onsets, freqs, sustain=0.0).onset == -1.75


def test_one_artefact_trial_does_not_move_the_course():
    """The course is a median: a trial with a huge early response changes nothing much."""
    data, onsets, freqs = recording(0.75)
    clean = ssvep_response_timing(data, SFREQ, onsets, freqs)
    first = int(np.flatnonzero(freqs > 0)[0])
    t = np.arange(int(2.0 * SFREQ)) / SFREQ
    start = onsets[first] - int(2.5 * SFREQ)
    data[:, start:start + t.size] += 50.0 * np.sin(2 * np.pi * freqs[first] * t)
    spoilt = ssvep_response_timing(data, SFREQ, onsets, freqs)
    assert spoilt.onset == clean.onset
    assert np.abs(spoilt.snr - clean.snr).max() < 0.25 * clean.plateau


def test_trials_at_the_edges_of_the_recording():
    data, onsets, freqs = recording(0.75, n_trials=8)
    first = int(np.flatnonzero(freqs > 0)[0])
    full = ssvep_response_timing(data, SFREQ, onsets, freqs).n_trials
    # the first target trial's first window (centre -3 s, 1 s long) starts at -3.5 s
    just_in = onsets.copy()
    just_in[first] = int(3.5 * SFREQ)
    assert ssvep_response_timing(data, SFREQ, just_in, freqs).n_trials == full
    just_out = onsets.copy()
    just_out[first] = int(3.5 * SFREQ) - 1
    assert ssvep_response_timing(data, SFREQ, just_out, freqs).n_trials == full - 1
    # the last window (centre 6 s) ends at 6.5 s: a trial may end exactly at the end
    end = data.shape[1]
    last = int(np.flatnonzero(freqs > 0)[-1])
    at_end = onsets.copy()
    at_end[last] = end - int(6.5 * SFREQ)
    assert ssvep_response_timing(data, SFREQ, at_end, freqs).n_trials == full
    at_end[last] += 1
    assert ssvep_response_timing(data, SFREQ, at_end, freqs).n_trials == full - 1


def test_unsigned_and_scaled_inputs_give_the_same_course():
    data, onsets, freqs = recording(0.75, n_trials=8)
    base = ssvep_response_timing(data, SFREQ, onsets, freqs)
    for d, o in ((data, onsets.astype(np.uint32)), (1e-12 * data, onsets),
                 (1e100 * data, onsets), (np.round(1e3 * data).astype(np.int32), onsets)):
        other = ssvep_response_timing(d, SFREQ, o, freqs)
        np.testing.assert_allclose(other.snr, base.snr, rtol=1e-3)
        assert other.onset == base.onset


@pytest.mark.parametrize("n_trials", [4, 8, 24])
def test_no_onset_in_noise(n_trials):
    """The contrast bound grows as trials get fewer: white noise never has an onset."""
    for seed in range(20):
        data, onsets, freqs = recording(0.75, n_trials=n_trials, amplitude=0.0,
                                        seed=1000 * n_trials + seed)
        timing = ssvep_response_timing(data, SFREQ, onsets, freqs)
        assert timing.onset is None and not timing.censored, seed
        assert 0.85 < timing.baseline < 1.2


def test_the_record_is_plain_json():
    data, onsets, freqs = recording(0.75, n_trials=8)
    record = ssvep_response_timing(data, SFREQ, onsets, freqs).to_dict()
    assert json.loads(json.dumps(record, allow_nan=False)) == record


def test_bad_input_names_the_argument():
    data, onsets, freqs = recording(0.75, n_trials=8)
    flat = data.copy()
    flat[3] = 0.0
    twice = onsets.copy()
    twice[1] = twice[0]
    cases = [
        (dict(data=data[0]), "data"),
        (dict(data=np.where(np.arange(data.shape[1]) == 5, np.nan, data)), "data"),
        (dict(data="eeg"), "data"),
        (dict(data=data > 0), "data"),  # booleans are no samples
        (dict(data=np.zeros_like(data)), "data"),
        (dict(data=flat), "data"),  # one flat channel
        (dict(data=1e200 * data), "data"),
        (dict(onsets=onsets.astype(float)), "onsets"),
        (dict(onsets=onsets > 0), "onsets"),
        (dict(onsets=np.array([], dtype=np.int64), freqs=np.array([])), "onsets"),
        (dict(onsets=twice), "onsets"),
        (dict(onsets=onsets - onsets[0] - 1), "onsets"),  # a negative marker
        (dict(onsets=onsets.astype(np.uint64) + np.uint64(2**63)), "onsets"),
        (dict(onsets=onsets + (2**63 - 1 - int(onsets.max()))), "onsets"),
        (dict(onsets=onsets + data.shape[1] // 2), "onsets"),  # beyond the end
        (dict(freqs=freqs[:-1]), "freqs"),
        (dict(freqs=np.where(freqs > 0, 126.0, 0.0)), "freqs"),  # Nyquist - 2 Hz
        (dict(freqs=np.where(freqs > 0, 2.0, 0.0)), "freqs"),  # the reference bins < 0 Hz
        (dict(freqs=-freqs), "freqs"),
        (dict(freqs=freqs > 0), "freqs"),
        (dict(freqs=freqs.astype(str)), "freqs"),
        (dict(freqs=np.zeros_like(freqs)), "freqs"),  # only rest: nothing to time
        (dict(sfreq=0.0), "sfreq"),
        (dict(sfreq=True), "sfreq"),
        (dict(tmax=-5.0), "tmax"),
        (dict(tmax=-3.0), "tmax"),  # tmin == tmax: no room for the sustain
        (dict(tmax=1e300), "tmax"),
        (dict(tmax=1e7, step=1 / SFREQ), "tmax"),
        (dict(window=0.5), "window"),  # its main lobe would cover the reference bins
        (dict(window=1e6), "window"),
        (dict(step=float("nan")), "step"),
        (dict(sustain=-1.0), "sustain"),
        (dict(n_harmonics=0), "n_harmonics"),
        (dict(contrast=-0.5), "contrast"),
    ]
    for change, argument in cases:
        kwargs = dict(data=data, sfreq=SFREQ, onsets=onsets, freqs=freqs) | change
        with pytest.raises(ValidationError) as info:
            ssvep_response_timing(**kwargs)
        assert info.value.argument == argument, (list(change), info.value)


def test_harmonics_above_nyquist_are_left_out_not_failed():
    data, onsets, freqs = recording(0.75, n_trials=8)
    few = ssvep_response_timing(data, SFREQ, onsets, freqs, n_harmonics=1)
    many = ssvep_response_timing(data, SFREQ, onsets, freqs, n_harmonics=10**6)
    assert np.isfinite(many.snr).all() and many.onset is not None and few.onset is not None


@pytest.mark.data
def test_ssvep_exo_subject_08s_response_precedes_its_markers(ssvep_exo_path):
    """docs/ssvep.md: on every session of subject 08 the response is visible before its
    cue markers; on no session of the other subjects."""
    from bcicore.io.datasets import load_ssvep_exo

    for subject in range(1, 9):
        for session in load_ssvep_exo(subject, path=ssvep_exo_path):
            timing = ssvep_response_timing(session.data, session.sfreq, session.onsets,
                                           session.freqs)
            if subject == 8:
                assert timing.onset is not None and timing.onset < 0, session.session
            else:
                assert timing.onset is None or timing.onset > 0.5, (subject, session.session)
