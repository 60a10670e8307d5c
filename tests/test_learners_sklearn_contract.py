"""scikit-learn estimator contract: check_estimator with a documented set of exceptions.

Deliberate deviations (docs/learners.md, "scikit-learn contract"):
- 1-D ``X`` is read as one column in fit and as one query in predict (the robot asks
  one position per control step), so ``check_fit1d``/``check_fit2d_predict1d`` differ;
- multi-output ``y`` is native, so no DataConversionWarning for a column vector;
- bad input raises ``bcicore.errors.ValidationError`` (a ValueError), also for object
  dtypes where scikit-learn expects TypeError;
- GMR with K=1 is a linear model, too weak for ``check_regressors_train``'s score bar,
  and has no ``n_iter_`` of its own (it is on ``gmr_.gmm_``).
"""

import warnings

import pytest
from sklearn.utils.estimator_checks import check_estimator

from bcicore.learners import GMR, GRNN, GaussianMixture, GaussianProcess

_COMMON = {"check_dtype_object", "check_fit1d", "check_fit2d_predict1d",
           "check_supervised_y_2d"}
_ALLOWED = {
    "GaussianProcess": _COMMON,
    "GRNN": _COMMON,
    "GaussianMixture": _COMMON,
    "GMR": _COMMON | {"check_regressors_train", "check_non_transformer_estimators_n_iter"},
}


@pytest.mark.parametrize("est", [GaussianProcess(), GRNN(), GaussianMixture(n_components=1),
                                 GMR(n_components=1)], ids=lambda e: type(e).__name__)
def test_check_estimator_subset(est):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        results = check_estimator(est, on_fail=None)
    failed = {r["check_name"] for r in results if r["status"] == "failed"}
    passed = {r["check_name"] for r in results if r["status"] == "passed"}
    assert len(passed) > 30
    assert failed <= _ALLOWED[type(est).__name__], failed - _ALLOWED[type(est).__name__]
