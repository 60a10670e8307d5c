# %% [markdown]
# # SSVEP detection with a rest state, pseudo-online on ssvep-exo
#
# Every streaming detector of `bcicore` on the ssvep-exo recordings (Kalunga et al. 2016,
# 13/17/21 Hz LEDs plus a rest class, 8 occipital channels at 256 Hz), evaluated as an
# online system would meet the data: leave one session out within each subject, the
# held-out trials cut to [cue - 1.5 s, cue + 5 s] and streamed **in a shuffled order** in
# chunks of 32 samples, each trial scored by the last decision at or before cue + t, for
# t = 1 ... 4 s from the same stream.
#
# * 4 classes (rest + 3): detectors fitted on the other sessions (training-free ones only
#   learn their rest threshold there).
# * 3 classes: training-free detectors, unfitted, target trials only.
# * `--variants`: the design variants tried, per subject, and the leave-one-subject-out
#   estimate of the design choice (for each subject, the variant best on the other seven,
#   measured on it).
# * `--cost`: seconds per decision of every registered SSVEP detector at 8, 64 and 256
#   channels (synthetic data), as a share of its hop.
#
# Without the recordings it runs on synthetic SSVEP from `bcicore.simulate`.
#
# Run: `python examples/ssvep_exo_evaluation.py [--subjects 1 2 ...] [--variants] [--cost]
# [--json docs/results/ssvep.json]`. The figures of docs/ssvep.md: the same run (without
# `--variants`, 3 min) with `--out docs/images/ssvep_exo_evaluation`.

# %%
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import bcicore.plugins as plugins  # noqa: E402
from bcicore.errors import DataNotFoundError, ValidationError  # noqa: E402
from bcicore.evaluation.trials import (  # noqa: E402
    confusion_matrix,
    evaluate_trials,
    seconds_per_decision,
)
from bcicore.io.datasets import EXO_FREQS, dataset_path, load_ssvep_exo_subjects  # noqa: E402
from bcicore.simulate import ssvep_session  # noqa: E402

SCORE_AT = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0)
#: The windows of the dynamic window alone (the default until Dec 25).
PREVIOUS_WINDOWS = [1.0, 1.25, 1.5, 2.0, 3.0]
#: The row of the registered default (docs/render.py reads it by this name).
DEFAULT_LABEL = "CCA + LR (calibrated)"
DETECTORS = {
    # name: (plugin, parameters, training-free?)
    "seed FFT (Oz)": ("ssvep-welch", {"channels": [0]}, True),
    "seed FFT (8 ch)": ("ssvep-welch", {}, True),
    "TD-CCA": ("ssvep-tdcca", {}, True),
    # the registered default: the hand-over with a change to rest that needs twice the
    # evidence (the design chosen leave one subject out below); the others are the
    # earlier defaults and the plain accumulation, written out
    DEFAULT_LABEL: ("ssvep-cca-lr", {}, False),
    "CCA + LR, hand-over without the rest factor (default on Dec 25)":
        ("ssvep-cca-lr", {"rest_factor": 1.0}, False),
    "CCA + LR, dynamic window (default until Dec 25)":
        ("ssvep-cca-lr", {"window": PREVIOUS_WINDOWS, "accumulate": False}, False),
    "CCA + LR, evidence since onset":
        ("ssvep-cca-lr", {"window": PREVIOUS_WINDOWS, "handover": None, "rest_factor": 1.0},
         False),
}
#: The default windows with 0.5 and 0.75 s ones added.
SHORT_FROM_05 = [0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0]
#: The dynamic window alone (the default until Dec 25), which every variant below starts
#: from: what a variant does not set is this, whatever the registered default becomes.
DYNAMIC = {"window": PREVIOUS_WINDOWS, "accumulate": False, "handover": None,
           "rest_factor": 1.0}
#: Calibrated design variants (4 classes), every one through the same protocol.
VARIANTS_4 = {
    "previous ssvep-cca-lr: channels' TD-CCA, one 4 s window, C by CV in 0.01..10":
        {"features": ["subspace"], "subspace_lags": [0, 1, 2, 3], "window": [4.0],
         "short": [], "Cs": [0.01, 0.1, 1.0, 10.0]},
    "+ learned filters and Fourier shares, one 4 s window": {"window": [4.0], "short": []},
    "one 3 s window": {"window": [3.0], "short": []},
    "one 1 s window": {"window": [1.0], "short": []},
    "long windows pooled (1.5, 2, 3 s)": {"window": [1.5, 2.0, 3.0], "short": []},
    "all five windows pooled": {"short": []},
    "dynamic window, switch margin 0": {"switch_margin": 0.0},
    "dynamic window (margin 0.025; the default until Dec 25)": {},
    "dynamic window, switch margin 0.05": {"switch_margin": 0.05},
    "dynamic, short pool = 1 s only": {"short": [1.0]},
    "dynamic, subspace lags 0..3": {"subspace_lags": [0, 1, 2, 3]},
    "dynamic, C by CV in 0.003..0.1": {"Cs": [0.003, 0.01, 0.03, 0.1]},
    "dynamic, feature re-centring on the stream": {"adapt": True},
    "dynamic, 2 filters per target": {"n_filters": 2},
    "dynamic, without the Fourier shares": {"features": ["filters", "subspace"]},
    "dynamic, without the subspace": {"features": ["filters", "fourier"]},
    # evidence accumulated since the onset of the current attention (CUSUM reset)
    "accumulated since onset, change threshold 0.5 nats":
        {"accumulate": True, "change_threshold": 0.5},
    "accumulated since onset, change threshold 1 nat": {"accumulate": True},
    "accumulated since onset, change threshold 2 nats":
        {"accumulate": True, "change_threshold": 2.0},
    "accumulated since onset, change threshold 4 nats":
        {"accumulate": True, "change_threshold": 4.0},
    "accumulated since onset (1 nat), feature re-centring on the stream":
        {"accumulate": True, "adapt": True},
    # shorter windows (0.5, 0.75 s) in the short pool: the response of the first second
    # after the cue, before a 1 s window holds only the new state
    "dynamic, short pool 0.5-1.25 s": {"window": SHORT_FROM_05, "short": [0.5, 0.75, 1.0, 1.25]},
    "dynamic, short pool 0.5-1 s": {"window": SHORT_FROM_05, "short": [0.5, 0.75, 1.0]},
    "accumulated since onset (1 nat), short pool 0.5-1.25 s":
        {"window": SHORT_FROM_05, "short": [0.5, 0.75, 1.0, 1.25], "accumulate": True},
    "accumulated since onset (2 nats), short pool 0.5-1.25 s":
        {"window": SHORT_FROM_05, "short": [0.5, 0.75, 1.0, 1.25], "accumulate": True,
         "change_threshold": 2.0},
    "accumulated since onset (0.5 nats), short pool 0.5-1 s":
        {"window": SHORT_FROM_05, "short": [0.5, 0.75, 1.0], "accumulate": True,
         "change_threshold": 0.5},
    # a fast run (0.5-nat CUSUM on the 0.5-1 s windows, a window growing with it) decides
    # until the 1-nat accumulation's run has lasted the hand-over time
    **{f"fast onset, handing over to the 1-nat accumulation after {h:g} s":
       {"window": SHORT_FROM_05, "short": [0.5, 0.75, 1.0, 1.25], "accumulate": True,
        "handover": h} for h in (1.5, 2.0, 2.5)},
    # a change from a target to rest needs this many times the evidence, in both runs
    # (rest is the absence of an SSVEP: a response that weakens on a long look favours it)
    **{f"fast onset, hand-over after 1.5 s, a change to rest needs {f:g} times the evidence":
       {"window": SHORT_FROM_05, "short": [0.5, 0.75, 1.0, 1.25], "accumulate": True,
        "handover": 1.5, "rest_factor": f} for f in (1.5, 2.0, 3.0)},
}
VARIANTS_4 = {label: {**DYNAMIC, **params} for label, params in VARIANTS_4.items()}
#: Cross-session adaptation, measured as pairs (without, with) on every subject.
ADAPTATION_PAIRS = {
    "feature re-centring, dynamic window":
        ("dynamic window (margin 0.025; the default until Dec 25)",
         "dynamic, feature re-centring on the stream"),
    "feature re-centring, accumulated since onset":
        ("accumulated since onset, change threshold 1 nat",
         "accumulated since onset (1 nat), feature re-centring on the stream"),
}
#: Training-free variants (3 classes, unfitted).
VARIANTS_3 = {
    "TD-CCA 4 s (previous default)": {"window": 4.0, "adapt": False},
    "TD-CCA 3 s": {"window": 3.0, "adapt": False},
    "TD-CCA 2.5 s": {"window": 2.5, "adapt": False},
    "TD-CCA 4 s, re-centred": {"window": 4.0},
    "TD-CCA 3 s, re-centred": {"window": 3.0},
    "TD-CCA 2.5 s, re-centred": {"window": 2.5},
    "TD-CCA 2.5 + 3 s, re-centred (default)": {},
    "TD-CCA 2 + 2.5 + 3 s, re-centred": {"window": [2.0, 2.5, 3.0]},
    "FB-TD-CCA 3 bands, 2.5 + 3 s, re-centred":
        {"bands": [[5.0, 45.0], [14.0, 50.0], [22.0, 50.0]]},
}
CLASSES = (0.0, *EXO_FREQS)

# %%
parser = argparse.ArgumentParser(
    description="Pseudo-online evaluation of the SSVEP detectors on ssvep-exo (leave one "
                "session out, shuffled trials streamed in 32-sample chunks), the design "
                "variants with their leave-one-subject-out choice, and the cost per decision.")
parser.add_argument("--subjects", type=int, nargs="+", default=list(range(1, 9)),
                    help="subjects of ssvep-exo to evaluate (default: all, 1-8)")
parser.add_argument("--out", type=Path, default=Path("figures/ssvep_exo_evaluation"),
                    help="folder for the PNG figures")
parser.add_argument("--json", type=Path, default=None, help="write the results here")
parser.add_argument("--variants", action="store_true",
                    help="also evaluate the design variants and their leave-one-subject-out "
                         "choice (about 1 h on one core)")
parser.add_argument("--cost", action="store_true",
                    help="also time one decision of every SSVEP detector at 8/64/256 channels")
parser.add_argument("--seed", type=int, default=0, help="seed of the trial shuffling")
args, _ = parser.parse_known_args()
args.out.mkdir(parents=True, exist_ok=True)
os.environ.setdefault("OMP_NUM_THREADS", "1")

# %% [markdown]
# ## Data: the real recordings, or synthetic sessions laid out the same way

# %%
def load_subjects(subjects):
    try:
        dataset_path("ssvep-exo")
    except DataNotFoundError as exc:  # no recordings at all: the synthetic smoke run
        print(f"{exc}\n-> running on synthetic SSVEP sessions from bcicore.simulate instead.")
        synthetic = {s: [ssvep_session(EXO_FREQS, n_per_class=8, snr=0.15 + 0.05 * s,
                                       session=k, random_state=100 * s + k) for k in (1, 2)]
                     for s in subjects}
        return synthetic, "synthetic"
    try:
        return usable(*load_ssvep_exo_subjects(subjects)), "ssvep-exo"
    except (DataNotFoundError, ValidationError) as exc:  # a subject missing or unusable
        raise SystemExit(str(exc)) from None


def usable(kept, skipped):
    """The subjects leave one session out can evaluate; the others named, not fatal."""
    for subject, why in skipped.items():
        print(f"subject {subject:02d} skipped: {why}")
    SKIPPED.update(skipped)
    return kept


SKIPPED: dict[int, str] = {}
data, source = load_subjects(args.subjects)
print(f"data: {source}, subjects {list(data)}")

# %% [markdown]
# ## The evaluation: every subject, leave one session out, all scoring times at once

# %%
def bootstrap_ci(trials_by_subject, at, rng, n=2000, targets_only=False):
    """95 % CI of the mean of per-subject accuracies, trials resampled within subject."""
    right = [np.array([t.predicted_at(at) == t.true for t in trials
                       if t.true != 0.0 or not targets_only], dtype=float)
             for trials in trials_by_subject]
    means = [np.mean([r[rng.integers(0, len(r), len(r))].mean() for r in right])
             for _ in range(n)]
    return [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))]


def evaluate(plugin, params, fit, targets_only):
    def make():
        return plugins.create("detector", plugin, sfreq=256.0, freqs=EXO_FREQS, **params)

    per_subject = [evaluate_trials(make, sessions, fit=fit, score_at=SCORE_AT,
                                   random_state=args.seed)
                   for sessions in data.values()]
    acc = {str(t): [r.accuracy(targets_only=targets_only, at=t) for r in per_subject]
           for t in SCORE_AT}
    return per_subject, acc


rng = np.random.default_rng(0)
results: dict = {
    # the command that measured this file (figure folder and output path aside)
    "command": " ".join(["python examples/ssvep_exo_evaluation.py"]
                        + (["--subjects", *map(str, args.subjects)]
                           if args.subjects != list(range(1, 9)) else [])
                        + (["--variants"] if args.variants else [])
                        + (["--cost"] if args.cost else [])
                        + (["--seed", str(args.seed)] if args.seed else [])
                        + ["--json", "docs/results/ssvep.json"]),
    "source": source, "subjects": list(data), "score_at": list(SCORE_AT),
    **({"skipped": {str(s): why for s, why in SKIPPED.items()}} if SKIPPED else {}),
    "protocol": "leave one session out within subject (subject 08 session 1 excluded); "
                "held-out trials cut to [cue - 1.5 s, cue + 5 s], streamed in a seeded "
                "shuffled order in chunks of 32 samples; each trial scored by the last "
                "decision at or before cue + t",
    "detectors": {},
}
trials_by_detector = {}
for label, (name, params, training_free) in DETECTORS.items():
    t0 = time.perf_counter()
    r4, acc4 = evaluate(name, params, True, False)
    trials_by_detector[label] = [t for r in r4 for t in r.trials]
    delays = [d for r in r4 for d in r.delays()]
    entry = {
        "plugin": name, "params": params,
        "acc4": acc4["4.0"], "acc4_mean": float(np.mean(acc4["4.0"])),
        "acc4_at": acc4, "acc4_mean_at": {t: float(np.mean(a)) for t, a in acc4.items()},
        "ci4": bootstrap_ci([r.trials for r in r4], 4.0, rng),
        "ci2": bootstrap_ci([r.trials for r in r4], 2.0, rng),
        "acc3": None, "acc3_mean": None, "ci3": None,
        "delay_median": float(np.median(delays)) if len(delays) else None,
    }
    if training_free:
        r3, acc3 = evaluate(name, params, False, True)
        entry.update(acc3=acc3["4.0"], acc3_mean=float(np.mean(acc3["4.0"])),
                     ci3=bootstrap_ci([r.trials for r in r3], 4.0, rng, targets_only=True))
    entry["seconds"] = time.perf_counter() - t0
    results["detectors"][label] = entry

# %%
print(f"{'detector':24s} " + " ".join(f"S{s:02d}" for s in data)
      + "   @4 s   @2 s  3-class  delay")
for label, r in results["detectors"].items():
    row = " ".join(f"{a:.2f}" for a in r["acc4"])
    acc3 = f"{r['acc3_mean']:.3f}" if r["acc3_mean"] is not None else "  -  "
    delay = f"{r['delay_median']:.2f}s" if r["delay_median"] is not None else "-"
    print(f"{label:24s} {row}  {r['acc4_mean']:.3f}  {r['acc4_mean_at']['2.0']:.3f}  "
          f"{acc3}  {delay}")

# %% [markdown]
# ## Design variants and the leave-one-subject-out estimate of the choice
#
# Each variant's score per subject; then, for each subject, the variant with the best
# mean over the *other* subjects is chosen and measured on it, so the figure carries the
# cost of having chosen the design on subjects to an unseen subject. The calibrated
# designs are chosen on the mean of the 2 s and 4 s accuracies (both are targets).

# %%
def loso(table, objective):
    """Per subject: the variant with the best mean ``objective`` over the other subjects
    (ties: the earlier variant in the table)."""
    labels = list(table)
    score = np.array([objective(table[v]) for v in labels])  # (n_variants, n_subjects)
    return [labels[int(np.argmax(np.delete(score, s, axis=1).mean(axis=1)))]
            for s in range(score.shape[1])]


if args.variants:
    variants4, variants3, trials4 = {}, {}, {}
    for label, params in VARIANTS_4.items():
        t0 = time.perf_counter()
        r4v, acc = evaluate("ssvep-cca-lr", params, True, False)
        trials4[label] = [r.trials for r in r4v]
        variants4[label] = {"params": params, "acc_at": acc,
                            "mean_at": {t: float(np.mean(a)) for t, a in acc.items()},
                            "seconds": time.perf_counter() - t0}
        print(f"4-class {label:60s} @2 {variants4[label]['mean_at']['2.0']:.3f} "
              f"@4 {variants4[label]['mean_at']['4.0']:.3f}", flush=True)
    for label, params in VARIANTS_3.items():
        _, acc = evaluate("ssvep-tdcca", params, False, True)
        variants3[label] = {"params": params, "acc": acc["4.0"],
                            "mean": float(np.mean(acc["4.0"]))}
        print(f"3-class {label:60s} @4 {variants3[label]['mean']:.3f}", flush=True)

    def both(v):
        return (np.asarray(v["acc_at"]["2.0"]) + np.asarray(v["acc_at"]["4.0"])) / 2

    chosen4 = loso(variants4, both)
    chosen3 = loso(variants3, lambda v: np.asarray(v["acc"]))
    results["variants4"] = variants4
    results["variants3"] = variants3
    results["loso4"] = {
        "objective": "mean of the 4-class accuracies at cue + 2 s and cue + 4 s",
        "chosen": chosen4,
        "acc2": [variants4[c]["acc_at"]["2.0"][s] for s, c in enumerate(chosen4)],
        "acc4": [variants4[c]["acc_at"]["4.0"][s] for s, c in enumerate(chosen4)],
    }
    results["loso4"].update(acc2_mean=float(np.mean(results["loso4"]["acc2"])),
                            acc4_mean=float(np.mean(results["loso4"]["acc4"])))
    # the same figures at every scoring time, their CIs (trials of each subject's chosen
    # design resampled within subject) and the subjects decided worse at 4 s than at 2 s
    chosen_trials = [trials4[c][s] for s, c in enumerate(chosen4)]
    results["loso4"].update(
        acc_at={t: [variants4[c]["acc_at"][t][s] for s, c in enumerate(chosen4)]
                for t in map(str, SCORE_AT)},
        ci2=bootstrap_ci(chosen_trials, 2.0, rng), ci4=bootstrap_ci(chosen_trials, 4.0, rng),
        worse_at_4s=[int(subj) for subj, a2, a4 in zip(data, results["loso4"]["acc2"],
                                                        results["loso4"]["acc4"]) if a4 < a2])
    results["loso4"]["mean_at"] = {t: float(np.mean(a))
                                   for t, a in results["loso4"]["acc_at"].items()}
    results["adaptation"] = {}
    for name, (without, with_) in ADAPTATION_PAIRS.items():
        gain = {t: (np.asarray(variants4[with_]["acc_at"][t])
                    - np.asarray(variants4[without]["acc_at"][t])).tolist()
                for t in ("2.0", "4.0")}
        results["adaptation"][name] = {
            "without": without, "with": with_, "gain2": gain["2.0"], "gain4": gain["4.0"],
            "helps_every_subject": bool(all(g2 + g4 > 0 for g2, g4
                                            in zip(gain["2.0"], gain["4.0"]))),
            "not_helped": [int(subj) for subj, g2, g4 in zip(data, gain["2.0"], gain["4.0"])
                           if g2 + g4 <= 0]}
    results["loso3"] = {
        "objective": "3-class accuracy at cue + 4 s", "chosen": chosen3,
        "acc": [variants3[c]["acc"][s] for s, c in enumerate(chosen3)],
    }
    results["loso3"]["acc_mean"] = float(np.mean(results["loso3"]["acc"]))
    for name, a in results["adaptation"].items():
        print(f"adaptation {name}: not helped on {a['not_helped']}")
    print("leave-one-subject-out design choice: 4-class @2 "
          f"{results['loso4']['acc2_mean']:.3f} @4 {results['loso4']['acc4_mean']:.3f}, "
          f"3-class {results['loso3']['acc_mean']:.3f}")

# %% [markdown]
# ## Cost per decision at 8, 64 and 256 channels (synthetic data, one core)

# %%
if args.cost:
    from threadpoolctl import threadpool_limits

    cost: dict = {"channels": [8, 64, 256], "detectors": {}}
    with threadpool_limits(limits=1):
        for name in [n for n in plugins.available("detector") if n.startswith("ssvep-")]:
            row = {}
            for n_ch in cost["channels"]:
                det = plugins.create("detector", name, sfreq=256.0, freqs=EXO_FREQS)
                if getattr(det, "requires_fit", True):
                    cal = ssvep_session(EXO_FREQS, n_per_class=3, snr=0.6, random_state=1,
                                        n_channels=n_ch)
                    det.fit(*cal.epochs(0.0, 5.0))
                hop = float(det.hop)
                noise = np.random.default_rng(7).standard_normal((n_ch, 8 * 256)) * 1e-5
                seconds = seconds_per_decision(det, noise)
                row[str(n_ch)] = {"seconds": seconds, "share_of_hop": seconds / hop}
            cost["detectors"][name] = row
            print(f"cost {name:14s} " + "  ".join(
                f"{n} ch {1e3 * v['seconds']:.2f} ms ({100 * v['share_of_hop']:.1f} %)"
                for n, v in row.items()), flush=True)
    results["cost"] = cost

if args.json:
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=1) + "\n")

# %% [markdown]
# ## Figures: spectrum with the target peaks (cf. the seed's Fig. 1D), confusion
# matrices at cue + 2 s and 4 s, accuracy per subject, accuracy against time after the cue

# %%
import scipy.signal  # noqa: E402

shown = 7 if 7 in data else next(iter(data))  # subject 07 has the clearest peaks
first = data[shown][0]
X, y = first.epochs(0.0, 5.0)
fig, ax = plt.subplots(figsize=(7, 4))
for f, color in zip(CLASSES, ("grey", "C0", "C1", "C2")):
    freqs, psd = scipy.signal.welch(X[y == f][:, 0], fs=256.0, nperseg=512, axis=-1)
    band = (freqs >= 5) & (freqs <= 45)
    ax.semilogy(freqs[band], psd.mean(axis=0)[band], color=color,
                label="rest" if f == 0.0 else f"{f:g} Hz")
for f in EXO_FREQS:
    for harmonic in (1, 2):
        if f * harmonic <= 45:
            ax.axvline(f * harmonic, color="k", lw=0.5, ls=":" if harmonic == 1 else "--")
ax.set(xlabel="frequency (Hz)", ylabel="PSD at Oz (V$^2$/Hz)",
       title=f"S{first.subject:02d} session {first.session}: PSD per class "
             "(dotted: targets, dashed: 2nd harmonics)")
ax.legend()
fig.tight_layout()
fig.savefig(args.out / "spectrum.png", dpi=120)

# the detectors (the comparison rows of earlier defaults left out), at cue + 2 s and 4 s
shown_detectors = [label for label in trials_by_detector if "," not in label]
fig, axes = plt.subplots(2, len(shown_detectors), figsize=(3.2 * len(shown_detectors), 6.4),
                         squeeze=False)
for row, at in zip(axes, (2.0, 4.0)):
    for ax, label in zip(row, shown_detectors):
        cm = confusion_matrix(trials_by_detector[label], CLASSES, at=at)
        ax.imshow(cm / cm.sum(axis=1, keepdims=True), vmin=0, vmax=1, cmap="Blues")
        for i in range(len(CLASSES)):
            for j in range(len(CLASSES)):
                ax.text(j, i, cm[i, j], ha="center", va="center", fontsize=8)
        names = ["rest", *(f"{f:g}" for f in EXO_FREQS)]
        ax.set(xticks=range(4), yticks=range(4), xticklabels=names, yticklabels=names,
               xlabel="decided", ylabel="true", title=f"{label}, cue + {at:g} s")
        ax.title.set_fontsize(9)
fig.tight_layout()
fig.savefig(args.out / "confusion.png", dpi=120)

fig, ax = plt.subplots(figsize=(8, 4))
width = 0.8 / len(results["detectors"])
for i, (label, r) in enumerate(results["detectors"].items()):
    ax.bar(np.arange(len(data)) + i * width, r["acc4"], width,
           label=f"{label} ({r['acc4_mean']:.2f})")
ax.axhline(0.25, color="k", lw=0.5, ls=":")
ax.set(xticks=np.arange(len(data)) + 0.4 - width / 2,
       xticklabels=[f"S{s:02d}" for s in data], ylim=(0, 1),
       ylabel="4-class accuracy at cue + 4 s", title="pseudo-online, leave one session out")
ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
fig.tight_layout()
fig.savefig(args.out / "accuracy_per_subject.png", dpi=120)

fig, (ax, ax_subjects) = plt.subplots(1, 2, figsize=(13, 4.2))
for label, r in results["detectors"].items():
    ax.plot(SCORE_AT, [r["acc4_mean_at"][str(t)] for t in SCORE_AT], "o-", label=label)
# each subject with the default detector: does more looking ever give a worse answer?
default = results["detectors"][DEFAULT_LABEL]
for k, s in enumerate(data):
    ax_subjects.plot(SCORE_AT, [default["acc4_at"][str(t)][k] for t in SCORE_AT], "o-",
                     ms=3, lw=1, label=f"S{s:02d}")
for a in (ax, ax_subjects):
    a.axhline(0.25, color="k", lw=0.5, ls=":")
    # the figures the default must reach (issue 22): 80 % at cue + 2 s, 88 % at cue + 4 s
    a.plot([2.0, 4.0], [0.80, 0.88], "k_", ms=18, mew=2, label="target")
    a.set(xlabel="scored at cue + t (s)", ylabel="4-class accuracy", ylim=(0, 1))
ax.set_title("how soon the decision is right (mean over subjects)")
ax_subjects.set_title(f"{DEFAULT_LABEL}, each subject")
ax.legend(fontsize=7, loc="lower right")
ax_subjects.legend(fontsize=7, loc="lower right", ncol=3)
fig.tight_layout()
fig.savefig(args.out / "accuracy_over_time.png", dpi=120)
print(f"figures written to {args.out}")
