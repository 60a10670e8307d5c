"""Compiled single query of :class:`bcicore.learners.GaussianProcess`.

A query reads only the *active* base points (kernel value at least the tolerance). They
are kept as *spans*: runs of consecutive base indices, stored compactly in ``kc`` with
exact zeros for the few inactive points inside a run (runs closer than
:data:`MERGE_GAP` are joined). ``fit`` orders the base spatially (grid strips of the
first coordinate, the second coordinate inside a strip), so the active points of a query
form a handful of runs and ``k^T P0 k`` reads contiguous row segments of the precision,
four rows at a time, instead of gathering single entries (n = 1000 on a 20 m floor,
l = 0.5 m, 167 active points in 7 runs: 2.5-3 us against 7-10 us for the gather, and
3.5 us one row at a time: four rows share each load of ``kc`` and keep four sums going).

:func:`packed_query` finds the candidates through a table of the strips (a binary
search on the strips, then on the second coordinate inside each: 0.2 us, where testing
every base point took 4 us) and reads the O(n) part of the state from one packed float
array (:func:`pack_query_state`), because each array argument costs the numba
dispatcher about 0.05 us. :func:`single_query` takes the arrays themselves and tests
every base point (any order of ``X0``); both share the span algebra (:func:`_posterior`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Active runs whose index gap is at most this many points are joined (the zeros in
#: between cost less than starting another segment in every row; 8 and 16 measured alike).
MERGE_GAP = 8

# reassociation and contraction only: NaN/inf semantics stay (the query checks finiteness)
_FM = {"reassoc", "contract", "nsz"}

# header slots of the packed state (all values are float64; counts and offsets are exact)
_N0, _NA, _D, _DOUT, _NS = 0, 1, 2, 3, 4
_S2, _INV2L2, _CUT, _THR, _CELL, _REACH = 5, 6, 7, 8, 9, 10
_OFF = 11  # offsets of: cells, starts, X0, Xa, alpha, y_mean
_HEADER = _OFF + 6


def strip_cells(X: np.ndarray, cell: float) -> np.ndarray:
    """Grid strip of each point: ``floor(x_0 / cell)`` (the spatial order's first key)."""
    return np.floor(X[:, 0] / cell)


def strip_table(X0: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """``(cells, starts)``: the occupied strips of ``X0`` (sorted by strip) and their
    first rows, ``starts[-1] = n0``. Only occupied strips are listed, so the table has at
    most n0 entries whatever the spread of the points in units of ``cell``."""
    c = strip_cells(X0, cell)
    first = np.flatnonzero(np.r_[True, c[1:] != c[:-1]])
    return c[first], np.r_[first, X0.shape[0]].astype(np.float64)


def pack_query_state(X0, Xa, alpha, y_mean, hyper, cell: float) -> np.ndarray:
    """One float64 array holding the O(n) part of what :func:`packed_query` reads.

    ``X0`` must be in the spatial order of ``cell`` (strips, then the second coordinate;
    ``gp.spatial_order``); ``hyper`` = (s^2, 1/(2 l^2), cutoff_r2, thr). The matrices
    ``P0``, ``W`` and ``C`` stay separate arguments: copies of them would cost memory of
    the order of the precision.
    """
    cells, starts = strip_table(X0, cell)
    parts = [cells, starts, X0.ravel(), Xa.ravel(), alpha.ravel(),
             np.asarray(y_mean, dtype=np.float64)]
    head = np.zeros(_HEADER)
    head[_N0], head[_NA], head[_D] = X0.shape[0], Xa.shape[0], X0.shape[1]
    head[_DOUT], head[_NS] = alpha.shape[1], cells.shape[0]
    head[_S2:_CELL] = hyper
    head[_CELL], head[_REACH] = cell, np.sqrt(hyper[2])
    head[_OFF:_HEADER] = _HEADER + np.cumsum([0] + [p.size for p in parts[:-1]])
    return np.concatenate([head] + parts)


@njit(cache=True)
def _collect(x, X0, lo, hi, s2, inv2l2, cutoff_r2, thr, kc, sp, ns, m):
    """Append the active points among base rows ``lo..hi-1`` to the spans.

    ``sp[s]`` = (first base index, length, offset in ``kc``). Returns ``(ns, m)``: spans
    and compact entries so far. A point is active if its squared distance is within
    ``cutoff_r2`` and its kernel value at least ``thr`` (the tests of the full scan).
    """
    d = X0.shape[1]
    for i in range(lo, hi):
        r2 = 0.0
        for j in range(d):
            t = x[j] - X0[i, j]
            r2 += t * t
        if r2 <= cutoff_r2:
            k = s2 * np.exp(-r2 * inv2l2)
            if k >= thr:
                if ns > 0 and i - (sp[ns - 1, 0] + sp[ns - 1, 1]) <= MERGE_GAP:
                    for _ in range(i - (sp[ns - 1, 0] + sp[ns - 1, 1])):
                        kc[m] = 0.0  # inactive points inside a joined run
                        m += 1
                    sp[ns - 1, 1] = i + 1 - sp[ns - 1, 0]
                else:
                    sp[ns, 0], sp[ns, 1], sp[ns, 2] = i, 1, m
                    ns += 1
                kc[m] = k
                m += 1
    return ns, m


@njit(cache=True)
def _lower_bound(X0, col, lo, hi, v, strict):
    """First row in ``lo..hi-1`` with ``X0[row, col] >= v`` (``> v`` if ``strict``);
    the column is sorted there."""
    while lo < hi:
        mid = (lo + hi) >> 1
        if X0[mid, col] < v or (strict and X0[mid, col] == v):
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def _strip_spans(x, X0, cells, starts, cell, reach, s2, inv2l2, cutoff_r2, thr, kc, sp):
    """Spans of the active points, visiting only the strips and rows within ``reach``.

    The bounds are widened by 1e-12 (reach + |x|) so that rounding in ``x - reach`` cannot
    drop a point the distance test would keep (the test itself is :func:`_collect`'s).
    """
    sc = 1 if X0.shape[1] > 1 else 0  # coordinate sorted inside a strip
    pad0 = reach + 1e-12 * (reach + abs(x[0]))
    c_lo = np.floor((x[0] - pad0) / cell)
    c_hi = np.floor((x[0] + pad0) / cell)
    pad = reach + 1e-12 * (reach + abs(x[sc]))
    v_lo, v_hi = x[sc] - pad, x[sc] + pad
    s = np.searchsorted(cells, c_lo)  # first strip >= c_lo
    ns, m = 0, 0
    while s < cells.shape[0] and cells[s] <= c_hi:
        lo, hi = int(starts[s]), int(starts[s + 1])
        first = _lower_bound(X0, sc, lo, hi, v_lo, False)
        last = _lower_bound(X0, sc, first, hi, v_hi, True)
        ns, m = _collect(x, X0, first, last, s2, inv2l2, cutoff_r2, thr, kc, sp, ns, m)
        s += 1
    return ns, m


@njit(cache=True, fastmath=_FM)
def quad_spans(P0, kc, sp, ns):
    """``k^T P0 k`` for ``k`` given by the spans, from the lower triangle of ``P0``.

    Rows go four at a time: the four dot products share each load of ``kc`` and run as
    independent chains (one row at a time is bound by the latency of its sum); the small
    triangle among the four rows is added explicitly.
    """
    q = 0.0
    for s in range(ns):
        b, L, o = sp[s, 0], sp[s, 1], sp[s, 2]
        r = 0
        while r + 4 <= L:
            g = b + r
            a0 = a1 = a2 = a3 = 0.0
            for t in range(s + 1):
                cb, co = sp[t, 0], sp[t, 2]
                n = sp[t, 1] if t < s else r
                p0, p1 = P0[g, cb:cb + n], P0[g + 1, cb:cb + n]
                p2, p3 = P0[g + 2, cb:cb + n], P0[g + 3, cb:cb + n]
                kk = kc[co:co + n]
                for j in range(n):
                    kj = kk[j]
                    a0 += p0[j] * kj
                    a1 += p1[j] * kj
                    a2 += p2[j] * kj
                    a3 += p3[j] * kj
            k0, k1, k2, k3 = kc[o + r], kc[o + r + 1], kc[o + r + 2], kc[o + r + 3]
            a1 += P0[g + 1, g] * k0
            a2 += P0[g + 2, g] * k0 + P0[g + 2, g + 1] * k1
            a3 += P0[g + 3, g] * k0 + P0[g + 3, g + 1] * k1 + P0[g + 3, g + 2] * k2
            q += (k0 * (P0[g, g] * k0 + 2.0 * a0) + k1 * (P0[g + 1, g + 1] * k1 + 2.0 * a1)
                  + k2 * (P0[g + 2, g + 2] * k2 + 2.0 * a2)
                  + k3 * (P0[g + 3, g + 3] * k3 + 2.0 * a3))
            r += 4
        while r < L:
            v = kc[o + r]
            g = b + r
            if v != 0.0:
                acc = 0.0
                for t in range(s + 1):
                    cb, co = sp[t, 0], sp[t, 2]
                    n = sp[t, 1] if t < s else r
                    p0 = P0[g, cb:cb + n]
                    kk = kc[co:co + n]
                    for j in range(n):
                        acc += p0[j] * kk[j]
                q += v * (P0[g, g] * v + 2.0 * acc)
            r += 1
    return q


@njit(cache=True, fastmath=_FM)
def _posterior(x, Xa, P0, W, C, alpha, y_mean, s2, inv2l2, kc, sp, ns, out):
    """Mean into ``out[:d_out]`` and latent std into ``out[d_out]`` from the spans.

    Block inversion (see ``gp``): ``k^T K^-1 k = k0^T P0 k0 + |C^-1 (W^T k0 - ka)|^2``;
    the appended points are all used (there are few of them).
    """
    n0, na, d, d_out = P0.shape[0], Xa.shape[0], Xa.shape[1], alpha.shape[1]
    for c in range(d_out):  # one output at a time: the sum stays in a register (out may
        acc = y_mean[c]     # alias alpha for the compiler, so += out[c] is a store chain)
        for s in range(ns):
            b, L, o = sp[s, 0], sp[s, 1], sp[s, 2]
            for r in range(L):
                acc += kc[o + r] * alpha[b + r, c]
        out[c] = acc
    q = quad_spans(P0, kc, sp, ns)
    if na > 0:
        u = np.empty(na)
        for c in range(na):
            r2 = 0.0
            for j in range(d):
                t = x[j] - Xa[c, j]
                r2 += t * t
            ka = s2 * np.exp(-r2 * inv2l2)
            for e in range(d_out):
                out[e] += ka * alpha[n0 + c, e]
            u[c] = -ka
        for s in range(ns):  # u += W^T k0, row by row (W is C-ordered)
            b, L, o = sp[s, 0], sp[s, 1], sp[s, 2]
            for r in range(L):
                v = kc[o + r]
                if v != 0.0:
                    Wr = W[b + r]
                    for c in range(na):
                        u[c] += v * Wr[c]
        for c in range(na):  # forward substitution C y = u, accumulating |y|^2
            acc = u[c]
            for e in range(c):
                acc -= C[c, e] * u[e]
            u[c] = acc / C[c, c]
            q += u[c] * u[c]
    var = s2 - q
    out[d_out] = np.sqrt(var) if var > 0.0 else 0.0


@njit(cache=True)
def _finite(x):
    """No NaN/inf in ``x`` (checked outside the fastmath kernels, which assume it)."""
    for j in range(x.shape[0]):
        if not np.isfinite(x[j]):
            return False
    return True


@njit(cache=True)
def single_query(x, X0, Xa, P0, W, C, alpha, y_mean, hyper, out):
    """Mean and latent std of one query ``x``, written to ``out[:d_out]``, ``out[d_out]``.

    ``hyper`` = (s^2, 1/(2 l^2), cutoff_r2, thr). Base points with squared distance above
    ``cutoff_r2`` or kernel value below ``thr`` are skipped; appended points are always
    used. Every base point is tested (no strip table: any order of ``X0`` works). Returns
    False if ``x`` holds NaN/inf.
    """
    if not _finite(x):
        return False
    n0 = X0.shape[0]
    kc = np.empty(n0)
    sp = np.empty((n0, 3), dtype=np.int64)
    ns, _ = _collect(x, X0, 0, n0, hyper[0], hyper[1], hyper[2], hyper[3], kc, sp, 0, 0)
    _posterior(x, Xa, P0, W, C, alpha, y_mean, hyper[0], hyper[1], kc, sp, ns, out)
    return True


@njit(cache=True)
def packed_query(x, P0, W, C, F, out):
    """:func:`single_query` on a state from :func:`pack_query_state`, finding the
    candidates through its strip table; writes ``out[0, :d_out]`` and ``out[0, d_out]``.
    Returns False if ``x`` holds NaN/inf."""
    if not _finite(x):
        return False
    n0, na, d, d_out = int(F[_N0]), int(F[_NA]), int(F[_D]), int(F[_DOUT])
    if P0.shape != (n0, n0) or W.shape != (n0, na) or C.shape != (na, na):
        # a state caught between two updates: never read past an array
        raise ValueError("packed_query: the arrays do not match the packed state")
    n = n0 + na
    oc, ost, ox0, oxa = int(F[_OFF]), int(F[_OFF + 1]), int(F[_OFF + 2]), int(F[_OFF + 3])
    oal, oym = int(F[_OFF + 4]), int(F[_OFF + 5])
    nstrip = int(F[_NS])
    X0 = F[ox0:ox0 + n0 * d].reshape((n0, d))
    kc = np.empty(n0)
    sp = np.empty((n0, 3), dtype=np.int64)
    ns, _ = _strip_spans(x, X0, F[oc:oc + nstrip], F[ost:ost + nstrip + 1], F[_CELL],
                         F[_REACH], F[_S2], F[_INV2L2], F[_CUT], F[_THR], kc, sp)
    _posterior(x, F[oxa:oxa + na * d].reshape((na, d)), P0, W, C,
               F[oal:oal + n * d_out].reshape((n, d_out)), F[oym:oym + d_out],
               F[_S2], F[_INV2L2], kc, sp, ns, out[0])
    return True
