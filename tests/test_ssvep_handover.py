"""A fast onset run that decides until the accumulated run has lasted the hand-over time."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import bcicore.plugins as plugins
from bcicore.errors import ValidationError
from bcicore.persistence import load_decoder, save_decoder
from bcicore.simulate import ssvep_eeg, ssvep_session
from bcicore.ssvep.accumulate import HandoverAccumulator

FREQS = (13.0, 17.0, 21.0)
SF = 256.0
WINDOWS = [0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0]


def _cusum(lp: np.ndarray, threshold: float):
    """Plain re-statement of the CUSUM run: per hop the run's class, its length in hops
    and its mean log posterior."""
    n, k = lp.shape
    c = int(np.argmax(lp[0]))
    g, start, onset = np.zeros(k), np.zeros(k, dtype=int), 0
    classes, lengths, means = [], [], []
    for i in range(n):
        g = g + lp[i] - lp[i, c]
        zero = g <= 0
        zero[c] = True
        g[zero], start[zero] = 0.0, i + 1
        best = int(np.argmax(g))
        if g[best] > threshold:
            c, onset = best, int(start[best])
            g[:], start[:] = 0.0, i + 1
        classes.append(c)
        lengths.append(i + 1 - onset)
        means.append(lp[onset : i + 1].mean(axis=0))
    return classes, lengths, means


def _log_posteriors(n: int, k: int, seed: int) -> np.ndarray:
    z = np.random.default_rng(seed).normal(0.0, 2.0, (n, k))
    return z - np.log(np.exp(z).sum(axis=1, keepdims=True))


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 100), k=st.integers(2, 5), seed=st.integers(0, 10_000),
       threshold=st.sampled_from([0.5, 1.0, 4.0]), fast=st.sampled_from([0.25, 0.5, 1.0]),
       handover=st.sampled_from([0.0, 3.0, 6.0, 1e9]), slack=st.sampled_from([0.0, 2.0]))
def test_handover_matches_the_plain_reference(n, k, seed, threshold, fast, handover, slack):
    dyn, short, grown = (_log_posteriors(n, k, seed + j) for j in range(3))
    _, slow_len, slow_mean = _cusum(dyn, threshold)
    fast_class, fast_len, _ = _cusum(short, fast)
    acc = HandoverAccumulator(k, threshold, fast, handover, slack)
    since = 0  # the fast decision averages since the hop its class last changed
    for i in range(n):
        if i > 0 and fast_class[i] != fast_class[i - 1]:
            since = i
        assert acc.onset(short[i]) == fast_len[i] + slack
        got = acc.update(dyn[i], grown[i])
        expected = slow_mean[i] if slow_len[i] >= handover else grown[since : i + 1].mean(0)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-10)


@pytest.mark.parametrize("kwargs, argument", [
    ({"fast_threshold": 0.0}, "fast_threshold"), ({"fast_threshold": "1"}, "fast_threshold"),
    ({"handover": -1.0}, "handover"), ({"handover": float("nan")}, "handover"),
    ({"handover": True}, "handover"), ({"slack": -0.5}, "slack"),
])
def test_handover_accumulator_bad_parameters_raise_naming_the_argument(kwargs, argument):
    args = {"n_classes": 4, "threshold": 1.0, "fast_threshold": 0.5, "handover": 6.0,
            "slack": 2.0, **kwargs}
    with pytest.raises(ValidationError, match=f"^{argument}"):
        HandoverAccumulator(**args)


# ---- in the calibrated detector --------------------------------------------------------

@pytest.fixture(scope="module")
def epochs():
    return ssvep_session(FREQS, n_per_class=6, snr=0.6, random_state=1).epochs(0.0, 5.0)


def make(**kw):
    args = {"window": WINDOWS, "short": [0.5, 0.75, 1.0, 1.25], "accumulate": True, **kw}
    return plugins.create("detector", "ssvep-cca-lr", sfreq=SF, freqs=FREQS, **args)


def stream(det, data, chunk=32):
    det.reset()
    out = []
    for i in range(0, data.shape[1], chunk):
        out += det.update(data[:, i : i + chunk])
    return out


def gaze_shift(snr, seed=42):
    return np.concatenate([ssvep_eeg(13.0, 8.0, SF, 8, snr=snr, random_state=seed),
                           ssvep_eeg(21.0, 8.0, SF, 8, snr=snr, random_state=seed + 1)],
                          axis=1)


def test_handover_zero_is_the_accumulated_detector_and_a_late_one_is_not(epochs):
    x = gaze_shift(0.15)
    accumulated = stream(make().fit(*epochs), x)
    at_once = stream(make(handover=0.0).fit(*epochs), x)
    np.testing.assert_array_equal([d.scores for d in at_once],
                                  [d.scores for d in accumulated])
    never = stream(make(handover=1e6).fit(*epochs), x)
    assert sum(a.label != b.label for a, b in zip(never, accumulated)) > 0


def test_handover_decisions_do_not_depend_on_chunking(epochs):
    det = make(handover=1.5).fit(*epochs)
    x = gaze_shift(0.5, seed=40)
    ref = stream(det, x, 32)
    for chunk in (1, 7, 500):
        out = stream(det, x, chunk)
        assert [d.time for d in out] == [d.time for d in ref]
        assert [d.label for d in out] == [d.label for d in ref]
        np.testing.assert_allclose([d.scores for d in out], [d.scores for d in ref],
                                   rtol=0, atol=1e-12)
    for d in ref:
        assert np.isclose(d.scores.sum(), 1.0) and d.confident == (d.scores.max() >= 0.6)


def test_handover_follows_a_gaze_shift_no_later_than_the_accumulation(epochs):
    x = gaze_shift(0.5)
    first = {}
    for handover in (None, 1.5):
        out = stream(make(handover=handover).fit(*epochs), x)
        assert np.mean([d.label == 13.0 for d in out if 3.0 < d.time < 8.0]) > 0.9
        assert all(d.label == 21.0 for d in out if d.time > 8.0 + 3.0)
        first[handover] = next(d.time for d in out if d.time > 8.0 and d.label == 21.0)
    assert first[1.5] <= first[None] < 8.0 + 2.0


@pytest.mark.parametrize("kwargs, argument", [
    ({"handover": -1.0}, "handover"), ({"handover": "1"}, "handover"),
    ({"handover": 1.0, "accumulate": False}, "handover"),
    ({"handover": 1.0, "fast_threshold": -1.0}, "fast_threshold"),
    ({"handover": 1.0, "fast_short": [0.6]}, "fast_short"),
    ({"handover": 1.0, "fast_short": []}, "fast_short"),
    ({"handover": 1.0, "window": [1.25, 2.0], "short": [1.25]}, "fast_short"),
])
def test_handover_bad_parameters_raise_naming_the_argument(kwargs, argument, epochs):
    with pytest.raises(ValidationError, match=f"^{argument}"):
        make(**kwargs).fit(*epochs)


def test_a_saved_handover_decoder_loads_to_the_same_decisions(epochs, tmp_path):
    det = make(handover=1.5, fast_short=[0.5, 0.75]).fit(*epochs)
    names = [f"O{i}" for i in range(epochs[0].shape[1])]
    save_decoder(det, tmp_path / "decoder", ch_names=names)
    stored = json.loads((tmp_path / "decoder.json").read_text())
    params = json.dumps(stored)
    assert '"handover": 1.5' in params and '"fast_short": [0.5, 0.75]' in params
    loaded = load_decoder(tmp_path / "decoder").detector
    x = gaze_shift(0.3)
    a, b = stream(det, x), stream(loaded, x)
    assert [d.label for d in a] == [d.label for d in b]
    np.testing.assert_array_equal([d.scores for d in a], [d.scores for d in b])
