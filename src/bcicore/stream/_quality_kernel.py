"""The per-sample rules of :class:`~bcicore.stream.quality.QualityMonitor`: a compiled
kernel that follows a stream chunk by chunk, and the plain-numpy reference it must match.

Reason codes: 0 good, else 1 + the index in :data:`~bcicore.stream.quality.REASONS`
(1 non-finite, 2 saturated, 3 constant, 4 flat, 5 clipped). The reference states the
rules window by window on a whole stream; the kernel reaches the same codes in a few
pass per sample, measuring a window sample by sample only where a bound from the blocks
it holds whole does not clear it (the tests match the two on streams cut at random).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["flag_samples", "flag_samples_reference"]


@njit(cache=True)
def _summarise_blocks(e, base, b0, b1, h, whole, w, flat, flat_steps, clip_total,
                      clip_each, bs):  # pragma: no cover - compiled
    """Block ``b`` (samples ``b h .. b h + h - 1``, at ``e[b h - base]``) for ``b`` in
    ``b0 .. b1`` in column ``b - b0`` of ``bs``: its maximum, samples on it, minimum,
    samples on it, smallest non-zero step inside, the step into it (inf: none), and
    whether its ``whole`` last blocks clear a window that ends in the next block
    (see :func:`flag_samples`)."""
    inf = np.inf
    for b in range(b0, b1 + 1):
        k0, q = b * h - base, b - b0
        seg = e[k0 : k0 + h]
        vmax = vmin = seg[0]
        step = inf
        for k in range(1, h):
            u = seg[k]
            vmax = max(vmax, u)
            vmin = min(vmin, u)
            d = abs(u - seg[k - 1])
            step = min(step, d if d > 0 else inf)
        at_max = at_min = 0.0
        for k in range(h):
            at_max += seg[k] == vmax
            at_min += seg[k] == vmin
        d = abs(seg[0] - e[k0 - 1]) if k0 > 0 else inf
        bs[0, q], bs[1, q], bs[2, q], bs[3, q] = vmax, at_max, vmin, at_min
        bs[4, q], bs[5, q] = step, d if d > 0 else inf
    rest = w - whole * h  # the window's samples outside its last whole blocks
    for q in range(0, b1 - b0 + 1):
        f0 = q - whole + 1
        if f0 < 0 or whole < 1:
            bs[6, q] = 0.0
            continue
        # the cheap bound first: one block of F neither flat nor near-flat clears
        # "flat" for the window (its peak-to-peak is at least the block's, its smallest
        # step at most the block's), and F's samples on their own blocks' extremes
        # bound those on the window's extremes
        moving = False
        on_extremes = 0.0
        for p in range(f0, q + 1):
            ptp = bs[0, p] - bs[2, p]
            moving = moving or (ptp >= flat and ptp > flat_steps * bs[4, p])
            on_extremes += bs[1, p] + bs[3, p]
        if moving and on_extremes + rest < clip_total:
            bs[6, q] = 1.0
            continue
        fmax, fmin, fstep = bs[0, f0], bs[2, f0], bs[4, f0]
        for p in range(f0 + 1, q + 1):
            fmax = max(fmax, bs[0, p])
            fmin = min(fmin, bs[2, p])
            fstep = min(fstep, min(bs[4, p], bs[5, p]))
        fcmax = fcmin = 0.0
        for p in range(f0, q + 1):
            fcmax += bs[1, p] if bs[0, p] == fmax else 0.0
            fcmin += bs[3, p] if bs[2, p] == fmin else 0.0
        ptp = fmax - fmin
        bs[6, q] = ptp >= flat and ptp > flat_steps * fstep and (
            fcmax + fcmin + rest < clip_total or min(fcmax, fcmin) + rest < clip_each)


@njit(cache=True)
def _judge(e, k0, w, flat, flat_steps, clip_total,
           clip_each):  # pragma: no cover - compiled
    """0, 4 (flat) or 5 (clipped): the window ``e[k0 : k0 + w]`` (finite) by the
    definitions."""
    u = e[k0]
    vmax, at_max, vmin, at_min = u, 1.0, u, 1.0
    step, n_moves = np.inf, 0
    for k in range(k0 + 1, k0 + w):
        un = e[k]
        d = abs(un - u)
        if d > 0:
            n_moves += 1
            if d < step:
                step = d
        u = un
        if u > vmax:
            vmax, at_max = u, 1.0
        elif u == vmax:
            at_max += 1.0
        if u < vmin:
            vmin, at_min = u, 1.0
        elif u == vmin:
            at_min += 1.0
    ptp = vmax - vmin
    if ptp < flat or (ptp <= flat_steps * step and 4 * n_moves >= w - 1):
        return 4
    # both rails held: a dead stretch next to EEG holds one extreme only
    if at_max + at_min >= clip_total and min(at_max, at_min) >= clip_each:
        return 5
    return 0


@njit(cache=True)
def flag_samples(x, picks, others, tail, ints, iparams, fparams, codes, onset, e,
                 bs):  # pragma: no cover - compiled
    """Reason code of every sample of the monitored rows ``picks`` of ``x``.

    ``iparams`` holds ``n0, run_n, flat_n, hop, finite_only``: ``n0`` is the index
    (since reset) of ``x[:, 0]`` (advanced by the chunk's length here), ``run_n`` the
    repeats that make a channel constant, ``flat_n`` the window, ``hop`` the block; with
    ``finite_only`` a chunk holding a non-finite sample on any row is refused (returns
    ``back = -1``, nothing changed); ``fparams`` holds
    ``flat, flat_steps, clip_fraction, max_amp, lo, hi`` (see
    :func:`flag_samples_reference`; packed: a compiled call costs per argument). Per
    monitored channel ``i`` the state is updated in place: ``tail[i]`` (the last
    ``flat_n`` samples, oldest first) and ``ints[i]`` (the current repeat count, the
    index of the newest non-finite sample, whether the previous sample was in a
    recognised run).

    A window is judged first from the last blocks of ``hop`` samples (aligned to the
    stream) it holds whole, as many as every window holds, each summarised once: with
    :math:`F` those blocks and :math:`P` the
    window's other samples, :math:`p_F \\ge` ``flat`` and :math:`p_F > k\\,q_F` rule
    out "flat" (the window's peak-to-peak is at least :math:`p_F`, its smallest step at
    most :math:`q_F`), and :math:`c^{max}_F + c^{min}_F + P` below the clipped count
    (or the smaller count plus :math:`P` below its quarter) rules out "clipped" (a
    sample on the window's extreme is one of :math:`F`'s on :math:`F`'s extreme, or
    outside :math:`F`). Real EEG passes in every window, so a clean chunk costs a copy,
    a pass and a few block summaries; a window not cleared so is measured sample by
    sample, and the codes are those of the definitions (:func:`flag_samples_reference`).

    ``e`` (at least ``flat_n + n``) and ``bs`` (7 rows, at least ``(flat_n + n) //
    hop + 2`` columns) are scratch. ``codes`` and ``onset`` (``len(picks)`` rows, at
    least ``n`` columns) must come zeroed; a flagged channel's first ``n`` columns are
    written: ``onset`` is ``codes > 0`` plus the earlier samples of each run recognised
    in this chunk. Returns ``(back, flagged, others_finite)``: how many samples before
    the chunk such runs reach, whether any sample was flagged, and
    whether the rows ``others`` (not monitored) are all finite.
    """
    n = x.shape[1]
    n0, run_n, flat_n, hop = iparams[0], iparams[1], iparams[2], iparams[3]
    flat, flat_steps, clip_fraction = fparams[0], fparams[1], fparams[2]
    max_amp, lo, hi = fparams[3], fparams[4], fparams[5]
    if iparams[4]:  # refuse a chunk holding a non-finite sample, before any change
        for c in range(x.shape[0]):
            for j in range(n):
                if not np.isfinite(x[c, j]):
                    return -1, False, False
    iparams[0] = n0 + n
    w, h = flat_n, hop
    clip_total, clip_each = clip_fraction * flat_n, 0.25 * clip_fraction * flat_n
    back = 0
    flagged = False
    base = n0 - w  # the sample at e[0]: e is the tail, then the chunk
    a_lo, a_hi = max(n0, w - 1), n0 + n - 1  # the windows ending in this chunk
    # every window holds at least ``whole`` blocks whole: the last ones before its end,
    # a bound from them holds for it
    whole = (w - h + 1) // h
    b0 = (a_lo + 1) // h - whole  # the blocks the windows of this chunk use
    b1 = (a_hi + 1) // h - 1
    for i in range(picks.size):
        c = picks[i]
        t = tail[i]
        for k in range(w):
            e[k] = t[k]
        r, lb, inr = ints[i, 0], ints[i, 1], ints[i, 2] != 0
        prev = e[w - 1] if n0 > 0 else np.nan
        # the common case first: every sample in range, no run, every window cleared
        out_of_range = repeats = 0
        pv = e[w - 1]
        for j in range(n):  # the copy, and one branch-free pass (NaN is out of range)
            v = x[c, j]
            e[w + j] = v
            out_of_range += not (abs(v) < max_amp and lo < v < hi)
            repeats += v == pv
            pv = v
        _summarise_blocks(e, base, b0, b1, h, whole, w, flat, flat_steps, clip_total,
                          clip_each, bs)
        ok = lb < a_lo - w + 1
        rr = 1
        if out_of_range:
            ok = False
        elif repeats:  # the runs, one by one
            rr, pv = r, prev
            for j in range(n):
                v = e[w + j]
                rr = rr + 1 if v == pv else 1
                if rr >= run_n:
                    ok = False
                    break
                pv = v
        if ok and a_hi >= a_lo:
            for q in range((a_lo + 1) // h - 1, (a_hi + 1) // h):
                if bs[6, q - b0]:
                    continue
                # the windows whose last whole block is q, sample by sample
                for a in range(max(a_lo, q * h + h - 1), min(a_hi, q * h + 2 * h - 2) + 1):
                    if _judge(e, a - base - w + 1, w, flat, flat_steps, clip_total,
                              clip_each):
                        ok = False
                        break
                if not ok:
                    break
        if ok:
            for k in range(w):
                t[k] = e[n + k]
            ints[i, 0], ints[i, 2] = rr, 0
            continue
        # something is flagged: every sample by the rules
        for j in range(n):
            a = n0 + j
            v = e[w + j]
            finite = np.isfinite(v)
            if finite and v == prev:
                r += 1
            else:
                r = 1 if finite else 0
            if not finite:
                lb = a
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
            elif a >= w - 1 and lb < a - w + 1:  # the window [a - w + 1, a], all finite
                if not bs[6, (a + 1) // h - 1 - b0]:
                    code = _judge(e, a - w + 1 - base, w, flat, flat_steps, clip_total,
                                  clip_each)
                    if code:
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
        for k in range(w):
            t[k] = e[n + k]
        ints[i, 0], ints[i, 1], ints[i, 2] = r, lb, 1 if inr else 0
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
