"""GRNN: Matlab newgrnn semantics, numba vs numpy, partial_fit, bad input."""

import json

import numpy as np
import pytest

from bcicore import plugins
from bcicore.errors import NotFittedError, ValidationError
from bcicore.learners import GRNN
from bcicore.learners.grnn import GRNN_BIAS, grnn_predict_numpy


def test_half_weight_at_spread():
    # two neurons, query at distance `spread` from one and far from the other's influence
    net = GRNN(spread=0.5).fit(np.array([[0.0], [10.0]]), np.array([1.0, 0.0]))
    a = np.exp(-(GRNN_BIAS * 0.5 / 0.5) ** 2)
    assert abs(a - 0.5) < 1e-12
    # equidistant query: equal weights -> mean of targets
    assert abs(net.predict(np.array([[5.0]]))[0] - 0.5) < 1e-12


def test_matches_numpy_reference_multi_output():
    rng = np.random.default_rng(1)
    P, T = rng.normal(size=(60, 3)), rng.normal(size=(60, 2))
    Q = rng.normal(size=(25, 3)) * 3
    net = GRNN(spread=0.7).fit(P, T)
    m, s = net.predict(Q, return_std=True)
    mr, sr = grnn_predict_numpy(Q, P, T, 0.7)
    np.testing.assert_allclose(m, mr, atol=1e-10)
    np.testing.assert_allclose(s, sr, atol=1e-10)


def test_far_queries_are_finite_nearest_neighbour():
    net = GRNN(spread=0.1).fit(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[1.0], [2.0]]))
    m = net.predict(np.array([1e6, 0.0]))
    assert np.isfinite(m).all() and abs(m[0, 0] - 2.0) < 1e-12


def test_partial_fit_equals_fit_and_json():
    rng = np.random.default_rng(2)
    P, T = rng.normal(size=(30, 2)), rng.normal(size=30)
    a = GRNN(0.5).fit(P[:10], T[:10]).partial_fit(P[10:], T[10:])
    b = GRNN(0.5).fit(P, T)
    Q = rng.normal(size=(5, 2))
    np.testing.assert_allclose(a.predict(Q), b.predict(Q), atol=1e-12)
    c = GRNN.from_dict(json.loads(a.to_json()))
    np.testing.assert_allclose(c.predict(Q), b.predict(Q), atol=1e-12)
    assert isinstance(plugins.create("regressor", "grnn", spread=2.0), GRNN)


@pytest.mark.parametrize("spread", [0.0, -2.0, np.inf])
def test_bad_spread(spread):
    with pytest.raises(ValidationError, match="spread"):
        GRNN(spread).fit(np.zeros((2, 1)), np.zeros(2))


def test_bad_input():
    for n in (0, 1):
        with pytest.raises(ValidationError, match="X"):
            GRNN().fit(np.zeros((n, 2)), np.zeros(n))
    with pytest.raises(ValidationError, match="Y"):
        GRNN().fit(np.zeros((3, 1)), np.zeros(2))
    with pytest.raises(ValidationError, match="finite"):
        GRNN().fit(np.array([[np.nan], [0.0]]), np.zeros(2))
    with pytest.raises(NotFittedError):
        GRNN().predict(np.zeros((1, 1)))
    with pytest.raises(ValidationError, match="columns"):
        GRNN().fit(np.zeros((2, 2)), np.zeros(2)).predict(np.zeros((1, 3)))
