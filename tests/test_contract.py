"""Every registered plugin keeps its protocol's promises (bcicore.testing), and each check
fails on a plugin that breaks one promise.

The suites run over ``plugins.available(kind)``, so a plugin registered tomorrow (built-in
or through an entry point, as bcicore_robot's) is checked too; a plugin this file cannot
build fails here, asking for a builder, instead of being skipped.
"""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest

import bcicore.plugins as plugins
from bcicore.errors import ValidationError
from bcicore.protocols import Decision
from bcicore.simulate.ssvep import ssvep_eeg
from bcicore.stream.sources import ArraySource
from bcicore.testing import (
    CHUNKINGS,
    check_plant,
    check_regressor,
    check_round_trip,
    check_selection_policy,
    check_source,
    check_stream_detector,
    check_trajectory_model,
)

SFREQ = 256.0
FREQS = (13.0, 17.0, 21.0)


# ---------------------------------------------------------------------------------------
# data and builders

@pytest.fixture(scope="module")
def ssvep_data():
    rng = np.random.default_rng(0)
    labels = [*FREQS, 0.0] * 3
    X = np.stack([ssvep_eeg(f or None, 5.0, SFREQ, 4, snr=0.6, random_state=rng)
                  for f in labels]) * 1e6
    stream = np.concatenate([ssvep_eeg(f, 5.0, SFREQ, 4, snr=0.6, random_state=rng)
                             for f in (13.0, None)], axis=1) * 1e6
    return X, np.asarray(labels), stream


@pytest.fixture(scope="module")
def p300_data():
    from bcicore.p300 import P300Classifier
    from bcicore.simulate.p300 import p300_session

    train = p300_session(4, n_repetitions=4, amplitude=0.8, random_state=0)
    test = p300_session(2, n_repetitions=4, amplitude=0.8, random_state=5)
    X, y = train.epochs()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        clf = P300Classifier(train.sfreq, cv=3).fit(X, y)
    events = list(zip(test.onsets.tolist(), test.codes.tolist(), strict=True))
    return clf, test, events


def _detector_case(name, ssvep_data, p300_data):
    """``(detector, X, y, stream, events)`` for the detector plugin ``name``."""
    factory = plugins.get_factory("detector", name)
    if name == "p300-stream":
        clf, test, events = p300_data
        return factory(clf, test.grid, test.sfreq, n_repetitions=4), None, None, \
            test.data, events, P300_CHUNKINGS
    X, y, stream = ssvep_data
    det = factory()
    params = det.get_params() if hasattr(det, "get_params") else {}
    if "freqs" not in params:
        pytest.fail(f"detector {name!r}: add a builder to tests/test_contract.py")
    det.set_params(sfreq=SFREQ, freqs=FREQS)
    if "window" in params and name == "ssvep-cca-lr":
        det.set_params(window=(1.0, 1.5), Cs=(0.1,))
    return det, X, y, stream, (), CHUNKINGS


#: The P300 detector documents chunks shorter than the pause between selections.
P300_CHUNKINGS = ((32,), (7, 13, 1, 25), (50,))


@pytest.mark.parametrize("name", plugins.available("detector"))
def test_every_detector_keeps_the_stream_detector_contract(name, ssvep_data, p300_data):
    det, X, y, stream, events, chunkings = _detector_case(name, ssvep_data, p300_data)
    check_stream_detector(det, X, y, stream=stream, events=events, chunkings=chunkings)


CLASSES = [None, 13.0, 17.0, 21.0]  # a rest-aware detector: None is its rest class


def _decision_stream(seed: int, t0: float = 0.0):
    """Decisions of a rest-aware detector (class posteriors) over rest / target trials,
    with the layout of the trials: ``(decisions, cues, cued labels)``."""
    rng = np.random.default_rng(seed)
    decisions, cues, cued, t = [], [], [], t0
    for target in (0, 1, 0, 2, 0, 3, 0, 1):
        cues.append(t + 0.25)
        cued.append(0.0 if target == 0 else CLASSES[target])
        for _ in range(20):
            t += 0.25
            logits = rng.normal(0, 0.6, 4)
            logits[target] += 2.5 if target else 1.5
            p = np.exp(logits - logits.max())
            p /= p.sum()
            i = int(np.argmax(p))
            decisions.append(Decision(CLASSES[i], p, t, bool(p[i] >= 0.6)))
    return decisions, np.asarray(cues), np.asarray(cued)


@pytest.fixture(scope="module")
def decision_data():
    from bcicore.stream.records import DecisionRecord, TrialLayout

    decisions, cues, cued = _decision_stream(1)
    cal, ccues, ccued = _decision_stream(2)
    record = DecisionRecord.from_decisions(cal, CLASSES)
    return decisions, [record], [TrialLayout(ccues, ccued, duration=5.0)]


@pytest.mark.parametrize("name", plugins.available("selection"))
def test_every_selection_policy_keeps_its_contract(name, decision_data):
    decisions, records, layouts = decision_data
    check_selection_policy(plugins.create("selection", name), decisions, CLASSES,
                           records, layouts)


def _array_source():
    data = np.random.default_rng(0).normal(size=(3, 1000))
    return ArraySource(data, SFREQ, ch_names=["C3", "Cz", "C4"], chunk_size=37)


SOURCES = {"array": _array_source}


@pytest.mark.parametrize("name", sorted(SOURCES))
def test_every_source_keeps_its_contract(name):
    check_source(SOURCES[name])


PLANT_COMMANDS = {"home": ("go", "left", "right", "stop"),
                  # the P300 session's robot: its commands are the grid's labels
                  "grid": ("@FWRD", "@TRNL", "@LEFT", "@BACK", "PAUSE", "@FWRD", "RESUM",
                           "@RGHT", "@TRHT", "#HELLO", "CPOSE")}


@pytest.mark.parametrize("name", plugins.available("plant"))
def test_every_plant_keeps_its_contract(name):
    if name not in PLANT_COMMANDS:
        pytest.fail(f"plant {name!r}: add its commands to tests/test_contract.py")
    check_plant(lambda: plugins.create("plant", name), PLANT_COMMANDS[name])


def test_the_grid_robot_keeps_the_plant_contract():
    """The P300 session's robot is driven through the same Plant protocol (its commands
    are the grid's labels: walks, side-steps, turns, speech, pause)."""
    pytest.importorskip("pymunk", reason="the grid robot walks on the robot extra's plant")
    from bcicore_robot.grid_setup import task_robot

    check_plant(task_robot, PLANT_COMMANDS["grid"], seconds=3.0)
    assert set(task_robot().commands) >= {"@FWRD", "@LEFT", "PAUSE", "#HELLO"}


def _regression_data():
    rng = np.random.default_rng(0)
    X = rng.uniform(-2, 2, size=(40, 2))
    return X, np.sin(X[:, 0]) + 0.3 * X[:, 1] + rng.normal(0, 0.05, 40)


@pytest.mark.parametrize("name", plugins.available("regressor"))
def test_every_regressor_keeps_its_contract(name):
    check_regressor(plugins.create("regressor", name), *_regression_data())


def _demos(n=3):
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 60)
    return [np.column_stack([np.sin(3 * t) + rng.normal(0, 0.02, t.size),
                             t**2 + rng.normal(0, 0.02, t.size)]) for _ in range(n)]


@pytest.mark.parametrize("name", plugins.available("trajectory"))
def test_every_trajectory_model_keeps_its_contract(name):
    model = plugins.create("trajectory", name)
    if "random_state" in model.get_params():
        model.set_params(random_state=0)
    check_trajectory_model(model, _demos())


# ---------------------------------------------------------------------------------------
# each check fails on a plugin that breaks one promise

def _broken_detector(base_cls, promise):
    """A subclass of the built-in ``base_cls`` breaking exactly ``promise``."""

    class Broken(base_cls):
        def update(self, chunk, events=None):
            out = super().update(chunk, events)
            if promise == "classes_ and labels":
                return [Decision("nonsense", d.scores, d.time, d.confident) for d in out]
            if promise == "chunk-size invariance":
                return out[:1]  # one decision per call, whatever the chunk holds
            if promise == "scores meaning":
                return [Decision(d.label, -np.asarray(d.scores), d.time, d.confident)
                        if d.label is not None else d for d in out]
            return out

        def reset(self):
            if promise != "reset semantics":
                super().reset()

        def _check_chunk_shape(self, chunk):
            return chunk

    Broken.__name__ = f"Broken{base_cls.__name__}"
    return Broken


@pytest.mark.parametrize("promise", ["classes_ and labels", "chunk-size invariance",
                                     "scores meaning", "reset semantics"])
def test_check_stream_detector_fails_on_a_broken_detector(promise, ssvep_data):
    from bcicore.ssvep.welch import WelchSSVEP

    X, y, stream = ssvep_data
    det = _broken_detector(WelchSSVEP, promise)(sfreq=SFREQ, freqs=FREQS)
    with pytest.raises(AssertionError, match=f"promise '{promise}' broken"):
        check_stream_detector(det, X, y, stream=stream)


def test_check_stream_detector_fails_on_a_raw_error_for_bad_input(ssvep_data):
    from bcicore.ssvep.welch import WelchSSVEP

    class RawErrors(WelchSSVEP):
        def update(self, chunk, events=None):
            if np.ndim(chunk) != 2:
                raise IndexError("tuple index out of range")
            return super().update(chunk, events)

    X, y, stream = ssvep_data
    with pytest.raises(AssertionError, match="'bad input errors' broken.*IndexError"):
        check_stream_detector(RawErrors(sfreq=SFREQ, freqs=FREQS), X, y, stream=stream)


def test_check_stream_detector_fails_on_a_false_probability_declaration(ssvep_data):
    from bcicore.ssvep.welch import WelchSSVEP

    class Claims(WelchSSVEP):
        scores_kind = "probability"  # Welch powers do not sum to 1

    X, y, stream = ssvep_data
    with pytest.raises(AssertionError, match="'scores meaning' broken"):
        check_stream_detector(Claims(sfreq=SFREQ, freqs=FREQS), X, y, stream=stream)


class _FloatKeyedDwell:
    """The policies' old defect: keying on ``float(label)``."""

    requires_fit = False

    def __init__(self, inner=None):
        self.inner = inner or plugins.create("selection", "dwell", ks=None, k=3)

    def get_params(self, deep=True):
        return {"inner": self.inner}

    def set_params(self, **p):
        self.inner = p["inner"]
        return self

    def update(self, decisions):
        for d in decisions:
            if d.label is not None:
                float(d.label)
        return self.inner.update(decisions)

    def reset(self):
        self.inner.reset()

    def void(self):
        self.inner.void()


class _ForgetfulReset(_FloatKeyedDwell):
    def update(self, decisions):
        return self.inner.update(decisions)

    def reset(self):
        pass


class _LoudAtRest(_ForgetfulReset):
    """Selects 13 Hz after 30 rest decisions in a row (the test streams have 20)."""

    def reset(self):
        self.inner.reset()
        self.n_rest = 0

    def update(self, decisions):
        from bcicore.protocols import Choice

        out = []
        for d in decisions:
            self.n_rest = getattr(self, "n_rest", 0) + 1 if d.label is None else 0
            out += self.inner.update([d])
            if self.n_rest == 30:
                out.append(Choice(13.0, d.time, d))
        return out


@pytest.mark.parametrize("broken, promise", [(_FloatKeyedDwell, "keyed on the class index"),
                                             (_ForgetfulReset, "reset semantics"),
                                             (_LoudAtRest, "rest is silent")])
def test_check_selection_policy_fails_on_a_broken_policy(broken, promise, decision_data):
    decisions, _, _ = decision_data
    with pytest.raises(AssertionError, match=f"promise '{promise}' broken"):
        check_selection_policy(broken(), decisions, CLASSES)


class _BackwardsSource:
    def __init__(self):
        self.inner = _array_source()
        self.sfreq, self.ch_names = self.inner.sfreq, self.inner.ch_names

    def read(self, timeout=None):
        chunk, ts = self.inner.read(timeout)
        return chunk, ts[::-1]

    def close(self):
        self.inner.close()


class _NamelessSource(_BackwardsSource):
    def __init__(self):
        super().__init__()
        self.ch_names = self.ch_names[:2]

    def read(self, timeout=None):
        return self.inner.read(timeout)


@pytest.mark.parametrize("broken, promise", [(_BackwardsSource, "time stamps"),
                                             (_NamelessSource, "chunk shape")])
def test_check_source_fails_on_a_broken_source(broken, promise):
    with pytest.raises(AssertionError, match=f"promise '{promise}' broken"):
        check_source(broken)


class _ToyPlant:
    """A point that walks along x; ``flaw`` breaks one promise."""

    def __init__(self, flaw=None):
        self.flaw, self.time, self.x, self.v = flaw, 0.0, 0.0, 0.0

    @property
    def position(self):
        return np.array([self.x])

    def apply(self, command):
        if command not in ("go", "stop"):
            if self.flaw == "unknown command error":
                return
            raise ValidationError("command", "'go' or 'stop'", command)
        self.v = 1.0 if command == "go" else 0.0

    def step(self, dt):
        if not (isinstance(dt, float | int) and dt >= 0):
            raise ValidationError("dt", "a non-negative number of seconds", dt)
        self.time += dt
        self.x += self.v * (dt**2 if self.flaw == "step-size invariance" else dt)


def test_check_plant_passes_a_sound_toy_plant():
    check_plant(_ToyPlant, ("go", "stop"))


@pytest.mark.parametrize("promise", ["unknown command error", "step-size invariance"])
def test_check_plant_fails_on_a_broken_plant(promise):
    with pytest.raises(AssertionError, match=f"promise '{promise}' broken"):
        check_plant(lambda: _ToyPlant(promise), ("go", "stop"))


def _broken_learner(kind, name, promise):
    base = plugins.get_factory(kind, name)

    class Broken(base):
        def predict(self, X, return_std=False):
            out = super().predict(X, return_std=return_std)
            if promise == "standard deviation" and return_std:
                return out[0], -np.abs(out[1]) - 1.0
            return out

        def reproduce(self, t):
            mean, cov = super().reproduce(t)
            if promise == "covariance":
                cov = cov.copy()
                cov[:, 0, -1] += 1.0
            return mean, cov

        def to_dict(self):
            d = copy.deepcopy(super().to_dict())
            if promise == "persistence round trip":
                d["params"] = {**d["params"], **self._perturb()}
            return d

        def _perturb(self):
            return {"noise_std": 0.5} if "noise_std" in self.get_params() else \
                {"n_components": 1} if "n_components" in self.get_params() else {"sigma": 9.0}

    Broken.__name__ = f"Broken{base.__name__}"
    return Broken


@pytest.mark.parametrize("promise", ["standard deviation", "persistence round trip"])
def test_check_regressor_fails_on_a_broken_regressor(promise):
    model = _broken_learner("regressor", "grnn", promise)()
    with pytest.raises(AssertionError, match=f"promise '{promise}' broken"):
        check_regressor(model, *_regression_data())


@pytest.mark.parametrize("promise", ["covariance"])
def test_check_trajectory_model_fails_on_a_broken_model(promise):
    model = _broken_learner("trajectory", "gmm-gmr", promise)(random_state=0)
    with pytest.raises(AssertionError, match=f"promise '{promise}' broken"):
        check_trajectory_model(model, _demos())


def test_testing_module_needs_neither_pytest_nor_the_robot_package():
    import subprocess
    import sys

    code = ("import sys; import bcicore.testing; "
            "bad = [m for m in ('pytest', 'bcicore_robot', 'pymunk', 'pinocchio') "
            "if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


# ---------------------------------------------------------------------------------------
# persistence: one protocol (to_dict / from_dict) for every storable object

def _storables():
    """Every stored object kind: learners (skill store), skill policies, rest thresholds."""
    from bcicore.ssvep.rest import RestThreshold

    X, y = _regression_data()
    out = {f"regressor:{n}": plugins.create("regressor", n).fit(X, y)
           for n in plugins.available("regressor")}
    for n in plugins.available("trajectory"):
        model = plugins.create("trajectory", n)
        if "random_state" in model.get_params():
            model.set_params(random_state=0)
        out[f"trajectory:{n}"] = model.fit(_demos())
    rng = np.random.default_rng(0)
    out["rest-threshold"] = RestThreshold().fit(
        np.r_[rng.normal(0, 1, 30), rng.normal(3, 1, 30)], np.r_[[True] * 30, [False] * 30])
    return out


def _skill_policy(name):
    t = np.linspace(0, 1, 30)
    demo = np.column_stack([3 * t, t, np.full(t.size, 0.3)])
    return plugins.create("skill", name).fit([demo]), demo[:, :2]


@pytest.mark.parametrize("name", sorted(_storables()))
def test_every_storable_object_round_trips_through_json(name):
    obj = _storables()[name]
    back = check_round_trip(obj)
    if hasattr(obj, "predict"):
        X = _regression_data()[0]
        assert np.allclose(back.predict(X), obj.predict(X), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name", plugins.available("skill"))
def test_every_skill_policy_round_trips_through_json(name):
    policy, X = _skill_policy(name)
    check_round_trip(policy, lambda a, b: np.allclose(a.predict(X), b.predict(X)))


class _LossyThreshold:
    """Forgets its threshold on the way through JSON."""

    def __init__(self, threshold=1.0):
        self.threshold = threshold

    def to_dict(self):
        return {"threshold": self.threshold}

    @classmethod
    def from_dict(cls, data):
        return cls()


@pytest.mark.parametrize("obj, promise", [(_LossyThreshold(2.0), "persistence round trip"),
                                          (object(), "persistence protocol")])
def test_check_round_trip_fails_on_a_broken_storable(obj, promise):
    with pytest.raises(AssertionError, match=f"promise '{promise}' broken"):
        check_round_trip(obj)


@pytest.mark.parametrize("name", plugins.available("classifier"))
def test_every_classifier_round_trips_through_json(name):
    from bcicore.simulate.p300 import p300_session

    train = p300_session(3, n_repetitions=3, amplitude=0.8, random_state=1)
    X, y = train.epochs()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        clf = plugins.create("classifier", name)
        if "sfreq" in clf.get_params():
            clf.set_params(sfreq=train.sfreq)
        if "cv" in clf.get_params():
            clf.set_params(cv=3)
        clf.fit(X, y)
    check_round_trip(clf, lambda a, b: np.allclose(a.decision_function(X),
                                                   b.decision_function(X), rtol=1e-12,
                                                   atol=1e-12))


@pytest.mark.parametrize("name", [n for n in plugins.available("detector") if n != "p300-stream"])
def test_our_ssvep_detectors_decide_bit_identically_whatever_the_chunks(name, ssvep_data):
    """Stricter than the contract's tolerance, for the detectors shipped here: a live run
    and the same samples decoded offline in one call agree exactly (a BLAS projection
    of each chunk once made them differ by 2e-9, which failed the live example under
    load, when reads stop being whole pushes)."""
    det, X, y, stream, _, _ = _detector_case(name, ssvep_data, None)
    if hasattr(det, "fit"):  # as the contract check does
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            det.fit(X, y)
    runs = []
    for cuts in ((stream.shape[1],), (9, 17), (1, 7, 61, 250)):
        det.reset()
        out, pos, k = [], 0, 0
        while pos < stream.shape[1]:
            n = cuts[k % len(cuts)]
            out += det.update(stream[:, pos : pos + n])
            pos, k = pos + n, k + 1
        runs.append(out)
    assert len(runs[0]) > 0
    for other in runs[1:]:
        assert [(d.label, d.time, d.confident) for d in other] == \
            [(d.label, d.time, d.confident) for d in runs[0]]
        for a, b in zip(runs[0], other):
            np.testing.assert_array_equal(np.asarray(a.scores), np.asarray(b.scores))
