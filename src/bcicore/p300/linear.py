"""The binary linear classifiers' shared part: feature checks, score, probabilities.

Subclasses (:class:`~bcicore.p300.sgd.SGDLogisticRegression`,
:class:`~bcicore.p300.lda.ShrinkageLDA`, ...) learn ``coef_`` and ``intercept_``;
scoring, probabilities and labels are the same for all of them.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.validation import check_array

from .._validation import check_fitted
from ..errors import ValidationError

__all__ = ["LinearBinaryClassifier", "check_features"]


def check_features(X, n_features=None, owner="the model"):
    """``X`` as a finite float64 ``(n_samples, n_features)`` array (``n_features`` as at
    fit when given); ValidationError naming what is wrong otherwise."""
    try:
        X = check_array(X, dtype=np.float64, ensure_all_finite=True)
    except TypeError:
        raise  # a non-numeric element: Python's TypeError names it
    except ValueError as exc:
        msg = str(exc)
        if "NaN" in msg or "infinity" in msg:
            raise ValidationError("X", "finite values (no NaN or inf)", msg) from None
        raise ValidationError("X", "a 2-D (n_samples, n_features) numeric array", msg) from None
    if n_features is not None and X.shape[1] != n_features:
        raise ValidationError("X", f"{n_features} features as at fit",
                              f"X has {X.shape[1]} features, but {owner} is expecting "
                              f"{n_features} features as input")
    return X



class LinearBinaryClassifier(ClassifierMixin, BaseEstimator):
    """Binary linear score :math:`w^\\top x + b` with ``coef_`` (1, d), ``intercept_`` (1,)
    and ``classes_`` (2,) learned by the subclass's ``fit``."""

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.classifier_tags.multi_class = False
        return tags

    def decision_function(self, X):
        """Signed distance :math:`w^\\top x + b` (positive = ``classes_[1]``, the target)."""
        check_fitted(self, "coef_")
        X = check_features(X, self.n_features_in_, type(self).__name__)
        return X @ self.coef_[0] + self.intercept_[0]

    def predict_proba(self, X):
        """Class probabilities :math:`\\sigma(\\pm(w^\\top x + b))`, columns = ``classes_``."""
        z = self.decision_function(X)
        p1 = 0.5 * (1.0 + np.tanh(0.5 * z))  # numerically safe logistic
        return np.column_stack([1.0 - p1, p1])

    def predict(self, X):
        """The more probable class."""
        z = self.decision_function(X)
        return self.classes_[(z > 0).astype(int)]
