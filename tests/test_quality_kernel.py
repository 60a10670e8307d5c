"""The compiled quality kernel against its plain-numpy reference: the same reason codes
and onset marks on adversarial streams (EEG-like noise with flat, near-flat, stuck,
clipped, saturated and non-finite stretches, quantised to ADC steps), whatever the
chunks the stream is cut into."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from bcicore.stream._quality_kernel import flag_samples_reference
from bcicore.stream.quality import QualityMonitor

SF = 256.0
PROPS = settings(max_examples=25, deadline=None, database=None,
                 suppress_health_check=list(HealthCheck))


def _stream(seed: int, n: int, n_ch: int) -> np.ndarray:
    """Noise with dead stretches of every kind, in whole ADC steps of 1e-3."""
    rng = np.random.default_rng(seed)
    x = np.round(rng.standard_normal((n_ch, n)) * 20.0) * 1e-3
    for _ in range(int(rng.integers(1, 8))):
        c, a = int(rng.integers(n_ch)), int(rng.integers(n))
        b = min(n, a + int(rng.integers(1, 90)))
        kind = int(rng.integers(7))
        if kind == 0:
            x[c, a:b] = np.nan
        elif kind == 1:
            x[c, a:b] = 2e6 * rng.choice([-1, 1])
        elif kind == 2:
            x[c, a:b] = x[c, a]
        elif kind == 3:  # near-flat: a level and one step
            x[c, a:b] = 0.5 + 1e-3 * rng.integers(0, 2, b - a)
        elif kind == 4:  # clipped between two rails
            x[c, a:b] = np.clip(x[c, a:b] * 40, -0.4, 0.4)
        elif kind == 5:
            x[c, a:b] = np.inf
        else:  # below the absolute flat floor
            x[c, a:b] = 1e-9 * rng.standard_normal(b - a)
    return x


def _chunked(monitor: QualityMonitor, x: np.ndarray, cuts: list[int]):
    """Codes and onset of ``x`` fed at ``cuts``, as the monitor reports them per chunk."""
    n = x.shape[1]
    bad = np.zeros(n, dtype=bool)
    onset = np.zeros(n, dtype=bool)
    edges = [0, *sorted({c for c in cuts if 0 < c < n}), n]
    for a, b in zip(edges[:-1], edges[1:]):
        flags = monitor.update(x[:, a:b])
        bad[a:b] = flags.bad
        onset[a:b] = flags.onset_bad
        if flags.back:
            onset[max(0, a - flags.back):a] = True
    return bad, onset


@PROPS
@given(seed=st.integers(0, 10_000), n=st.integers(1, 500), n_ch=st.integers(1, 4),
       cuts=st.lists(st.integers(1, 499), max_size=12),
       window=st.sampled_from([0.008, 0.012, 0.05, 0.125, 0.2]),
       clip_fraction=st.sampled_from([0.1, 0.5, 1.0]), flat_steps=st.sampled_from([0.0, 3.0]))
@example(seed=0, n=600, n_ch=3, cuts=[], window=0.125, clip_fraction=0.5, flat_steps=3.0)
@example(seed=1, n=600, n_ch=2, cuts=list(range(1, 600)), window=0.125, clip_fraction=0.5,
         flat_steps=3.0)
def test_kernel_matches_the_reference_whatever_the_chunks(seed, n, n_ch, cuts, window,
                                                          clip_fraction, flat_steps):
    """Every setting that moves the kernel's block bound (the window, hence the block;
    the clipped fraction; the ADC-step rule on and off)."""
    x = _stream(seed, n, n_ch)
    monitor = QualityMonitor(n_ch, SF, flat_window=window, clip_fraction=clip_fraction,
                             flat_steps=flat_steps)
    bad, onset = _chunked(monitor, x, cuts)
    codes, ref_onset = flag_samples_reference(
        x, monitor._run_n, monitor._flat_n, monitor.flat, monitor.flat_steps,
        monitor.clip_fraction, monitor.max_amplitude)
    np.testing.assert_array_equal(bad, (codes > 0).any(axis=0))
    np.testing.assert_array_equal(onset, ref_onset.any(axis=0))


def test_a_refused_chunk_changes_nothing():
    """``update_if_finite`` on a chunk holding NaN (any channel, monitored or not) gives
    None and leaves the history as if the chunk never came."""
    rng = np.random.default_rng(3)
    x = _stream(3, 400, 3)
    x[:, 150:200] = np.round(rng.standard_normal((3, 50)) * 20.0) * 1e-3  # finite here
    junk = x[:, 200:240].copy()
    junk[int(rng.integers(3)), 17] = np.nan
    a = QualityMonitor(3, SF, picks=[0, 2])
    b = QualityMonitor(3, SF, picks=[0, 2])
    for m in (a, b):
        m.update(x[:, :200])
    assert a.update_if_finite(junk) is None
    for start in range(200, 400, 50):
        fa, fb = a.update(x[:, start : start + 50]), b.update(x[:, start : start + 50])
        np.testing.assert_array_equal(fa.onset_bad, fb.onset_bad)
        assert fa.reasons == fb.reasons and fa.back == fb.back
    assert a.update_if_finite(x[:, :10]) is not None


def test_the_reference_finds_each_kind_and_the_kernel_too():
    """Not a vacuous match: every reason occurs in the streams the property draws."""
    seen = set()
    for seed in range(60):
        x = _stream(seed, 600, 3)
        m = QualityMonitor(3, SF)
        codes, _ = flag_samples_reference(x, m._run_n, m._flat_n, m.flat, m.flat_steps,
                                          m.clip_fraction, m.max_amplitude)
        seen |= set(np.unique(codes).tolist())
        m.update(x)
    assert seen == {0, 1, 2, 3, 4, 5}


def test_unmonitored_channels_are_only_checked_for_finiteness():
    m = QualityMonitor(3, SF, picks=[0, 2])
    x = np.random.default_rng(0).standard_normal((3, 64))
    x[1, 5] = np.nan
    flags = m.update(x)
    assert not flags.any and not m.others_finite
    m.update(np.random.default_rng(1).standard_normal((3, 64)))
    assert m.others_finite
