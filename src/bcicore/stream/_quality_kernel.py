"""The per-sample rules of :class:`~bcicore.stream.quality.QualityMonitor`: a compiled
kernel that follows a stream chunk by chunk, and the plain-numpy reference it must match.

Reason codes: 0 good, else 1 + the index in :data:`~bcicore.stream.quality.REASONS`
(1 non-finite, 2 saturated, 3 constant, 4 flat, 5 clipped). The reference states the
rules window by window on a whole stream; the kernel reaches the same codes in a few
comparisons per sample (the tests match the two on streams cut at random).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["flag_samples", "flag_samples_reference"]


@njit(cache=True)
def flag_samples(x, picks, others, n0, last, run, in_run, last_bad, nz, n_moves, hv, suf,
                 pre, sv, ssuf, spre, run_n, flat_n, flat, flat_steps, clip_fraction,
                 max_amp, lo, hi, codes, onset):  # pragma: no cover - compiled
    """Reason code of every sample of the monitored rows ``picks`` of ``x``.

    ``n0`` is the index (since reset) of ``x[:, 0]``. Per monitored channel ``i``:
    ``last[i]``, ``run[i]`` (the previous value and its repeat count), ``in_run[i]``
    (the previous sample was in a recognised run), ``last_bad[i]`` (index of the newest
    non-finite sample), ``nz[i]`` and ``n_moves[i]`` (the window's non-zero steps and
    their count), the van Herk / Gil-Werman blocks ``hv, suf, pre`` (the window's
    maximum and minimum and how many samples reach them: blocks of the window's length,
    the running extremes of the current block and the suffix extremes of the previous
    one) and ``sv, ssuf, spre`` (the window's smallest non-zero step, the same way) are
    updated in place. ``codes`` and ``onset`` ``(len(picks), n)`` are written whole:
    ``onset`` is ``codes > 0`` plus the earlier samples of each run recognised in this
    chunk. Returns ``(back, flagged, others_finite)``: how many samples before the chunk
    such runs reach, whether any sample was flagged, and whether the rows ``others``
    (not monitored) are all finite.
    """
    n = x.shape[1]
    w, w2 = flat_n, max(1, flat_n - 1)  # samples and steps of a window
    clip_total, clip_each = clip_fraction * flat_n, 0.25 * clip_fraction * flat_n
    back = 0
    flagged = False
    inf = np.inf
    for i in range(picks.size):
        c = picks[i]
        # the channel's state in locals (numba keeps them in registers)
        prev, r, inr, lb, nm = last[i], run[i], in_run[i], last_bad[i], n_moves[i]
        pmax, cmax, pmin, cmin = pre[0, i], pre[1, i], pre[2, i], pre[3, i]
        sp = spre[i]
        # the channel's rows as 1-D views (no 3-D index arithmetic per sample)
        h_hi, h_lo, sv_i, ssuf_i, nz_i = hv[0, i], hv[1, i], sv[i], ssuf[i], nz[i]
        f_hi, f_nhi, f_lo, f_nlo = suf[0, i], suf[1, i], suf[2, i], suf[3, i]
        # positions in the blocks, advanced by one per sample (no division per sample)
        pos, p2 = (n0 - 1) % w, (n0 - 1) % w2
        for j in range(n):
            a = n0 + j
            pos = pos + 1 if pos + 1 < w else 0
            p2 = p2 + 1 if p2 + 1 < w2 else 0
            v = x[c, j]
            finite = np.isfinite(v)
            prev_ok = np.isfinite(prev)
            moved = finite and prev_ok and v != prev
            if finite and v == prev:
                r += 1
            else:
                r = 1 if finite else 0
            if not finite:
                lb = a
            if pos == 0:
                if a > 0:  # the block just completed: its suffix extremes and counts
                    smax, kmax, smin, kmin = -inf, 0.0, inf, 0.0
                    for k in range(w - 1, -1, -1):
                        u = h_hi[k]
                        if u > smax:
                            smax, kmax = u, 1.0
                        elif u == smax:
                            kmax += 1.0
                        u = h_lo[k]
                        if u < smin:
                            smin, kmin = u, 1.0
                        elif u == smin:
                            kmin += 1.0
                        f_hi[k], f_nhi[k] = smax, kmax
                        f_lo[k], f_nlo[k] = smin, kmin
                pmax, cmax, pmin, cmin = -inf, 0.0, inf, 0.0
            vh = v if finite else -inf  # a window holding one is never judged by these
            vl = v if finite else inf
            h_hi[pos], h_lo[pos] = vh, vl
            if vh > pmax:
                pmax, cmax = vh, 1.0
            elif vh == pmax:
                cmax += 1.0
            if vl < pmin:
                pmin, cmin = vl, 1.0
            elif vl == pmin:
                cmin += 1.0
            # the steps, the same way over the window's flat_n - 1 steps
            st = abs(v - prev) if moved else inf
            if p2 == 0:
                if a > 0:
                    m = inf
                    for k in range(w2 - 1, -1, -1):
                        if sv_i[k] < m:
                            m = sv_i[k]
                        ssuf_i[k] = m
                sp = inf
            sv_i[p2] = st
            if st < sp:
                sp = st
            # the window's non-zero steps: a near-flat input changes often, within a few
            # steps; a window mostly made of a stuck stretch changes rarely
            nm += int(moved) - int(nz_i[p2])
            nz_i[p2] = moved
            prev = v if finite else np.nan
            start = j + 1  # first sample of a run recognised at j (none)
            code = 0
            if not finite:
                code = 1
            elif abs(v) >= max_amp or v <= lo or v >= hi:
                code = 2
            elif r >= run_n:
                code = 3
                start = j - r + 1
            elif a >= w - 1 and lb < a - w + 1:
                # the window [a - w + 1, a], all finite (else judged by that sample)
                if pos == w - 1:  # the window is this block
                    vmax, at_max, vmin, at_min = pmax, cmax, pmin, cmin
                else:  # the previous block's suffix from the window's start, and this one's
                    s0 = pos + 1
                    vmax = max(f_hi[s0], pmax)
                    at_max = (f_nhi[s0] if f_hi[s0] == vmax else 0.0) \
                        + (cmax if pmax == vmax else 0.0)
                    vmin = min(f_lo[s0], pmin)
                    at_min = (f_nlo[s0] if f_lo[s0] == vmin else 0.0) \
                        + (cmin if pmin == vmin else 0.0)
                step = sp if p2 == w2 - 1 else min(ssuf_i[p2 + 1], sp)
                ptp = vmax - vmin
                if ptp < flat or (ptp <= flat_steps * step and 4 * nm >= w - 1):
                    code = 4
                    start = j - w + 1
                # both rails held: a dead stretch next to EEG holds one extreme only
                elif at_max + at_min >= clip_total and min(at_max, at_min) >= clip_each:
                    code = 5
                    start = j - w + 1
            codes[i, j] = code
            onset[i, j] = code > 0
            if code > 0:
                flagged = True
            if start <= j:
                if not inr:  # a run recognised now: its earlier samples are bad too
                    for k in range(max(start, 0), j):
                        onset[i, k] = True
                    if -start > back:
                        back = -start
                inr = True
            else:
                inr = False
        last[i], run[i], in_run[i], last_bad[i], n_moves[i] = prev, r, inr, lb, nm
        pre[0, i], pre[1, i], pre[2, i], pre[3, i] = pmax, cmax, pmin, cmin
        spre[i] = sp
    others_finite = True
    for c in others:
        for j in range(n):
            if not np.isfinite(x[c, j]):
                others_finite = False
                break
    return back, flagged, others_finite


def flag_samples_reference(x, run_n: int, flat_n: int, flat: float, flat_steps: float,
                           clip_fraction: float, max_amp: float, lo: float = -np.inf,
                           hi: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """Codes and onset mask ``(n_channels, n)`` of a whole stream, by the definitions.

    Plain numpy, window by window (slow): what :func:`flag_samples` computes chunk by
    chunk. A run recognised at sample ``j`` (constant, flat or clipped) also marks in
    ``onset`` its earlier samples from its first one (the run's, or the window's start).
    """
    x = np.asarray(x, dtype=np.float64)
    n_ch, n = x.shape
    codes = np.zeros((n_ch, n), dtype=np.int8)
    onset = np.zeros((n_ch, n), dtype=bool)
    for c in range(n_ch):
        v = x[c]
        fin = np.isfinite(v)
        run = np.zeros(n, dtype=np.int64)
        for j in range(n):
            if fin[j]:
                same = j > 0 and fin[j - 1] and v[j] == v[j - 1]
                run[j] = run[j - 1] + 1 if same else 1
        in_run = False
        for j in range(n):
            start, code = j + 1, 0
            if not fin[j]:
                code = 1
            elif abs(v[j]) >= max_amp or v[j] <= lo or v[j] >= hi:
                code = 2
            elif run[j] >= run_n:
                code, start = 3, j - run[j] + 1
            elif j >= flat_n - 1 and fin[j - flat_n + 1 : j + 1].all():
                win = v[j - flat_n + 1 : j + 1]
                steps = np.abs(np.diff(win))
                moving = steps[steps > 0]
                step = moving.min() if moving.size else np.inf
                ptp = win.max() - win.min()
                at_max = int((win == win.max()).sum())
                at_min = int((win == win.min()).sum())
                if ptp < flat or (ptp <= flat_steps * step
                                  and 4 * moving.size >= flat_n - 1):
                    code, start = 4, j - flat_n + 1
                elif (at_max + at_min >= clip_fraction * flat_n
                      and min(at_max, at_min) >= 0.25 * clip_fraction * flat_n):
                    code, start = 5, j - flat_n + 1
            codes[c, j] = code
            onset[c, j] = code > 0
            if start <= j:
                if not in_run:
                    onset[c, start:j] = True
                in_run = True
            else:
                in_run = False
    return codes, onset
