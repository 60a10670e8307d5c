# %% [markdown]
# # SSVEP: do the cue markers mark the start of the stimulation?
#
# Every figure "at cue + t" assumes the markers mark when the stimulus starts. This
# example checks that on each recording without a decoder
# (`bcicore.evaluation.timing.ssvep_response_timing`): the median SNR of the attended
# frequency in 1 s windows around every target trial's marker, and the time from which it
# stays above the midpoint of its range. A subject whose response appears more than
# ``--flag`` seconds earlier or later than the others' is flagged, and the registered
# default detector is evaluated on it again (the protocol of
# `examples/ssvep_exo_evaluation.py`: leave one session out, held-out trials streamed in a
# shuffled order) with its markers moved by that difference, rounded to the detector's
# hop (and by 0.5 and 1 s less, so the conclusion does not rest on the estimate): if the
# accuracy then grows with time as on the others, the anomaly is in its markers, not in
# the decoder.
#
# Data: ssvep-exo (``--data`` or ``BCICORE_DATA`` with ``ssvep-exo/``). Without it the
# script runs on synthetic sessions from `bcicore.simulate`, one subject's markers made
# 2 s late on purpose, and says so (a smoke run).
#
# Run: ``python examples/ssvep_marker_timing.py --out docs/images/ssvep_marker_timing
# --json docs/results/ssvep_timing.json`` (a second for the check; the detector's
# evaluation takes 5-10 s per subject and per tried shift), then ``python docs/render.py``.

# %%
from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import bcicore.plugins as plugins  # noqa: E402
from bcicore.errors import DataNotFoundError, ValidationError  # noqa: E402
from bcicore.evaluation.timing import ssvep_response_timing  # noqa: E402
from bcicore.evaluation.trials import evaluate_trials  # noqa: E402
from bcicore.io.datasets import EXO_FREQS, dataset_path, load_ssvep_exo_subjects  # noqa: E402
from bcicore.simulate import ssvep_session  # noqa: E402

SCORE_AT = (1.0, 2.0, 3.0, 4.0)
HOP = 0.25  # the detector's hop: markers are moved by multiples of it

# %%
parser = argparse.ArgumentParser(description="Where the SSVEP starts relative to each "
                                 "recording's cue markers, and the default detector's "
                                 "accuracy on a flagged subject with its markers moved.")
parser.add_argument("--data", type=Path, default=None,
                    help="folder holding ssvep-exo/ (as BCICORE_DATA does); default: searched")
parser.add_argument("--subjects", type=int, nargs="+", default=list(range(1, 9)),
                    help="ssvep-exo subjects (default: 1-8; a subject with fewer than two "
                    "usable sessions is named and left out)")
parser.add_argument("--flag", type=float, default=1.0,
                    help="flag a subject whose median onset differs from the other "
                    "subjects' median by more than this (s)")
parser.add_argument("--json", type=Path, default=None, help="write the results here")
parser.add_argument("--out", type=Path, default=Path("figures/ssvep_marker_timing"),
                    help="folder for the PNG figures")
args = parser.parse_args()
if not args.flag > 0:
    raise SystemExit(f"--flag: expected a positive number of seconds, got {args.flag}")


def load_subjects(subjects):
    path = None if args.data is None else args.data / "ssvep-exo"
    try:
        dataset_path("ssvep-exo", path)
    except DataNotFoundError as exc:  # no recordings at all: the synthetic smoke run
        print(f"{exc}\n-> running on synthetic SSVEP sessions from bcicore.simulate instead "
              "(a smoke run; subject 2's markers are made 2 s late).")
        out = {}
        for s in subjects[:3]:
            sessions = [ssvep_session(EXO_FREQS, n_per_class=4, snr=0.3, session=k,
                                      random_state=100 * s + k) for k in (1, 2)]
            if s == subjects[min(1, len(subjects) - 1)]:
                late = int(2.0 * sessions[0].sfreq)
                sessions = [dataclasses.replace(x, onsets=x.onsets + late) for x in sessions]
            out[s] = sessions
        return out, "synthetic"
    try:
        kept, skipped = load_ssvep_exo_subjects(subjects, path=path)
    except (DataNotFoundError, ValidationError) as exc:  # a subject missing or unusable
        raise SystemExit(str(exc)) from None
    for subject, why in skipped.items():
        print(f"subject {subject:02d} skipped: {why}")
    return kept, "ssvep-exo"


data, source = load_subjects(args.subjects)
print(f"data: {source}, subjects {list(data)}")

# %% [markdown]
# ## The response's time course around the markers, session by session

# %%
start = time.perf_counter()
timing = {s: [ssvep_response_timing(x.data, x.sfreq, x.onsets, x.freqs) for x in sessions]
          for s, sessions in data.items()}
for s, courses in timing.items():
    print(f"S{s:02d}: onsets " + ", ".join(
        "before the first window" if c.censored else "none" if c.onset is None
        else f"{c.onset:+.2f} s" for c in courses))


def median_onset(courses) -> float | None:
    found = [c.onset for c in courses if c.onset is not None]
    return statistics.median(found) if found else None


subject_onset = {s: median_onset(c) for s, c in timing.items()}
flagged: dict[int, dict] = {}
for s, onset in subject_onset.items():
    others = [o for k, o in subject_onset.items() if k != s and o is not None]
    if onset is None or not others:
        continue
    lag = onset - statistics.median(others)
    if abs(lag) > args.flag:
        flagged[s] = {"lag": lag, "shift": HOP * round(lag / HOP),
                      "reference": statistics.median(others)}
print(f"flagged (onset more than {args.flag:g} s from the others'): "
      + (", ".join(f"S{s:02d} by {v['lag']:+.2f} s" for s, v in flagged.items()) or "none"))

# %% [markdown]
# ## A flagged subject evaluated again with its markers moved

# %%


def make():
    return plugins.create("detector", "ssvep-cca-lr", sfreq=256.0, freqs=EXO_FREQS)


def accuracy_by_time(sessions, name: str) -> dict | None:
    try:
        result = evaluate_trials(make, sessions, score_at=SCORE_AT)
    except ValidationError as exc:  # markers whose trials leave the recording
        print(f"{name}: not evaluated ({exc})")
        return None
    return {f"{t:g}": result.accuracy(at=t) for t in SCORE_AT}


def tried_shifts(shift: float) -> list[float]:
    """The estimated shift and the ones 0.5 and 1 s smaller in size (same sign), so
    the conclusion does not rest on the estimate's precision."""
    sign = 1.0 if shift > 0 else -1.0
    return [v for v in (shift - sign * 1.0, shift - sign * 0.5, shift) if v * sign > 0]


# every subject with its recorded markers: the means a flagged subject's markers move
per_subject = {s: accuracy_by_time(data[s], f"S{s:02d} recorded markers") for s in data}
for s, entry in flagged.items():
    entry["recorded"] = per_subject[s]
    entry["moved"] = {}
    for shift in tried_shifts(entry["shift"]):
        moved = [dataclasses.replace(x, onsets=x.onsets + int(round(shift * x.sfreq)))
                 for x in data[s]]
        entry["moved"][f"{shift:+.2f}"] = accuracy_by_time(
            moved, f"S{s:02d} markers moved by {shift:+.2f} s")
    for name, acc in [("recorded markers", entry["recorded"])] + [
            (f"markers moved by {k} s", v) for k, v in entry["moved"].items()]:
        if acc is not None:
            print(f"S{s:02d} {name}: " + ", ".join(
                f"cue + {t} s {100 * a:.1f} %" for t, a in acc.items()))


def mean_accuracy(replace: dict) -> dict | None:
    """Mean over the subjects at each time, some subjects' figures replaced."""
    rows = [replace.get(s, acc) for s, acc in per_subject.items()]
    if any(r is None for r in rows):
        return None
    return {f"{t:g}": statistics.fmean(r[f"{t:g}"] for r in rows) for t in SCORE_AT}


means = {"recorded": mean_accuracy({})}
for s, entry in flagged.items():
    for shift, acc in entry["moved"].items():
        if acc is not None:
            means[f"S{s:02d} moved by {shift} s"] = mean_accuracy({s: acc})
for name, acc in means.items():
    if acc is not None:
        print(f"mean over {len(per_subject)} subjects, {name}: " + ", ".join(
            f"cue + {t} s {100 * a:.1f} %" for t, a in acc.items()))
seconds = time.perf_counter() - start

# %% [markdown]
# ## Figures

# %%
args.out.mkdir(parents=True, exist_ok=True)
fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
ax = axes[0]
for s, courses in timing.items():
    for c in courses:
        ax.plot(c.times, c.snr, color="C3" if s in flagged else "0.6",
                lw=1.6 if s in flagged else 0.9,
                label=f"S{s:02d} (flagged)" if s in flagged and c is courses[0] else None)
ax.axvline(0, color="k", lw=0.8)
ax.set_xlabel("window centre relative to the cue marker (s)")
ax.set_ylabel("median SNR at the attended frequency")
ax.set_title("every session (grey), flagged subjects (red)")
if flagged:
    ax.legend(fontsize=8)
ax = axes[1]
for k, (s, entry) in enumerate(flagged.items()):
    curves = [("recorded markers", entry["recorded"], ":")] + [
        (f"moved by {m} s", v, "-") for m, v in entry["moved"].items()]
    for j, (name, acc, ls) in enumerate(curves):
        if acc is not None:
            ax.plot(SCORE_AT, list(acc.values()), ls, marker="o", color=f"C{k}",
                    alpha=1.0 if j in (0, len(curves) - 1) else 0.5,
                    label=f"S{s:02d}, {name}")
ax.set_xlabel("scoring time after the cue (s)")
ax.set_ylabel("4-class accuracy (default detector)")
ax.set_ylim(0, 1.02)
ax.set_title("flagged subjects: recorded vs moved markers")
if flagged:
    ax.legend(fontsize=8)
else:
    ax.text(0.5, 0.5, "no subject flagged", ha="center", transform=ax.transAxes)
fig.tight_layout()
fig.savefig(args.out / "response_timing.png", dpi=110)
print(f"figures written to {args.out}")

# %%
if args.json is not None:
    record = {
        "command": "python examples/ssvep_marker_timing.py --out "
                   "docs/images/ssvep_marker_timing --json docs/results/ssvep_timing.json",
        "source": source, "subjects": list(data), "flag": args.flag, "hop": HOP,
        "score_at": list(SCORE_AT),
        "sessions": {str(s): [{"session": int(x.session), **c.to_dict()}
                              for x, c in zip(data[s], courses)]
                     for s, courses in timing.items()},
        "subject_onset": {str(s): o for s, o in subject_onset.items()},
        "flagged": {str(s): v for s, v in flagged.items()},
        "per_subject": {str(s): v for s, v in per_subject.items()},
        "means": means,
        "seconds": seconds,
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(record, indent=1))
    print(f"results written to {args.json}")
