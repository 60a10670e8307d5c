# %% [markdown]
# # SSVEP: how much of the figure is the calibration's shuffle
#
# `ssvep-cca-lr` learns its per-window regressions from a stream of the calibration
# epochs joined **in a shuffled order** (`random_state` seeds that order): the causal
# filters carry each epoch's end into the next one's first second, so the windows near
# the onset of a response, the ones a decision at cue + 2 s rests on, depend on which
# epoch came before. Nothing in that order is a design choice, so a figure measured with
# one seed is one draw: this example measures the registered default with several seeds
# on the protocol of `examples/ssvep_exo_evaluation.py` (leave one session out within
# subject, the held-out trials streamed in a shuffled order that does *not* change with
# the seed, scored at cue + 2 s and cue + 4 s) and reports the spread.
#
# Data: ssvep-exo (``BCICORE_DATA`` with ``ssvep-exo/``). Without it the script runs on
# synthetic sessions from `bcicore.simulate` and says so (a smoke run; its numbers mean
# nothing).
#
# Run: ``python examples/ssvep_calibration_seeds.py --out docs/images/ssvep_calibration_seeds
# --json docs/results/ssvep_seeds.json`` (about half a minute per seed for the 8 subjects
# on a quiet core, 3-4 min on a loaded one), then ``python docs/render.py``.

# %%
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import bcicore.plugins as plugins  # noqa: E402
from bcicore.errors import DataNotFoundError, ValidationError  # noqa: E402
from bcicore.evaluation.trials import evaluate_trials  # noqa: E402
from bcicore.io.datasets import EXO_FREQS, dataset_path, load_ssvep_exo_subjects  # noqa: E402
from bcicore.simulate import ssvep_session  # noqa: E402

SCORE_AT = (2.0, 4.0)
TARGETS = {2.0: 0.80, 4.0: 0.88}  # issue 22's 4-class targets

# %%
parser = argparse.ArgumentParser(description="The default SSVEP detector's pseudo-online "
                                 "accuracy for several calibration shuffles (random_state).")
parser.add_argument("--subjects", type=int, nargs="+", default=list(range(1, 9)),
                    help="ssvep-exo subjects (default: 1-8; a subject with fewer than "
                    "two usable sessions is named and left out)")
parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4],
                    help="random_state values of the detector (0 is the default)")
parser.add_argument("--json", type=Path, default=None, help="write the results here")
parser.add_argument("--out", type=Path, default=Path("figures/ssvep_calibration_seeds"),
                    help="folder for the PNG figures")
args = parser.parse_args()


def load_subjects(subjects):
    try:
        dataset_path("ssvep-exo")
    except DataNotFoundError as exc:  # no recordings at all: the synthetic smoke run
        print(f"{exc}\n-> running on synthetic SSVEP sessions from bcicore.simulate instead "
              "(a smoke run: its numbers mean nothing).")
        return {s: [ssvep_session(EXO_FREQS, n_per_class=4, snr=0.15 + 0.05 * s, session=k,
                                  random_state=100 * s + k) for k in (1, 2)]
                for s in subjects}, "synthetic"
    try:
        kept, skipped = load_ssvep_exo_subjects(subjects)
    except (DataNotFoundError, ValidationError) as exc:  # a subject missing or unusable
        raise SystemExit(str(exc)) from None
    for subject, why in skipped.items():  # leave one session out needs two
        print(f"subject {subject:02d} skipped: {why}")
    return kept, "ssvep-exo"


data, source = load_subjects(args.subjects)
print(f"data: {source}, subjects {list(data)}, seeds {args.seeds}")

# %% [markdown]
# ## Every seed, every subject, the same held-out streams

# %%
per_seed: dict[int, dict] = {}
start = time.perf_counter()
for seed in args.seeds:
    def make(seed=seed):
        return plugins.create("detector", "ssvep-cca-lr", sfreq=256.0, freqs=EXO_FREQS,
                              random_state=seed)

    acc: dict[float, list[float]] = {t: [] for t in SCORE_AT}
    for sessions in data.values():
        result = evaluate_trials(make, sessions, score_at=SCORE_AT)
        for t in SCORE_AT:
            acc[t].append(result.accuracy(at=t))
    per_seed[seed] = {f"acc{t:g}": acc[t] for t in SCORE_AT}
    per_seed[seed].update({f"mean{t:g}": float(np.mean(acc[t])) for t in SCORE_AT})
    per_seed[seed]["worse_at_4s"] = [s for s, a2, a4 in zip(data, acc[2.0], acc[4.0])
                                     if a4 < a2]
    print(f"random_state={seed}: " + ", ".join(
        f"cue + {t:g} s {100 * per_seed[seed][f'mean{t:g}']:.1f} %" for t in SCORE_AT)
        + f"; worse at 4 s: {per_seed[seed]['worse_at_4s']}")
seconds = time.perf_counter() - start


def spread(values: list[float]) -> dict:
    return {"min": min(values), "max": max(values), "mean": statistics.fmean(values),
            "sd": statistics.stdev(values) if len(values) > 1 else 0.0}


summary = {f"mean{t:g}": spread([per_seed[s][f"mean{t:g}"] for s in args.seeds])
           for t in SCORE_AT}
# a subject's range over the seeds: how far one user's figure moves with the shuffle
subject_range = {f"{t:g}": [max(per_seed[s][f"acc{t:g}"][i] for s in args.seeds)
                            - min(per_seed[s][f"acc{t:g}"][i] for s in args.seeds)
                            for i in range(len(data))] for t in SCORE_AT}
worse_every_seed = [s for s in data if all(s in per_seed[k]["worse_at_4s"] for k in args.seeds)]
for t in SCORE_AT:
    m = summary[f"mean{t:g}"]
    print(f"cue + {t:g} s: mean over seeds {100 * m['mean']:.1f} % (sd {100 * m['sd']:.1f}, "
          f"{100 * m['min']:.1f}-{100 * m['max']:.1f}); target {100 * TARGETS[t]:.0f} %")
print(f"worse at 4 s than at 2 s with every seed: {worse_every_seed}")

# %% [markdown]
# ## Figures: per subject, every seed; the mean per seed against the targets

# %%
args.out.mkdir(parents=True, exist_ok=True)
subjects = list(data)
fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), gridspec_kw={"width_ratios": [3, 3, 2]})
colors = plt.cm.viridis(np.linspace(0, 0.9, len(args.seeds)))
for ax, t in zip(axes[:2], SCORE_AT):
    for j, (seed, c) in enumerate(zip(args.seeds, colors)):
        x = np.arange(len(subjects)) + (j - (len(args.seeds) - 1) / 2) * 0.1
        ax.plot(x, per_seed[seed][f"acc{t:g}"], "o", color=c, ms=5,
                label=f"random_state={seed}")
    ax.axhline(TARGETS[t], color="k", ls=":", lw=1, label=f"target {100 * TARGETS[t]:.0f} %")
    ax.set_xticks(range(len(subjects)), [f"S{s:02d}" for s in subjects])
    ax.set_ylim(0.3, 1.02)
    ax.set_ylabel(f"4-class accuracy at cue + {t:g} s")
    ax.set_title(f"per subject, cue + {t:g} s")
axes[0].legend(fontsize=7, loc="lower left")
ax = axes[2]
width = 0.8 / len(SCORE_AT)
for k, t in enumerate(SCORE_AT):
    means = [per_seed[s][f"mean{t:g}"] for s in args.seeds]
    ax.bar(np.arange(len(args.seeds)) + (k - 0.5) * width, means, width,
           label=f"cue + {t:g} s")
    ax.axhline(TARGETS[t], color=f"C{k}", ls=":", lw=1)
ax.set_xticks(range(len(args.seeds)), [str(s) for s in args.seeds])
ax.set_xlabel("random_state (calibration shuffle)")
ax.set_ylim(0.6, 0.95)
ax.set_ylabel("mean over subjects")
ax.set_title("mean per seed (dotted: targets)")
ax.legend(fontsize=8, loc="upper left")
fig.suptitle(f"ssvep-cca-lr (registered default) on {source}: the same held-out streams, "
             "calibration streamed in different shuffled orders")
fig.tight_layout()
fig.savefig(args.out / "accuracy_by_seed.png", dpi=110)
plt.close(fig)
print(f"figures written to {args.out.resolve()}")

# %%
if args.json:
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({
        "command": "python examples/ssvep_calibration_seeds.py --out "
                   "docs/images/ssvep_calibration_seeds --json docs/results/ssvep_seeds.json",
        "source": source, "subjects": subjects, "seeds": args.seeds,
        "score_at": list(SCORE_AT), "targets": {f"{t:g}": v for t, v in TARGETS.items()},
        "per_seed": {str(s): v for s, v in per_seed.items()}, "summary": summary,
        "subject_range": subject_range, "worse_at_4s_every_seed": worse_every_seed,
        "seconds": seconds}, indent=1) + "\n")
    print(f"results written to {args.json}")
