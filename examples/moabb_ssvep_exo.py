# %% [markdown]
# # bcicore inside MOABB: ssvep-exo (Kalunga2016) side by side with MOABB's pipelines
#
# MOABB's own evaluation of its `Kalunga2016` dataset (ssvep-exo: 13/17/21 Hz LEDs and a
# rest class, 8 occipital channels at 256 Hz, epochs cue + 2-4 s) with MOABB's SSVEP
# pipelines and bcicore's three SSVEP decoders (`bcicore.integrations.moabb`) on the
# same folds: within session, `StratifiedKFold(5, shuffle=True, random_state=42)` per
# session (MOABB's `WithinSessionSplitter`), 4 classes (rest + 3) and 3 classes.
#
# * The data come from the local recordings (`--data`), laid out in MOABB's MNE_DATA
#   layout in a cache folder (`--mne-data`): nothing is downloaded, nothing is copied into
#   the repository. MOABB's dataset has 12 subjects; the local data has 01-08.
# * bcicore's pipelines and MOABB's CCA run through MOABB's `WithinSessionEvaluation`
#   (`SSVEP` paradigm, one band 7-45 Hz). CCA refuses the rest class: 3 classes only.
# * MOABB 1.7.2's `WithinSessionEvaluation` with `FilterBankSSVEP` hands filter-bank
#   pipelines only the first band (X of shape (n, 8, 513, 1): `evaluations/base.py` takes
#   `make_process_pipelines(...)[0]`). The filter-bank pipelines (SSVEP_TS+LR,
#   SSVEP_MDM, SSVEP_TS+SVM) are therefore run here on the folds of MOABB's own splitter
#   with all bands from `paradigm.get_data()`; MOABB's evaluation as shipped is reported
#   beside them.
#
# Run: `python examples/moabb_ssvep_exo.py [--subjects 1 2 ...] [--json PATH]`
# (needs the `moabb` extra: `pip install -e ".[moabb]"`). The docs' figure, from the
# committed results: `python examples/moabb_ssvep_exo.py --replot docs/results/moabb.json
# --out docs/images/moabb_ssvep_exo`.

# %%
from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

#: MOABB's results page for Kalunga2016 (12 subjects, within session, all 4 classes).
PUBLISHED = {"SSVEP_TS+LR": 0.709, "SSVEP_MDM": 0.709, "SSVEP_TS+SVM": 0.690}


def _default_data() -> Path:
    env = os.environ.get("BCICORE_DATA")
    return Path(env) if env else Path("..") / "shared" / "data"


def _default_cache() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "bcicore" / "moabb_mne_data"


parser = argparse.ArgumentParser(
    description="MOABB's within-session evaluation of ssvep-exo (Kalunga2016) with MOABB's "
                "SSVEP pipelines and bcicore's decoders on the same folds, 4 and 3 classes.",
    formatter_class=argparse.ArgumentDefaultsHelpFormatter)
parser.add_argument("--data", type=Path, default=_default_data(),
                    help="the folder that holds ssvep-exo/ ($BCICORE_DATA if set, else "
                         "../shared/data)")
parser.add_argument("--mne-data", type=Path, default=_default_cache(),
                    help="cache folder used as MNE_DATA for MOABB's file layout (built from "
                         "--data; never inside the repository)")
parser.add_argument("--subjects", type=int, nargs="+", default=None,
                    help="subjects to evaluate (None: every one in --data, 1-8 here)")
parser.add_argument("--out", type=Path, default=Path("figures/moabb_ssvep_exo"),
                    help="folder for the PNG figures")
parser.add_argument("--json", type=Path, default=None,
                    help="write the results here (docs/results/moabb.json for the docs)")
parser.add_argument("--n-boot", type=int, default=2000,
                    help="bootstrap resamples of subjects for the 95 %% CIs")
parser.add_argument("--replot", type=Path, default=None,
                    help="only redraw the figure from a results file written by --json "
                         "(no evaluation, no MOABB needed)")
args, _ = parser.parse_known_args()


def plot(results: dict, out: Path) -> Path:
    """Mean accuracy per pipeline (95 % CI), each subject, MOABB's published figures."""
    out.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    for ax, (n, entry) in zip(axes, results["classes"].items()):
        pipes = sorted(entry["pipelines"].items(), key=lambda kv: kv[1]["mean"])
        for i, (name, p) in enumerate(pipes):
            color = "tab:green" if p["origin"] == "bcicore" else "tab:blue"
            ax.barh(i, p["mean"], color=color, alpha=0.6)
            ax.errorbar(p["mean"], i, xerr=[[p["mean"] - p["ci"][0]],
                                            [p["ci"][1] - p["mean"]]], color="k", capsize=3)
            ax.plot(p["acc"], np.full(len(p["acc"]), i), "k.", alpha=0.5)
            if n == "4" and name in results["published"]:
                ax.plot(results["published"][name], i, "r|", markersize=18, mew=2)
        ax.set_yticks(range(len(pipes)), [name for name, _ in pipes])
        ax.axvline(1 / int(n), color="grey", ls=":")
        ax.set_xlim(0, 1)
        ax.set_xlabel("accuracy (5-fold within session; dots: subjects)")
        published = " (red: MOABB's published, 12)" if n == "4" else ""
        ax.set_title(f"{n} classes, {len(results['subjects'])} subjects{published}")
    fig.suptitle("ssvep-exo / Kalunga2016 in MOABB: bcicore (green) and MOABB (blue), "
                 "95 % CI over subjects")
    fig.tight_layout()
    path = out / "moabb_ssvep_exo.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


if args.replot is not None:
    print(f"figure written to {plot(json.loads(args.replot.read_text()), args.out)}")
    sys.exit(0)

try:
    import moabb
    from moabb.evaluations import WithinSessionEvaluation
    from moabb.evaluations.splitters import WithinSessionSplitter
    from moabb.paradigms import SSVEP, FilterBankSSVEP
    from moabb.pipelines import SSVEP_CCA, ExtendedSSVEPSignal
    from pyriemann.classification import MDM
    from pyriemann.estimation import Covariances
    from pyriemann.tangentspace import TangentSpace
except ImportError as exc:
    sys.exit(f"this example needs MOABB ({exc}): pip install -e \".[moabb]\"")

from sklearn.base import clone  # noqa: E402
from sklearn.linear_model import LogisticRegression  # noqa: E402
from sklearn.model_selection import StratifiedKFold  # noqa: E402
from sklearn.pipeline import make_pipeline  # noqa: E402
from sklearn.svm import SVC  # noqa: E402

from bcicore.errors import DataNotFoundError  # noqa: E402
from bcicore.integrations.moabb import (  # noqa: E402
    local_kalunga2016,
    moabb_pipelines,
    prepare_kalunga2016,
)
from bcicore.io.datasets import dataset_path  # noqa: E402

os.environ.setdefault("OMP_NUM_THREADS", "1")
warnings.filterwarnings("ignore")
logging.getLogger("moabb").setLevel(logging.ERROR)
import mne  # noqa: E402

mne.set_log_level("ERROR")

# %% [markdown]
# ## Data: ssvep-exo in MOABB's MNE_DATA layout (a cache folder, no download)

# %%
try:
    exo = dataset_path("ssvep-exo", args.data / "ssvep-exo")
except DataNotFoundError as exc:
    sys.exit(f"{exc}\n(--data is the folder that holds ssvep-exo/)")
t_start = time.perf_counter()
runs = prepare_kalunga2016(args.mne_data, args.subjects, path=exo)
subjects = sorted(runs)
dataset = local_kalunga2016(args.mne_data, subjects)
print(f"Kalunga2016 from {exo} laid out in {args.mne_data}: subjects {subjects}, runs "
      + ", ".join(f"S{s:02d}:{len(r)}" for s, r in runs.items()))

# %% [markdown]
# ## Pipelines: MOABB's (its `pipelines/*-SSVEP.yml`) and bcicore's

# %%
FILTER_BANK = {
    "SSVEP_TS+LR": make_pipeline(ExtendedSSVEPSignal(), Covariances(estimator="oas"),
                                 TangentSpace(metric="riemann"), LogisticRegression(C=1.0)),
    "SSVEP_MDM": make_pipeline(ExtendedSSVEPSignal(), Covariances(estimator="oas"),
                               MDM(metric="riemann")),
    "SSVEP_TS+SVM": make_pipeline(ExtendedSSVEPSignal(), Covariances(estimator="oas"),
                                  TangentSpace(metric="riemann"), SVC(kernel="linear")),
}
BCICORE = moabb_pipelines()  # labels name their frequency: mne_labels=True below
CCA = {"SSVEP_CCA": make_pipeline(SSVEP_CCA(n_harmonics=3))}
TARGETS = ["13", "17", "21"]
CLASSES = {"4": TARGETS + ["rest"], "3": TARGETS}
hdf5 = args.mne_data / "moabb_results"


def within_session(paradigm, pipelines, **kwargs) -> dict:
    """MOABB's WithinSessionEvaluation: subject -> pipeline -> mean accuracy over folds."""
    evaluation = WithinSessionEvaluation(paradigm=paradigm, datasets=[dataset],
                                         overwrite=True, random_state=42, n_jobs=1,
                                         hdf5_path=str(hdf5), save_model=False, **kwargs)
    table = evaluation.process(pipelines)
    out: dict = {}
    for row in table.itertuples():
        out.setdefault(row.pipeline, {})[int(row.subject)] = float(row.score)
    return out


def folds_by_hand(paradigm, pipelines) -> tuple[dict, dict]:
    """All bands from ``paradigm.get_data``, on the folds of MOABB's own splitter."""
    scores: dict = {name: {} for name in pipelines}
    shapes = {}
    for subject in subjects:
        X, y, meta = paradigm.get_data(dataset, [subject])
        shapes[subject] = list(X.shape)
        splitter = WithinSessionSplitter(n_folds=5, shuffle=True, random_state=42)
        folds = list(splitter.split(y, meta.reset_index(drop=True)))
        plain = StratifiedKFold(5, shuffle=True, random_state=42).split(X, y)
        assert all(np.array_equal(te, te2) for (_, te), (_, te2) in zip(folds, plain))
        for name, pipe in pipelines.items():
            acc = [np.mean(clone(pipe).fit(X[tr], y[tr]).predict(X[te]) == y[te])
                   for tr, te in folds]
            scores[name][subject] = float(np.mean(acc))
    return scores, shapes


# %% [markdown]
# ## The evaluations, 4 classes (rest + 3) and 3 classes

# %%
results: dict = {
    "command": " ".join(["python examples/moabb_ssvep_exo.py"]
                        + (["--subjects", *map(str, subjects)] if args.subjects else [])
                        + ["--json", "docs/results/moabb.json"]),
    "source": "ssvep-exo (local recordings) as MOABB's Kalunga2016", "subjects": subjects,
    "runs": {str(s): len(r) for s, r in runs.items()}, "moabb_public_subjects": 12,
    "protocol": "MOABB WithinSessionEvaluation (random_state=42): within session, "
                "StratifiedKFold(5, shuffle=True, random_state=42) per session (MOABB's "
                "WithinSessionSplitter; Kalunga2016 is one session of all runs), epochs cue "
                "+ 2-4 s (513 samples); SSVEP paradigm 7-45 Hz for bcicore and CCA, "
                "FilterBankSSVEP (one 0.5 Hz band per target) for the Riemannian pipelines, "
                "run on the same splitter's folds with all bands; CI: 95 % percentile "
                "bootstrap over subjects",
    "versions": {"moabb": moabb.__version__, "mne": mne.__version__},
    "published": PUBLISHED, "classes": {}, "seconds": {},
}
for n, events in CLASSES.items():
    t0 = time.perf_counter()
    single = SSVEP(events=events, n_classes=len(events))
    bank = FilterBankSSVEP(filters=None, events=events, n_classes=len(events))
    entry: dict = {"events": events, "pipelines": {}}
    moabb_eval = within_session(single, {**BCICORE, **(CCA if n == "3" else {})},
                                return_epochs=True, mne_labels=True)
    by_hand, shapes = folds_by_hand(bank, FILTER_BANK)
    first_band = within_session(bank, FILTER_BANK)
    for name, per_subject in {**by_hand, **moabb_eval}.items():
        entry["pipelines"][name] = {
            "origin": "bcicore" if name.startswith("bcicore") else "moabb",
            "evaluation": ("MOABB WithinSessionEvaluation" if name in moabb_eval else
                           "MOABB's WithinSessionSplitter folds, all bands (by hand)"),
            "acc": [per_subject[s] for s in subjects]}
    entry["moabb_first_band_only"] = {name: [v[s] for s in subjects]
                                      for name, v in first_band.items()}
    entry["filter_bank_shape"] = shapes[subjects[0]]
    results["classes"][n] = entry
    results["seconds"][n] = time.perf_counter() - t0
    print(f"{n} classes: {time.perf_counter() - t0:.0f} s")

# %% [markdown]
# ## Means over subjects with bootstrap CIs, and bcicore's gain on the same folds

# %%
rng = np.random.default_rng(0)
boot = rng.integers(0, len(subjects), (args.n_boot, len(subjects)))


def ci(values) -> list[float]:
    means = np.asarray(values)[boot].mean(axis=1)
    return [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))]


for n, entry in results["classes"].items():
    pipes = entry["pipelines"]
    for p in pipes.values():
        p["mean"], p["ci"] = float(np.mean(p["acc"])), ci(p["acc"])
    best_moabb = max((k for k, p in pipes.items() if p["origin"] == "moabb"),
                     key=lambda k: pipes[k]["mean"])
    entry["best_moabb"] = best_moabb
    for p in pipes.values():
        if p["origin"] == "bcicore":
            diff = np.asarray(p["acc"]) - np.asarray(pipes[best_moabb]["acc"])
            p["minus_best_moabb"], p["minus_best_moabb_ci"] = float(diff.mean()), ci(diff)
    entry["moabb_first_band_only_mean"] = {k: float(np.mean(v)) for k, v
                                           in entry["moabb_first_band_only"].items()}
    print(f"\n{n} classes ({', '.join(entry['events'])}), subjects {subjects}")
    for name, p in sorted(pipes.items(), key=lambda kv: -kv[1]["mean"]):
        row = " ".join(f"{a:.2f}" for a in p["acc"])
        print(f"  {name:22s} {row}  mean {p['mean']:.3f} "
              f"[{p['ci'][0]:.3f}, {p['ci'][1]:.3f}]")
    print("  MOABB's evaluation as shipped (first band only): "
          + ", ".join(f"{k} {v:.3f}" for k, v in entry["moabb_first_band_only_mean"].items()))
results["seconds"]["total"] = time.perf_counter() - t_start

# %% [markdown]
# ## Figure: mean accuracy per pipeline (95 % CI) and each subject

# %%
figure = plot(results, args.out)
print(f"\nfigure written to {figure}")

# %%
if args.json:
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=1) + "\n")
    print(f"results written to {args.json}")
