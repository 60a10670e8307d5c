"""Streaming SSVEP detectors: behaviour on synthetic EEG, streaming invariants, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import bcicore
import bcicore.plugins as plugins
from bcicore.errors import NotFittedError, ValidationError
from bcicore.simulate import ssvep_eeg, ssvep_session
from bcicore.ssvep import TDCCASSVEP, CalibratedCCASSVEP, WelchSSVEP

FREQS = (13.0, 17.0, 21.0)
NAMES = ("ssvep-welch", "ssvep-tdcca", "ssvep-cca-lr")
SF = 256.0


@pytest.fixture(scope="module")
def session():
    return ssvep_session(FREQS, n_per_class=6, snr=0.6, random_state=1)


@pytest.fixture(scope="module")
def epochs(session):
    return session.epochs(0.0, 5.0)


def stream(det, data, chunk=32):
    out = []
    for i in range(0, data.shape[1], chunk):
        out += det.update(data[:, i : i + chunk])
    return out


def make(name, **kw):
    return plugins.create("detector", name, sfreq=SF, freqs=FREQS, **kw)


@pytest.mark.parametrize("name", NAMES)
def test_detects_the_attended_frequency_and_rest_on_synthetic_eeg(name, epochs):
    X, y = epochs
    det = make(name).fit(X, y)
    test = ssvep_session(FREQS, n_per_class=4, snr=0.6, random_state=2)
    Xt, yt = test.epochs(0.0, 5.0)
    accuracy = det.score(Xt, yt)
    assert accuracy >= 0.85, f"{name}: {accuracy}"
    out = stream(det, test.data)
    assert all(isinstance(d, bcicore.Decision) for d in out)
    labels = {d.label for d in out}
    assert None in labels and {13.0, 17.0, 21.0} <= labels


@pytest.mark.parametrize("name", NAMES)
def test_decisions_do_not_depend_on_chunking(name, epochs, session):
    X, y = epochs
    data = session.data[:, : int(20 * SF)]
    det = make(name).fit(X, y)
    ref = stream(det, data, chunk=32)
    for chunk in (1, 7, 500):
        det.reset()
        out = stream(det, data, chunk=chunk)
        assert [d.time for d in out] == [d.time for d in ref]
        assert [d.label for d in out] == [d.label for d in ref]
        np.testing.assert_allclose([d.scores for d in out], [d.scores for d in ref],
                                   rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_decisions_are_causal(name, epochs, session):
    X, y = epochs
    data = session.data[:, : int(16 * SF)].copy()
    det = make(name).fit(X, y)
    ref = stream(det, data)
    cut = int(10 * SF)
    future = data.copy()
    future[:, cut:] = np.random.default_rng(0).standard_normal(future[:, cut:].shape) * 1e-3
    det.reset()
    out = stream(det, future)
    for a, b in zip(ref, out):
        if a.time < (cut - 0.5) / SF:
            assert a.label == b.label
            np.testing.assert_allclose(a.scores, b.scores, rtol=1e-12)
    assert any(a.label != b.label or not np.allclose(a.scores, b.scores)
               for a, b in zip(ref, out) if a.time > cut / SF + 4.5)


def test_decisions_depend_on_the_signal_not_on_time_since_reset():
    # the same 6 s of 17 Hz SSVEP after 0 s or after 37.5 s of other signal (a whole
    # number of hops, so the windows line up)
    x = ssvep_eeg(17.0, 6.0, SF, 8, snr=0.5, random_state=3)
    lead = ssvep_eeg(None, 37.5, SF, 8, random_state=4)
    for name in ("ssvep-tdcca", "ssvep-welch"):
        # without adaptation (which by design learns from what came before)
        det = make(name, band=None, adapt=False) if name == "ssvep-tdcca" else make(name)
        a = stream(det, x)[-1]
        det.reset()
        b = stream(det, np.concatenate([lead, x], axis=1))[-1]
        np.testing.assert_allclose(a.scores, b.scores, rtol=1e-7)
        assert a.label == b.label == 17.0


def test_time_is_that_of_the_newest_sample_used():
    det = make("ssvep-tdcca")
    out = stream(det, np.random.default_rng(0).standard_normal((8, int(6 * SF))))
    times = np.array([d.time for d in out])
    np.testing.assert_allclose(np.diff(times), 0.25)
    assert times[0] == pytest.approx((3 * SF - 1) / SF)  # the longest window: 3 s
    welch = stream(make("ssvep-welch"), np.zeros((8, int(6 * SF))) + 1.0)
    assert welch[0].time == pytest.approx((4.5 * SF - 1) / SF)


def test_welch_scores_equal_scipy_welch_over_the_window():
    rng = np.random.default_rng(5)
    x = rng.standard_normal((8, int(7 * SF)))
    det = WelchSSVEP(sfreq=SF, freqs=FREQS)
    last = stream(det, x, chunk=128)[-1]
    span = int(4.5 * SF)
    f, psd = scipy.signal.welch(x[:, -span:], fs=SF, window=np.hamming(256), nperseg=256,
                                noverlap=128, axis=-1)
    expected = psd[:, [13, 17, 21]].mean(axis=0)
    np.testing.assert_allclose(last.scores, expected, rtol=1e-10)
    assert last.label == FREQS[int(np.argmax(expected))]


def _plain_cca(x, y):
    qx, _ = np.linalg.qr((x - x.mean(1, keepdims=True)).T)
    qy, _ = np.linalg.qr((y - y.mean(1, keepdims=True)).T)
    return np.linalg.svd(qx.T @ qy, compute_uv=False)[0]


def test_tdcca_correlations_equal_plain_qr_cca_of_the_embedded_window():
    rng = np.random.default_rng(6)
    x = rng.standard_normal((4, int(5 * SF)))
    det = TDCCASSVEP(sfreq=SF, freqs=FREQS, window=4.0, lags=(0, 2), band=None, ridge=0.0)
    stream(det, x)
    rho, _ = det._correlations()
    rho = rho[0]  # the one window
    n = int(4 * SF)
    window = x[:, -n - 2 :]
    emb = np.concatenate([window[:, 2 - lag : 2 - lag + n] for lag in (0, 2)])
    t = (x.shape[1] - n + np.arange(n)) / SF
    for k, f in enumerate(FREQS):
        refs = np.array([g(2 * np.pi * h * f * t) for h in (1, 2) for g in (np.sin, np.cos)])
        assert rho[0, k] == pytest.approx(_plain_cca(emb, refs), abs=1e-8)


def test_rest_is_reported_as_none_after_calibration(epochs):
    X, y = epochs
    det = make("ssvep-tdcca").fit(X, y)
    assert det.rest_ is not None and det.rest_.balanced_accuracy_ > 0.8
    rest = ssvep_eeg(None, 12.0, SF, 8, random_state=9)
    out = stream(det, rest)
    assert np.mean([d.label is None for d in out]) > 0.8


def test_training_free_detectors_work_without_fit():
    x = ssvep_eeg(21.0, 5.0, SF, 8, snr=0.6, random_state=10)
    for name in ("ssvep-welch", "ssvep-tdcca"):
        assert stream(make(name), x)[-1].label == 21.0


def test_decoding_through_bipolar_and_channel_selection(epochs):
    X, y = epochs
    det = make("ssvep-welch", bipolar=[(0, 7)], notch=50.0).fit(X, y)
    assert det.n_channels_in_ == 8 and det._n_ch == 1
    det2 = make("ssvep-tdcca", channels=[0, 1, 2]).fit(X, y)
    assert det2.score(X, y) > 0.8


# ---- bad input -----------------------------------------------------------------------

def test_bad_chunks_raise_naming_the_argument():
    det = make("ssvep-tdcca")
    det.update(np.zeros((8, 10)))
    with pytest.raises(ValidationError, match="chunk: expected 8 channels"):
        det.update(np.zeros((3, 10)))
    with pytest.raises(ValidationError, match="2-D"):
        det.update(np.zeros(10))
    with pytest.raises(ValidationError, match="dtype"):
        det.update(np.array([["a"] * 4] * 8))
    with pytest.raises(ValidationError, match="at least 1 sample"):
        det.update(np.zeros((8, 0)))
    x = np.zeros((8, 10))
    x[2, 5] = np.nan
    with pytest.raises(ValidationError, match="channel 2, sample 5"):
        det.update(x)


@pytest.mark.parametrize("kwargs, argument", [
    ({"freqs": (13.0, 200.0)}, "freqs"),
    ({"freqs": (13.0,)}, "freqs"),
    ({"sfreq": -1.0}, "sfreq"),
    ({"window": 4.0, "buffer_length": 2.0}, "window"),
    ({"window": 1.1, "hop": 0.25}, "window"),
    ({"lags": (0, -1)}, "lags"),
    ({"n_harmonics": 7}, "n_harmonics"),
    ({"on_bad": "ignore"}, "on_bad"),
    ({"band": (30.0, 20.0)}, "band"),
])
def test_bad_parameters_raise_naming_the_argument(kwargs, argument):
    params = {"sfreq": SF, "freqs": FREQS, **kwargs}
    with pytest.raises(ValidationError, match=f"^{argument}"):
        TDCCASSVEP(**params).update(np.zeros((8, 300)))


def test_fit_with_one_class_and_update_before_fit_raise(epochs):
    X, y = epochs
    with pytest.raises(ValidationError, match="y: expected at least two classes"):
        make("ssvep-cca-lr").fit(X[y == 13.0], y[y == 13.0])
    with pytest.raises(NotFittedError):
        make("ssvep-cca-lr").update(np.zeros((8, 64)))
    with pytest.raises(ValidationError, match="X: expected finite"):
        Xn = X.copy()
        Xn[0, 0, 0] = np.inf
        make("ssvep-tdcca").fit(Xn, y)
    with pytest.raises(ValidationError, match="y: expected 0.0"):
        make("ssvep-tdcca").fit(X, np.where(y == 13.0, 14.0, y))
    with pytest.raises(ValidationError, match="X: expected epochs of at least"):
        make("ssvep-tdcca").fit(X[:, :, :500], y)


@pytest.mark.parametrize("name", NAMES)
def test_bad_samples_with_skip_yield_no_command(name, epochs, session):
    X, y = epochs
    det = make(name, on_bad="skip").fit(X, y)
    data = session.data[:, : int(30 * SF)].copy()
    data[3, int(12 * SF) : int(12 * SF) + 5] = np.nan
    out = stream(det, data)
    window = 4.5 if name == "ssvep-welch" else 3.0
    for d in out:
        start = d.time + 1 / SF - window
        holds_bad = d.time >= 12.0 and start <= 12.0 + 4 / SF
        if holds_bad:
            assert d.label is None and d.confident is False
    assert any(d.label is not None for d in out if d.time > 12.0 + window + 0.5)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 4).flatmap(lambda nd: st.tuples(
    st.just(nd), st.lists(st.integers(0, 70), min_size=nd, max_size=nd))),
    st.sampled_from([np.float64, np.float32, np.int16, np.complex128, np.bool_, object]),
    st.sampled_from([0.0, 1e-5, np.nan, np.inf, 1e300]))
def test_update_fuzz_only_raises_validation_errors(shape_spec, dtype, fill):
    nd, shape = shape_spec
    det = TDCCASSVEP(sfreq=SF, freqs=FREQS, window=1.0, on_bad="skip")
    rng = np.random.default_rng(sum(shape) + nd)
    try:
        chunk = np.asarray(rng.standard_normal(shape) * 1e-5).astype(dtype)
        if chunk.size and dtype in (np.float64, np.float32):
            with np.errstate(over="ignore"):  # 1e300 becomes inf in float32: also bad input
                chunk.flat[0] = fill
    except (TypeError, ValueError, OverflowError):
        return
    try:
        out = det.update(chunk)
    except ValidationError:
        return
    for d in out:
        assert d.label in (None, *FREQS)
        if np.isnan(d.scores).any():
            assert d.label is None and not d.confident


@pytest.mark.parametrize("kwargs, argument", [
    ({"channels": [0, 9]}, "channels"),
    ({"bipolar": [(0, 8)]}, "bipolar"),
    ({"notch": 200.0}, "notch"),
    ({"n_average": 0}, "n_average"),
])
def test_bad_derivations_raise_naming_the_argument(kwargs, argument):
    with pytest.raises(ValidationError, match=f"^{argument}"):
        WelchSSVEP(sfreq=SF, freqs=FREQS, **kwargs).update(np.zeros((8, 300)))


@pytest.mark.parametrize("name", NAMES)
def test_detectors_follow_the_scikit_learn_parameter_contract(name, epochs):
    from sklearn.base import clone

    det = make(name)
    params = det.get_params()
    assert params["sfreq"] == SF and tuple(params["freqs"]) == FREQS
    X, y = epochs
    fitted = clone(det).fit(X, y)
    # training-free detectors know their classes (the target frequencies) before fit
    assert hasattr(det, "classes_") == (not det.requires_fit) and hasattr(fitted, "classes_")
    assert not hasattr(det, "n_channels_in_") and hasattr(fitted, "n_channels_in_")
    copy = clone(fitted)  # a clone is unfitted, with the same parameters
    assert not hasattr(copy, "n_channels_in_") and copy.get_params() == fitted.get_params()
    assert hasattr(copy, "classes_") == (not copy.requires_fit)
    if not det.requires_fit:  # training-free: the target frequencies, before and after fit
        np.testing.assert_array_equal(det.classes_, FREQS)
        np.testing.assert_array_equal(fitted.classes_, FREQS)
        assert not hasattr(copy, "rest_")


def test_calibrated_detector_scores_are_class_posteriors(epochs):
    X, y = epochs
    det = CalibratedCCASSVEP(sfreq=SF, freqs=FREQS).fit(X, y)
    assert list(det.classes_) == [None, *FREQS]  # rest is None, as in Decision.label
    assert det.scores_kind == "probability"
    out = stream(det, ssvep_eeg(13.0, 6.0, SF, 8, snr=0.6, random_state=12))
    for d in out:
        assert d.scores.shape == (4,) and np.isclose(d.scores.sum(), 1.0)
        assert d.confident == (d.scores.max() >= det.min_proba)
    assert out[-1].label == 13.0


# ---- several windows, adaptation, reduction, learned projection ------------------------

def test_tdcca_scores_of_several_windows_add_up():
    x = ssvep_eeg(17.0, 8.0, SF, 8, snr=0.5, random_state=20)
    both = stream(make("ssvep-tdcca", window=(1.0, 2.5), adapt=False), x)
    one = stream(make("ssvep-tdcca", window=1.0, adapt=False), x)
    two = stream(make("ssvep-tdcca", window=2.5, adapt=False), x)
    one = {d.time: d.scores for d in one}
    for d, d2 in zip(both, two):
        assert d.time == d2.time
        np.testing.assert_allclose(d.scores, one[d.time] + d2.scores, rtol=1e-9)
    with pytest.raises(ValidationError, match="^window"):
        make("ssvep-welch", window=(1.0, 2.0)).update(np.zeros((8, 300)))
    with pytest.raises(ValidationError, match="^window"):
        make("ssvep-tdcca", window=(1.0, 1.1)).update(np.zeros((8, 300)))


def test_adaptation_learns_a_background_that_biases_one_target():
    # a steady 13 Hz interference (an LED seen in the periphery, or alpha at 13 Hz) while
    # the user looks at 17 Hz, 21 Hz and at nothing in turn: without adaptation 13 Hz wins
    # everywhere; re-centred scores find the attended target once the background is known
    rng = np.random.default_rng(21)
    order = [17.0, 21.0, None] * 3
    x = np.concatenate([ssvep_eeg(f, 8.0, SF, 8, snr=0.5, random_state=30 + i)
                        for i, f in enumerate(order)], axis=1)
    t = np.arange(x.shape[1]) / SF
    x += 0.8 * x.std() * np.sin(2 * np.pi * 13.0 * t + rng.uniform(0, 6, (8, 1)))
    plain = stream(make("ssvep-tdcca", adapt=False), x)
    adapted = stream(make("ssvep-tdcca", adapt=True), x)

    def share_right(decisions):
        right = [d.label == order[int(d.time // 8)] for d in decisions
                 if d.time > 24.0 and order[int(d.time // 8)] and d.time % 8 > 3.5]
        return np.mean(right)

    assert share_right(plain) < 0.2 and share_right(adapted) > 0.9


def test_tdcca_reduces_many_channels_to_a_stream_subspace():
    x = ssvep_eeg(21.0, 12.0, SF, 64, snr=0.5, random_state=23)
    det = make("ssvep-tdcca", n_components=8)
    out = stream(det, x)
    assert det._moments[0].d == 8 * 4  # 8 components x 4 lags, not 64 x 4
    assert np.mean([d.label == 21.0 for d in out[-20:]]) >= 0.9
    assert out[0].time == pytest.approx((3 * SF - 1) / SF)
    # at or below n_components channels nothing is reduced
    y = ssvep_eeg(21.0, 6.0, SF, 8, snr=0.5, random_state=24)
    a = stream(make("ssvep-tdcca", n_components=8), y)
    b = stream(make("ssvep-tdcca", n_components=None), y)
    np.testing.assert_allclose([d.scores for d in a], [d.scores for d in b], rtol=1e-12)


def test_calibrated_detector_projects_before_embedding(epochs):
    X, y = epochs
    det = make("ssvep-cca-lr").fit(X, y)
    assert det.projection_.shape == (8, 3 + 8)  # one filter per target + the subspace
    assert det._n_ch == 11 and det.n_channels_in_ == 8
    many = ssvep_session(FREQS, n_per_class=3, snr=0.6, random_state=25, n_channels=40)
    det40 = make("ssvep-cca-lr", n_components=4).fit(*many.epochs(0.0, 5.0))
    assert det40.projection_.shape == (40, 3 + 4) and det40._n_ch == 7
    assert all(m.d <= 4 * 4 for m in det40._moments)  # no embedding of the 40 channels
    test = ssvep_session(FREQS, n_per_class=2, snr=0.6, random_state=26, n_channels=40)
    assert det40.score(*test.epochs(0.0, 5.0)) >= 0.75


def _first_at(decisions, label, after):
    return next(d.time for d in decisions if d.time >= after and d.label == label)


def test_dynamic_window_decides_sooner_after_a_gaze_shift(epochs):
    X, y = epochs
    x = np.concatenate([ssvep_eeg(13.0, 8.0, SF, 8, snr=0.6, random_state=27),
                        ssvep_eeg(21.0, 8.0, SF, 8, snr=0.6, random_state=28)], axis=1)
    dynamic = stream(make("ssvep-cca-lr", window=(1.0, 1.25, 1.5, 2.0, 3.0),
                          accumulate=False).fit(X, y), x)
    long_only = stream(make("ssvep-cca-lr", window=(3.0,), short=()).fit(X, y), x)
    assert _first_at(dynamic, 21.0, 8.0) <= _first_at(long_only, 21.0, 8.0) - 0.5
    for out in (dynamic, long_only):  # both settle on the right target
        assert all(d.label == 21.0 for d in out if d.time > 8.0 + 3.5)
        assert np.mean([d.label == 13.0 for d in out if 3.0 < d.time < 8.0]) > 0.9


def test_calibrated_adaptation_keeps_posteriors(epochs):
    X, y = epochs
    det = make("ssvep-cca-lr", adapt=True).fit(X, y)
    out = stream(det, ssvep_eeg(17.0, 10.0, SF, 8, snr=0.6, random_state=29))
    assert all(np.isclose(d.scores.sum(), 1.0) for d in out)
    assert out[-1].label == 17.0


@pytest.mark.parametrize("kwargs, argument", [
    ({"short": (0.6,)}, "short"),
    ({"switch_margin": 1.5}, "switch_margin"),
    ({"features": ("filters", "tensor")}, "features"),
    ({"n_filters": 0}, "n_filters"),
    ({"subspace_lags": (0, 9)}, "subspace_lags"),
    ({"filter_start": 4.9}, "filter_start"),
    ({"Cs": (0.0,)}, "Cs"),
    ({"min_proba": 0.0}, "min_proba"),
])
def test_calibrated_bad_parameters_raise_naming_the_argument(kwargs, argument, epochs):
    X, y = epochs
    with pytest.raises(ValidationError, match=f"^{argument}"):
        make("ssvep-cca-lr", **kwargs).fit(X, y)
