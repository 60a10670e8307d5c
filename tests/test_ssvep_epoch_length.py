"""An offline decision on an epoch uses the epoch it is given.

``predict`` / ``decision_function`` / ``predict_proba`` decide each epoch on its last
window, which ends on the epoch's last sample: an epoch as long as the window is enough
(a 2 s epoch of 513 samples at 256 Hz fits a 2 s window of 512), whatever its length
modulo the hop, and the delays of the CCA detectors' embedding may reach into the
mirrored warm-up instead of costing samples of the epoch.
"""

import numpy as np
import pytest

from bcicore.errors import ValidationError
from bcicore.simulate import ssvep_eeg
from bcicore.ssvep import TDCCASSVEP, CalibratedCCASSVEP, WelchSSVEP

FREQS = (13.0, 17.0, 21.0)
RNG = np.random.default_rng(0)


def _training_epochs(n_per_class=6, n_times=768, rest=True):
    classes = [*FREQS, None] if rest else list(FREQS)
    X, y = [], []
    for i in range(n_per_class):
        for f in classes:
            X.append(ssvep_eeg(f, n_times / 256, snr=0.5, random_state=100 * i + len(X))
                     [:, :n_times])
            y.append(0.0 if f is None else f)
    return np.asarray(X), np.asarray(y)


CALIBRATED = CalibratedCCASSVEP(freqs=FREQS, window=(1.0, 1.5, 2.0)).fit(*_training_epochs())
# (detector, samples of its longest window)
DETECTORS = [
    (TDCCASSVEP(freqs=FREQS, window=2.0), 512),
    (TDCCASSVEP(freqs=FREQS, window=(1.5, 2.0), lags=(0, 1, 2, 3, 4, 5)), 512),
    (WelchSSVEP(freqs=FREQS, window=1.0, hop=0.5, n_average=3), 512),
    (CALIBRATED, 512),
]
IDS = ["tdcca-2s", "tdcca-lags5", "welch-3x1s", "cca-lr"]


@pytest.mark.parametrize("det, need", DETECTORS, ids=IDS)
def test_an_epoch_as_long_as_the_window_is_decided_and_one_sample_less_raises(det, need):
    for n in (need, need + 1, need + 3, need + 37, need + 63, need + 64, need + 65):
        assert det.predict(RNG.standard_normal((2, 8, n))).shape == (2,)
    with pytest.raises(ValidationError, match=f"^X: expected epochs of at least {need} "):
        det.predict(RNG.standard_normal((2, 8, need - 1)))


@pytest.mark.parametrize("det, need", DETECTORS, ids=IDS)
def test_the_decision_ends_on_the_epochs_last_sample(det, need):
    # whatever the epoch's length modulo the hop, its last sample enters the decision: on a
    # hop grid that ended before it (the former behaviour) the scores would not move
    for n in range(need, need + 70, 7):
        X = RNG.standard_normal((1, 8, n))
        Y = X.copy()
        Y[..., -1] += 50.0
        assert not np.array_equal(det.decision_function(X), det.decision_function(Y)), n


@pytest.mark.parametrize("det, need", DETECTORS, ids=IDS)
def test_samples_before_the_last_window_do_not_decide_it(det, need):
    # an epoch whose last window holds 17 Hz after seconds of 13 Hz is decided as 17 Hz
    for extra in (1, 30, 64, 200):
        old = ssvep_eeg(13.0, 2.0, snr=1.5, random_state=extra)[:, :extra]
        new = ssvep_eeg(17.0, 3.0, snr=1.5, random_state=extra + 1)[:, :need]
        assert det.predict(np.concatenate([old, new], axis=1)[None]).tolist() == [17.0]


def test_513_sample_epochs_at_256_hz_are_classified_by_a_2s_window():
    # MOABB's ssvep-exo epochs (cue + 2-4 s): 513 samples; the window asks for 512
    det = TDCCASSVEP(freqs=FREQS, window=2.0)
    X = np.asarray([ssvep_eeg(f, 2.1, snr=0.4, random_state=i)[:, :513]
                    for i, f in enumerate(np.repeat(FREQS, 8))])
    assert np.mean(det.predict(X) == np.repeat(FREQS, 8)) >= 0.9


def test_training_free_fit_learns_its_rest_threshold_on_513_sample_epochs():
    X, y = _training_epochs(n_times=513)
    det = TDCCASSVEP(freqs=FREQS, window=2.0).fit(X, y)
    assert det.rest_ is not None
    assert np.mean(det.predict(X) == y) >= 0.75  # 4 classes, chance 0.25


def test_predict_proba_is_the_calibrated_posterior_of_the_last_window():
    X = RNG.standard_normal((3, 8, 600))
    proba = CALIBRATED.predict_proba(X)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(CALIBRATED.classes_[proba.argmax(axis=1)],
                                  np.where(CALIBRATED.predict(X) == 0.0, 0.0,
                                           CALIBRATED.predict(X)))
