"""SSVEP detector speed against the anchors named in the foundation issue.

* Welch detector: one hop of streaming update (8 channels, 256 Hz, a 0.5 s chunk, one
  decision) against recomputing ``scipy.signal.welch`` over the 4.5 s window each hop.
* TD-CCA detector: one decision (block moments + correlations) against a plain numpy
  implementation that embeds the 4 s window and runs QR-based CCA per target.
"""

from __future__ import annotations

import numpy as np
import scipy.signal

from bcicore.ssvep import TDCCASSVEP, WelchSSVEP

SF = 256.0
FREQS = (13.0, 17.0, 21.0)


def test_welch_hop_update_vs_scipy_welch_recompute(compare):
    rng = np.random.default_rng(0)
    det = WelchSSVEP(sfreq=SF, freqs=FREQS)
    det.update(rng.standard_normal((8, int(5 * SF))))  # fill: every hop now decides
    chunk = rng.standard_normal((8, 128))
    window = rng.standard_normal((8, int(4.5 * SF)))
    taper = np.hamming(256)
    bins = [13, 17, 21]

    def ours():
        out = det.update(chunk)
        assert len(out) == 1

    def anchor():
        _, psd = scipy.signal.welch(window, fs=SF, window=taper, nperseg=256, noverlap=128)
        int(np.argmax(psd[:, bins].mean(axis=0)))

    compare(ours, anchor, 20.0, "Welch hop update vs scipy.signal.welch")


def _plain_numpy_cca_decision(window, lags, refs):
    max_lag = max(lags)
    n = refs[0].shape[1]
    emb = np.concatenate([window[:, max_lag - lag : max_lag - lag + n] for lag in lags])
    qx, _ = np.linalg.qr((emb - emb.mean(axis=1, keepdims=True)).T)
    rho = []
    for y in refs:
        qy, _ = np.linalg.qr((y - y.mean(axis=1, keepdims=True)).T)
        rho.append(np.linalg.svd(qx.T @ qy, compute_uv=False)[0])
    return int(np.argmax(rho))


def test_tdcca_decision_vs_plain_numpy_cca(compare):
    rng = np.random.default_rng(1)
    det = TDCCASSVEP(sfreq=SF, freqs=FREQS)
    det.update(rng.standard_normal((8, int(5 * SF))))
    chunk = rng.standard_normal((8, 64))
    lags = (0, 1, 2, 3)
    n = int(4 * SF)
    window = rng.standard_normal((8, n + 3))
    t = np.arange(n) / SF
    refs = [np.array([g(2 * np.pi * h * f * t) for h in (1, 2) for g in (np.sin, np.cos)])
            for f in FREQS]

    def ours():
        assert len(det.update(chunk)) == 1

    def anchor():
        _plain_numpy_cca_decision(window, lags, refs)

    compare(ours, anchor, 2.0, "TD-CCA decision vs plain numpy CCA")
