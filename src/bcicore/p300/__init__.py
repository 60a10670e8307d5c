"""P300 event-related potentials: epoching, the seed's pipeline, stronger classifiers and
the row/column command-grid speller.

Plugins (listed in :data:`bcicore.plugins.BUILTINS`): ``classifier:p300-seed``,
``classifier:xdawn-ts``, ``classifier:xdawn-lda``, ``classifier:st-lda``,
``classifier:p300-ensemble`` and ``detector:p300-stream``.
"""

from ..io.epochs import character_groups, epochs_from_events, flash_onsets
from .adapters import EpochsFromFlat
from .calibration import CalibratedP300, ScoreLikelihoods
from .calibration_size import CalibrationSizeCurve, auc_by_calibration_size
from .classifier import (
    P300Classifier,
    SpatioTemporalLDAClassifier,
    ToeplitzLDAClassifier,
    XdawnLDAClassifier,
    XdawnTangentSpaceClassifier,
    make_seed_pipeline,
)
from .ensemble import P300EnsembleClassifier
from .online import P300StreamDetector
from .preprocessing import (
    ArtifactEditor,
    ChannelMeanRemoval,
    FourierBandpass,
    RobustClip,
    SpatialWhitening,
    Vectorizer,
    WindowMeans,
    causal_bandpass,
)
from .sgd import SGDLogisticRegression, SGDLogisticRegressionCV
from .stopping import itr_bits_per_minute, itr_optimal_threshold, wolpaw_bits
from .xdawn import TangentSpace, Xdawn, XdawnCovariances

__all__ = [
    "ArtifactEditor",
    "CalibratedP300",
    "CalibrationSizeCurve",
    "ChannelMeanRemoval",
    "EpochsFromFlat",
    "FourierBandpass",
    "P300Classifier",
    "P300EnsembleClassifier",
    "P300StreamDetector",
    "RobustClip",
    "ScoreLikelihoods",
    "SGDLogisticRegression",
    "SGDLogisticRegressionCV",
    "SpatialWhitening",
    "SpatioTemporalLDAClassifier",
    "TangentSpace",
    "ToeplitzLDAClassifier",
    "Vectorizer",
    "WindowMeans",
    "Xdawn",
    "XdawnCovariances",
    "XdawnLDAClassifier",
    "XdawnTangentSpaceClassifier",
    "auc_by_calibration_size",
    "causal_bandpass",
    "character_groups",
    "epochs_from_events",
    "flash_onsets",
    "itr_bits_per_minute",
    "itr_optimal_threshold",
    "make_seed_pipeline",
    "wolpaw_bits",
]
