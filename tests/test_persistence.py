"""Saved decoders: JSON + npz round trip, stream checks, corrupt and foreign files."""

from __future__ import annotations

import io
import json
import sys
import warnings

import numpy as np
import pytest

from bcicore import plugins
from bcicore.errors import DataFormatError, DataNotFoundError, ValidationError
from bcicore.p300 import P300Classifier
from bcicore.p300.calibration import CalibratedP300
from bcicore.p300.online import P300StreamDetector
from bcicore.persistence import FORMAT, load_decoder, save_decoder
from bcicore.protocols import StreamEvent
from bcicore.simulate import ssvep_session
from bcicore.simulate.p300 import p300_session
from bcicore.stream.sources import ArraySource

FREQS = (13.0, 17.0, 21.0)
SF = 256.0
NAMES = ["O1", "Oz", "O2", "PO3", "POz", "PO4", "Pz", "Cz"]


@pytest.fixture(scope="module")
def ssvep():
    session = ssvep_session(FREQS, n_per_class=6, snr=0.6, random_state=1)
    X, y = session.epochs(0.0, 5.0)
    test = ssvep_session(FREQS, n_per_class=2, snr=0.6, random_state=7)
    return X, y, test.data


def _decisions(det, data, chunk=37):
    det.reset()
    out = []
    for i in range(0, data.shape[1], chunk):
        out += det.update(data[:, i:i + chunk])
    return out


def _same(a, b):
    assert len(a) == len(b) > 0
    for x, y in zip(a, b):
        assert (x.label, x.time, x.confident) == (y.label, y.time, y.confident)
        np.testing.assert_array_equal(x.scores, y.scores)


SSVEP_CASES = {
    "ssvep-welch": {"rest_margin": 0.3},
    "ssvep-tdcca": {"window": (2.0, 3.0)},
    "ssvep-cca-lr": {"window": (1.0, 2.0), "Cs": (0.01, 0.1)},
    "ssvep-rest": {"detector": "ssvep-welch"},
}


@pytest.mark.parametrize("name", list(SSVEP_CASES))
def test_ssvep_decoders_round_trip_to_identical_decisions(tmp_path, ssvep, name):
    X, y, test = ssvep
    n = X.shape[1]
    det = plugins.create("detector", name, sfreq=SF, freqs=FREQS,
                         **SSVEP_CASES[name]).fit(X, y)
    names = NAMES[:n]
    json_path, npz_path = save_decoder(det, tmp_path / "dec", ch_names=names,
                                       meta={"accuracy": 0.9, "recording": "s01"})
    doc = json.loads(json_path.read_text())
    assert doc["format"] == FORMAT and doc["plugin"] == f"detector:{name}"
    assert doc["sfreq"] == SF and doc["ch_names"] == names
    saved = load_decoder(tmp_path / "dec.json", sfreq=SF, ch_names=names)
    assert saved.plugin == f"detector:{name}" and saved.meta == {"accuracy": 0.9,
                                                                 "recording": "s01"}
    assert type(saved.detector) is type(det)
    assert saved.detector.get_params(deep=False) == det.get_params(deep=False)
    assert saved.classes == np.asarray(det.classes_).tolist()
    _same(_decisions(saved.detector, test), _decisions(det, test))
    # the npz holds plain arrays only
    with np.load(npz_path, allow_pickle=False) as npz:
        assert all(npz[k].dtype.kind != "O" for k in npz.files)


@pytest.fixture(scope="module")
def p300():
    train = p300_session(6, n_repetitions=5, amplitude=0.8, random_state=0)
    test = p300_session(3, n_repetitions=5, amplitude=0.8, random_state=5)
    X, y = train.epochs()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = P300Classifier(train.sfreq, cv=3).fit(X, y)
        calibrated = CalibratedP300(plugins.create("classifier", "xdawn-lda",
                                                   sfreq=train.sfreq)).fit(X, y)
    return plain, calibrated, test


def _p300_decisions(det, test, chunk=50):
    det.reset()
    pending = list(zip(test.onsets.tolist(), test.codes.tolist()))
    out = []
    for start in range(0, test.data.shape[1], chunk):
        stop = min(start + chunk, test.data.shape[1])
        events = []
        while pending and pending[0][0] < stop:
            events.append(StreamEvent(*pending.pop(0)))
        out += det.update(test.data[:, start:stop], events)
    return out


@pytest.mark.parametrize("which", ["plain", "calibrated"])
def test_p300_decoder_round_trips_to_identical_selections(tmp_path, p300, which):
    plain, calibrated, test = p300
    clf = plain if which == "plain" else calibrated
    det = P300StreamDetector(clf, test.grid, test.sfreq, n_repetitions=5,
                             threshold=0.9 if which == "calibrated" else None,
                             carry=2 if which == "calibrated" else 0)
    names = [f"E{i}" for i in range(test.data.shape[0])]
    save_decoder(det, tmp_path / "p300", ch_names=names)
    saved = load_decoder(tmp_path / "p300", sfreq=test.sfreq, ch_names=names)
    new = saved.detector
    assert isinstance(new, P300StreamDetector) and type(new.classifier) is type(clf)
    assert new.calibrated == det.calibrated and new.threshold == det.threshold
    assert new.carry == det.carry
    assert saved.classes == list(det.classes_)
    _same(_p300_decisions(new, test), _p300_decisions(det, test))


def test_a_p300_decoder_written_before_carry_loads_without_it(tmp_path, p300):
    plain, _, test = p300
    det = P300StreamDetector(plain, test.grid, test.sfreq, n_repetitions=5, carry=3)
    names = [f"E{i}" for i in range(test.data.shape[0])]
    json_path, _ = save_decoder(det, tmp_path / "p300", ch_names=names)
    doc = json.loads(json_path.read_text())
    assert doc["state"]["params"].pop("carry") == 3  # an older file has no carry
    json_path.write_text(json.dumps(doc))
    assert load_decoder(json_path, sfreq=test.sfreq, ch_names=names).detector.carry == 0


def test_a_stream_of_another_rate_or_montage_is_refused(tmp_path, ssvep):
    X, y, _ = ssvep
    det = plugins.create("detector", "ssvep-welch", sfreq=SF, freqs=FREQS).fit(X, y)
    names = NAMES[:X.shape[1]]
    save_decoder(det, tmp_path / "d", ch_names=names)
    ok = ArraySource(np.zeros((len(names), 10)), SF, ch_names=names)
    assert load_decoder(tmp_path / "d", source=ok).ch_names == names
    cases = [
        (ArraySource(np.zeros((len(names), 10)), 250.0, ch_names=names), "250 Hz"),
        (ArraySource(np.zeros((len(names), 10)), SF, ch_names=names[::-1]),
         "another order"),
        (ArraySource(np.zeros((len(names), 10)), SF, ch_names=["Fz", *names[1:]]),
         r"missing \['O1'\]"),
    ]
    for source, message in cases:
        with pytest.raises(ValidationError, match=message) as info:
            load_decoder(tmp_path / "d", source=source)
        assert info.value.argument == "source"
        assert "ssvep-welch" in str(info.value)


def _saved(tmp_path, ssvep, name="ssvep-cca-lr"):
    X, y, _ = ssvep
    det = plugins.create("detector", name, sfreq=SF, freqs=FREQS,
                         **SSVEP_CASES[name]).fit(X, y)
    return save_decoder(det, tmp_path / "dec", ch_names=NAMES[:X.shape[1]])


def _rewrite(json_path, npz_path, doc, arrays):
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    npz_path.write_bytes(buffer.getvalue())
    import hashlib

    doc["npz_sha256"] = hashlib.sha256(buffer.getvalue()).hexdigest()
    json_path.write_text(json.dumps(doc))


def test_corrupt_or_foreign_files_are_refused(tmp_path, ssvep):
    json_path, npz_path = _saved(tmp_path, ssvep)
    good_json, good_npz = json_path.read_text(), npz_path.read_bytes()
    doc = json.loads(good_json)
    with np.load(npz_path) as npz:
        arrays = {k: npz[k] for k in npz.files}

    def refused(match):
        with pytest.raises(DataFormatError, match=match):
            load_decoder(json_path)
        json_path.write_text(good_json)
        npz_path.write_bytes(good_npz)

    npz_path.write_bytes(good_npz[: len(good_npz) // 2])  # truncated
    refused("checksum")
    json_path.write_text("{not json")
    refused("not JSON")
    json_path.write_text(json.dumps({**doc, "format": "someone.else/2"}))
    refused("field format")
    json_path.write_text(json.dumps([1, 2, 3]))
    refused("field format")
    # state that does not fit the detector: caught when the copy runs, not later
    bad = dict(arrays)
    bad["coefs_"] = bad["coefs_"][:, :, :-3]
    _rewrite(json_path, npz_path, json.loads(good_json), bad)
    refused("does not run")
    d = json.loads(good_json)
    d["state"]["learned"]["__class__"] = {"value": "x"}
    _rewrite(json_path, npz_path, d, arrays)
    refused("not a stored learned state")
    d = json.loads(good_json)
    d["classes"] = [0.0, 13.0]
    _rewrite(json_path, npz_path, d, arrays)
    refused("classes")
    d = json.loads(good_json)
    del d["state"]["learned"]["projection_"]  # the spatial filters lost
    _rewrite(json_path, npz_path, d, arrays)
    refused("does not run")
    # a pickled object array with a matching checksum: never unpickled
    _rewrite(json_path, npz_path, json.loads(good_json),
             {**arrays, "coefs_": np.array([{"a": 1}], dtype=object)})
    refused("plain-array")
    (tmp_path / "dec.npz").unlink()
    with pytest.raises(DataNotFoundError):
        load_decoder(json_path)


def test_nothing_named_in_the_file_is_imported(tmp_path, ssvep, monkeypatch):
    """A file naming a module (as plugin, class or classifier) is refused without the
    module ever being imported."""
    trap = tmp_path / "bcicore_trap_module.py"
    trap.write_text("import sys\nsys.modules[__name__].IMPORTED = True\n"
                    "class Detector:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    json_path, npz_path = _saved(tmp_path, ssvep)
    good = json.loads(json_path.read_text())
    with np.load(npz_path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    for plugin in ("bcicore_trap_module:Detector", "bcicore_trap_module"):
        d = json.loads(json.dumps(good))
        d["plugin"] = f"detector:{plugin}"
        d["state"]["plugin"] = plugin
        _rewrite(json_path, npz_path, d, arrays)
        with pytest.raises(DataFormatError, match="not registered"):
            load_decoder(json_path)
    assert "bcicore_trap_module" not in sys.modules


def test_save_refuses_what_it_cannot_store(tmp_path, ssvep):
    X, y, _ = ssvep
    det = plugins.create("detector", "ssvep-welch", sfreq=SF, freqs=FREQS).fit(X, y)
    with pytest.raises(ValidationError, match="ch_names"):
        save_decoder(det, tmp_path / "x", ch_names=NAMES[:3])  # not the fitted channels
    with pytest.raises(ValidationError, match="ch_names"):
        save_decoder(det, tmp_path / "x", ch_names=["a"] * X.shape[1])
    with pytest.raises(ValidationError, match="meta"):
        save_decoder(det, tmp_path / "x", ch_names=NAMES[:X.shape[1]],
                     meta={"when": object()})
    cca = plugins.create("detector", "ssvep-cca-lr", sfreq=SF, freqs=FREQS)
    with pytest.raises(ValidationError, match="fitted detector"):
        save_decoder(cca, tmp_path / "x", ch_names=NAMES[:X.shape[1]])

    class Unregistered:
        sfreq = SF
        classes_ = (1, 2)

    with pytest.raises(ValidationError, match="registered"):
        save_decoder(Unregistered(), tmp_path / "x", ch_names=["a"])
    assert not list(tmp_path.glob("x.*"))


class MeanPowerDetector:
    """A third-party detector: one decision per second from per-class channel weights."""

    def __init__(self, sfreq=SF, classes=("left", "right")):
        self.sfreq = sfreq
        self.classes_ = tuple(classes)
        self.weights_ = None

    def fit(self, n_channels, seed=0):
        self.weights_ = np.random.default_rng(seed).standard_normal((len(self.classes_),
                                                                     n_channels))
        self.n_channels_in_ = n_channels
        return self

    def update(self, chunk, events=None):
        from bcicore.protocols import Decision

        self._buf = np.concatenate([self._buf, chunk], axis=1)
        out = []
        while self._buf.shape[1] >= int(self.sfreq):
            block, self._buf = self._buf[:, :int(self.sfreq)], self._buf[:, int(self.sfreq):]
            self._n += int(self.sfreq)
            scores = self.weights_ @ (block**2).mean(axis=1)
            i = int(np.argmax(scores))
            out.append(Decision(self.classes_[i], scores, (self._n - 1) / self.sfreq, True))
        return out

    def reset(self):
        self._buf = np.zeros((self.n_channels_in_, 0))
        self._n = 0

    def to_dict(self):
        return {"sfreq": self.sfreq, "classes": list(self.classes_),
                "n_channels": self.n_channels_in_, "weights": self.weights_.tolist()}

    @classmethod
    def from_dict(cls, data):
        det = cls(data["sfreq"], data["classes"])
        det.weights_ = np.asarray(data["weights"], dtype=float)
        det.n_channels_in_ = int(data["n_channels"])
        det.reset()
        return det


def test_third_party_detectors_store_through_the_persistent_protocol(tmp_path):
    plugins.register("detector", "test-mean-power", MeanPowerDetector)
    try:
        det = MeanPowerDetector().fit(3)
        save_decoder(det, tmp_path / "tp", ch_names=["C3", "Cz", "C4"])
        saved = load_decoder(tmp_path / "tp", ch_names=["C3", "Cz", "C4"])
        x = np.random.default_rng(1).standard_normal((3, 2000))
        det.reset()
        _same(saved.detector.update(x), det.update(x))
        assert saved.plugin == "detector:test-mean-power" and saved.classes == ["left",
                                                                                 "right"]
        # a file of the development format (get_state) is refused, naming what to do
        doc = json.loads((tmp_path / "tp.json").read_text())
        doc["state"] = {"plugin": "test-mean-power", "custom": {}, "arrays": []}
        (tmp_path / "old.json").write_text(json.dumps(doc))
        (tmp_path / "old.npz").write_bytes((tmp_path / "tp.npz").read_bytes())
        with pytest.raises(DataFormatError, match="save the detector again"):
            load_decoder(tmp_path / "old")
    finally:
        plugins._registry["detector"].pop("test-mean-power", None)
    with pytest.raises(DataFormatError, match="not registered"):  # the plugin is gone
        load_decoder(tmp_path / "tp")
