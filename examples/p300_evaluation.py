# %% [markdown]
# # P300 evaluation: classifiers, calibrated dynamic stopping and ITR on real EEG
#
# * ROC AUC per subject on p300-unicorn S1-S3, 5-fold CV grouped by character (flashes
#   split into characters at gaps > 1 s), raw epochs 0-600 ms for our classifiers (every
#   filter works inside the epoch: nothing after the epoch's end is used); the anchor
#   (pyriemann XdawnCovariances(4, "oas") + TangentSpace + LogisticRegression) on epochs
#   of the causally band-passed continuous signal (4th-order Butterworth, 0.5-12 Hz,
#   forward only).
# * Calibrated dynamic stopping: the ensemble's out-of-fold training scores give the
#   likelihoods of target / non-target scores; the speller accumulates the posterior
#   flash by flash and stops after the first complete repetition at which it reaches a
#   threshold (0.99, and the threshold with the best ITR simulated from the training
#   data). BCI2000 6x6: train on eeg3_1, spell eeg3_2. p300-unicorn: the same inside the
#   character-grouped CV, on a virtual 8 x 8 row/column grid (each recorded repetition
#   has 16 flashes of which 2 are targets: they become the attended cell's row and
#   column, the other 14 the other rows and columns).
# * Wolpaw ITR with the time per flash and the pause between selections of each
#   recording; calibration time of the seed pipeline vs scikit-learn.
# * Leave-one-subject-out design choice over the development subjects (p300-unicorn
#   S1-S3 and the BCI2000 sample subject, runs eeg3_1 + eeg3_2 as one subject of 8
#   characters): every candidate design is measured on every subject with the same
#   character-grouped 5-fold protocol; the design a subject gets is the one with the best
#   mean over the *other* subjects, and its figure on the left-out subject is what a new
#   user can expect. Beside it the per-subject figure (the design chosen on all dev
#   subjects) and the anchor, each with a 95 % bootstrap interval over the held-out
#   characters (folds).
#
# Data: set ``BCICORE_DATA`` to the folder holding ``p300-unicorn/`` (g.tec Unicorn
# BR41N.IO hackathon recordings, e.g. repository tomarp/P300-Speller, folder data/) and
# ``p300-bci2000/`` (BCI2000 distribution, data/samplefiles/eeg3_1.dat, eeg3_2.dat).
# Without them the script runs on simulated sessions and says so (two short subjects and
# two short 6x6 runs: a smoke run of seconds, its numbers mean nothing).
#
# Run: ``python examples/p300_evaluation.py --json docs/results/p300.json``, then
# ``python docs/render.py`` regenerates the tables of docs/p300.md from that JSON. The
# figures of docs/p300.md: the same run with ``--out docs/images/p300_evaluation`` (2 min).
# Other p300-unicorn subjects (the public set has 5): ``--subjects 4 5``, and ``--data DIR``
# for a folder holding ``p300-unicorn/`` and ``p300-bci2000/`` (as ``BCICORE_DATA``).

# %%
from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from sklearn.linear_model import LogisticRegressionCV  # noqa: E402
from sklearn.model_selection import GroupKFold  # noqa: E402

from bcicore import plugins  # noqa: E402
from bcicore.errors import DataNotFoundError  # noqa: E402
from bcicore.io.datasets import dataset_path, load_bci2000, load_p300_unicorn  # noqa: E402
from bcicore.p300 import (  # noqa: E402
    CalibratedP300,
    ChannelMeanRemoval,
    FourierBandpass,
    P300Classifier,
    P300EnsembleClassifier,
    ToeplitzLDAClassifier,
    itr_bits_per_minute,
    itr_optimal_threshold,
    make_seed_pipeline,
)
from bcicore.p300.ensemble import default_members  # noqa: E402
from bcicore.p300.evaluation import (  # noqa: E402
    anchor_epochs,
    anchor_pipeline,
    dynamic_stopping,
    fold_bootstrap_ci,
    grouped_cv_auc,
    leave_one_subject_out_choice,
    runs_as_subject,
    spelling_accuracy,
    virtual_codes,
)
from bcicore.p300.sgd import roc_auc  # noqa: E402
from bcicore.p300.speller import BCI2000_LETTERS, CommandGrid  # noqa: E402
from bcicore.simulate.p300 import p300_session  # noqa: E402

ALPHAS = (1e-4, 1e-3, 1e-2, 3e-2, 1e-1, 3e-1)
ENSEMBLE = "p300-ensemble"
ANCHOR = "anchor (pyriemann, causal filter)"
LRCV = "seed features + LogisticRegressionCV"
SAFE_THRESHOLD = 0.99
TLDA = "st-tlda (block-Toeplitz LDA, 0.5-20 Hz at ~125 Hz)"
ENSEMBLE_TLDA = "p300-ensemble + st-tlda"


def extra_designs(sfreq: float) -> dict:
    """Candidate designs that are not registered plugins (measured, chosen LOSO)."""
    decim = max(1, int(round(sfreq / 125.0)))
    return {
        TLDA: ToeplitzLDAClassifier(sfreq, decim=decim),
        ENSEMBLE_TLDA: P300EnsembleClassifier(sfreq, estimators=[
            *default_members(sfreq), ("st-tlda", ToeplitzLDAClassifier(sfreq, decim=decim))]),
    }


VIRTUAL_GRID = CommandGrid([[f"r{r}c{c}" for c in range(8)] for r in range(8)])


def lrcv_equivalent(sfreq: float, n_train: int):
    """The seed's features with scikit-learn's LogisticRegressionCV (same grid, folds)."""
    lr = LogisticRegressionCV(Cs=[1.0 / (a * n_train * 0.9) for a in ALPHAS], cv=10,
                              scoring="roc_auc", l1_ratios=(0.0,),
                              use_legacy_attributes=False)
    return make_seed_pipeline(sfreq, final=lr)


def timing(session, n_codes: int) -> tuple[float, float]:
    """(seconds per flash onset-to-onset, pause between selections) of a recording."""
    onsets = np.asarray(session.onsets)
    groups = np.asarray(session.groups)
    within = np.diff(onsets)[np.diff(groups) == 0]
    soa = float(np.median(within)) / session.sfreq
    gaps = [onsets[groups == g][0] - onsets[groups == g - 1][-1]
            for g in np.unique(groups)[1:]]
    pause = float(np.median(gaps)) / session.sfreq - soa if gaps else 1.0
    return soa, pause


# %%
def load_subjects(numbers, data: Path | None):
    path = None if data is None else data / "p300-unicorn"
    try:
        dataset_path("p300-unicorn", path)
    except DataNotFoundError as exc:  # no recordings at all: the simulated smoke run
        print(f"p300-unicorn not found ({exc}); using simulated sessions")
        # a smoke run, seconds long: two short sessions (3 repetitions, 240 flashes)
        return [p300_session(5, VIRTUAL_GRID, n_repetitions=3, amplitude=a, pause=5.0,
                             random_state=s)
                for s, a in enumerate((0.8, 0.6))], False
    try:
        return [load_p300_unicorn(s, path=path) for s in numbers], True
    except DataNotFoundError as exc:  # the recordings are here, a subject is not
        raise SystemExit(str(exc)) from None


def load_runs(data: Path | None):
    # run names are found in the p300-bci2000 folder (BCICORE_DATA); --data names its parent
    runs = [("eeg3_1" if data is None else data / "p300-bci2000" / "eeg3_1.dat"),
            ("eeg3_2" if data is None else data / "p300-bci2000" / "eeg3_2.dat")]
    try:
        dataset_path("p300-bci2000", None if data is None else data / "p300-bci2000")
    except DataNotFoundError as exc:  # no recordings at all: the simulated smoke run
        print(f"p300-bci2000 not found ({exc}); using simulated 6x6 runs")
        grid = CommandGrid(BCI2000_LETTERS)
        return (p300_session(4, grid, 5, sfreq=256.0, amplitude=0.6, random_state=10),
                p300_session(4, grid, 5, sfreq=256.0, amplitude=0.6, random_state=11),
                False)
    try:
        return load_bci2000(runs[0]), load_bci2000(runs[1]), True
    except DataNotFoundError as exc:  # the folder is here, a run is not
        raise SystemExit(str(exc)) from None


# %%
def ensemble_cv(session, n_mappings: int, seed: int):
    """Character-grouped CV of the calibrated ensemble: fold AUCs and stopping results."""
    X, y = session.epochs(0.0, 0.6)
    groups = np.asarray(session.groups)
    soa, pause = timing(session, VIRTUAL_GRID.n_codes)
    rng = np.random.default_rng(seed)
    aucs, thresholds = [], []
    runs: dict[str, list] = {"safe": [], "itr": []}
    max_rep = int(np.bincount(groups).min() // VIRTUAL_GRID.n_codes)
    for train, test in GroupKFold(5).split(X, y, groups):
        cal = CalibratedP300(P300EnsembleClassifier(session.sfreq)).fit(X[train], y[train])
        aucs.append(roc_auc(y[test], cal.estimator_.decision_function(X[test])))
        thr, _ = itr_optimal_threshold(cal, VIRTUAL_GRID, soa, pause,
                                       max_repetitions=max_rep, random_state=seed)
        thresholds.append(thr)
        llr = cal.log_likelihood_ratio(X[test])
        for _ in range(n_mappings):
            targets = [VIRTUAL_GRID.label(int(rng.integers(8)), int(rng.integers(8)))
                       for _ in np.unique(groups[test])]
            codes = virtual_codes(y[test], groups[test], VIRTUAL_GRID, targets, rng)
            for key, t in (("safe", SAFE_THRESHOLD), ("itr", thr)):
                res = dynamic_stopping(llr, codes, groups[test], VIRTUAL_GRID, t,
                                       max_repetitions=max_rep)
                runs[key] += [(r["selected"] == tgt, r["repetitions"])
                              for r, tgt in zip(res, targets, strict=True)]
    stop = {}
    for key, rows in runs.items():
        acc = float(np.mean([ok for ok, _ in rows]))
        reps = float(np.mean([r for _, r in rows]))
        t_sel = reps * VIRTUAL_GRID.n_codes * soa + pause
        stop[key] = {"accuracy": acc, "repetitions_mean": reps, "n_selections": len(rows),
                     "itr_bits_per_min": itr_bits_per_minute(64, acc, t_sel),
                     "seconds_per_selection": t_sel}
    stop["itr"]["thresholds"] = thresholds
    stop["safe"]["threshold"] = SAFE_THRESHOLD
    return aucs, stop, {"seconds_per_flash": soa, "pause_s": pause,
                        "max_repetitions": max_rep}


def evaluate_unicorn(subjects, numbers, n_mappings: int, seed: int):
    names = [n for n in plugins.available("classifier") if n != ENSEMBLE]
    extras = list(extra_designs(250.0))
    auc: dict[str, list[float]] = {n: [] for n in [ENSEMBLE, *names, *extras, LRCV, ANCHOR]}
    folds: dict[str, list[list[float]]] = {n: [] for n in auc}
    stopping: list[dict] = []
    for k, (s, number) in enumerate(zip(subjects, numbers, strict=True), start=1):
        X, y = s.epochs(0.0, 0.6)
        t0 = time.perf_counter()
        ens_folds, stop, tm = ensemble_cv(s, n_mappings, seed + k)
        folds[ENSEMBLE].append(ens_folds)
        ens_auc = float(np.mean(ens_folds))
        stopping.append({"subject": number, **tm, **{f"{key}_{f}": v for key, d in stop.items()
                                                for f, v in d.items()}})
        print(f"subject S{number}: ensemble AUC {ens_auc:.4f} ({time.perf_counter() - t0:.0f} s);"
              f" stopping p>={SAFE_THRESHOLD}: acc {stop['safe']['accuracy']:.3f}, reps "
              f"{stop['safe']['repetitions_mean']:.2f}, ITR "
              f"{stop['safe']['itr_bits_per_min']:.1f}; ITR-optimal thresholds "
              f"{stop['itr']['thresholds']}: acc {stop['itr']['accuracy']:.3f}, reps "
              f"{stop['itr']['repetitions_mean']:.2f}, ITR "
              f"{stop['itr']['itr_bits_per_min']:.1f} bits/min")
        for n, v in candidate_fold_aucs(s.sfreq, X, y, s.groups, names).items():
            folds[n].append(v)
        folds[LRCV].append(grouped_cv_auc(lrcv_equivalent(s.sfreq, int(len(y) * 0.8)),
                                          X, y, s.groups).tolist())
        folds[ANCHOR].append(anchor_fold_aucs([s], X, y, s.groups))
        for n, v in folds.items():
            auc[n].append(float(np.mean(v[-1])))
        print("   " + ", ".join(f"{n} {v[-1]:.4f}" for n, v in auc.items()))
    return auc, folds, stopping


def candidate_fold_aucs(sfreq, X, y, groups, names) -> dict:
    """Fold AUCs of the registered classifiers ``names`` and of :func:`extra_designs`."""
    ests = {n: plugins.create("classifier", n, sfreq=sfreq) for n in names}
    ests.update(extra_designs(sfreq))
    return {n: grouped_cv_auc(est, X, y, groups).tolist() for n, est in ests.items()}


def anchor_fold_aucs(sessions, X, y, groups) -> list[float]:
    """The anchor's fold AUCs on the causally filtered epochs of ``sessions`` (NaN
    without pyriemann)."""
    try:
        Xa = np.concatenate([anchor_epochs(s)[0] for s in sessions])
    except ImportError:
        return [float("nan")] * 5
    return grouped_cv_auc(anchor_pipeline(), Xa, y, groups).tolist()


def evaluate_loso(unicorn_folds: dict, runs, real_bci: bool, names) -> dict:
    """Leave-one-subject-out design choice over the development subjects.

    ``unicorn_folds``: ``{design: [fold AUCs of S1, S2, ...]}`` from
    :func:`evaluate_unicorn`; the BCI2000 runs (when real) add the subject ``eeg3``
    (both runs, 8 characters, the same 5-fold protocol). The anchor is no candidate (it
    reads causally filtered continuous data); it is measured beside.
    """
    subjects = list(names)  # "S1", ... of the p300-unicorn subjects, in their order
    fold_auc = {n: dict(zip(subjects, v, strict=True)) for n, v in unicorn_folds.items()}
    if real_bci:
        X, y, groups = runs_as_subject(runs)
        names = [n for n in plugins.available("classifier")]
        extra = candidate_fold_aucs(runs[0].sfreq, X, y, groups, names)
        extra[LRCV] = grouped_cv_auc(lrcv_equivalent(runs[0].sfreq, int(len(y) * 0.8)),
                                     X, y, groups).tolist()
        extra[ANCHOR] = anchor_fold_aucs(runs, X, y, groups)
        for n in fold_auc:
            fold_auc[n]["eeg3"] = extra[n]
        subjects.append("eeg3")
        print("eeg3 (eeg3_1 + eeg3_2): " + ", ".join(
            f"{n} {np.mean(v):.4f}" for n, v in extra.items()))
    anchor = fold_auc.pop(ANCHOR)
    choice = leave_one_subject_out_choice(fold_auc)

    def cell(design_of, subs):
        picked = [fold_auc[design_of[s]][s] if design_of is not None else anchor[s]
                  for s in subs]
        lo, hi = fold_bootstrap_ci(picked)
        return {"auc": float(np.mean([np.mean(f) for f in picked])), "ci95": [lo, hi]}

    everyone = {s: choice["all"] for s in subjects}
    out = {"subjects": subjects, "designs": list(fold_auc), "fold_auc": fold_auc,
           "anchor_fold_auc": anchor, "choice": choice, "per_subject": {}, "loso": {},
           "anchor": {}}
    for s in subjects:
        out["per_subject"][s] = {"design": choice["all"], **cell(everyone, [s])}
        out["loso"][s] = {"design": choice[s], **cell(choice, [s])}
        out["anchor"][s] = cell(None, [s])
    groups_of = {"mean": subjects, "mean_unicorn": [s for s in subjects if s != "eeg3"]}
    for key, subs in groups_of.items():
        out[key] = {"per_subject": cell(everyone, subs), "loso": cell(choice, subs),
                    "anchor": cell(None, subs), "subjects": subs}
    for s in subjects:
        print(f"LOSO {s}: chosen on the others {choice[s]!r}: "
              f"{out['loso'][s]['auc']:.4f}; per-subject ({choice['all']!r}) "
              f"{out['per_subject'][s]['auc']:.4f}; anchor {out['anchor'][s]['auc']:.4f}")
    m = out["mean"]
    print(f"LOSO mean over {subjects}: {m['loso']['auc']:.4f} {np.round(m['loso']['ci95'], 4)}"
          f", per-subject {m['per_subject']['auc']:.4f}, anchor {m['anchor']['auc']:.4f}")
    return out


def calibration_times(subjects, numbers):
    rows = []
    for k, s in zip(numbers, subjects, strict=True):
        X, y = s.epochs()
        ours = P300Classifier(s.sfreq, alphas=ALPHAS)
        ours.fit(X, y)  # numba compilation / cache load outside the timing
        t0 = time.perf_counter()
        ours.fit(X, y)
        t_ours = time.perf_counter() - t0
        ref = lrcv_equivalent(s.sfreq, len(y))
        t0 = time.perf_counter()
        ref.fit(X, y)
        t_ref = time.perf_counter() - t0
        ens = CalibratedP300(P300EnsembleClassifier(s.sfreq))
        t0 = time.perf_counter()
        ens.fit(X, y)
        t_ens = time.perf_counter() - t0
        rows.append({"subject": k, "n_epochs": len(y), "p300_seed_s": t_ours,
                     "lrcv_s": t_ref, "calibrated_ensemble_s": t_ens})
        print(f"calibration subject {k} ({len(y)} epochs): P300Classifier {t_ours:.2f} s, "
              f"LogisticRegressionCV pipeline {t_ref:.2f} s, calibrated ensemble "
              f"{t_ens:.1f} s")
    return rows


# %%
def spelling(train, test, real):
    grid = None if real else test.grid
    curves = {}
    for n in plugins.available("classifier"):
        acc, picks = spelling_accuracy(plugins.create("classifier", n, sfreq=train.sfreq),
                                       train, test, int(np.bincount(test.groups).min()
                                                        // 12), grid=grid)
        curves[n] = acc.tolist()
        print(f"spelling {n}: " + " ".join(f"{a:.2f}" for a in acc)
              + f"  (after 3: {''.join(picks[2])})")
    return curves


def bci2000_stopping(train, test, real):
    """Dynamic stopping on the test run: calibrated ensemble vs the uncalibrated seed."""
    grid = CommandGrid.from_flat(test.grid, test.n_rows, test.n_cols) if real else test.grid
    X, y = train.epochs()
    Xt, yt = test.epochs()
    soa, pause = timing(test, grid.n_codes)
    max_rep = int(np.bincount(test.groups).min() // grid.n_codes)
    cal = CalibratedP300(P300EnsembleClassifier(train.sfreq)).fit(X, y)
    thr, table = itr_optimal_threshold(cal, grid, soa, pause, max_repetitions=max_rep)
    llr = cal.log_likelihood_ratio(Xt)
    seed = P300Classifier(train.sfreq).fit(X, y)
    rows = {}
    for key, evidence, t in (
            ("seed_uncalibrated_p99", seed.decision_function(Xt), SAFE_THRESHOLD),
            ("ensemble_calibrated_p99", llr, SAFE_THRESHOLD),
            ("ensemble_calibrated_itr_optimal", llr, thr)):
        res = dynamic_stopping(evidence, test.codes, test.groups, grid, t,
                               max_repetitions=max_rep)
        text = list(test.target_text)
        acc = float(np.mean([r["selected"] == c for r, c in zip(res, text, strict=True)]))
        reps = float(np.mean([r["repetitions"] for r in res]))
        t_sel = reps * grid.n_codes * soa + pause
        rows[key] = {"threshold": t, "accuracy": acc, "repetitions_mean": reps,
                     "repetitions": [r["repetitions"] for r in res],
                     "selected": "".join(r["selected"] for r in res),
                     "posteriors": [r["posterior"] for r in res],
                     "itr_bits_per_min": itr_bits_per_minute(grid.n_rows * grid.n_cols,
                                                             acc, t_sel),
                     "seconds_per_selection": t_sel}
        print(f"eeg3_2 {key} (p >= {t}): {rows[key]['selected']} (target "
              f"{''.join(text)}), repetitions {rows[key]['repetitions']}, ITR "
              f"{rows[key]['itr_bits_per_min']:.1f} bits/min")
    return {"seconds_per_flash": soa, "pause_s": pause, "max_repetitions": max_rep,
            "auc_test_run": roc_auc(yt, cal.estimator_.decision_function(Xt)),
            "itr_optimal_threshold": thr, "simulated_on_training": table, **rows}


# %%
def plot_erps(subjects, out: Path, names=("S1", "S2", "S3")):
    fig, axes = plt.subplots(2, 4, figsize=(12, 5), sharex=True, sharey=True)
    ch_names = subjects[0].ch_names
    tgt, non = [], []
    for s in subjects:
        X, y = s.epochs(0.0, 0.8)
        Z = FourierBandpass(0.5, 12.0, s.sfreq).fit_transform(
            ChannelMeanRemoval().fit_transform(X))
        tgt.append(Z[y == 1].mean(axis=0))
        non.append(Z[y == 0].mean(axis=0))
    t = np.arange(tgt[0].shape[1]) / subjects[0].sfreq * 1e3
    gt, gn = np.mean(tgt, axis=0), np.mean(non, axis=0)
    for c, ax in enumerate(axes.ravel()[: gt.shape[0]]):
        ax.plot(t, gt[c], label="target", color="C3")
        ax.plot(t, gn[c], label="non-target", color="C0")
        ax.axvspan(150, 450, color="0.9", zorder=0)
        ax.set_title(ch_names[c])
    axes[0, 0].legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("time after flash (ms)")
    for ax in axes[:, 0]:
        ax.set_ylabel("amplitude (uV, 0.5-12 Hz)")
    fig.suptitle(f"Grand-average ERPs, p300-unicorn {', '.join(names)} "
                 "(shaded: 150-450 ms)")
    fig.tight_layout()
    fig.savefig(out / "erp_grand_average.png", dpi=120)
    plt.close(fig)


def plot_auc(table, out: Path, names=None):
    fig, ax = plt.subplots(figsize=(11, 4))
    labels = None if names is None else list(names)
    names = list(table)
    width = 0.8 / len(names)
    for i, n in enumerate(names):
        v = np.asarray(table[n])
        ax.bar(np.arange(v.size) + i * width, v, width,
               label=f"{n} (mean {np.nanmean(v):.3f})")
    ax.set_xticks(np.arange(len(table[names[0]])) + 0.4 - width / 2)
    ax.set_xticklabels(labels or [f"S{k + 1}" for k in range(len(table[names[0]]))])
    ax.set_ylim(0.75, 1.0)
    ax.set_ylabel("ROC AUC (5-fold, grouped by character)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(out / "auc_per_subject.png", dpi=120)
    plt.close(fig)


def plot_loso(loso, out: Path, target: float = 0.97):
    """Per subject: the design chosen on the other subjects (its fold-bootstrap 95 % CI)
    against the anchor, and the AUC the design must reach."""
    subjects = list(loso["subjects"])
    fig, ax = plt.subplots(figsize=(8, 4))
    x = np.arange(len(subjects))
    for dx, key, color, label in ((-0.2, "loso", "C0", "design chosen on the others"),
                                  (0.2, "anchor", "C8", "anchor (pyriemann)")):
        auc = np.array([loso[key][s]["auc"] for s in subjects])
        ci = np.array([loso[key][s]["ci95"] for s in subjects])
        ax.bar(x + dx, auc, 0.4, color=color,
               label=f"{label} (mean {loso['mean'][key]['auc']:.3f})")
        # a percentile interval need not contain the mean: never a negative error bar
        ax.errorbar(x + dx, auc, yerr=np.clip([auc - ci[:, 0], ci[:, 1] - auc], 0, None),
                    fmt="none", color="k", capsize=3)
    ax.axhline(target, color="grey", ls=":", lw=1, label=f"target {target:g}")
    ax.set_xticks(x, [f"{s}\n{loso['loso'][s]['design']}" for s in subjects], fontsize=7)
    ax.set(ylim=(0.8, 1.0), ylabel="ROC AUC (5-fold, grouped by character)",
           title="Leave one subject out: the design each subject would get")
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(out / "auc_loso.png", dpi=120)
    plt.close(fig)


def plot_spelling(curves, stop, out: Path):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    ax = axes[0]
    for n, acc in curves.items():
        ax.plot(np.arange(1, len(acc) + 1), np.asarray(acc) * 100, marker="o", label=n)
    ax.axvline(3, color="0.6", ls=":", label="the seed's 3 repetitions")
    ax.set_xlabel("repetitions (fixed)")
    ax.set_ylabel("characters right (%)")
    ax.set_title("BCI2000 6x6: train eeg3_1, spell eeg3_2")
    ax.set_ylim(-5, 105)
    ax.legend(fontsize=8)
    ax = axes[1]
    table = stop["simulated_on_training"]
    ax.plot(table["repetitions"], table["itr_bits_per_min"], marker="o", color="C2")
    for t, r, v in zip(table["thresholds"], table["repetitions"], table["itr_bits_per_min"],
                       strict=True):
        ax.annotate(f"{t:g}", (r, v), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("mean repetitions (simulated from eeg3_1 calibration)")
    ax.set_ylabel("Wolpaw ITR (bits/min)")
    ax.set_title(f"posterior threshold vs ITR (chosen: {stop['itr_optimal_threshold']:g})")
    fig.tight_layout()
    fig.savefig(out / "accuracy_vs_repetitions.png", dpi=120)
    plt.close(fig)


# %%
# %%
def main(argv=None):
    parser = argparse.ArgumentParser(
        description="P300 classifiers (AUC), calibrated dynamic stopping and ITR on "
                    "p300-unicorn and BCI2000 (simulated sessions when the data folder "
                    "is missing).")
    parser.add_argument("--out", default="figures/p300_evaluation", type=Path,
                        help="folder for the PNG figures (default: %(default)s)")
    parser.add_argument("--json", type=Path, default=None,
                        help="write the measured figures to this JSON file")
    parser.add_argument("--mappings", type=int, default=20,
                        help="random cell assignments per held-out p300-unicorn "
                             "character in the stopping evaluation (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0,
                        help="random seed of the simulations (default: %(default)s)")
    parser.add_argument("--subjects", type=int, nargs="+", default=[1, 2, 3],
                        help="p300-unicorn subjects, files S<n>.mat (default: %(default)s)")
    parser.add_argument("--data", type=Path, default=None,
                        help="folder holding p300-unicorn/ and p300-bci2000/ (as "
                             "BCICORE_DATA does); default: searched")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    warnings.simplefilter("ignore")  # lbfgs convergence chatter of the references
    subjects, real_unicorn = load_subjects(args.subjects, args.data)
    numbers = args.subjects if real_unicorn else list(range(1, len(subjects) + 1))
    names = [f"S{n}" for n in numbers]
    train, test, real_bci = load_runs(args.data)
    n_mappings = args.mappings if real_unicorn else min(args.mappings, 3)  # smoke run
    auc, unicorn_folds, unicorn_stop = evaluate_unicorn(subjects, numbers, n_mappings,
                                                        args.seed)
    print("\nmean AUC over subjects:")
    for n, v in auc.items():
        print(f"  {n:40s} {np.nanmean(v):.4f}  per subject {np.round(v, 4).tolist()}")
    loso = evaluate_loso(unicorn_folds, (train, test), real_bci, names)
    stop = bci2000_stopping(train, test, real_bci)
    curves = spelling(train, test, real_bci)
    cal = calibration_times(subjects, numbers)
    plot_erps(subjects, args.out, names)
    plot_auc(auc, args.out, names)
    plot_loso(loso, args.out)
    plot_spelling(curves, stop, args.out)
    results = {
        "command": "python examples/p300_evaluation.py --json docs/results/p300.json"
                   + ("" if args.subjects == [1, 2, 3] else
                      " --subjects " + " ".join(map(str, args.subjects)))
                   + ("" if args.data is None else f" --data {args.data}"),
        "date": time.strftime("%Y-%m-%d"), "real_unicorn": real_unicorn,
        "real_bci2000": real_bci, "n_mappings": n_mappings, "seed": args.seed,
        "subjects": names,
        "protocol": f"p300-unicorn {', '.join(names)}, raw epochs 0-600 ms, GroupKFold(5) over "
                    "characters, AUC = mean of fold AUCs; anchor on causally "
                    "(sosfilt) 0.5-12 Hz band-passed epochs",
        "auc": auc, "auc_mean": {n: float(np.nanmean(v)) for n, v in auc.items()},
        "auc_folds": unicorn_folds, "loso": loso,
        "unicorn_stopping": unicorn_stop,
        "bci2000": stop, "spelling_accuracy_fixed_repetitions": curves,
        "calibration_s": cal,
    }
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=1))
        print(f"results written to {args.json}")
    print(f"figures written to {args.out}")


if __name__ == "__main__":
    main()
