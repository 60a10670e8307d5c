"""Dynamic time warping of multi-dimensional series and alignment of demonstrations.

Sakoe & Chiba, "Dynamic programming algorithm optimization for spoken word recognition",
IEEE Trans. ASSP 26(1), 1978. With local cost ``c(i, j) = |a_i - b_j|`` the accumulated
cost is

    D(i, j) = c(i, j) + min(D(i-1, j-1), D(i-1, j), D(i, j-1)),   D(0, 0) = c(0, 0),

and the path is read back from ``(n-1, m-1)``. The kernels keep only two rows (or three
anti-diagonals) of ``D`` and one byte per cell for the back-pointers (8x less memory
traffic than a full cost matrix). Wide bands go anti-diagonal by anti-diagonal: the cells
of one depend only on the two before it, so its loop vectorises, where a row is one
serial chain through its left neighbours. Both kernels do the same floating-point
operations in the same order, so they give bit-identical costs and paths.
A Sakoe-Chiba ``window`` limits ``|i - j|`` (widened to the length difference).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from .._validation import as_2d, check_int
from ..errors import ValidationError

__all__ = ["dtw_path", "dtw_path_numpy", "align_demonstrations", "check_demos"]

_METRICS = ("euclidean", "sqeuclidean")


@njit(cache=True)
def _traceback(back, off, lo, n, m, by_diagonal):
    # the path from (n-1, m-1) back to (0, 0); the pointer of cell (i, j) is at
    # off[k] + r, with k, r = i + j, i - lo[k] (anti-diagonals) or i, j - lo[i] (rows)
    path = np.empty((n + m, 2), dtype=np.int64)
    i, j, L = n - 1, m - 1, 0
    while True:
        path[L, 0] = i
        path[L, 1] = j
        L += 1
        if i == 0 and j == 0:
            break
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            k = i + j if by_diagonal else i
            s = back[off[k] + (i if by_diagonal else j) - lo[k]]
            if s == 0:
                i -= 1
                j -= 1
            elif s == 1:
                i -= 1
            else:
                j -= 1
    return path[:L][::-1].copy()


@njit(cache=True)
def _dtw_rows(a, b, w, squared):
    # row by row: the left neighbour makes each row one serial chain (fast for narrow bands)
    n, d = a.shape
    m = b.shape[0]
    inf = np.inf
    # rows padded with one inf cell on the left so the inner loop has no edge branches
    prev = np.full(m + 1, inf)
    cur = np.full(m + 1, inf)
    back = np.zeros((n, m), dtype=np.uint8)  # 0 diagonal, 1 from (i-1, j), 2 from (i, j-1)
    prev[0] = 0.0  # virtual D(-1, -1) = 0 so that D(0, 0) = c(0, 0)
    for i in range(n):
        lo = max(0, i - w)
        hi = min(m, i + w + 1)
        cur[lo] = inf  # cell left of the band (the buffer holds row i-2)
        bi = back[i]
        left = inf
        for j in range(lo, hi):
            c = 0.0
            for k in range(d):
                t = a[i, k] - b[j, k]
                c += t * t
            if not squared:
                c = np.sqrt(c)
            best = prev[j]
            arg = 0
            up = prev[j + 1]
            if up < best:
                best = up
                arg = 1
            if left < best:
                best = left
                arg = 2
            left = c + best
            cur[j + 1] = left
            bi[j] = arg
        if i == 0:
            prev[0] = inf
        prev, cur = cur, prev
    return prev[m], _traceback(back.ravel(), np.arange(n) * m, np.zeros(n, np.int64), n, m,
                               False)


@njit(cache=True)
def _diagonal_cost(ar, br, c, squared):
    # ar, br: (d, L) views of a's rows and b's reversed rows along one anti-diagonal
    d, L = ar.shape
    a0 = ar[0]
    b0 = br[0]
    for r in range(L):
        t = a0[r] - b0[r]
        c[r] = t * t
    for q in range(1, d):
        aq = ar[q]
        bq = br[q]
        for r in range(L):
            t = aq[r] - bq[r]
            c[r] += t * t
    if not squared:
        for r in range(L):
            c[r] = np.sqrt(c[r])


@njit(cache=True)
def _diagonal_step(diag, side, out, c, back):
    # cell r: diagonal neighbour diag[r], upper side[r], left side[r + 1]
    for r in range(out.shape[0]):
        dg = diag[r]
        up = side[r]
        lf = side[r + 1]
        s1 = up < dg
        best = up if s1 else dg
        s2 = lf < best
        best = lf if s2 else best
        out[r] = c[r] + best
        back[r] = np.uint8(2) if s2 else np.uint8(s1)


@njit(cache=True)
def _dtw_diagonals(a, b, w, squared):
    # anti-diagonal k = i + j by anti-diagonal: its cells depend only on the two before, so
    # each one is a loop without a carried dependency (vectorised); the back-pointers are
    # stored diagonal after diagonal, ``off[k] + i - ilo[k]``
    n, d = a.shape
    m = b.shape[0]
    inf = np.inf
    at = np.ascontiguousarray(a.T)
    br = np.ascontiguousarray(b[::-1].T)  # br[:, m - 1 - j] = b[j]
    K = n + m - 1
    ilo = np.empty(K, dtype=np.int64)
    off = np.empty(K + 1, dtype=np.int64)
    off[0] = 0
    for k in range(K):
        lo = max(0, k - m + 1, (k - w + 1) // 2)
        hi = min(n - 1, k, (k + w) // 2)
        ilo[k] = lo
        off[k + 1] = off[k] + max(hi - lo + 1, 0)
    back = np.empty(off[K], dtype=np.uint8)
    D0 = np.full(n + 2, inf)
    D1 = np.full(n + 2, inf)
    D2 = np.full(n + 2, inf)
    c = np.empty(n)
    for k in range(K):
        lo = ilo[k]
        L = off[k + 1] - off[k]
        hi = lo + L - 1
        # b rows j = k - i for i = lo..hi are br columns m - 1 - k + i
        s = m - 1 - k
        _diagonal_cost(at[:, lo:hi + 1], br[:, s + lo:s + hi + 1], c[:L], squared)
        if k == 0:
            D0[1] = c[0]
        else:
            _diagonal_step(D2[lo:hi + 1], D1[lo:hi + 2], D0[lo + 1:hi + 2], c[:L],
                           back[off[k]:off[k + 1]])
        D0[lo] = inf
        D0[hi + 2] = inf
        D2, D1, D0 = D1, D0, D2
    return D1[n], _traceback(back, off, ilo, n, m, True)


#: Band half-widths below this go row by row: a diagonal's fixed cost (slices, a call)
#: outweighs its vectorised cells when it holds fewer than about 48 of them.
_ROWS_BELOW = 24


def _dtw(a, b, w, squared):
    if w < _ROWS_BELOW:
        return _dtw_rows(a, b, w, squared)
    return _dtw_diagonals(a, b, w, squared)


def _window(n: int, m: int, window) -> int:
    if window is None:
        return max(n, m)
    w = check_int(window, "window", 0)
    return max(w, abs(n - m))


def _check_series(a, argument: str) -> np.ndarray:
    return as_2d(a, argument, min_rows=1)


def dtw_path(a, b, window: int | None = None, metric: str = "euclidean"):
    """DTW cost and warping path between two (multi-dimensional) series.

    Parameters
    ----------
    a : array (n,) or (n, d)
    b : array (m,) or (m, d)
        Same number of columns as ``a``.
    window : int or None
        Sakoe-Chiba band half-width in samples (at least ``|n - m|``); None = no band.
    metric : {"euclidean", "sqeuclidean"}
        Local cost; "sqeuclidean" follows ``dtaidistance`` (its distance is the square
        root of this cost).

    Returns
    -------
    cost : float
        Accumulated cost of the optimal path.
    path : ndarray (L, 2) of int
        Index pairs ``(i, j)`` from (0, 0) to (n-1, m-1), monotone, steps of at most 1.
    """
    A = _check_series(a, "a")
    B = _check_series(b, "b")
    if A.shape[1] != B.shape[1]:
        raise ValidationError("b", f"{A.shape[1]} columns (as a)", B.shape)
    if metric not in _METRICS:
        raise ValidationError("metric", f"one of {_METRICS}", metric)
    cost, path = _dtw(A, B, _window(A.shape[0], B.shape[0], window), metric == "sqeuclidean")
    return float(cost), path


def dtw_path_numpy(a, b, window: int | None = None, metric: str = "euclidean"):
    """Plain-numpy reference of :func:`dtw_path` (full cost matrix, same tie rules)."""
    A, B = as_2d(a, "a"), as_2d(b, "b")
    n, m = A.shape[0], B.shape[0]
    w = _window(n, m, window)
    c = ((A[:, None, :] - B[None, :, :]) ** 2).sum(-1)
    if metric == "euclidean":
        c = np.sqrt(c)
    D = np.full((n, m), np.inf)
    for i in range(n):
        for j in range(max(0, i - w), min(m, i + w + 1)):
            if i == 0 and j == 0:
                D[0, 0] = c[0, 0]
                continue
            cands = [D[i - 1, j - 1] if i and j else np.inf, D[i - 1, j] if i else np.inf,
                     D[i, j - 1] if j else np.inf]
            D[i, j] = c[i, j] + min(cands)
    path = [(n - 1, m - 1)]
    i, j = n - 1, m - 1
    while (i, j) != (0, 0):
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            cands = [D[i - 1, j - 1], D[i - 1, j], D[i, j - 1]]
            k = int(np.argmin(cands))  # first minimum: diagonal, then up, then left
            i, j = [(i - 1, j - 1), (i - 1, j), (i, j - 1)][k]
        path.append((i, j))
    return float(D[n - 1, m - 1]), np.array(path[::-1], dtype=np.int64)


def check_demos(demos) -> list[np.ndarray]:
    """Demonstrations as a list of finite float64 ``(T_i, D)`` arrays of one ``D``;
    ValidationError naming what is wrong otherwise (the learners' shared input check)."""
    if isinstance(demos, np.ndarray) and demos.ndim == 3:
        demos = list(demos)
    if not isinstance(demos, Sequence) or isinstance(demos, str) or len(demos) == 0:
        raise ValidationError("demos", "a non-empty list of (T_i, D) arrays",
                              type(demos).__name__)
    out: list[np.ndarray] = []
    for i, d in enumerate(demos):
        arr = as_2d(d, f"demos[{i}]", min_rows=2)
        if out and arr.shape[1] != out[0].shape[1]:
            raise ValidationError(f"demos[{i}]", f"{out[0].shape[1]} columns", arr.shape)
        out.append(arr)
    return out


def align_demonstrations(demos, reference="medoid", window: int | None = None):
    """Warp every demonstration onto the time axis of a reference demonstration.

    Each demo is DTW-aligned to the reference; the demo samples matched to reference
    step ``j`` are averaged, giving all demos the reference's length.

    Parameters
    ----------
    demos : sequence of arrays (T_i, D), T_i >= 2
    reference : "medoid" or int
        "medoid" picks the demo with the smallest summed DTW cost to the others.
    window : int or None
        Sakoe-Chiba band passed to :func:`dtw_path`.

    Returns
    -------
    aligned : ndarray (n_demos, T_ref, D)
    ref_index : int
    """
    ds = check_demos(demos)
    n = len(ds)
    if isinstance(reference, str) and reference == "medoid":
        costs = np.zeros((n, n))
        for i in range(n):
            for j in range(i + 1, n):
                costs[i, j] = costs[j, i] = dtw_path(ds[i], ds[j], window)[0]
        ref = int(np.argmin(costs.sum(1)))
    elif isinstance(reference, (int, np.integer)) and not isinstance(reference, bool) \
            and 0 <= int(reference) < n:
        ref = int(reference)
    else:
        raise ValidationError("reference", f"'medoid' or an index in [0, {n})", reference)
    R = ds[ref]
    out = np.empty((n, R.shape[0], R.shape[1]))
    for k, d in enumerate(ds):
        if k == ref:
            out[k] = R
            continue
        _, path = dtw_path(R, d, window)
        sums = np.zeros_like(R)
        counts = np.zeros(R.shape[0])
        np.add.at(sums, path[:, 0], d[path[:, 1]])
        np.add.at(counts, path[:, 0], 1.0)
        out[k] = sums / counts[:, None]
    return out, ref
