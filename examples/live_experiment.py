# %% [markdown]
# # A live experiment with virtual subjects: calibrate, then Study I live, then day 2
#
# Every subject runs the commands a lab runs, as child processes, in wall-clock time:
# `bcicore virtual-subject` (the person and the amplifier, its SNR drawn from the Study I
# accuracy distribution: `bcicore.simulate.stream_users.StreamUsers`), `bcicore
# calibrate` (cued trials on the page, recorded, fitted, saved), `bcicore session` day 1
# (train a route by steering, then run it as a skill) and day 2 (the same store: the skill
# again), each page in headless Chromium, EEG and markers over LSL on loopback, the skill
# store in SQLite. Then the same users (seeds, SNRs) run the in-memory Study I
# (`bcicore_robot.studies.study1_user` with a stream-driven selector, one training
# and one hierarchical trial) and the two are compared.
#
# Usage: `python examples/live_experiment.py --paradigm ssvep --subjects 3 --seed 0
# --json results/live_experiment.json`.
#
# Writes `paradigm`, `subjects`, `success_rate`, `selections` (per trial: mean,
# median, ci95), `false_per_min_watching`, `calibration_accuracy`, `online_accuracy`,
# `latency_ms` (`sample_to_command`, `command_to_paint`: p50, p99),
# `replay_matches_live`, `agrees_with_simulation` and the per-subject rows. With
# `--paradigm p300`: the P300 calibration and one run of the Fig. 4 task (below), and
# `latency_ms.epoch_to_command` beside `sample_to_command`.

# %%
from __future__ import annotations

import argparse
import bisect
import functools
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from bcicore.live.processes import page_address, start_command, stop_command


def _phase(browser, argv: list[str], vs_argv: list[str], folder: Path, name: str,
           timeout: float) -> int:
    """One command with its virtual subject and its page in the browser."""
    url_file = folder / f"{name}.url"
    subject = start_command([*vs_argv, "--url-file", str(url_file), "--log",
                             str(folder / f"{name}-attention.jsonl")], folder / f"{name}-vs.log")
    try:
        proc = start_command([*argv, "--url-file", str(url_file), "--port", "0"],
                             folder / f"{name}.log")
        page = browser.new_page(page_address(url_file, proc))
        try:
            return proc.wait(timeout)
        finally:
            page.close()
            stop_command(proc)
    finally:
        stop_command(subject)


def _attention(path: Path, key: str = "hz") -> tuple[np.ndarray, list]:
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return np.array([r["t"] for r in rows]), [r.get(key) for r in rows]


def _score_selections(folder: Path, attention: Path, lag: float = 1.0) -> dict[str, Any]:
    """Selections against what the subject attended ``lag`` s before the deciding sample
    (the window's centre of mass); minutes attending nothing (watching or the pauses)."""
    from bcicore.stream.recording import read_events

    times, hz = _attention(attention)
    sel = read_events(folder / "recording", "selections")
    n_ok = n_false = n_target = 0
    for e in sel:
        t = float(e["time"]) - lag
        i = int(np.searchsorted(times, t, side="right")) - 1
        want = hz[i] if i >= 0 else None
        if want is None:
            n_false += 1
        else:
            n_target += 1
            n_ok += abs(float(e["payload"]["label"]) - float(want)) < 1e-6
    dec = read_events(folder / "recording", "decisions")
    t0, t1 = float(dec[0]["time"]), float(dec[-1]["time"])
    edges = np.clip(np.append(times, t1), t0, t1)
    watch = sum(edges[k + 1] - edges[k] for k in range(len(hz)) if hz[k] is None)
    return {"n_target": n_target, "n_correct": n_ok, "n_false": n_false,
            "watch_min": watch / 60.0}


def task_selections(folder: Path) -> list[int]:
    """Per trial of a session folder, the selections made until its task was done: the
    in-memory Study I's ``selections`` (the Save and Yes after the robot stood in the goal,
    or a misread Continue there, are not the task's). From the recorded events: a task is
    done by the first ``skill_done``, or the first ``stop`` after which the robot stands
    in the goal (the next pose); a trial without one (a timeout) counts all its own."""
    from bcicore.stream.recording import read_events

    rec = folder / "recording"
    sel = [float(e["wall"]) for e in read_events(rec, "selections")]
    commands = [(float(e["wall"]), e["payload"]["data"]["name"])
                for e in read_events(rec, "commands")]
    poses = [(float(e["wall"]), e["payload"]) for e in read_events(rec, "poses")]
    pose_walls = [w for w, _ in poses]
    counts, start = [], -math.inf
    for trial in read_events(rec, "trials"):
        end = float(trial["wall"])
        done = end
        for wall, name in commands:
            if not start < wall <= end:
                continue
            i = bisect.bisect_right(pose_walls, wall)
            if name == "skill_done" or (name == "stop" and i < len(poses) and poses[i][1][
                    "at_goal"] and not poses[i][1]["walking"]):
                done = wall
                break
        counts.append(sum(start < w <= done for w in sel))
        start = end
    return counts


def _with_task_selections(session: dict[str, Any], folder: Path) -> dict[str, Any]:
    """The session's trials with ``task_selections`` (:func:`task_selections`)."""
    counts = task_selections(folder)
    trials = session.get("trials", [])
    if len(counts) == len(trials):
        for trial, n in zip(trials, counts, strict=True):
            trial["task_selections"] = n
    return session


def _ci(values, n_boot: int = 2000, seed: int = 0) -> list[float] | None:
    """Bootstrap 95 % interval of the mean (None for fewer than two values)."""
    v = np.asarray(values, dtype=float)
    if v.size < 2:
        return None
    rng = np.random.default_rng(seed)
    means = rng.choice(v, (n_boot, v.size)).mean(axis=1)
    return [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))]


def _pct(values) -> dict[str, float | None]:
    v = np.asarray([x for x in values if x == x], dtype=float)
    return ({"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99)),
             "n": int(v.size)} if v.size else {"p50": None, "p99": None, "n": 0})


def run_subject(browser, seed: int, snr: float, folder: Path, args) -> dict[str, Any]:
    folder.mkdir(parents=True, exist_ok=True)
    stream = f"vs-{os.getpid()}-{seed}"
    vs = ["virtual-subject", "--snr", f"{snr:.6f}", "--seed", str(seed), "--name", stream]
    cal = folder / "calibration"
    rc = _phase(browser, ["calibrate", "--stream", stream, "--out", str(cal),
                          "--trials-per-class", str(args.trials_per_class),
                          "--duration", str(args.duration), "--pause", str(args.pause),
                          "--folds", str(min(4, args.trials_per_class)),
                          "--stall-timeout", "10",
                          "--marker-name", f"{stream}-cal"],
                vs, folder, "calibrate", 1800)
    row: dict[str, Any] = {"seed": seed, "snr": snr, "calibrate_rc": rc}
    if rc != 0:
        return row
    row["calibration"] = json.loads((cal / "calibration.json").read_text())
    # the user expects its calibration's latency (up to the session's 0.25-s step) until
    # it has learned its own, as the in-memory user of the comparison does
    expected = row["calibration"].get("expected_latency_s") or 4.0
    selection_time = math.ceil(float(expected) / 0.25 - 1e-9) * 0.25
    store = folder / "skills.db"
    for day, n_trials in ((1, 2), (2, 1)):
        out = folder / f"day{day}"
        rc = _phase(browser, ["session", "--stream", stream, "--decoder", str(cal / "decoder"),
                              "--out", str(out), "--store", str(store),
                              "--trials", str(n_trials), "--duration", str(args.max_session),
                              "--marker-name", f"{stream}-d{day}", "--replay-check",
                              "--seed", str(seed),
                              "--max-trial-time", str(args.max_trial_time)],
                    [*vs, "--task", "session", "--selection-time", f"{selection_time:g}"],
                    folder, f"day{day}", args.max_session + 600)
        day_row: dict[str, Any] = {"rc": rc}
        if rc == 0:
            day_row["session"] = _with_task_selections(
                json.loads((out / "session.json").read_text()), out)
            day_row["scored"] = _score_selections(out, folder / f"day{day}-attention.jsonl")
        row[f"day{day}"] = day_row
    return row


# %% [markdown]
# ## P300: calibrate on the page, then the Fig. 4 task live
#
# The subject's selection accuracy is drawn from the same Study I distribution as the
# SSVEP subjects' and turned into a P300 SNR
# (:func:`bcicore.simulate.p300_stream.snr_for_selection_accuracy`, clipped to its
# measured range). `bcicore calibrate --paradigm p300` (cued cells, `--sequences` of
# `--repetitions`), then `bcicore session --paradigm p300 --trials 1`: one run of the
# seed's Fig. 4 task on the 4x4 grid, the robot walking, speaking and gesturing. The
# in-memory counterpart is `bcicore_robot.grid_setup.build_session` with the same SNR,
# seed, calibration, classifier and repetitions, and the live rule for an unconfident
# decision: the cells flash again (`unconfident="repeat"`), nothing is selected.

# %%
def p300_snr(accuracy: float) -> float:
    from bcicore.simulate.p300_stream import SNR_ACCURACY_TABLE, snr_for_selection_accuracy

    accs = [row[1] for row in SNR_ACCURACY_TABLE]
    return snr_for_selection_accuracy(min(max(accuracy, accs[0]), accs[-1]))


def _score_p300(folder: Path, attention: Path, lag: float = 1.0) -> dict[str, Any]:
    """The session's commands against the task (each judged by the world against what
    the task wanted next) and the minutes the subject attended no cell (task done)."""
    from bcicore.stream.recording import read_events

    commands = [e["payload"]["data"] for e in read_events(folder / "recording", "commands")]
    times, cells = _attention(attention, key="cell")
    sel = read_events(folder / "recording", "selections")
    n_false = 0
    for e in sel:
        i = int(np.searchsorted(times, float(e["time"]) - lag, side="right")) - 1
        n_false += i < 0 or cells[i] is None
    dec = read_events(folder / "recording", "decisions")
    t0, t1 = float(dec[0]["time"]), float(dec[-1]["time"])
    edges = np.clip(np.append(times, t1), t0, t1)
    watch = sum(edges[k + 1] - edges[k] for k in range(len(cells)) if cells[k] is None)
    accepted = [c for c in commands if c.get("accepted")]
    return {"n_target": len(commands) - n_false, "n_false": n_false,
            "n_correct": sum(bool(c.get("correct")) for c in commands),
            "n_accepted": len(accepted),
            "n_accepted_correct": sum(bool(c.get("correct")) for c in accepted),
            "watch_min": watch / 60.0}


def run_subject_p300(browser, seed: int, snr: float, folder: Path, args) -> dict[str, Any]:
    folder.mkdir(parents=True, exist_ok=True)
    stream = f"vs-{os.getpid()}-{seed}"
    # the subject's EEG is published --subject-latency s behind its time stamps so that
    # every flash marker is in before the samples of its ERP are drawn (a marker later
    # than that loses the ERP before it: a busy machine delays the page's onsets)
    vs = ["virtual-subject", "--paradigm", "p300", "--snr", f"{snr:.6f}", "--seed",
          str(seed), "--name", stream, "--latency", f"{args.subject_latency:g}"]
    cal = folder / "calibration"
    rc = _phase(browser, ["calibrate", "--paradigm", "p300", "--stream", stream, "--out",
                          str(cal), "--sequences", str(args.sequences), "--repetitions",
                          str(args.repetitions), "--folds", str(min(4, args.sequences)),
                          "--stall-timeout", "10", "--marker-name", f"{stream}-cal"],
                [*vs, "--markers", f"{stream}-cal"], folder, "calibrate", 1800)
    row: dict[str, Any] = {"seed": seed, "snr": snr, "calibrate_rc": rc}
    if rc != 0:
        return row
    row["calibration"] = json.loads((cal / "calibration.json").read_text())
    out = folder / "day1"
    rc = _phase(browser, ["session", "--paradigm", "p300", "--stream", stream, "--decoder",
                          str(cal / "decoder"), "--out", str(out), "--store",
                          str(folder / "gestures.db"), "--trials", "1", "--duration",
                          str(args.max_session), "--marker-name", f"{stream}-ses",
                          "--replay-check", "--seed", str(seed),
                          "--max-trial-time", str(args.max_trial_time)],
                [*vs, "--markers", f"{stream}-ses", "--task", "session"], folder, "day1",
                args.max_session + 600)
    day: dict[str, Any] = {"rc": rc}
    if rc == 0:
        day["session"] = json.loads((out / "session.json").read_text())
        day["scored"] = _score_p300(out, folder / "day1-attention.jsonl")
    row["day1"] = day
    return row


def simulate_subject_p300(seed: int, snr: float, max_trial_time: float,
                          protocol: dict[str, Any]) -> list[dict[str, Any]]:
    """The same user (seed, SNR) in the in-memory grid session, calibrated and decoded
    as live: ``protocol``'s sequences and repetitions, the classifier ``bcicore
    calibrate --paradigm p300`` fits by default, the calibration's repetitions online."""
    from bcicore.live.fitting_p300 import DEFAULT_CARRY, DEFAULT_CLASSIFIER
    from bcicore_robot.grid_setup import build_session, learn_gestures
    from bcicore_robot.grid_user import FIG4_TASK

    library = learn_gestures(":memory:", random_state=seed)
    reps = int(protocol["repetitions"])
    session, _ = build_session(FIG4_TASK, eeg="synthetic", snr=snr, gestures=library,
                               random_state=seed, classifier=DEFAULT_CLASSIFIER,
                               max_time=max_trial_time, unconfident="repeat",
                               settings={"n_calibration": int(protocol["sequences"]),
                                         "carry": DEFAULT_CARRY,
                                         "calibration_repetitions": reps,
                                         "n_repetitions": reps})
    res = session.run()
    return [{"success": bool(res.completed), "selections": int(res.selections),
             "accuracy": float(res.accuracy), "time_s": float(res.time_s)}]


def collect_subject(folder: Path, seed: int, snr: float, p300: bool = False
                    ) -> dict[str, Any]:
    """The row of a subject from its folders (a run cut short keeps its finished days)."""
    score = _score_p300 if p300 else _score_selections
    row: dict[str, Any] = {"seed": seed, "snr": snr}
    cal = folder / "calibration" / "calibration.json"
    if not cal.is_file():
        return row
    row["calibration"] = json.loads(cal.read_text())
    for day in ("day1", "day2"):
        out = folder / day / "session.json"
        if out.is_file():
            session = json.loads(out.read_text())
            if not p300:
                session = _with_task_selections(session, folder / day)
            row[day] = {"rc": 0, "session": session,
                        "scored": score(folder / day, folder / f"{day}-attention.jsonl")}
    return row


def simulate_subject(seed: int, max_trial_time: float, protocol: dict[str, float]
                     ) -> list[dict[str, Any]]:
    """The same user in the in-memory Study I: one training and one skill trial, with
    what the live subject had: its calibration protocol (``protocol``: trials per class,
    seconds of a trial and of its pause), the decoder ``bcicore calibrate`` fits by
    default, and two-option screens on the first two stimuli (as the page shows them)."""
    from bcicore.live.fitting import DEFAULT_DETECTOR, DEFAULT_DETECTOR_PARAMS
    from bcicore.simulate.stream_users import StreamUsers
    from bcicore_robot.studies import study1_user

    users = StreamUsers(detector=(DEFAULT_DETECTOR, DEFAULT_DETECTOR_PARAMS), screens="first",
                        calibration={"n_per_class": int(protocol["trials_per_class"]),
                                     "duration": float(protocol["duration"]),
                                     "pause": float(protocol["pause"])})
    # user `seed` is the same draw (accuracy, SNR) as live
    res = study1_user(seed, n_train=1, n_test=1, max_trial_time=max_trial_time,
                      make_selector=users)
    return [*res["train"], *res["hierarchical"]]


def _trials_of(row: dict[str, Any]) -> list[dict[str, Any]]:
    """Every task run of the subject, its ``selections`` as the in-memory one counts them:
    until the task was done (SSVEP, ``task_selections``), a P300 run's commands."""
    return [{**t, "all_selections": t.get("selections"),
             "selections": t.get("task_selections", t.get("selections", t.get("commands")))}
            for day in ("day1", "day2")
            for t in row.get(day, {}).get("session", {}).get("trials", [])]


def summarize(rows: list[dict[str, Any]], sims: list[list[dict[str, Any]]],
              paradigm: str) -> dict[str, Any]:
    trials = [t for r in rows for t in _trials_of(r)]
    success = [bool(t["success"]) for t in trials]
    sel = [t["selections"] for t in trials if t.get("selections") is not None]
    sel_all = [t["all_selections"] for t in trials if t.get("all_selections") is not None]
    scored = [r[d]["scored"] for r in rows for d in ("day1", "day2")
              if r.get(d, {}).get("scored")]
    n_target = sum(s["n_target"] for s in scored)
    n_false = sum(s["n_false"] for s in scored)
    watch = sum(s["watch_min"] for s in scored)
    s2c = [v for r in rows for d in ("day1", "day2")
           for v in r.get(d, {}).get("session", {}).get("sample_to_command_ms", [])]
    c2p = [v for r in rows for d in ("day1", "day2")
           for v in r.get(d, {}).get("session", {}).get("command_to_paint_ms", [])]
    e2c = [v for r in rows for d in ("day1", "day2")
           for v in r.get(d, {}).get("session", {}).get("epoch_to_command_ms", [])]
    replays = [r[d]["session"].get("replay", {}).get("matches", False) for r in rows
               for d in ("day1", "day2") if r.get(d, {}).get("session")]
    sim_trials = [t for s in sims for t in s]
    sim_success = [bool(t["success"]) for t in sim_trials]
    sim_sel = [t["selections"] for t in sim_trials]
    live_ci, sim_ci = _ci(success), _ci(sim_success)
    live_sel_ci, sim_sel_ci = _ci(sel), _ci(sim_sel)

    def overlap(a, b) -> bool:
        return a is not None and b is not None and a[0] <= b[1] and b[0] <= a[1]

    key = "cv_accuracy" if paradigm == "ssvep" else "cv_auc"
    cal = [r["calibration"][key] for r in rows if "calibration" in r]
    latency = {"sample_to_command": _pct(s2c), "command_to_paint": _pct(c2p)}
    if paradigm == "p300":  # from the epoch's last sample: + lookahead + amplifier delay
        latency["epoch_to_command"] = _pct(e2c)
        n_ok = sum(s["n_accepted_correct"] for s in scored)
        n_acc = sum(s["n_accepted"] for s in scored)
    return {
        "paradigm": paradigm, "subjects": len(rows),
        "trials": len(trials),
        "success_rate": float(np.mean(success)) if success else None,
        "success_ci95": live_ci,
        "selections": {"mean": float(np.mean(sel)) if sel else None,
                       "median": float(np.median(sel)) if sel else None, "ci95": live_sel_ci,
                       # with those made after the task was done (Save, Yes, a misread
                       # Continue in the goal): what the session's trial records count
                       "with_post_task_mean": float(np.mean(sel_all)) if sel_all else None},
        "false_per_min_watching": n_false / watch if watch > 0 else None,
        "calibration_accuracy": float(np.mean(cal)) if cal else None,
        "online_accuracy": (sum(s["n_correct"] for s in scored) / n_target
                            if n_target else None),
        "calibration_metric": key,
        **({"online_accuracy_carried_out": n_ok / n_acc if n_acc else None}
           if paradigm == "p300" else {}),
        "latency_ms": latency,
        "replay_matches_live": bool(replays) and all(replays),
        "simulation": {"trials": len(sim_trials),
                       "success_rate": float(np.mean(sim_success)) if sim_success else None,
                       "success_ci95": sim_ci,
                       "selections_mean": float(np.mean(sim_sel)) if sim_sel else None,
                       "selections_ci95": sim_sel_ci},
        "agrees_with_simulation": overlap(live_ci, sim_ci) and overlap(live_sel_ci,
                                                                       sim_sel_ci),
        "rows": rows,
    }


def simulate_user(seed: int, p300: bool, max_trial_time: float,
                  protocol: dict[str, Any]) -> list[dict[str, Any]]:
    """The in-memory counterpart of one live subject (either paradigm)."""
    if p300:
        from bcicore.simulate.stream_users import StreamUsers

        snr = p300_snr(StreamUsers().draw(seed)[0])  # as the live subject's
        return simulate_subject_p300(seed, snr, max_trial_time, protocol)
    return simulate_subject(seed, max_trial_time, protocol)


def simulate_rows(rows: list[dict[str, Any]], simulate: Any, n_jobs: int
                  ) -> list[list[dict[str, Any]]]:
    """Each row's simulation: the one it kept, else run (``n_jobs`` processes)."""
    todo = [r["seed"] for r in rows if not r.get("simulation")]
    done: dict[int, Any] = {}
    if n_jobs > 1 and len(todo) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(n_jobs) as pool:
            done = dict(zip(todo, pool.map(simulate, todo), strict=True))
    else:
        done = {seed: simulate(seed) for seed in todo}
    return [r.get("simulation") or done[r["seed"]] for r in rows]


class _Nothing:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> None:
        return None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="A live experiment with virtual subjects: calibrate, "
                                "then Study I live, then day 2 (bcicore virtual-subject, "
                                "calibrate and session as child processes).",
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--paradigm", choices=("ssvep", "p300"), default="ssvep",
                   help="ssvep: calibrate, Study I day 1 and day 2; p300: calibrate, "
                        "the Fig. 4 task")
    p.add_argument("--subjects", type=int, default=3, help="virtual subjects")
    p.add_argument("--seed", type=int, default=0, help="first subject's seed")
    p.add_argument("--json", default=None, help="write the results here")
    p.add_argument("--workdir", default=None, help="keep every subject's folders here")
    p.add_argument("--trials-per-class", type=int, default=8,
                   help="calibration trials per class (rest included)")
    p.add_argument("--duration", type=float, default=5.0, help="calibration flicker (s)")
    p.add_argument("--pause", type=float, default=3.0, help="calibration pause (s)")
    p.add_argument("--sequences", type=int, default=5,
                   help="p300: calibration sequences (cued cells)")
    p.add_argument("--repetitions", type=int, default=3,
                   help="p300: repetitions of every row and column flash in a sequence")
    p.add_argument("--subject-latency", type=float, default=1.0,
                   help="p300: seconds the virtual subject publishes its EEG behind its "
                        "time stamps (its flash markers must arrive before)")
    p.add_argument("--max-session", type=float, default=900.0,
                   help="longest session (s of wall clock)")
    p.add_argument("--max-trial-time", type=float, default=300.0,
                   help="a trial not done after this many seconds fails")
    p.add_argument("--n-jobs", type=int, default=1,
                   help="processes for the simulations of --collect and --merge")
    p.add_argument("--no-simulation", action="store_true",
                   help="skip the in-memory Study I of the same users")
    p.add_argument("--collect", nargs="+", default=None, metavar="DIR",
                   help="summarize the subject-SEED folders under these work folders "
                        "(runs cut short: finished days count) and the rows of these "
                        "results JSON files instead of running subjects")
    p.add_argument("--merge", nargs="+", default=None, metavar="JSON",
                   help="summarize the subjects of these earlier runs together (their "
                        "simulations are run again) instead of running subjects")
    args = p.parse_args(argv)
    import tempfile

    from bcicore.app.browser import Browser
    from bcicore.simulate.stream_users import StreamUsers

    users = StreamUsers()
    p300 = args.paradigm == "p300"
    protocol: dict[str, Any] = (
        {"paradigm": "p300", "sequences": args.sequences, "repetitions": args.repetitions,
         "task": "fig4", "day1_trials": 1, "subject_latency": args.subject_latency,
         "max_trial_time": args.max_trial_time}
        if p300 else {"trials_per_class": args.trials_per_class, "duration": args.duration,
                      "pause": args.pause, "day1_trials": 2, "day2_trials": 1})

    def draw(seed: int) -> tuple[float, float]:
        acc, snr = users.draw(seed)
        return (acc, p300_snr(acc)) if p300 else (acc, snr)

    def simulate(seed: int) -> list[dict[str, Any]]:
        return simulate_user(seed, p300, args.max_trial_time, protocol)
    work = Path(args.workdir or tempfile.mkdtemp(prefix="bcicore-live-"))
    rows, sims = [], []
    t0 = time.monotonic()
    if args.collect:
        rows = []
        for top in args.collect:
            if top.endswith(".json"):  # an earlier run's results: its subjects' rows
                rows += json.loads(Path(top).read_text())["rows"]
                continue
            for sub in sorted(Path(top).glob("subject-*")):
                seed = int(sub.name.split("-")[1])
                row = collect_subject(sub, seed, draw(seed)[1], p300)
                if "day1" in row:
                    row["accuracy_drawn"] = users.draw(seed)[0]
                    rows.append(row)
        seen: set[int] = set()  # a subject once, from the first source that has it
        rows = [r for r in rows if not (r["seed"] in seen or seen.add(r["seed"]))]
        rows.sort(key=lambda r: r["seed"])
        args.merge = [str(top) for top in args.collect]
        sims = [] if args.no_simulation else simulate_rows(
            rows, functools.partial(simulate_user, p300=p300,
                                    max_trial_time=args.max_trial_time, protocol=protocol),
            args.n_jobs)
        args.subjects, args.seed = len(rows), min(r["seed"] for r in rows)
        wall = None
    elif args.merge:
        runs = [json.loads(Path(f).read_text()) for f in args.merge]
        rows = [r for run in runs for r in run["rows"]]
        sims = [] if args.no_simulation else simulate_rows(
            rows, functools.partial(simulate_user, p300=p300,
                                    max_trial_time=args.max_trial_time, protocol=protocol),
            args.n_jobs)
        args.subjects = len(rows)
        args.seed = min(r["seed"] for r in rows)
        wall = sum(run.get("wall_seconds", 0.0) for run in runs)
    with Browser() if not args.merge else _Nothing() as browser:
        for k in range(0 if args.merge else args.subjects):
            seed = args.seed + k
            acc, snr = draw(seed)
            print(f"subject {seed}: accuracy {acc:.3f}, SNR {snr:.3f}", flush=True)
            row = (run_subject_p300 if p300 else run_subject)(
                browser, seed, snr, work / f"subject-{seed:03d}", args)
            row["accuracy_drawn"] = acc
            rows.append(row)
            if not args.no_simulation:
                sims.append(simulate(seed))
            print(f"subject {seed} done after {time.monotonic() - t0:.0f} s", flush=True)
    for row, sim in zip(rows, sims, strict=False):
        row["simulation"] = sim  # the same user in memory: kept so a merge reuses it
    out = summarize(rows, sims, args.paradigm)
    settings = (f"--sequences {args.sequences} --repetitions {args.repetitions} "
                f"--subject-latency {args.subject_latency:g} --max-trial-time "
                f"{args.max_trial_time:g}" if p300
                else f"--trials-per-class {args.trials_per_class} --duration "
                     f"{args.duration:g} --pause {args.pause:g}")
    name = "live_experiment_p300" if p300 else "live_experiment"
    out["command"] = (f"python examples/live_experiment.py --paradigm {args.paradigm} "
                      f"--subjects {args.subjects} --seed {args.seed} {settings} "
                      f"--json docs/results/{name}.json"
                      + (f" (subjects of {' '.join(args.merge)}, joined with --collect or "
                         "--merge)" if args.merge else ""))
    out["wall_seconds"] = wall if args.merge else time.monotonic() - t0
    out["protocol"] = protocol
    text = json.dumps(out, indent=1, default=str)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(text)
    print(json.dumps({k: v for k, v in out.items() if k != "rows"}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
