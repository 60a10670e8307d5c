"""GP single query (``learners._gp_kernels``): the compiled kernels against plain numpy.

The fast path finds the active base points through a table of grid strips and reads the
precision in row segments; every piece is checked against numpy: the strip search
finds exactly the active set of a scan of all points (also on strip boundaries, at the
cut-off distance and far from the origin), the quadratic form over spans equals
``k @ P @ k``, and mean and std equal the truncated posterior and scikit-learn.
"""

import numpy as np
import pytest
from scipy.linalg import solve_triangular
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

from bcicore.errors import ValidationError
from bcicore.learners import GaussianProcess
from bcicore.learners import _gp_kernels as gk
from bcicore.learners.gp import STRIP_WIDTH, spatial_order


def _truncated_numpy(gp, x):
    """Mean and std of one query with the kernels' truncation, in plain numpy."""
    s2, inv2l2, cut, thr = gp._hyper
    r2 = ((gp._X0 - x) ** 2).sum(axis=1)
    k0 = np.where(r2 <= cut, s2 * np.exp(-r2 * inv2l2), 0.0)
    k0[k0 < thr] = 0.0
    ka = s2 * np.exp(-((gp._Xa - x) ** 2).sum(axis=1) * inv2l2)
    n0 = gp._X0.shape[0]
    mean = gp.y_mean_ + k0 @ gp.alpha_[:n0] + ka @ gp.alpha_[n0:]
    q = k0 @ gp._P0 @ k0
    if ka.size:
        y = solve_triangular(gp._C, gp._W.T @ k0 - ka, lower=True)
        q += y @ y
    return mean, np.sqrt(max(s2 - q, 0.0))


def _exact_numpy(gp, x):
    """The untruncated posterior from a fresh inverse of K_y (all training points)."""
    X = gp.X_train_
    k = gp._kernel(x[None], X)[0]
    Ky = gp._kernel(X, X) + gp.noise_std_**2 * np.eye(len(X))
    mean = gp.y_mean_ + k @ np.linalg.solve(Ky, gp._Yc)
    return mean, np.sqrt(max(gp.signal_std_**2 - k @ np.linalg.solve(Ky, k), 0.0))


def _dense(kc, sp, ns, n0):
    """The kernel vector over all base points from the compact spans."""
    k = np.zeros(n0)
    for b, L, o in sp[:ns]:
        k[b:b + L] = kc[o:o + L]
    return k


def _spans_both_ways(gp, x):
    """Dense kernel vectors from the strip search and from the scan of every point."""
    n0 = gp._X0.shape[0]
    s2, inv2l2, cut, thr = gp._hyper
    cell = STRIP_WIDTH * gp.length_scale_
    cells, starts = gk.strip_table(gp._X0, cell)
    kc1, sp1 = np.empty(n0), np.empty((n0, 3), np.int64)
    ns1, m1 = gk._strip_spans(x, gp._X0, cells, starts, cell, np.sqrt(cut), s2, inv2l2,
                              cut, thr, kc1, sp1)
    kc2, sp2 = np.empty(n0), np.empty((n0, 3), np.int64)
    ns2, m2 = gk._collect(x, gp._X0, 0, n0, s2, inv2l2, cut, thr, kc2, sp2, 0, 0)
    for kc, sp, ns, m in ((kc1, sp1, ns1, m1), (kc2, sp2, ns2, m2)):
        # spans: increasing, apart by more than the merge gap, compact offsets
        # consecutive, starting on an active point
        b, L, o = sp[:ns].T
        assert np.all(b[1:] - (b[:-1] + L[:-1]) > gk.MERGE_GAP)
        assert np.array_equal(o, np.cumsum(L) - L) and m == L.sum()
        assert np.all(kc[o] >= thr)
    return _dense(kc1, sp1, ns1, n0), _dense(kc2, sp2, ns2, n0)


def _room(n, side, d, seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, side, (n, d))
    Y = np.column_stack([np.sin(X[:, 0]), np.cos(X[:, -1])])
    return X, Y + rng.normal(0, 0.1, Y.shape), rng


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("tol", [1e-12, 1e-3, 0.0])
def test_strip_search_finds_the_scan_active_set(d, tol):
    X, Y, rng = _room(400, 12.0, d, d)
    gp = GaussianProcess(length_scale=0.4, kernel_tol=tol).fit(X, Y)
    # the base is in spatial order: strips ascending, the sorted coordinate inside them
    c = gk.strip_cells(gp._X0, STRIP_WIDTH * gp.length_scale_)
    assert np.all(np.diff(c) >= 0)
    sc = 1 if d > 1 else 0
    same = c[1:] == c[:-1]
    assert np.all(np.diff(gp._X0[:, sc])[same] >= 0)
    queries = np.vstack([rng.uniform(-2, 14, (30, d)), X[:10],
                         np.full((1, d), 100.0)])  # far: nothing active
    queries[:5, 0] = np.round(queries[:5, 0] / 0.8) * 0.8  # on strip boundaries
    for q in queries:
        k_strips, k_scan = _spans_both_ways(gp, q)
        np.testing.assert_array_equal(k_strips, k_scan)


def test_points_at_the_cut_off_and_far_from_the_origin():
    # grid points at exact multiples of the strip width; the cut-off radius is 2 strips
    g = np.arange(0.0, 8.0, 0.5)
    X = np.array([(a, b) for a in g for b in g])
    Y = np.sin(X[:, :1])
    for offset in (0.0, 1e6):
        gp = GaussianProcess(length_scale=0.5, kernel_tol=np.exp(-8.0)).fit(X + offset, Y)
        for q in ((4.0, 4.0), (2.0, 4.0), (3.0, 2.5), (0.0, 0.0), (7.5, 1.0)):
            x = np.asarray(q) + offset
            k_strips, k_scan = _spans_both_ways(gp, x)
            np.testing.assert_array_equal(k_strips, k_scan)
            at_cut = ((gp._X0 - x) ** 2).sum(axis=1) == 4.0
            assert at_cut.any() and np.all(k_scan[at_cut] > 0)  # kept: k = exp(-8) = thr
            m, s = gp.predict(x, return_std=True)
            mr, sr = _truncated_numpy(gp, x)
            np.testing.assert_allclose(m[0], mr, atol=1e-10)
            assert abs(s[0] - sr) < 1e-10


@pytest.mark.parametrize("seed", range(4))
def test_quad_spans_matches_numpy(seed):
    rng = np.random.default_rng(seed)
    n = 70
    A = rng.normal(size=(n, n))
    P = A @ A.T
    # spans of every length mod 4, single points, zeros inside, one at the very end
    starts, lengths = [0, 6, 9, 20, 37, 50, 64], [5, 1, 11, 13, 6, 9, 6]
    kc = rng.uniform(0.1, 1.0, sum(lengths))
    kc[[3, 12, 30]] = 0.0
    sp = np.column_stack([starts, lengths, np.r_[0, np.cumsum(lengths)[:-1]]])
    for ns in range(len(starts) + 1):
        k = _dense(kc, sp, ns, n)
        ref = k @ P @ k
        assert abs(gk.quad_spans(P, kc, sp, ns) - ref) < 1e-12 * max(1.0, abs(ref))


@pytest.mark.parametrize("d", [1, 2, 3])
def test_single_query_matches_truncated_posterior_and_sklearn(d):
    X, Y, rng = _room(300, 8.0, d, 10 + d)
    gp = GaussianProcess(length_scale=0.6, signal_std=1.3).fit(X, Y)
    kern = ConstantKernel(1.3**2, "fixed") * RBF(0.6, "fixed")
    sk = GaussianProcessRegressor(kern, alpha=0.01, optimizer=None).fit(X, Y)
    for q in np.vstack([rng.uniform(-1, 9, (20, d)), X[:5] + 0.01]):
        m, s = gp.predict(q, return_std=True)
        mr, sr = _truncated_numpy(gp, q)
        np.testing.assert_allclose(m[0], mr, atol=1e-10)
        assert abs(s[0] - sr) < 1e-10
        ms, ss = sk.predict(q[None], return_std=True)
        np.testing.assert_allclose(m, ms, atol=1e-8)
        assert abs(s[0] - ss[0, 0]) < 1e-8
        # the unpacked kernel (scan of every point) agrees with the packed one
        out = np.empty(3)
        assert gk.single_query(q, gp._X0, gp._Xa, gp._P0, gp._W, gp._C, gp.alpha_,
                               gp.y_mean_, gp._hyper, out)
        np.testing.assert_allclose(out[:2], m[0], atol=1e-12)
        assert abs(out[2] - s[0]) < 1e-12


def test_appended_points_and_fold_keep_the_fast_path_exact():
    X, Y, rng = _room(330, 8.0, 2, 5)
    gp = GaussianProcess(length_scale=0.5).fit(X[:200], Y[:200])
    Q = rng.uniform(0, 8, (15, 2))
    for a, b in ((200, 230), (230, 260), (260, 330)):  # the last one folds
        gp.partial_fit(X[a:b], Y[a:b])
        for q in Q:
            m, s = gp.predict(q, return_std=True)
            mr, sr = _truncated_numpy(gp, q)
            np.testing.assert_allclose(m[0], mr, atol=1e-10)
            assert abs(s[0] - sr) < 1e-10
            me, se = _exact_numpy(gp, q)
            np.testing.assert_allclose(m[0], me, atol=1e-8)
            assert abs(s[0] - se) < 1e-8
    assert gp._n0 == 330 and gp._Xa.shape[0] == 0  # folded: one base, re-ordered
    order = spatial_order(gp._X0, STRIP_WIDTH * gp.length_scale_)
    np.testing.assert_array_equal(order, np.arange(330))


def test_state_round_trip_reorders_and_queries_agree():
    X, Y, rng = _room(150, 6.0, 2, 7)
    gp = GaussianProcess(length_scale=0.7).fit(X[:100], Y[:100]).partial_fit(X[100:], Y[100:])
    back = GaussianProcess.from_dict(gp.to_dict())  # appended points become base points
    order = spatial_order(back._X0, STRIP_WIDTH * back.length_scale_)
    np.testing.assert_array_equal(order, np.arange(150))
    for q in rng.uniform(0, 6, (10, 2)):
        for a, b in zip(gp.predict(q, return_std=True), back.predict(q, return_std=True),
                        strict=True):
            np.testing.assert_allclose(a, b, atol=1e-9)


def test_output_shapes_bad_queries_and_a_stale_state():
    X, Y, _ = _room(60, 4.0, 2, 3)
    gp = GaussianProcess().fit(X, Y[:, 0])
    q = np.array([1.0, 2.0])
    m, s = gp.predict(q, return_std=True)
    assert m.shape == (1,) and s.shape == (1,) and gp.predict(q).shape == (1,)
    m2, s2 = gp.predict(q[None], return_std=True)  # one row takes the same path
    assert m2.shape == (1,) and m2[0] == m[0] and s2[0] == s[0]
    gp2 = GaussianProcess().fit(X, Y)
    assert gp2.predict(q, return_std=True)[0].shape == (1, 2)
    with pytest.raises(ValidationError, match="finite"):
        gp.predict(np.array([np.nan, 1.0]), return_std=True)
    with pytest.raises(ValueError, match="do not match"):
        gk.packed_query(q, gp._P0[:-1, :-1].copy(), gp._W, gp._C, gp._pack,
                        np.empty((1, 2)))
