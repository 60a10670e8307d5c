"""Fuzzing every public entry that takes arrays: only bcicore errors, never a crash, and
never a decision from bad samples.

Two kinds of properties:

* robustness: random shapes, dtypes, NaN/inf, empty arrays, ragged lists, scalars, strings
  and absurd amplitudes into sources, detectors, classifiers, learners and the skill
  store raise a :class:`bcicore.errors.BcicoreError` (or succeed) - never a raw numpy,
  scipy or scikit-learn exception;
* bad samples: a stretch of non-finite, absurd, saturated or stuck samples inside good
  EEG never yields a confident decision from a window that holds it, for every detector
  fed directly and through the online runner.

The default run (1,500 junk calls, 60 examples of each bad-sample property) stays under
a minute; ``BCICORE_FUZZ_SCALE=20`` runs twenty times more.
"""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest
from fuzz_strategies import junk
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bcicore import plugins
from bcicore.errors import BcicoreError
from bcicore.learners.demonstration import DemonstrationModel
from bcicore.learners.dtw import align_demonstrations, dtw_path
from bcicore.learners.gmm import GaussianMixture
from bcicore.learners.gmr import GMR
from bcicore.learners.gp import GaussianProcess
from bcicore.learners.grnn import GRNN
from bcicore.p300.online import P300StreamDetector
from bcicore.simulate.p300 import p300_session
from bcicore.simulate.ssvep import ssvep_eeg, ssvep_session
from bcicore.skills import SkillStore
from bcicore.stream.base import MIN_CONSTANT_RUN, check_chunk
from bcicore.stream.quality import QualityMonitor
from bcicore.stream.runner import OnlineRunner, run
from bcicore.stream.sources import ArrayMarkerSource, ArraySource, parse_marker

# BCICORE_FUZZ_SCALE=20 runs twenty times more examples (the default run stays near 45 s)
SCALE = float(os.environ.get("BCICORE_FUZZ_SCALE", "1"))
JUNK = settings(max_examples=int(1500 * SCALE), deadline=None, database=None, derandomize=True,
                suppress_health_check=list(HealthCheck))
PROFILE = settings(JUNK, max_examples=int(60 * SCALE))

SF = 256.0
FREQS = (13.0, 17.0, 21.0)
# absurd values overflow on purpose (float32 casts, squares); the point is the exception
pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")

# ---- fitted things to feed -----------------------------------------------------------

def _quiet(fn):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn()


_SESSION = ssvep_session(n_per_class=2, random_state=0)
_EPOCHS = _SESSION.epochs(0, 5)
_P300 = p300_session(n_characters=3, n_repetitions=3, sfreq=SF, random_state=0)
_P300_X, _P300_Y = _P300.epochs()


def _detector(name, **kw):
    return plugins.create("detector", name, sfreq=SF, freqs=FREQS, **kw)


FITTED = {
    "ssvep-welch": _quiet(lambda: _detector("ssvep-welch").fit(*_EPOCHS)),
    "ssvep-tdcca": _quiet(lambda: _detector("ssvep-tdcca").fit(*_EPOCHS)),
    "ssvep-cca-lr": _quiet(lambda: _detector("ssvep-cca-lr", Cs=(1.0,)).fit(*_EPOCHS)),
    "ssvep-rest": _quiet(lambda: _detector("ssvep-rest").fit(*_EPOCHS)),
}
CLASSIFIERS = {name: _quiet(lambda name=name: plugins.create(
    "classifier", name, **({"sfreq": SF, "cv": 3} if name == "p300-seed" else {}))
    .fit(_P300_X, _P300_Y)) for name in plugins.available("classifier")}
FITTED["p300-stream"] = P300StreamDetector(CLASSIFIERS["p300-seed"], _P300.grid, SF)
# the same detectors marking non-finite samples bad instead of raising
SKIP = {
    "ssvep-welch": _quiet(lambda: _detector("ssvep-welch", on_bad="skip").fit(*_EPOCHS)),
    "ssvep-tdcca": _quiet(lambda: _detector("ssvep-tdcca", on_bad="skip").fit(*_EPOCHS)),
    "ssvep-cca-lr": _quiet(lambda: _detector("ssvep-cca-lr", Cs=(1.0,), on_bad="skip")
                           .fit(*_EPOCHS)),
    "ssvep-rest": _quiet(lambda: _detector(
        "ssvep-rest", detector_params={"on_bad": "skip"}).fit(*_EPOCHS)),
    # the hand-over design (docs/ssvep.md): two CUSUM runs and windows from 0.5 s
    "ssvep-cca-lr handover": _quiet(lambda: _detector(
        "ssvep-cca-lr", Cs=(1.0,), on_bad="skip", window=(0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0),
        accumulate=True, handover=1.5).fit(*_EPOCHS)),
}
_XY = np.random.default_rng(0).uniform(0, 5, (30, 2))
_H = np.sin(_XY[:, 0])
GP = GaussianProcess().fit(_XY, _H)
RBF = GRNN().fit(_XY, _H)
GMM = _quiet(lambda: GaussianMixture(n_components=2, random_state=0).fit(_XY))
REG = _quiet(lambda: GMR(n_components=2, random_state=0).fit(np.column_stack([_XY, _H])))
_T = np.linspace(0, 1, 25)
DEMO = _quiet(lambda: DemonstrationModel(n_components=2, random_state=0).fit(
    [np.column_stack([_T, np.sin(_T * k), np.cos(_T * k)]) for k in (3.0, 3.2, 2.9)]))
STORE = SkillStore(":memory:")


def _drain(src):
    while not src.ended:
        src.read()


def _runner_process(chunk, stamps):
    with OnlineRunner(ArraySource(np.zeros((8, 10)), SF), _detector("ssvep-tdcca")) as r:
        r.process(chunk, stamps)


# name -> (callable, shape hints of its array arguments)
ENTRIES: dict = {
    "ArraySource": (lambda d: _drain(ArraySource(d, SF, chunk_size=7)), [(8, 40)]),
    "ArraySource(timestamps)": (lambda d, t: _drain(ArraySource(d, SF, timestamps=t)),
                                [(4, 20), (20,)]),
    "ArrayMarkerSource": (lambda s, c: ArrayMarkerSource(
        ArraySource(np.zeros((2, 50)), SF), s, c).read(), [(5,), (5,)]),
    "parse_marker": (lambda v: parse_marker(v), [None]),
    "check_chunk": (lambda x: check_chunk(x, 8, "skip"), [(8, 40)]),
    "QualityMonitor.update": (lambda x: QualityMonitor(8, SF).update(x), [(8, 40)]),
    "OnlineRunner.process": (_runner_process, [(8, 32), (32,)]),
    "SkillStore.add_demonstration": (lambda x, y: STORE.add_demonstration("fuzz", x, y),
                                     [(6, 2), (6,)]),
    "GaussianProcess.fit": (lambda x, y: GaussianProcess().fit(x, y), [(8, 2), (8,)]),
    "GaussianProcess.predict": (lambda x: GP.predict(x, return_std=True), [(4, 2)]),
    "GaussianProcess.partial_fit": (lambda x, y: _quiet(
        lambda: GaussianProcess().fit(_XY, _H).partial_fit(x, y)), [(3, 2), (3,)]),
    "GRNN.fit": (lambda x, y: GRNN().fit(x, y), [(8, 2), (8,)]),
    "GRNN.predict": (lambda x: RBF.predict(x, return_std=True), [(4, 2)]),
    "GRNN.partial_fit": (lambda x, y: GRNN().fit(_XY, _H).partial_fit(x, y),
                         [(3, 2), (3,)]),
    "GaussianMixture.fit": (lambda x: GaussianMixture(n_components=2, max_iter=5).fit(x),
                            [(12, 2)]),
    "GaussianMixture.predict": (lambda x: GMM.predict(x), [(4, 2)]),
    "GMR.fit": (lambda x: GMR(n_components=2, max_iter=5).fit(x), [(12, 3)]),
    "GMR.predict": (lambda x: REG.predict(x), [(4, 2)]),
    "DemonstrationModel.fit": (lambda d: DemonstrationModel(n_components=2, max_iter=5)
                               .fit(d), [(3, 10, 3)]),
    "DemonstrationModel.reproduce": (lambda t: DEMO.reproduce(t), [(10,)]),
    "dtw_path": (lambda a, b: dtw_path(a, b), [(6, 2), (5, 2)]),
    "align_demonstrations": (lambda d: align_demonstrations(d), [(3, 8, 2)]),
}
for _name in ("ssvep-welch", "ssvep-tdcca", "ssvep-cca-lr", "ssvep-rest"):
    ENTRIES[f"{_name}.update"] = (lambda x, n=_name: FITTED[n].update(x), [(8, 300)])
    ENTRIES[f"{_name}.fit"] = (lambda x, y, n=_name: _quiet(
        lambda: _detector(n).fit(x, y)), [(4, 8, 300), (4,)])
    ENTRIES[f"{_name}.predict"] = (lambda x, n=_name: FITTED[n].predict(x), [(2, 8, 300)])
ENTRIES["p300-stream.update"] = (lambda x, e: FITTED["p300-stream"].update(x, e),
                                 [(8, 200), (3, 2)])
ENTRIES["p300-stream.new"] = (lambda c, s: P300StreamDetector(c, _P300.grid, s),
                              [None, None])
for _name, _clf in CLASSIFIERS.items():
    ENTRIES[f"{_name}.fit"] = (lambda x, y, n=_name: _quiet(lambda: plugins.create(
        "classifier", n, **({"sfreq": SF, "cv": 3} if n == "p300-seed" else {}))
        .fit(x, y)), [(12, 4, 30), (12,)])
    for _method in ("decision_function", "predict", "predict_proba"):
        ENTRIES[f"{_name}.{_method}"] = (
            lambda x, c=_clf, m=_method: getattr(c, m)(x), [_P300_X[:3].shape])


def _call(name, args):
    fn, _ = ENTRIES[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            fn(*args)
        except BcicoreError:
            pass  # a clear error naming the argument: what we want for junk


def _entry_args():
    return st.sampled_from(sorted(ENTRIES)).flatmap(
        lambda name: st.tuples(st.just(name),
                               st.tuples(*[junk(h) for h in ENTRIES[name][1]])))


@JUNK
@given(case=_entry_args())
def test_junk_into_any_entry_raises_only_bcicore_errors(case):
    name, args = case
    _call(name, args)


@pytest.mark.parametrize("name", sorted(ENTRIES))
def test_every_entry_accepts_or_names_the_problem_with_typical_junk(name):
    """Deterministic corner cases for every entry (empty, scalar, ragged, strings)."""
    cases = [None, 3.0, np.nan, "x", [], [[1.0, 2.0], [3.0]], np.zeros(0),
             np.zeros((0, 0)), np.full((2, 2), np.inf), np.array([["a"]]),
             np.ones((2, 2), dtype=np.complex128)]
    n_args = len(ENTRIES[name][1])
    for value in cases:
        _call(name, (value,) * n_args)


# ---- bad samples never give a decision -----------------------------------------------

# samples a decision reads: the longest window plus the largest delay (3 s + 3 for the CCA
# detectors' defaults)
_SPAN = {"ssvep-welch": 256 + 7 * 128, "ssvep-tdcca": 768 + 3, "ssvep-cca-lr": 768 + 3,
         "ssvep-rest": 768 + 3, "ssvep-cca-lr handover": 768 + 3}


def _good_stream(seconds=14.0, seed=0):
    return ssvep_eeg(17.0, seconds, SF, 8, snr=0.8, random_state=seed)


def _corrupt(x, kind, a, b, channel):
    x = x.copy()
    if kind == "nan":
        x[channel, a:b] = np.nan
    elif kind == "inf":
        x[channel, a:b] = -np.inf
    elif kind == "absurd":
        x[channel, a:b] = np.linspace(2e6, 1e300, b - a)
    elif kind == "stuck":
        x[:, a:b] = 0.0 if channel % 2 else 5.0  # every channel of a dead amplifier
    return x


def _offending(decisions, span, a, b):
    """Confident labelled decisions ``(sample index, Decision)`` whose window
    ``[index - span + 1, index]`` overlaps ``[a, b)``."""
    return [(i, d) for i, d in decisions
            if d.confident and d.label is not None and i >= a and i - span + 1 < b]


@PROFILE
@given(name=st.sampled_from(sorted(_SPAN)), kind=st.sampled_from(
    ["nan", "inf", "absurd", "stuck"]), start=st.integers(1200, 2400),
    length=st.integers(1, 600), chunk=st.integers(1, 80), channel=st.integers(0, 7))
def test_detectors_fed_directly_never_decide_from_bad_samples(name, kind, start, length,
                                                              chunk, channel):
    x = _good_stream()
    a, b = start, start + length
    if kind == "stuck":
        # fed directly, a stuck stretch is caught per chunk: align the stretch to chunks
        # of at least MIN_CONSTANT_RUN samples (the runner follows it across any chunks)
        chunk = max(chunk, MIN_CONSTANT_RUN)
        a = (a // chunk) * chunk
        b = a + max(1, length // chunk) * chunk
    bad = _corrupt(x, kind, a, b, channel)
    det = SKIP[name]
    det.reset()
    out = []
    for i in range(0, bad.shape[1], chunk):
        out += det.update(bad[:, i:i + chunk])
    indexed = [(int(round(d.time * SF)), d) for d in out]
    assert not _offending(indexed, _SPAN[name], a, b)
    assert any(d.confident for d in out)  # the good stretches still give decisions


@PROFILE
@given(kind=st.sampled_from(["nan", "absurd", "stuck"]), start=st.integers(300, 3000),
       length=st.integers(1, 600), chunk=st.integers(1, 40))
def test_p300_never_scores_an_epoch_holding_bad_samples(kind, start, length, chunk):
    s = _P300
    x = s.data * 1e-6
    a, b = start, start + length
    if kind == "stuck":
        chunk = max(chunk, MIN_CONSTANT_RUN)
        a = (a // chunk) * chunk
        b = a + max(1, length // chunk) * chunk
    bad = _corrupt(x, kind, a, b, 3)
    events = list(zip(s.onsets.tolist(), s.codes.tolist()))
    n_times = FITTED["p300-stream"].n_times
    clean = [(o, c) for o, c in events if o + n_times <= a or o >= b]
    det = P300StreamDetector(CLASSIFIERS["p300-seed"], s.grid, SF, on_bad="skip")
    ref = P300StreamDetector(CLASSIFIERS["p300-seed"], s.grid, SF, on_bad="skip")
    live = []
    for i in range(0, bad.shape[1], chunk):
        live += det.update(bad[:, i:i + chunk],
                           [e for e in events if i <= e[0] < i + chunk])
    # exactly as if the flashes over bad samples had never happened
    expected = []  # same chunks: the detector drops flashes of a selection it decided
    for i in range(0, x.shape[1], chunk):  # within the chunk, so chunking matters
        expected += ref.update(x[:, i:i + chunk], [e for e in clean if i <= e[0] < i + chunk])
    assert det.n_bad_epochs == len(events) - len(clean)
    assert [d.label for d in live] == [d.label for d in expected]
    assert [d.time for d in live] == [d.time for d in expected]


@settings(PROFILE, max_examples=max(20, PROFILE.max_examples // 3))
@given(start=st.integers(600, 1100), length=st.integers(40, 400),
       chunk=st.sampled_from([1, 2, 3, 5, 8, 13, 32, 64]), channel=st.integers(0, 7),
       value=st.sampled_from([0.0, 3.0, -1e-3]))
def test_runner_never_decides_from_a_stuck_channel_whatever_the_chunks(start, length,
                                                                       chunk, channel,
                                                                       value):
    x = _good_stream(8.0, seed=1)
    a, b = start, start + length
    x[channel, a:b] = value
    window_n = 512  # a 2 s window keeps each example short; after a reset the lags see
    got = []        # zeros, so the window is exactly window_n samples of stream
    run(ArraySource(x, SF, chunk_size=chunk), _detector("ssvep-tdcca", window=2.0),
        got.append)
    # a stuck run is recognised at its MIN_CONSTANT_RUN-th repeated value: decisions made
    # before that may hold its first few samples, none after
    recognised = a + QualityMonitor(8, SF)._run_n - 1
    indexed = [(int(round(g.timestamp * SF)), g.decision) for g in got]  # stamps i / SF
    assert not _offending([(i, d) for i, d in indexed if i >= recognised], window_n, a, b)
    assert any(i >= b for i, _ in indexed)  # decisions resume after the stuck stretch
