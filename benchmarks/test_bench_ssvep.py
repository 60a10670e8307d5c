"""SSVEP detector speed against the anchors named in the foundation issue.

* Welch detector: one hop of streaming update (8 channels, 256 Hz, a 0.5 s chunk, one
  decision) against recomputing ``scipy.signal.welch`` over the 4.5 s window each hop.
* TD-CCA detector: one decision (block moments + correlations) against a plain numpy
  implementation that embeds the 4 s window and runs QR-based CCA per target.
* Every registered SSVEP detector: cost of one decision at 8, 64 and 256 channels as a
  share of its hop (the real-time budget), all channel counts in the same run.
"""

from __future__ import annotations

import numpy as np
import pytest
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
    det = TDCCASSVEP(sfreq=SF, freqs=FREQS, window=4.0, adapt=False)  # like the anchor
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


# ---- cost per decision at 8, 64 and 256 channels, as a share of the hop ----------------

#: Share of the hop a decision may take (issue 13): <= 10 % at 64 and <= 50 % at 256
#: channels; 8 channels are measured and reported.
BUDGET = {64: 0.10, 256: 0.50}
CHANNELS = (8, 64, 256)
ATTEMPTS = 3  # as in conftest: a failing share is measured again up to twice


def _ssvep_detectors() -> list[str]:
    import bcicore.plugins as plugins

    return [name for name in plugins.available("detector") if name.startswith("ssvep-")]


def _fitted(name: str, n_channels: int):
    import bcicore.plugins as plugins
    from bcicore.simulate import ssvep_session

    det = plugins.create("detector", name, sfreq=SF, freqs=FREQS)
    if getattr(det, "requires_fit", True):  # calibrated detectors and the rest model
        session = ssvep_session(FREQS, n_per_class=3, snr=0.6, random_state=1,
                                n_channels=n_channels)
        det.fit(*session.epochs(0.0, 5.0))
    return det


def test_every_ssvep_detector_is_registered_here():
    # a new detector must show its cost at high channel counts too
    assert {"ssvep-welch", "ssvep-tdcca", "ssvep-cca-lr", "ssvep-rest"} <= set(_ssvep_detectors())


@pytest.mark.parametrize("name", ["ssvep-welch", "ssvep-tdcca", "ssvep-cca-lr", "ssvep-rest"])
def test_cost_per_decision_is_a_small_share_of_the_hop(name, benchmark):
    from bcicore.evaluation.trials import seconds_per_decision

    rng = np.random.default_rng(7)
    shares, attempts = {}, {}
    for n_channels in CHANNELS:
        det = _fitted(name, n_channels)
        hop = float(det.hop)
        data = rng.standard_normal((n_channels, int(8 * SF))) * 1e-5
        tries = []
        for _ in range(ATTEMPTS):  # a load burst must not fail the run; a regression does
            tries.append(seconds_per_decision(det, data) / hop)
            if tries[-1] <= BUDGET.get(n_channels, np.inf):
                break
        shares[n_channels], attempts[n_channels] = min(tries), tries
        if n_channels == 64:
            chunk = data[:, : int(round(hop * SF))]
            benchmark.pedantic(det.update, args=(chunk,), rounds=5, iterations=1)
    benchmark.extra_info.update({f"share_{n}": s for n, s in shares.items()})
    print(f"\n{name}: cost per decision / hop at " + ", ".join(
        f"{n} ch {100 * s:.2f} %" for n, s in shares.items()))
    for n_channels, budget in BUDGET.items():
        assert shares[n_channels] <= budget, (
            f"{name} at {n_channels} channels: a decision takes {attempts[n_channels]} of "
            f"the hop in each attempt, need <= {budget}")
