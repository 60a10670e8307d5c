"""Every registered plugin of every kind, fuzzed through its public surface.

The walk is driven by the registry (``bcicore.plugins.available(kind)`` for every kind in
``bcicore.plugins.KINDS``, entry-point plugins included), so a new plugin is covered
without a new test:

* constructor parameters: every parameter of the factory (and, for a factory taking
  ``**params``, of the class it builds) gets bad values (NaN, inf, negative, zero, huge,
  wrong type, unknown string, empty, nested). The plugin is built and then exercised as its
  kind is used (fit on valid data, then predict / update / step). Each outcome is either a
  :class:`bcicore.errors.BcicoreError` or success; a raw numpy / scipy / numba / Python
  exception fails. Values that are invalid for any parameter (NaN, a complex number, an
  object, an unknown string where no string is taken) must be refused, not accepted;
* call inputs: hypothesis junk (random shapes, dtypes, NaN/inf, ragged lists, scalars,
  strings) into every method of a valid, fitted instance of each kind.

A kind's knowledge lives in one :class:`Kit` (how to build a valid instance, how to use
it, which methods take input). The suite counts every call per plugin and every outcome
by type; ``BCICORE_TEST_RESULTS=docs/results`` writes the counts to
``docs/results/fuzz.json`` (rendered in docs/safety.md). Hypothesis runs derandomized
with no example database, so the counts and any failure reproduce; ``BCICORE_FUZZ_SCALE``
multiplies the examples.
"""

from __future__ import annotations

import inspect
import math
import os
import warnings
from collections import Counter, defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from fuzz_strategies import junk
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bcicore import plugins
from bcicore.errors import BcicoreError
from bcicore.protocols import Decision
from bcicore.simulate.p300 import p300_session
from bcicore.simulate.ssvep import ssvep_session

SCALE = float(os.environ.get("BCICORE_FUZZ_SCALE", "1"))
CALLS = settings(max_examples=max(1, int(40 * SCALE)), deadline=None, database=None,
                 derandomize=True, suppress_health_check=list(HealthCheck))
SF = 256.0
FREQS = (13.0, 17.0, 21.0)
pytestmark = pytest.mark.filterwarnings("ignore")

# ---- counts (written to docs/results/fuzz.json) ---------------------------------------
#: "kind:name" -> Counter of outcomes ("calls", "constructor", "input", "clear:<Error>",
#: "ok", "raw:<Error>", "accepted-invalid")
COUNTS: dict[str, Counter] = defaultdict(Counter)


def _outcome(plugin: str, part: str, fn: Callable[[], Any]) -> str:
    """Run ``fn``; count and return ``"ok"``, ``"clear:<Error>"`` or ``"raw:<Error>"``."""
    c = COUNTS[plugin]
    c["calls"] += 1
    c[part] += 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            fn()
        except BcicoreError as exc:
            out = f"clear:{type(exc).__name__}"
        except Exception as exc:  # noqa: BLE001  the point: any other error is a defect
            out = f"raw:{type(exc).__name__}: {str(exc)[:120]}"
        else:
            out = "ok"
    c[out.split(": ")[0]] += 1
    return out


# ---- valid data each kind is used with ------------------------------------------------
def _quiet(fn):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn()


_SSVEP = ssvep_session(n_per_class=2, random_state=0)
SSVEP_X, SSVEP_Y = _SSVEP.epochs(0, 5)
_P300 = p300_session(n_characters=3, n_repetitions=3, sfreq=SF, random_state=0)
P300_X, P300_Y = _P300.epochs()
P300_CHUNK = _P300.data[:, :400] * 1e-6
P300_EVENTS = [(int(o), int(c)) for o, c in zip(_P300.onsets, _P300.codes) if o < 300]
_RNG = np.random.default_rng(0)
REG_X = _RNG.uniform(0, 5, (30, 2))
REG_Y = np.sin(REG_X[:, 0])
_T = np.linspace(0, 1, 25)
DEMOS = [np.column_stack([_T, np.sin(_T * k), np.cos(_T * k)]) for k in (3.0, 3.2, 2.9)]
_S = np.linspace(0, 3, 20)
GPS = [np.column_stack([_S, 0.3 * _S + d, np.full(20, 0.3)]) for d in (0.0, 0.2)]


def _ssvep_fit(det):
    det.fit(SSVEP_X, SSVEP_Y)


def _p300_classifier():
    return _quiet(lambda: plugins.create("classifier", "xdawn-lda", sfreq=SF)
                  .fit(P300_X, P300_Y))


_CLF = _p300_classifier()


def _decisions(classes, n=12, label_of=None):
    """A stream of confident decisions for a policy (one per 0.25 s)."""
    classes = list(classes)
    out = []
    for i in range(n):
        scores = np.full(len(classes), 0.05)
        scores[1] = 0.9
        out.append(Decision(classes[1], scores / scores.sum(), i * 0.25, True))
    return out


@dataclass
class Kit:
    """How to build, use and feed the plugins of one kind."""

    base: Callable[[str], dict]  # name -> the parameters a valid instance needs
    use: Callable[[Any], None]  # fit on valid data and use once (after construction)
    fitted: Callable[[str], Any]  # name -> a valid, fitted instance
    # method -> (call(obj, *args), shape hints of the args)
    inputs: dict[str, tuple[Callable, list]] = field(default_factory=dict)


def _detector_base(name):
    if name == "p300-stream":
        return {"classifier": _CLF, "grid": _P300.grid, "sfreq": SF}
    if name.startswith("ssvep-"):
        small = {"ssvep-cca-lr": {"window": (1.0, 2.0), "Cs": (1.0,)}}.get(name, {})
        return {"sfreq": SF, "freqs": FREQS, **small}
    return {"sfreq": SF}  # a third-party detector: sfreq is the protocol's one must


def _detector_use(det):
    if hasattr(det, "fit") and not getattr(det, "classifier", None):
        _ssvep_fit(det)
    if getattr(det, "classifier", None) is not None:  # P300: chunk + flash markers
        det.update(P300_CHUNK, P300_EVENTS)
    else:
        for i in range(0, 1280, 160):
            det.update(SSVEP_X[0][:, i:i + 160])
        if hasattr(det, "predict"):
            det.predict(SSVEP_X[:2])


_FITTED: dict[str, Any] = {}


def _fitted(kind):
    def build(name):
        key = f"{kind}:{name}"
        if key not in _FITTED:
            obj = plugins.create(kind, name, **KITS[kind].base(name))
            _quiet(lambda: KITS[kind].use(obj))
            _FITTED[key] = obj
        return _FITTED[key]

    return build


def _calibration():
    """A 78 s decision stream of a detector that is right while the user attends."""
    from bcicore.stream.records import DecisionRecord, TrialLayout

    classes = np.array([0.0, *FREQS])
    cues = np.arange(12) * 6.5
    labels = classes[np.arange(12) % 4]
    times = np.arange(0.0, 78.0, 0.25)
    index = np.minimum((times // 6.5).astype(int), 11)
    attended = np.where(times - cues[index] < 5.0, labels[index], 0.0)
    scores = np.full((times.size, 4), 0.1)
    scores[np.arange(times.size), np.searchsorted(classes, attended)] = 0.7
    record = DecisionRecord(times, scores, attended, attended != 0.0, classes)
    return [record], [TrialLayout(cues, labels)]


CALIBRATION = _calibration()


def _policy_use(pol):
    pol.fit(*CALIBRATION)
    pol.update(_decisions((0.0, *FREQS)))


def _classifier_use(clf):
    clf.fit(P300_X, P300_Y)
    clf.predict_proba(P300_X[:3])


def _regressor_use(reg):
    reg.fit(REG_X, REG_Y)
    reg.predict(REG_X[:3], return_std=True)


def _trajectory_use(model):
    model.fit(DEMOS)
    model.reproduce(_T[:5])


def _skill_use(skill):
    skill.fit(GPS)
    skill.query(np.array([1.0, 0.5]))
    skill.predict(np.array([[1.0, 0.5]]))


def _plant_use(plant):
    # a turn in the plant's own vocabulary ("left" for the walking plant, "@TRNL" for
    # the grid robot)
    commands = list(getattr(plant, "commands", ()) or ())
    plant.apply("left" if not commands or "left" in commands else
                ("@TRNL" if "@TRNL" in commands else commands[0]))
    plant.step(0.5)
    if hasattr(plant, "steer"):  # a plant with a heading to set (not the grid robot)
        plant.steer(0.3)
    plant.step(0.25)


KITS: dict[str, Kit] = {
    "detector": Kit(_detector_base, _detector_use, _fitted("detector"), {
        "update": (lambda d, x: d.update(x), [(8, 300)]),
        "fit": (lambda d, x, y: d.fit(x, y), [(4, 8, 300), (4,)]),
        "predict": (lambda d, x: d.predict(x), [(2, 8, 300)]),
    }),
    "selection": Kit(lambda name: {}, _policy_use, _fitted("selection"), {
        "update": (lambda p, s, t: p.update([Decision(FREQS[0], s, t, True)]),
                   [(4,), None]),
        "update(label)": (lambda p, label: p.update(
            [Decision(label, np.array([0.1, 0.2, 0.4, 0.3]), 1.0, True)]), [None]),
    }),
    "classifier": Kit(
        lambda name: {"sfreq": SF, **({"cv": 2} if name in ("p300-seed", "p300-ensemble")
                                       else {})},
        _classifier_use, _fitted("classifier"), {
            "fit": (lambda c, x, y: c.fit(x, y), [(12, 4, 30), (12,)]),
            "predict": (lambda c, x: c.predict(x), [P300_X[:3].shape]),
            "predict_proba": (lambda c, x: c.predict_proba(x), [P300_X[:3].shape]),
            "decision_function": (lambda c, x: c.decision_function(x), [P300_X[:3].shape]),
        }),
    "regressor": Kit(lambda name: {}, _regressor_use, _fitted("regressor"), {
        "fit": (lambda r, x, y: r.fit(x, y), [(8, 2), (8,)]),
        "predict": (lambda r, x: r.predict(x, return_std=True), [(4, 2)]),
        "partial_fit": (lambda r, x, y: r.partial_fit(x, y), [(3, 2), (3,)]),
    }),
    "trajectory": Kit(lambda name: {"n_components": 2, "max_iter": 5},
                      _trajectory_use, _fitted("trajectory"), {
                          "fit": (lambda m, d: m.fit(d), [(3, 10, 3)]),
                          "reproduce": (lambda m, t: m.reproduce(t), [(10,)]),
                      }),
    "skill": Kit(lambda name: {}, _skill_use, _fitted("skill"), {
        "fit": (lambda s, d: s.fit(d), [(2, 10, 3)]),
        "query": (lambda s, x: s.query(x), [(2,)]),
        "predict": (lambda s, x: s.predict(x), [(3, 2)]),
        "confident": (lambda s, x, m: s.confident(x, m), [(2,), None]),
    }),
    "plant": Kit(lambda name: {}, _plant_use, _fitted("plant"), {
        "step": (lambda p, dt: p.step(dt), [None]),
        "steer": (lambda p, h: p.steer(h), [None]),
        "apply": (lambda p, c: p.apply(c), [None]),
        "reset": (lambda p, s: p.reset(s), [None]),
    }),
}

# ---- the registry walk ----------------------------------------------------------------
PLUGINS = [(kind, name) for kind in plugins.KINDS for name in plugins.available(kind)]


def test_every_kind_has_a_kit_and_every_plugin_is_walked():
    """A new kind must get a Kit here; a new plugin of a known kind needs nothing."""
    assert set(plugins.KINDS) <= set(KITS)
    assert {"heading", "home"} <= {name for _, name in PLUGINS}  # entry points too


def _parameters(kind, name) -> dict[str, Any]:
    """Public parameters and their defaults (``inspect.Parameter.empty`` if required)."""
    factory = plugins.get_factory(kind, name)
    sig = inspect.signature(factory)
    params = {p.name: p.default for p in sig.parameters.values()
              if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    if any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values()):
        built = plugins.create(kind, name, **KITS[kind].base(name))
        for p in inspect.signature(type(built).__init__).parameters.values():
            if p.name != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY):
                params.setdefault(p.name, p.default)
    return params


class _Opaque:
    """An object of no type any parameter takes."""

    def __repr__(self):
        return "<opaque>"


#: values no parameter of any plugin may accept silently
NEVER_VALID = [math.nan, complex(1, 1), _Opaque(), "not-a-valid-option"]
#: values that may be valid for some parameters, but must never give a raw error
PROBES = [-1, 0, -1.5, math.inf, -math.inf, 1e300, 2**70, True, None, (), [[1.0]], {},
          (math.nan,), (-1.0,), ("x",), np.array([1.0, 2.0])]


#: probes per parameter at the default scale (a deterministic rotation through PROBES, so
#: the parameters of a plugin share all probes between them); every probe from scale 2
N_PROBES = len(PROBES) if SCALE >= 2 else 6


def _bad_values(default, index=0):
    start = (index * N_PROBES) % len(PROBES)
    probes = (PROBES[start:] + PROBES[:start])[:N_PROBES]
    values = list(NEVER_VALID) + probes
    if isinstance(default, str):
        values.remove("not-a-valid-option")
        values.append("not-a-valid-option")  # unknown option of a string parameter
    return values


def _is_never_valid(value, default) -> bool:
    if isinstance(value, float) and math.isnan(value):
        return True
    if isinstance(value, complex | _Opaque):
        return True
    return isinstance(value, str) and value == "not-a-valid-option"


PARAM_CASES = [(kind, name, param) for kind, name in PLUGINS
               for param in _parameters(kind, name)]


@pytest.mark.parametrize(("kind", "name", "param"), PARAM_CASES,
                         ids=[f"{k}:{n}:{p}" for k, n, p in PARAM_CASES])
def test_bad_constructor_parameter_is_refused_clearly(kind, name, param):
    kit = KITS[kind]
    params_of = _parameters(kind, name)
    default = params_of[param]
    raw, accepted = [], []
    for value in _bad_values(default, list(params_of).index(param)):
        params = {**kit.base(name), param: value}

        def build_and_use(params=params):
            obj = plugins.create(kind, name, **params)
            kit.use(obj)

        out = _outcome(f"{kind}:{name}", "constructor", build_and_use)
        if out.startswith("raw:"):
            raw.append((value, out[4:]))
        elif out == "ok" and _is_never_valid(value, default):
            COUNTS[f"{kind}:{name}"]["accepted-invalid"] += 1
            accepted.append(value)
    assert not raw, f"{kind}:{name}({param}=...) raised raw errors: {raw}"
    assert not accepted, f"{kind}:{name}({param}=...) accepted invalid values {accepted}"


INPUT_CASES = [(kind, name, method) for kind, name in PLUGINS
               for method in KITS[kind].inputs]


@pytest.mark.parametrize(("kind", "name", "method"), INPUT_CASES,
                         ids=[f"{k}:{n}.{m}" for k, n, m in INPUT_CASES])
def test_junk_into_every_method_gives_a_clear_error_or_a_result(kind, name, method):
    kit = KITS[kind]
    call, hints = kit.inputs[method]
    obj = kit.fitted(name)
    if not hasattr(obj, method.split("(")[0]):
        pytest.skip(f"{kind}:{name} has no {method}")
    raw = []

    @CALLS
    @given(args=st.tuples(*[junk(h) for h in hints]))
    def run(args):
        out = _outcome(f"{kind}:{name}", "input", lambda: call(obj, *args))
        if out.startswith("raw:"):
            raw.append(out[4:])
            raise AssertionError(f"{kind}:{name}.{method}{args!r}: {out}")

    run()
    assert not raw


def test_not_fitted_use_raises_not_fitted():
    """Using a plugin that needs ``fit`` before it raises NotFittedError, not a raw one."""

    for kind, name in PLUGINS:
        if kind not in ("classifier", "regressor", "trajectory", "skill"):
            continue
        obj = plugins.create(kind, name, **KITS[kind].base(name))
        method = {"classifier": lambda o: o.predict(P300_X[:2]),
                  "regressor": lambda o: o.predict(REG_X[:2]),
                  "trajectory": lambda o: o.reproduce(_T[:3]),
                  "skill": lambda o: o.predict(REG_X[:2])}[kind]
        out = _outcome(f"{kind}:{name}", "input", lambda o=obj, m=method: m(o))
        assert out == "clear:NotFittedError", f"{kind}:{name} before fit: {out}"


@pytest.mark.parametrize("name", plugins.available("selection"))
def test_policies_never_select_from_decisions_with_nan_scores(name):
    """Confident decisions whose scores are NaN (a bad window) never complete a selection;
    the same decisions with finite scores do (so the test can fail)."""
    pol = plugins.create("selection", name)
    _quiet(lambda: pol.fit(*CALIBRATION))
    good = _decisions((0.0, *FREQS), n=40)
    nan = [Decision(d.label, np.full(4, np.nan), d.time, True) for d in good]
    assert pol.update(nan) == []
    pol.reset()
    assert pol.update(good)


@pytest.mark.parametrize("name", plugins.available("selection"))
@pytest.mark.parametrize("label", ["17", None, b"x", (1,), np.nan])
def test_policies_take_none_and_refuse_non_numeric_labels(name, label):
    pol = plugins.create("selection", name)
    _quiet(lambda: pol.fit(*CALIBRATION))
    d = Decision(label, np.array([0.1, 0.2, 0.4, 0.3]), 1.0, True)
    out = _outcome(f"selection:{name}", "input", lambda: pol.update([d] * 20))
    assert out in ("ok", "clear:ValidationError"), out
    if label is None:
        assert out == "ok"


@pytest.mark.parametrize(("kind", "name", "params", "argument"), [
    ("detector", "ssvep-tdcca", {"channels": -1}, "channels"),
    ("detector", "ssvep-tdcca", {"ridge": math.nan}, "ridge"),
    ("detector", "ssvep-tdcca", {"rest_margin": math.nan}, "rest_margin"),
    ("detector", "ssvep-welch", {"rest_margin": math.nan}, "rest_margin"),
    ("detector", "ssvep-tdcca", {"adapt_prior": math.inf}, "adapt_prior"),
    ("detector", "ssvep-cca-lr", {"adapt_prior": math.inf}, "adapt_prior"),
    ("regressor", "gp", {"optimize": "x"}, "optimize"),
    ("classifier", "p300-seed", {"n_epochs": 2**70}, "n_epochs"),
])
def test_the_reported_parameters_name_themselves(kind, name, params, argument):
    """The cases of issue 19, each refused with a ValidationError naming the argument."""
    from bcicore.errors import ValidationError

    obj = plugins.create(kind, name, **{**KITS[kind].base(name), **params})
    with pytest.raises(ValidationError, match=f"^{argument}: expected"):
        _quiet(lambda: KITS[kind].use(obj))


def test_plant_step_refuses_a_string_duration():
    from bcicore.errors import PlantError

    plant = plugins.create("plant", "home")
    for dt in ("1", True, math.nan, -1.0, 1e9):
        with pytest.raises(PlantError, match="^dt: expected"):
            plant.step(dt)
    assert plant.time == 0.0  # nothing ran


def test_zz_counts(record_result):
    """Write the counts of this run (runs last in the file): calls and outcomes."""
    walked = {f"{k}:{n}" for k, n in PLUGINS}
    assert walked <= set(COUNTS) or not os.environ.get("BCICORE_TEST_RESULTS")
    per_plugin = {key: dict(sorted(COUNTS[key].items())) for key in sorted(COUNTS)}
    kinds: dict[str, Counter] = defaultdict(Counter)
    for key, counter in COUNTS.items():
        kinds[key.split(":")[0]].update(counter)
    record_result("fuzz.json", "scale", SCALE)
    record_result("fuzz.json", "n_plugins", len(PLUGINS))
    record_result("fuzz.json", "n_parameters", len(PARAM_CASES))
    record_result("fuzz.json", "plugins", per_plugin)
    record_result("fuzz.json", "kinds", {k: dict(sorted(v.items()))
                                         for k, v in sorted(kinds.items())})
