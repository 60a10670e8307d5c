# %% [markdown]
# # P300: how many calibration characters a user needs
#
# The single-flash AUC of the development subjects with the character-grouped 5-fold
# protocol of `examples/p300_evaluation.py`, but every fold's classifier calibrated on
# only 1, 2, ... of its training characters (`bcicore.p300.auc_by_calibration_size`):
# every subset of that many characters when there are at most `--max-subsets`, else a
# seeded sample, each scored on the same held-out characters. Subjects: p300-unicorn
# S1-S3 (5 characters, 240 flashes each) and the BCI2000 sample subject `eeg3` (runs
# eeg3_1 + eeg3_2, 8 characters, 180 flashes each). Classifiers: the registered default
# `p300-ensemble` and its fastest member design `st-lda`.
#
# The curve answers a lab's question (how long to calibrate) and one of issue 22's: is
# more of the user's own calibration the lever that lifts the AUC to 0.97? The last
# doubling's gain, kept constant for every further doubling, gives the calibration at
# which 0.97 would be reached: an optimistic bound, since these curves flatten (the
# gain per doubling shrinks on every subject).
#
# Data: as `examples/p300_evaluation.py` (``BCICORE_DATA`` with ``p300-unicorn/`` and
# ``p300-bci2000/``). Without them the script runs on simulated sessions and says so (a
# smoke run; its numbers mean nothing).
#
# Run: ``python examples/p300_calibration_size.py --out docs/images/p300_calibration_size
# --json docs/results/p300_calibration_size.json``, then ``python docs/render.py``.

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

from bcicore import plugins  # noqa: E402
from bcicore.errors import DataNotFoundError  # noqa: E402
from bcicore.io.datasets import load_bci2000, load_p300_unicorn  # noqa: E402
from bcicore.p300 import auc_by_calibration_size  # noqa: E402
from bcicore.p300.evaluation import runs_as_subject  # noqa: E402
from bcicore.simulate.p300 import p300_session  # noqa: E402

CLASSIFIERS = ("p300-ensemble", "st-lda")
TARGET = 0.97  # issue 22's AUC


# %%
def load_subjects() -> tuple[dict, bool]:
    """``{name: (X, y, groups, sfreq)}`` of the development subjects, and whether real."""
    try:
        subjects = {}
        for k in (1, 2, 3):
            s = load_p300_unicorn(k)
            X, y = s.epochs(0.0, 0.6)
            subjects[f"S{k}"] = (X, y, np.asarray(s.groups), s.sfreq)
        runs = [load_bci2000("eeg3_1"), load_bci2000("eeg3_2")]
    except DataNotFoundError as exc:
        print(f"P300 data not found ({exc}); using simulated sessions")
        subjects = {}
        for k, amplitude in enumerate((0.8, 0.5)):
            s = p300_session(7, n_repetitions=4, amplitude=amplitude, random_state=k)
            X, y = s.epochs(0.0, 0.6)
            subjects[f"sim{k + 1}"] = (X, y, np.asarray(s.groups), s.sfreq)
        return subjects, False
    # one subject of 8 characters, as in the leave-one-subject-out choice
    subjects["eeg3"] = (*runs_as_subject(runs), runs[0].sfreq)
    return subjects, True


def measure(subjects: dict, max_subsets: int, seed: int) -> dict:
    out: dict = {}
    for name in CLASSIFIERS:
        out[name] = {}
        for subject, (X, y, groups, sfreq) in subjects.items():
            t0 = time.perf_counter()
            curve = auc_by_calibration_size(plugins.create("classifier", name, sfreq=sfreq),
                                            X, y, groups, max_subsets=max_subsets,
                                            random_state=seed)
            row = curve.to_dict()
            row["characters_for_target"] = curve.characters_for(TARGET)
            row["flashes_per_character"] = float(len(y) / np.unique(groups).size)
            out[name][subject] = row
            print(f"{name:14s} {subject:5s} " + "  ".join(
                f"{n}: {a:.4f}" for n, a in zip(curve.sizes, curve.auc, strict=True))
                + f"  gain/doubling {row['gain_per_doubling']:+.4f}"
                + f"  AUC {TARGET} needs >= {np.ceil(row['characters_for_target']):.0f} "
                  "characters (optimistic)"
                + f"  ({time.perf_counter() - t0:.0f} s)", flush=True)
    return out


# %%
def plot(curves: dict, out: Path) -> None:
    fig, axes = plt.subplots(1, len(curves), figsize=(5.2 * len(curves), 4), sharey=True)
    for ax, (name, per_subject) in zip(np.atleast_1d(axes), curves.items(), strict=True):
        for subject, row in per_subject.items():
            ax.plot(row["sizes"], row["auc"], "o-", label=subject)
        ax.axhline(TARGET, color="k", ls=":", lw=1, label=f"AUC {TARGET}")
        ax.set_xscale("log", base=2)
        sizes = sorted({n for row in per_subject.values() for n in row["sizes"]})
        ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.minorticks_off()
        ax.set_xlabel("calibration characters")
        ax.set_title(name)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("single-flash AUC, held-out characters")
    np.atleast_1d(axes)[0].legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out / "p300_calibration_size.png", dpi=110)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(
        description="P300 AUC against the number of calibration characters (simulated "
                    "sessions when the data folder is missing).")
    parser.add_argument("--out", default="figures/p300_calibration_size", type=Path,
                        help="folder for the PNG figure (default: %(default)s)")
    parser.add_argument("--json", type=Path, default=None,
                        help="write the measured figures to this JSON file")
    parser.add_argument("--max-subsets", type=int, default=10,
                        help="at most this many calibration subsets per size and fold "
                             "(default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the subset sample (default: %(default)s)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    warnings.simplefilter("ignore")
    subjects, real = load_subjects()
    # the smoke run without data: one subset per size, seconds instead of minutes
    max_subsets = args.max_subsets if real else 1
    curves = measure(subjects, max_subsets, args.seed)
    plot(curves, args.out)
    results = {
        "command": "python examples/p300_calibration_size.py --out "
                   "docs/images/p300_calibration_size --json "
                   "docs/results/p300_calibration_size.json",
        "date": time.strftime("%Y-%m-%d"), "real": real, "target": TARGET,
        "max_subsets": max_subsets, "seed": args.seed,
        "protocol": "GroupKFold(5) over characters as examples/p300_evaluation.py; every "
                    "fold calibrated on n of its training characters (all subsets, or a "
                    "seeded sample of max_subsets), scored on its held-out characters; "
                    "AUC = mean over folds of the mean over subsets",
        "curves": curves,
    }
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=1))
        print(f"results written to {args.json}")
    print(f"figures written to {args.out}")


if __name__ == "__main__":
    main()
