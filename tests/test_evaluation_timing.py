"""The response-timing check of a recording's cue markers (bcicore.evaluation.timing)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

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


@pytest.mark.parametrize("lag", [0.75, -1.0, 2.0])
def test_the_onset_follows_where_the_response_starts(lag):
    data, onsets, freqs = recording(lag)
    timing = ssvep_response_timing(data, SFREQ, onsets, freqs)
    # a 1 s window centred at t holds the response from t - 0.5 s on: its power is half
    # the plateau's when about 70 % of the window is filled, so the midpoint comes a
    # little after the start
    assert lag - 0.25 <= timing.onset <= lag + 0.5
    assert timing.plateau > 2 * timing.baseline
    assert timing.n_trials == 18  # the rest trials are not counted


def test_late_markers_show_as_an_earlier_onset():
    """The situation of ssvep-exo subject 08: the markers 2 s after the stimulation."""
    data, onsets, freqs = recording(0.75)
    right = ssvep_response_timing(data, SFREQ, onsets, freqs)
    late = ssvep_response_timing(data, SFREQ, onsets + int(2.0 * SFREQ), freqs)
    assert late.onset == pytest.approx(right.onset - 2.0, abs=0.25)
    assert late.onset < 0


@settings(max_examples=25, deadline=None)
@given(steps=st.integers(-8, 8))
def test_moving_the_markers_by_whole_steps_moves_the_course_with_them(steps):
    data, onsets, freqs = recording(0.75, n_trials=12)
    base = ssvep_response_timing(data, SFREQ, onsets, freqs, tmin=-5.0, tmax=8.0)
    moved = ssvep_response_timing(data, SFREQ, onsets + int(steps * 0.25 * SFREQ), freqs,
                                  tmin=-5.0 + steps * -0.25, tmax=8.0 + steps * -0.25)
    # the same windows of the same data: the course is the same, only relabelled in time
    np.testing.assert_allclose(moved.snr, base.snr, rtol=1e-9)
    np.testing.assert_allclose(moved.times, base.times - steps * 0.25, atol=1e-9)
    assert moved.onset == pytest.approx(base.onset - steps * 0.25, abs=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_no_onset_in_noise(seed):
    data, onsets, freqs = recording(0.75, amplitude=0.0, seed=seed)
    timing = ssvep_response_timing(data, SFREQ, onsets, freqs)
    assert timing.onset is None
    assert timing.plateau < 1.3 * timing.baseline


def test_the_record_is_plain_json():
    data, onsets, freqs = recording(0.75, n_trials=8)
    record = ssvep_response_timing(data, SFREQ, onsets, freqs).to_dict()
    assert json.loads(json.dumps(record)) == record


def test_bad_input_names_the_argument():
    data, onsets, freqs = recording(0.75, n_trials=8)
    cases = [
        (dict(data=data[0]), "data"),
        (dict(data=np.where(np.arange(data.shape[1]) == 5, np.nan, data)), "data"),
        (dict(data="eeg"), "data"),
        (dict(onsets=onsets.astype(float)), "onsets"),
        (dict(freqs=freqs[:-1]), "freqs"),
        (dict(freqs=np.where(freqs > 0, 200.0, 0.0)), "freqs"),
        (dict(freqs=-freqs), "freqs"),
        (dict(freqs=np.zeros_like(freqs)), "onsets"),  # only rest: nothing to time
        (dict(onsets=onsets + data.shape[1]), "onsets"),  # every trial outside
        (dict(sfreq=0.0), "sfreq"),
        (dict(tmax=-5.0), "tmax"),
        (dict(window=0.0), "window"),
        (dict(step=float("nan")), "step"),
        (dict(n_harmonics=0), "n_harmonics"),
        (dict(min_contrast=0.5), "min_contrast"),
    ]
    for change, argument in cases:
        kwargs = dict(data=data, sfreq=SFREQ, onsets=onsets, freqs=freqs) | change
        with pytest.raises(ValidationError) as info:
            ssvep_response_timing(**kwargs)
        assert info.value.argument == argument, (change.keys(), info.value)


@pytest.mark.data
def test_ssvep_exo_subject_08s_response_precedes_its_markers(ssvep_exo_path):
    """docs/ssvep.md: on every session of subject 08 the response is visible before its
    cue markers; on no session of the other subjects."""
    from bcicore.io.datasets import load_ssvep_exo

    for subject in range(1, 9):
        for session in load_ssvep_exo(subject):
            timing = ssvep_response_timing(session.data, session.sfreq, session.onsets,
                                           session.freqs)
            if subject == 8:
                assert timing.onset is not None and timing.onset < 0, session.session
            else:
                assert timing.onset is None or timing.onset > 0.5, (subject, session.session)
