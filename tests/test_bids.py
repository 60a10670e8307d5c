"""BIDS export: a bcicore recording folder into a BIDS dataset, read back by MNE-BIDS.

Real components: the Recorder fed by an ArraySource and its marker source, MNE-BIDS
writing and reading, pybv's BrainVision files, the ``bcicore`` command line.
"""

from __future__ import annotations

import csv
import json
import os
import re

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from bcicore.cli import main
from bcicore.errors import DataFormatError, DataNotFoundError, ValidationError
from bcicore.stream.recorder import Recorder, read_recording
from bcicore.stream.sources import ArraySource

mne_bids = pytest.importorskip("mne_bids", reason="the 'bids' extra (mne-bids) is not "
                               "installed")
pytest.importorskip("pybv", reason="the 'bids' extra (pybv) is not installed")

from bcicore.stream.bids import bids_task, marker_columns, write_bids  # noqa: E402

SFREQ = 256.0
HOSTILE = re.compile("[\x00-\x1f\x7f\x85\u2028\u2029]")
CUE = '{"kind":"cue","trial":1,"cue":2,"freq":21.0}'
REST = '{"kind":"flicker","trial":2,"freq":0.0}'
FLASH = '{"kind":"flash","id":1,"index":0,"code":7,"frame":0,"value":3}'
START = '{"kind":"ssvep_start","screen":1,"options":["13 Hz","17 Hz"],"freqs":[13,17]}'


def _record(folder, protocol, samples=(100, 356, 612, 900, 1500),
            codes=(CUE, REST, FLASH, START, "7"), seconds=8.0, gap=False):
    rng = np.random.default_rng(0)
    x = rng.standard_normal((4, int(seconds * SFREQ))) * 2e-5
    if gap:  # 128 samples the amplifier lost after sample 1200
        ts = 100.0 + np.arange(x.shape[1]) / SFREQ
        ts[1200:] += 0.5
        with Recorder(folder, sfreq=SFREQ, ch_names=["O1", "Oz", "O2", "Pz"],
                      protocol=protocol) as rec:
            for i in range(0, x.shape[1], 64):
                rec.write(x[:, i:i + 64], ts[i:i + 64])
        return x
    src = ArraySource(x, SFREQ, chunk_size=16, start_time=1000.0,
                      ch_names=["O1", "Oz", "O2", "Pz"])
    mk = src.marker_source(np.asarray(samples, dtype=np.int64), list(codes))
    with Recorder.for_source(folder, src, protocol=protocol, segment_length=3.0) as rec:
        source, markers = rec.tee(src), rec.tee_markers(mk)
        while not src.ended:
            source.read()
            markers.read()
    return x


def _events(path):
    tsv = str(path).replace("_eeg.vhdr", "_events.tsv")
    with open(tsv, newline="") as fh:
        return list(csv.DictReader(fh, delimiter="\t"))


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bids")
    folder = tmp / "calibration"
    x = _record(folder, {"paradigm": "ssvep", "freqs": [13.0, 17.0, 21.0]})
    root = tmp / "ds"
    out = write_bids(folder, root, subject="01", session="1", line_freq=50)
    return x, folder, root, out


def test_the_eeg_reads_back_through_mne_bids(exported):
    x, folder, root, out = exported
    assert out.name == "sub-01_ses-1_task-ssvepcalibration_eeg.vhdr" and out.is_file()
    raw = mne_bids.read_raw_bids(mne_bids.BIDSPath(subject="01", session="1",
                                                   task="ssvepcalibration",
                                                   datatype="eeg", root=root),
                                 verbose=False)
    assert raw.ch_names == ["O1", "Oz", "O2", "Pz"] and raw.info["sfreq"] == SFREQ
    data = raw.get_data()
    assert data.shape == x.shape
    # BrainVision float32: the samples to float32 precision, not bit for bit
    np.testing.assert_allclose(data, x, rtol=1e-6, atol=1e-12)
    assert raw.info["line_freq"] == 50
    assert [a["description"] for a in raw.annotations] == \
        ["cue/21Hz", "flicker/rest", "flash", "ssvep_start", "7"]


def test_every_marker_is_a_row_with_its_fields_as_columns(exported):
    _, folder, _, out = exported
    rows = _events(out)
    recorded = read_recording(folder).annotations
    assert len(rows) == len(recorded) == 5
    assert [int(r["sample"]) for r in rows] == [100, 356, 612, 900, 1500]
    assert [r["marker"] for r in rows] == [CUE, REST, FLASH, START, "7"]
    cue, rest, flash, start, plain = rows
    assert (cue["trial_type"], cue["freq"], cue["cue"], cue["trial"]) == \
        ("cue/21Hz", "21.0", "2", "1")
    assert rest["trial_type"] == "flicker/rest" and rest["cue"] == "n/a"
    # a field named like a BIDS column does not overwrite it
    assert flash["code"] == "7" and flash["marker_value"] == "3"
    assert json.loads(start["options"]) == ["13 Hz", "17 Hz"]
    assert plain["trial_type"] == "7" and plain["kind"] == "n/a"
    assert plain["value"] == "7"  # an amplifier's code keeps its number
    assert len({r["value"] for r in rows}) == 5 and "7" not in {cue["value"], rest["value"]}
    described = json.loads(open(str(out).replace("_eeg.vhdr", "_events.json")).read())
    assert "marker" in described and "marker_value" in described


def test_the_sidecar_and_the_source_folder(exported):
    _, folder, root, out = exported
    side = json.loads(open(str(out).replace(".vhdr", ".json")).read())
    assert side["SoftwareVersions"].startswith("bcicore ")
    assert json.loads(side["TaskDescription"])["freqs"] == [13.0, 17.0, 21.0]
    assert side["PowerLineFrequency"] == 50
    copy = root / "sourcedata" / "sub-01" / "ses-1" / "eeg" / \
        "sub-01_ses-1_task-ssvepcalibration"
    names = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))
    assert names == sorted(p.relative_to(copy).as_posix() for p in copy.rglob("*"))
    # the exact (double) samples are there for a replay through a saved decoder
    np.testing.assert_array_equal(read_recording(copy).get_data(),
                                  read_recording(folder).get_data())


def test_a_gap_is_a_bad_row_and_a_session_gets_its_task(tmp_path):
    folder = tmp_path / "session"
    _record(folder, {"paradigm": "p300", "kind": "session"}, gap=True)
    out = write_bids(folder, tmp_path / "ds", subject="P3", run=2, sourcedata=False)
    assert out.name == "sub-P3_task-p300session_run-2_eeg.vhdr"
    rows = _events(out)
    assert [(r["trial_type"], r["sample"], r["marker"]) for r in rows] == \
        [("BAD_gap", "1200", "n/a")]  # no marker sent it
    assert not (tmp_path / "ds" / "sourcedata").exists()


def test_a_killed_recording_is_exported_as_far_as_it_was_flushed(tmp_path):
    import shutil

    rng = np.random.default_rng(1)
    x = rng.standard_normal((4, 1280)) * 1e-5
    ts = 10.0 + np.arange(x.shape[1]) / SFREQ
    folder, snapshot = tmp_path / "live", tmp_path / "killed"
    with Recorder(folder, sfreq=SFREQ, ch_names=["a", "b", "c", "d"], segment_length=2.0,
                  flush_interval=3600) as rec:
        rec.write(x[:, :900], ts[:900])
        rec.mark([])
        rec.flush()
        rec.write(x[:, 900:], ts[900:])  # not flushed: what a kill loses
        shutil.copytree(folder, snapshot)  # the folder as a kill leaves it
    (snapshot / ".eeg_001.tmp_raw.fif").write_bytes(b"cut by the kill")
    assert json.loads((snapshot / "recording.json").read_text())["status"] == "recording"
    out = write_bids(snapshot, tmp_path / "ds", subject="02", sourcedata=False)
    raw = mne_bids.read_raw_bids(mne_bids.BIDSPath(subject="02", task="bcicalibration",
                                                   datatype="eeg", root=tmp_path / "ds"),
                                 verbose=False)
    assert out.is_file() and raw.n_times == 900
    np.testing.assert_allclose(raw.get_data(), x[:, :900], rtol=1e-6, atol=1e-12)


def test_a_recording_without_its_first_segment_keeps_its_samples(tmp_path):
    folder = tmp_path / "cut"
    _record(folder, {"paradigm": "ssvep"})
    (folder / "eeg_000_raw.fif").unlink()  # 768 samples (3 s) gone
    out = write_bids(folder, tmp_path / "ds", subject="03", sourcedata=False)
    # onsets and samples from the first sample on file, as BIDS counts them
    assert [(r["sample"], r["marker"]) for r in _events(out)] == \
        [("132", START), ("732", "7")]


def test_marker_fields_never_take_a_bids_column_or_each_others(tmp_path):
    texts = ['{"value":1,"marker_value":2,"HED":"x","stim_file":"f","response_time":"slow",'
             '"description":"d","ch_names":"c","hed_string":"h","a\\tb":3,"a\\\\tb":4}',
             '{"kind":"a\\tb","freq":13}', '{"kind":"","freq":true}', '{"freq":null}']
    types, columns = marker_columns(texts)
    assert types == ["marker", "a\\tb/13Hz", "marker", "marker/rest"]
    named = {k: v[0] for k, v in columns.items()}
    assert named["marker_value"] == 1 and named["marker_value_2"] == 2
    for key in ("HED", "stim_file", "response_time", "description", "ch_names",
                "hed_string"):
        assert f"marker_{key}" in named and key not in named
    assert named["a\\tb"] == 3 and named["a\\tb_2"] == 4  # escaped alike, kept apart
    folder = tmp_path / "fields"
    _record(folder, {"paradigm": "ssvep"}, samples=(100, 356, 612, 900),
            codes=tuple(texts))
    rows = _events(write_bids(folder, tmp_path / "ds", subject="04"))
    assert len(rows) == 4 and None not in rows[0]  # every row as wide as the header
    assert rows[0]["marker_HED"] == "x" and rows[1]["trial_type"] == "a\\tb/13Hz"


@pytest.mark.parametrize("kwargs, argument", [
    ({"subject": "0_1"}, "subject"), ({"subject": ""}, "subject"),
    ({"subject": None}, "subject"), ({"subject": "01", "session": "day 1"}, "session"),
    ({"subject": "01", "run": -1}, "run"), ({"subject": "01", "run": "a"}, "run"),
    ({"subject": "01", "run": "\u0663"}, "run"), ({"subject": "01", "task": "a-b"}, "task"),
    ({"subject": "01", "line_freq": 0}, "line_freq"),
    ({"subject": "01", "line_freq": "50"}, "line_freq"),
    ({"subject": True}, "subject"), ({"subject": "01\n"}, "subject"),
    ({"subject": "01", "session": "1\n"}, "session"),
])
def test_bad_arguments_are_named(exported, tmp_path, kwargs, argument):
    _, folder, _, _ = exported
    with pytest.raises(ValidationError) as err:
        write_bids(folder, tmp_path / "ds", **kwargs)
    assert err.value.argument == argument
    assert not (tmp_path / "ds").exists()  # refused before anything is written


def test_existing_files_need_overwrite_and_a_root_must_be_a_folder(exported, tmp_path):
    _, folder, root, out = exported
    before = out.read_bytes()
    with pytest.raises(ValidationError) as err:
        write_bids(folder, root, subject="01", session="1")
    assert err.value.argument == "overwrite" and out.read_bytes() == before
    again = write_bids(folder, root, subject="01", session="1", line_freq=50,
                       overwrite=True)
    assert again == out and len(_events(out)) == 5
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    with pytest.raises(ValidationError) as err:
        write_bids(folder, blocker / "ds", subject="01")
    assert err.value.argument == "root"


def test_what_is_not_a_recording_is_refused(tmp_path):
    with pytest.raises(DataNotFoundError):
        write_bids(tmp_path, tmp_path / "ds", subject="01")
    (tmp_path / "recording.json").write_text("{}")
    with pytest.raises(DataFormatError) as err:
        write_bids(tmp_path, tmp_path / "ds", subject="01")
    assert "format" in str(err.value)
    assert not (tmp_path / "ds").exists()


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(st.text(max_size=40),
                          st.dictionaries(st.one_of(st.sampled_from(
                              ["kind", "freq", "value", "marker_value", "HED", "hed",
                               "a\tb", "a\\tb", "", " ", "description", "marker"]),
                              st.text(min_size=1, max_size=8)),
                                          st.one_of(st.none(), st.integers(), st.floats(
                                              allow_nan=False), st.text(max_size=8),
                                              st.lists(st.integers(), max_size=3)),
                                          max_size=5).map(json.dumps)),
                max_size=12))
@example(texts=["\r"])  # blank but for a control character: n/a, not an escaped "\\r"
def test_marker_columns_of_any_markers(texts):
    types, columns = marker_columns(texts)
    assert len(types) == len(texts)
    for text, cell in zip(texts, columns["marker"]):
        if not text.strip():
            assert cell == "n/a"  # BIDS has no empty cell
        elif not HOSTILE.search(text):
            assert cell == text  # kept as sent
    assert all(len(v) == len(texts) for v in columns.values())
    assert not {"onset", "duration", "trial_type", "value", "sample"} & set(columns)
    assert all(isinstance(t, str) and t.strip() for t in types)
    assert len({c.lower() for c in columns}) == len(columns)  # no two columns alike
    cells = [*types, *columns, *(v for vs in columns.values() for v in vs)]
    # nothing a marker holds can split a TSV row or cell
    assert not any(isinstance(c, str) and HOSTILE.search(c) for c in cells)


def test_hostile_markers_keep_one_row_each(tmp_path):
    folder = tmp_path / "hostile"
    codes = ["a\tb", "line\nbreak", "   ", '{"kind":"x\\ty","n\\nm":"\\r"}', "\u00e9\u2028"]
    _record(folder, {"paradigm": "ssvep"}, codes=codes)
    out = write_bids(folder, tmp_path / "ds", subject="01")
    rows = _events(out)
    assert [int(r["sample"]) for r in rows] == [100, 356, 612, 900, 1500]
    assert [r["marker"] for r in rows][:2] == ["a\\tb", "line\\nbreak"]
    assert rows[2]["trial_type"] == "n/a" and rows[3]["trial_type"] == "x\\ty"
    # (FIF stores annotation text as Latin-1: the recording itself writes U+2028 as an
    # XML character reference; what it holds is what BIDS gets)
    assert rows[3]["n\\nm"] == "\\r"
    assert rows[4]["marker"] == read_recording(folder).annotations.description[4]


def test_the_task_label_of_a_protocol():
    assert bids_task({"paradigm": "ssvep"}) == "ssvepcalibration"
    assert bids_task({"paradigm": "p300", "kind": "session"}) == "p300session"
    assert bids_task({}) == "bcicalibration"
    assert bids_task({"paradigm": "-_-"}) == "calibration"


def test_the_command_line(exported, tmp_path, capsys):
    _, folder, _, _ = exported
    root = tmp_path / "ds"
    assert main(["bids", str(folder), "--root", str(root), "--subject", "07",
                 "--session", "2", "--line-freq", "60"]) == 0
    out = capsys.readouterr().out.strip()
    assert out.endswith("sub-07_ses-2_task-ssvepcalibration_eeg.vhdr")
    assert os.path.isfile(out)
    assert main(["bids", str(folder), "--root", str(root), "--subject", "07",
                 "--session", "2"]) == 2
    assert "overwrite" in capsys.readouterr().err
    assert main(["bids", str(folder), "--root", str(root), "--subject", "0 7"]) == 2
    assert "subject" in capsys.readouterr().err


def test_overwrite_finds_every_file_of_the_export_first(tmp_path):
    import shutil

    folder, bare = tmp_path / "rec", tmp_path / "bare"
    _record(folder, {"paradigm": "ssvep"})
    _record(bare, {"paradigm": "ssvep"}, samples=(), codes=())  # no marker at all
    root = tmp_path / "ds"
    out = write_bids(folder, root, subject="05")
    eeg = out.parent
    # the EEG folder gone, its row in scans.tsv and the sourcedata copy still there
    shutil.rmtree(eeg)
    with pytest.raises(ValidationError) as err:
        write_bids(folder, root, subject="05")
    assert err.value.argument == "overwrite" and "scans.tsv" in str(err.value)
    assert not eeg.exists()  # refused before anything was written
    shutil.rmtree(root / "sub-05")
    with pytest.raises(ValidationError, match="sourcedata"):
        write_bids(folder, root, subject="05")
    assert not (root / "sub-05").exists()
    # overwrite with a recording without markers: no old events.tsv beside the new EEG
    write_bids(folder, root, subject="05", overwrite=True)
    assert (eeg / "sub-05_task-ssvepcalibration_events.tsv").is_file()
    write_bids(bare, root, subject="05", overwrite=True)
    assert not (eeg / "sub-05_task-ssvepcalibration_events.tsv").exists()
    assert (eeg / "sub-05_task-ssvepcalibration_eeg.vhdr").is_file()


def test_the_copy_never_touches_the_recording(tmp_path):
    folder = tmp_path / "rec"
    _record(folder, {"paradigm": "ssvep"})
    before = sorted(p.name for p in folder.rglob("*"))
    with pytest.raises(ValidationError) as err:  # a root inside the recording
        write_bids(folder, folder / "bids", subject="06")
    assert err.value.argument == "root"
    assert sorted(p.name for p in folder.rglob("*")) == before
    root = tmp_path / "ds"
    write_bids(folder, root, subject="06")
    copy = root / "sourcedata" / "sub-06" / "eeg" / "sub-06_task-ssvepcalibration"
    with pytest.raises(ValidationError) as err:  # the export's own copy as the recording
        write_bids(copy, root, subject="06", overwrite=True)
    assert err.value.argument == "recording" and (copy / "recording.json").is_file()
    # a link where the copy goes: replaced by a copy, what it pointed to left alone
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "keep.txt").write_text("mine")
    import shutil
    shutil.rmtree(copy)
    copy.symlink_to(elsewhere, target_is_directory=True)
    write_bids(folder, root, subject="06", overwrite=True)
    assert not copy.is_symlink() and (copy / "recording.json").is_file()
    assert (elsewhere / "keep.txt").read_text() == "mine"
    copy_names = sorted(p.relative_to(copy).as_posix() for p in copy.rglob("*"))
    assert copy_names == sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))
