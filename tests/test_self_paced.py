"""Self-paced scoring and protocol (bcicore.stream.records, bcicore.evaluation.selfpaced)
without the recordings."""

from __future__ import annotations

import numpy as np
import pytest

import bcicore.plugins as plugins
from bcicore.errors import ValidationError
from bcicore.evaluation.selfpaced import (
    evaluate_session,
    nested_calibration,
    score_streams,
    session_streams,
)
from bcicore.protocols import Decision
from bcicore.simulate.attention import SyntheticSSVEPStream, attention_session
from bcicore.stream.records import DecisionRecord, SelfPacedScore, TrialLayout, score_selections

FREQS = (13.0, 17.0, 21.0)


def _layout():
    # rest at 0 and 6.5 s, then 13, 17, 21 Hz trials every 6.5 s
    return TrialLayout([0.0, 6.5, 13.0, 19.5, 26.0], [0.0, 0.0, 13.0, 17.0, 21.0], 5.0)


def test_score_counts_first_selection_in_window_false_selections_and_unscored():
    times = [2.0,    # false (rest trial 1)
             6.0,    # pause after rest: unscored
             13.5,   # inside the 13 Hz trial but before cue + grace: not scored
             15.0,   # first in window, right (latency 2.0)
             16.0,   # a repeat: extra
             21.0,   # 17 Hz trial, wrong
             22.0,   # its second selection: extra, does not rescue the trial
             40.0]   # after the end: unscored
    labels = [13.0, 13.0, 17.0, 13.0, 13.0, 21.0, 17.0, 13.0]
    s = score_selections(times, labels, _layout(), grace=1.0)
    assert (s.n_target, s.n_correct, s.n_wrong, s.n_missed) == (3, 1, 1, 1)
    assert s.latencies == (2.0,)
    assert s.n_false == 1 and s.rest_seconds == 10.0 and s.false_per_min == 6.0
    assert s.n_extra == 2
    assert s.n_unscored == 2  # 6.0 and 40.0; 13.5 lies inside a trial
    assert s.n_wrong_previous == 0  # 21 Hz in the 17 Hz trial: not the previous (13 Hz)
    again = score_selections([20.6], [13.0], _layout(), grace=1.0)
    assert again.n_wrong == 1 and again.n_wrong_previous == 1
    assert s.target_success == pytest.approx(1 / 3)
    assert s.median_latency == 2.0


def test_score_window_edges_are_inclusive():
    lay = TrialLayout([0.0, 10.0], [17.0, 0.0], 5.0)
    s = score_selections([1.0, 10.0, 15.0], [17.0, 13.0, 13.0], lay, grace=1.0)
    assert s.n_correct == 1 and s.latencies == (1.0,)
    assert s.n_false == 2


def test_scores_add_up_over_streams():
    a = score_selections([15.0], [13.0], _layout(), 1.0)
    b = score_selections([], [], _layout(), 1.0)
    total = a + b
    assert total.n_target == 6 and total.n_correct == 1 and total.rest_seconds == 20.0
    assert SelfPacedScore().target_success != SelfPacedScore().target_success  # NaN


def test_layout_and_score_bad_input_named():
    with pytest.raises(ValidationError, match="labels"):
        TrialLayout([0.0, 1.0], [0.0])
    with pytest.raises(ValidationError, match="cues"):
        TrialLayout([1.0, 0.5], [0.0, 13.0])
    with pytest.raises(ValidationError, match="duration"):
        TrialLayout([0.0], [0.0], duration=0.0)
    with pytest.raises(ValidationError, match="grace"):
        score_selections([], [], _layout(), grace=5.0)
    with pytest.raises(ValidationError, match="labels"):
        score_selections([1.0, 2.0], [13.0], _layout(), grace=1.0)


def test_decision_record_round_trip():
    decisions = [Decision(None, np.array([0.7, 0.1, 0.1, 0.1]), 0.25, True),
                 Decision(13.0, np.array([0.1, 0.7, 0.1, 0.1]), 0.5, False)]
    rec = DecisionRecord.from_decisions(decisions, [0.0, 13.0, 17.0, 21.0])
    assert len(rec) == 2 and np.isnan(rec.labels[0]) and rec.labels[1] == 13.0
    back = rec.decisions()
    assert [d.label for d in back] == [None, 13.0]
    assert [d.confident for d in back] == [True, False]
    np.testing.assert_array_equal(back[1].scores, decisions[1].scores)
    with pytest.raises(ValidationError, match="scores"):
        DecisionRecord(rec.times, rec.scores[:, :3], rec.labels, rec.confident, rec.classes)


def _sessions(snr=0.6, n_per_class=4, seed=0):
    stream = SyntheticSSVEPStream(FREQS, snr=snr, random_state=seed)
    return [attention_session(stream, n_per_class=n_per_class, session=k + 1,
                              random_state=seed + 10 + k) for k in range(2)]


def _detector():
    # the self-paced configuration: the evidence policy accumulates, not the detector
    return plugins.create("detector", "ssvep-cca-lr", sfreq=256.0, freqs=FREQS, window=2.0,
                          accumulate=False)


def test_nested_calibration_covers_every_trial_with_out_of_fold_decisions():
    session = _sessions()[0]
    [(rec, layout)] = nested_calibration(_detector, [session], n_folds=2)
    assert rec.times[0] >= layout.cues[0] and np.all(np.diff(rec.times) > 0)
    # decisions every hop from the first cue to the end of the last trial
    span = rec.times[-1] - layout.cues[0]
    assert abs(len(rec) - span / 0.25) < 2 * len(layout.cues)
    # out-of-fold posteriors still carry the attended class inside target trials
    hits = []
    # rest is None in classes_, 0.0 (rest_label) among the cued labels
    cued = np.array([layout.rest_label if c is None else c for c in rec.classes])
    for cue, label in zip(layout.cues, layout.labels):
        inside = (rec.times > cue + 3.0) & (rec.times <= cue + 5.0)
        hits += list(cued[rec.scores[inside].argmax(axis=1)] == label)
    assert np.mean(hits) > 0.8
    with pytest.raises(ValidationError, match="n_folds"):
        nested_calibration(_detector, [session], n_folds=5)  # 4 trials per class


def test_evaluate_session_on_clear_synthetic_ssvep_reaches_high_success():
    train, test = _sessions(snr=0.8)
    res = evaluate_session(_detector, lambda: plugins.create("selection", "evidence"),
                           [train], test, n_folds=2, curve=(0.7, 0.99))
    assert res.score.n_target == 12
    assert res.score.target_success >= 0.75
    assert res.score.false_per_min <= 3.0
    assert set(res.operating_point) == {"alpha", "hazard", "threshold", "release"}
    assert [v for v, _ in res.curve] == [0.7, 0.99]


def test_an_accumulating_detector_under_the_evidence_policy_is_refused():
    # the policy sums the posteriors: refused before any stream is computed
    train, test = _sessions()

    def accumulating():
        return plugins.create("detector", "ssvep-cca-lr", sfreq=256.0, freqs=FREQS,
                              window=2.0)

    with pytest.raises(ValidationError, match="detector.*accumulate=False"):
        evaluate_session(accumulating, lambda: plugins.create("selection", "evidence"),
                         [train], test)
    # streams computed apart and scored later: refused when scored
    streams = session_streams(accumulating, [train], test, n_folds=2)
    assert streams.accumulates_evidence
    with pytest.raises(ValidationError, match="detector.*accumulate=False"):
        score_streams(streams, lambda: plugins.create("selection", "evidence"))
    # the dwell policy counts confident decisions, it does not sum them: allowed
    evaluate_session(accumulating, lambda: plugins.create("selection", "dwell"),
                     [train], test, n_folds=2)


def test_a_recording_without_rest_trials_is_named():
    train, test = _sessions()
    no_rest = attention_session(SyntheticSSVEPStream(FREQS, snr=0.6, random_state=1),
                                n_per_class=4, rest=False, random_state=2)
    no_rest.subject = 12
    with pytest.raises(ValidationError, match="subject12 session 1"):
        evaluate_session(_detector, lambda: plugins.create("selection", "dwell"),
                         [train], no_rest)


def _write_exo_subject(root, subject, sessions, rest=True):
    """ssvep-exo-style files (raw .fif + events) of synthetic sessions."""
    import mne

    folder = root / f"subject{subject:02d}"
    folder.mkdir(parents=True)
    code = {0.0: 1, 13.0: 2, 21.0: 3, 17.0: 4}
    for k, s in enumerate(sessions, start=1):
        s.raw.save(folder / f"session{k}_raw.fif", verbose="error")
        events = np.stack([s.onsets, np.zeros_like(s.onsets),
                           [code[float(f)] for f in s.freqs]], axis=1)
        mne.write_events(folder / f"session{k}-eve.fif", events, verbose="error")


def test_every_subject_folder_present_loads_and_one_without_rest_is_named(tmp_path):
    from bcicore.io.datasets import exo_subjects, load_ssvep_exo

    root = tmp_path / "ssvep-exo"
    _write_exo_subject(root, 12, _sessions(n_per_class=2))
    stream = SyntheticSSVEPStream(FREQS, snr=0.6, random_state=4)
    _write_exo_subject(root, 11, [attention_session(stream, n_per_class=2, rest=False,
                                                    session=k, random_state=k)
                                  for k in (1, 2)])
    assert exo_subjects(root) == [11, 12]
    sessions = load_ssvep_exo(12, path=root)
    assert [s.session for s in sessions] == [1, 2] and sessions[0].subject == 12
    assert sorted(set(sessions[0].freqs.tolist())) == [0.0, 13.0, 17.0, 21.0]
    no_rest = load_ssvep_exo(11, path=root)
    with pytest.raises(ValidationError, match="subject11 session"):
        evaluate_session(_detector, lambda: plugins.create("selection", "dwell"),
                         no_rest[:1], no_rest[1])


def test_subjects_with_one_session_are_named_and_left_out(tmp_path):
    from bcicore.io.datasets import load_ssvep_exo_subjects

    root = tmp_path / "ssvep-exo"
    _write_exo_subject(root, 9, _sessions(n_per_class=2))  # two sessions
    _write_exo_subject(root, 10, _sessions(n_per_class=2)[:1])  # one session
    three = _sessions(n_per_class=2) + _sessions(n_per_class=2)[:1]
    _write_exo_subject(root, 12, three)
    kept, skipped = load_ssvep_exo_subjects(path=root)
    assert list(kept) == [9, 12] and [len(v) for v in kept.values()] == [2, 3]
    assert list(skipped) == [10] and "1 usable session" in skipped[10]
    kept, skipped = load_ssvep_exo_subjects([12, 10], path=root, min_sessions=3)
    assert list(kept) == [12] and list(skipped) == [10]
    for bad in (0, -1, 1.5, "2", True):
        with pytest.raises(ValidationError, match="min_sessions"):
            load_ssvep_exo_subjects(path=root, min_sessions=bad)
    with pytest.raises(ValidationError, match="subjects"):
        load_ssvep_exo_subjects([], path=root)
    with pytest.raises(ValidationError, match="2 usable sessions") as e:
        load_ssvep_exo_subjects([10], path=root)  # nobody left to evaluate
    assert "1 usable session" in str(e.value)


def test_a_missing_subject_is_an_error_not_a_synthetic_run(tmp_path):
    # the recordings are there but the subject is not: the example must not fall back to
    # synthetic data (that fallback is for a machine without the recordings)
    import os
    import subprocess
    import sys
    from pathlib import Path

    _write_exo_subject(tmp_path / "ssvep-exo", 9, _sessions(n_per_class=2))
    example = Path(__file__).resolve().parents[1] / "examples" / "self_paced_ssvep.py"
    env = {**os.environ, "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1"}
    run = subprocess.run([sys.executable, str(example), "--data", str(tmp_path),
                          "--subjects", "13", "--out", str(tmp_path / "figs")],
                         env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode != 0
    assert "subject13" in run.stderr and "[9]" in run.stderr
    assert "synthetic" not in run.stdout


def test_example_runs_without_data_and_writes_json_and_figures(tmp_path):
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "examples" / "self_paced_ssvep.py"
    env = {**os.environ, "BCICORE_DATA": str(tmp_path), "MPLBACKEND": "Agg",
           "OMP_NUM_THREADS": "1"}
    out = tmp_path / "figs"
    result = subprocess.run(
        [sys.executable, str(example), "--subjects", "1", "--n-folds", "2", "--out", str(out),
         "--json", str(tmp_path / "r.json")],
        env=env, capture_output=True, text=True, timeout=900, check=True)
    assert "synthetic" in result.stdout
    r = json.loads((tmp_path / "r.json").read_text())
    for key in ("per_subject", "target_success", "median_latency_s", "false_per_min"):
        assert key in r
    assert r["source"] == "synthetic" and r["per_subject"]["1"]["n_target"] == 48
    assert 0.0 <= r["target_success"] <= 1.0 and r["baseline"]["policy"] == "dwell"
    assert len(r["curve"]["values"]) == len(r["curve"]["target_success"])
    for name in ("trade_off.png", "per_subject.png"):
        assert (out / name).stat().st_size > 10_000
