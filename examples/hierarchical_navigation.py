# %% [markdown]
# # Study I: low-level vs hierarchical BCI navigation
#
# The hierarchical SSVEP seed (Chung et al., "A hierarchical architecture for adaptive
# brain-computer interfacing", IJCAI 2011) in simulation, closed loop: a simulated user
# (`bcicore_robot.user.SimulatedUser`: a route planned on the room in the menu's 45-degree
# turns, commands timed for their latency) drives a walking robot
# (`bcicore_robot.plants.navigation.HomePlant`, pymunk) through the hierarchical menu
# (`bcicore.interface.menu.HierarchicalMenu`) from the lower-left start of the Study-I
# room, around a partition wall, to the goal in the lower right. The loop runs in steps
# of 0.25 s: the user attends an option or watches the robot, the selector turns
# attention into selections, the robot walks.
#
# 1. **Train by demonstration**: three low-level runs (Train | New/Existing, then
#    Left/Right/Stop; a Stop pauses: Save | Continue | Discard) whose GPS logs (0.5 Hz)
#    train a GP skill (position -> heading).
# 2. **Compare**: one low-level run and one hierarchical run (Test | task | Yes; the GP
#    drives and stops to ask where it doubts, the user guides) per simulated user.
#
# Every trial counts (a failure is charged the 600 s timeout on both times; a user who
# never stored a demonstration has a hierarchical failure at the timeout); the table has
# the shape of the seed's Table 1 with mean, median, std and bootstrap 95 % CIs, and the
# CI of each paired difference.
#
# The selector (`--eeg`):
#
# - `synthetic` (default): the user's attention drives a synthetic SSVEP EEG stream
#   (`bcicore.simulate.attention.SyntheticSSVEPStream`, each user's SNR drawn so that the
#   detector's 3-class accuracy is 77.5 % on average with an SD of 10 points) through the
#   real detector (`ssvep-cca-lr`, 2 s window, by plugin name: `--detector`) and the
#   selection policy (`evidence`), both calibrated on the user's own synthetic
#   calibration session (`bcicore.simulate.stream_users.StreamUsers`). Selections, their
#   latency and errors, and the false selections while the user watches the robot come
#   out of the signal; a false Stop stops the robot.
# - `real`: the same with one ssvep-exo subject's EEG (`--subjects`, default 1-8):
#   calibrated on the subject's first session, the other sessions' recorded trials
#   spliced by attention (rest trials while the user watches); `--trials` runs per
#   subject (new splice orders and plant noise), every subject reported.
# - `none`: the accuracy model `SimulatedSelector(--accuracy, --selection-time)` of the
#   earlier runs (uniform errors, no false selections).
#
# The "100 % accuracy" column is the accuracy model at 1.0 (deterministic figures).
#
# Run (the figures of docs/robot.md, one core each):
# `python examples/hierarchical_navigation.py --trials 100 --n-jobs 1 --json
# docs/results/study1_stream_synthetic.json --out docs/images/study1_stream_synthetic`;
# `--eeg real --trials 4 --n-jobs 1 --json docs/results/study1_stream_real.json --out
# docs/images/study1_stream_real`; `--eeg none --trials 200 --n-jobs 1
# --replay-subjects 1 3 4 --json docs/results/study1_accuracy_model.json --out
# docs/images/study1_accuracy_model`; then `python docs/render.py` (the tables of
# docs/robot.md come from the JSON)

# %%
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bcicore.cli import parse_param  # noqa: E402
from bcicore_robot.plants.navigation import Room  # noqa: E402
from bcicore_robot.studies import (  # noqa: E402
    bootstrap_ci,
    charged,
    mean_difference,
    run_batch,
    study1_user,
    summarize,
)

#: The seed's Table 1 (means): low-level -> hierarchical
SEED_TABLE1 = {"selections": (20.0, 5.0), "task_time": (220.0, 112.0),
               "nav_time": (124.0, 73.0)}
METRICS = ("selections", "task_time", "nav_time")
MODES = ("low_level", "hierarchical")
FREQS = (13.0, 17.0, 21.0)  # ssvep-exo stimulation frequencies, one per menu option
TIMEOUT = 600.0


# %% [markdown]
# ## Selectors: the stream-driven users, or the accuracy model

# %%
def parse_params(pairs: list[str]) -> dict:
    """``["window=2.0", "Cs=[0.1, 1]"]`` -> ``{"window": 2.0, "Cs": [0.1, 1]}`` (JSON values)."""
    return dict(parse_param(pair) for pair in pairs)


def detector_params(args) -> dict:
    """The self-paced configuration of ``--detector``, overridden by ``--detector-param``."""
    from bcicore.simulate.attention import self_paced_params

    return {**self_paced_params(args.detector), **parse_params(args.detector_param)}


def selector_factory(args, subject: int | None = None):
    """``make_selector(seed, day=1)`` for ``--eeg`` (None: the accuracy model)."""
    if args.eeg == "none":
        return None
    from bcicore.simulate.stream_users import StreamUsers

    detector = (args.detector, detector_params(args))
    return StreamUsers(args.eeg, subject=subject, detector=detector,
                       policy=(args.policy, {}), data_path=exo_folder(args.data))


class ReplayFactory:
    """A ReplaySelector for one ssvep-exo subject (picklable, so joblib/dask can ship it).

    One recorded 5 s trial per attempt through a fitted detector: a lookup of recorded
    outcomes (kept as a check; the continuous stream is ``--eeg real``).
    """

    def __init__(self, subject: int):
        self.subject = subject

    def __call__(self, seed: int, day: int = 1):
        from bcicore import ssvep
        from bcicore.interface.selectors import ReplaySelector
        from bcicore.io.datasets import load_ssvep_exo

        sessions = load_ssvep_exo(self.subject)
        Xtr, ytr = sessions[0].epochs(0.0, 5.0)
        det = ssvep.TDCCASSVEP(sfreq=256.0, freqs=FREQS).fit(Xtr, ytr)
        return ReplaySelector.from_session(det, sessions[-1], FREQS, random_state=seed)


# %% [markdown]
# ## The table: every trial, mean / median / std / bootstrap CI, paired differences

# %%
def false_rate(results: list[dict], mode: str, groups: list | None = None) -> dict:
    """False selections per minute of watching in ``mode``'s trials, with a bootstrap CI.

    The rate is pooled (false selections / minutes watched); the CI resamples users (or
    whole groups, e.g. real-EEG subjects) and recomputes the pooled ratio.
    """
    f = np.array([sum(t["false_selections"] for t in r[mode]) for r in results], float)
    w = np.array([sum(t["watch_time"] for t in r[mode]) for r in results], float) / 60.0
    rate = float(f.sum() / w.sum()) if w.sum() > 0 else 0.0
    rng = np.random.default_rng(0)
    members = ([np.array([i]) for i in range(len(results))] if groups is None else
               [np.flatnonzero(np.asarray(groups) == u) for u in np.unique(groups)])
    boot = []
    for _ in range(2000):
        pick = np.concatenate([members[j] for j in rng.integers(0, len(members),
                                                                 len(members))])
        boot.append(f[pick].sum() / w[pick].sum() if w[pick].sum() > 0 else 0.0)
    lo, hi = np.quantile(boot, [0.025, 0.975])
    return {"per_min": rate, "ci95": [float(lo), float(hi)], "false": int(f.sum()),
            "minutes": float(w.sum())}


def table(results: list[dict], groups: list | None = None) -> dict:
    """Per mode: the summary of every trial; plus the paired differences of the means.

    ``groups`` (one label per result, e.g. the real-EEG subject) makes every CI a
    cluster bootstrap: whole groups are resampled, since the runs of one subject share
    its calibration and recordings.
    """
    out: dict = {"ci_resamples": "subjects" if groups is not None else "users"}
    for mode in MODES:
        trials = [t for r in results for t in r[mode]]
        g = None if groups is None else [u for r, u in zip(results, groups, strict=True)
                                         for _ in r[mode]]
        s = summarize(trials, METRICS, timeout=TIMEOUT, groups=g)
        s["interrupts_per_trial"] = float(np.mean([t["interrupts"] for t in trials]))
        s["false_per_min_watching"] = false_rate(results, mode, groups)
        ok = [t for t in trials if t["success"] and t["shortest_path"] > 0]
        s["path_ratio_median"] = float(np.median(
            [t["path_length"] / t["shortest_path"] for t in ok])) if ok else float("nan")
        out[mode] = s
    keep = [i for i, r in enumerate(results) if r["low_level"] and r["hierarchical"]]
    paired = [results[i] for i in keep]
    g = None if groups is None else np.asarray([groups[i] for i in keep])
    out["difference"] = {}
    for k in METRICS:
        a = [charged(r["low_level"][0], k, TIMEOUT) for r in paired]
        b = [charged(r["hierarchical"][0], k, TIMEOUT) for r in paired]
        out["difference"][k] = mean_difference(a, b, paired=True)
        if g is not None:
            ci = bootstrap_ci(np.subtract(a, b), groups=g)
            out["difference"][k].update(ci95=list(ci), excludes_zero=bool(ci[0] > 0
                                                                         or ci[1] < 0))
        out["difference"][k]["hierarchical_lower_in_median"] = bool(np.median(b) < np.median(a))
    out["ratios"] = {k: {"ours": out["low_level"][k]["mean"] / out["hierarchical"][k]["mean"],
                         "seed": SEED_TABLE1[k][0] / SEED_TABLE1[k][1]} for k in METRICS}
    # bootstrap CI of the ratio of means (users, or groups, resampled; pairs kept together)
    rng = np.random.default_rng(0)
    members = ([np.arange(len(paired))[:, None]] if g is None
               else [np.flatnonzero(g == u) for u in np.unique(g)])
    for k in METRICS:
        a = np.array([charged(r["low_level"][0], k, TIMEOUT) for r in paired])
        b = np.array([charged(r["hierarchical"][0], k, TIMEOUT) for r in paired])
        if g is None:
            idx = rng.integers(0, len(a), (2000, len(a)))
            boot = a[idx].mean(axis=1) / b[idx].mean(axis=1)
        else:
            picks = rng.integers(0, len(members), (2000, len(members)))
            boot = np.array([a[np.concatenate([members[j] for j in p])].mean()
                             / b[np.concatenate([members[j] for j in p])].mean()
                             for p in picks])
        out["ratios"][k]["ci95"] = [float(q) for q in np.quantile(boot, [0.025, 0.975])]
    return out


def verify_users(make, seeds, detector: str, detector_params: dict) -> dict:
    """The drawn accuracies of synthetic users against their measured target-trial accuracy.

    For each user ``seed`` the pseudo-online target-trial accuracy of a synthetic user of
    the same SNR (``measure_accuracy``: fit on one synthetic session, the other's trials
    scored at cue + 4 s, both folds) — the check that the users' SNRs give the accuracy
    they were drawn for (the curve of ``StreamUsers.curve``).
    """
    from bcicore.simulate.attention import measure_accuracy

    drawn, snr = (np.array(v) for v in zip(*(make.draw(s) for s in seeds)))
    measured = np.array([measure_accuracy(float(x), 1, detector, detector_params,
                                          random_state=[int(s), 991])[0]
                         for s, x in zip(seeds, snr, strict=True)])
    return {"users": len(drawn), "seeds": [int(s) for s in seeds],
            "drawn_mean": float(drawn.mean()), "drawn_sd": float(drawn.std(ddof=1)),
            "measured_mean": float(measured.mean()),
            "measured_sd": float(measured.std(ddof=1)),
            "measured_ci95": list(bootstrap_ci(measured)),
            "drawn": drawn.round(4).tolist(), "measured": measured.round(4).tolist(),
            "curve": dict(make.curve)}


def closed_loop(results: list[dict]) -> dict:
    """What the selectors measured over the users' whole sessions (training included).

    Per user: the share of selections that were the attended option
    (``selection_accuracy``; false selections count as wrong), the selection time the
    user anticipated (the calibration's median latency), the share of EEG streamed while
    the stimuli paused after selections; pooled: false selections per minute of
    watching (every trial of every user).
    """
    stats = [r.get("selector") or {} for r in results]
    out: dict = {"users": len(results),
                 "selection_time_mean": float(np.mean([r["selection_time"] for r in results]))}
    trials = [t for r in results for k in ("train", *MODES) for t in r[k]]
    watch = sum(t["watch_time"] for t in trials)
    out["false_selections"] = int(sum(t["false_selections"] for t in trials))
    out["watch_minutes"] = watch / 60.0
    out["false_selections_per_min_watching"] = (out["false_selections"] / (watch / 60.0)
                                                if watch > 0 else 0.0)
    if not all(s.get("selections") for s in stats):
        return out
    acc = np.array([(s["selections"] - s["errors"] - s["false"]) / s["selections"]
                    for s in stats])
    out.update({
        "selection_accuracy_mean": float(acc.mean()),
        "selection_accuracy_sd": float(acc.std(ddof=1)) if acc.size > 1 else 0.0,
        "selection_accuracy_ci95": list(bootstrap_ci(acc)),
        "blank_share": float(sum(s["blank_time"] for s in stats)
                             / sum(s["time"] for s in stats)),
        "stream_hours": float(sum(s["time"] for s in stats) / 3600.0),
        "offscreen": int(sum(s["offscreen"] for s in stats)),
        "timeouts": int(sum(s.get("timeouts", 0) for s in stats)),
        "held_back": int(sum(s.get("held_back", 0) for s in stats))})
    drawn = [s["user"]["accuracy"] for s in stats if "accuracy" in s.get("user", {})]
    if drawn:
        out["drawn_accuracy_mean"] = float(np.mean(drawn))
        out["drawn_accuracy_sd"] = float(np.std(drawn, ddof=1)) if len(drawn) > 1 else 0.0
    return out


def perfect_user(results: list[dict]) -> dict:
    """The 100 %-accuracy figures (the seed's "min" column): selections, path ratio."""
    low = [t for r in results for t in r["low_level"]]
    hier = [t for r in results for t in r["hierarchical"]]
    return {"low_level_selections": max(t["selections"] for t in low),
            "hierarchical_selections": max(t["selections"] for t in hier),
            "low_level_path_ratio": max(t["path_length"] / t["shortest_path"] for t in low),
            "low_level_task_time": max(t["task_time"] for t in low),
            "hierarchical_task_time": max(t["task_time"] for t in hier),
            "low_level_nav_time": max(t["nav_time"] for t in low),
            "hierarchical_nav_time": max(t["nav_time"] for t in hier),
            "success": all(t["success"] for t in low + hier), "users": len(results)}


def _fmt(s: dict, k: str) -> str:
    lo, hi = s[k]["ci95"]
    return f"{s[k]['mean']:.1f} [{lo:.1f}, {hi:.1f}] | {s[k]['median']:.1f} | {s[k]['std']:.1f}"


def markdown(result: dict) -> str:
    """The result as markdown tables (printed; docs/robot.md's come from docs/render.py)."""
    tab, per = result["table"], result["perfect"]
    names = {"selections": "selections", "task_time": "task time (s)",
             "nav_time": "navigation time (s)"}
    lines = [f"Measured {result['date']}: {result['trials']} simulated users (seeds "
             f"{result['seed']}-{result['seed'] + result['trials'] - 1})"
             + (f" per subject {result['subjects']}" if result.get("subjects") else "")
             + f", {result['selector']}, `--n-jobs {result['n_jobs']}`, "
             f"{result['seconds']:.0f} s.", "",
             "| metric | low-level mean [95 % CI] | median | std | hierarchical mean "
             "[95 % CI] | median | std | low − hier [95 % CI] | low/hier [95 % CI] (seed) | "
             "100 % accuracy: low / hier |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for k in METRICS:
        d = tab["difference"][k]
        lines.append(
            f"| {names[k]} | {_fmt(tab['low_level'], k)} | {_fmt(tab['hierarchical'], k)} "
            f"| {d['difference']:.1f} [{d['ci95'][0]:.1f}, {d['ci95'][1]:.1f}] | "
            f"{tab['ratios'][k]['ours']:.2f} [{tab['ratios'][k]['ci95'][0]:.2f}, "
            f"{tab['ratios'][k]['ci95'][1]:.2f}] ({tab['ratios'][k]['seed']:.2f}) | "
            f"{per['low_level_' + k]:.0f} / {per['hierarchical_' + k]:.0f} |")
    lo, hi = tab["low_level"], tab["hierarchical"]
    cl = result["closed_loop"]
    lines += [
        f"| success rate [95 % CI] | {lo['success_rate']:.3f} [{lo['success_ci95'][0]:.3f}, "
        f"{lo['success_ci95'][1]:.3f}] | | | {hi['success_rate']:.3f} "
        f"[{hi['success_ci95'][0]:.3f}, {hi['success_ci95'][1]:.3f}] | | | | | |", "",
        f"Failures: low-level {lo['failures'] or 'none'}, hierarchical "
        f"{hi['failures'] or 'none'}. Interrupts (asks) per hierarchical trial "
        f"{hi['interrupts_per_trial']:.2f}. Training: {result['train_attempts_per_user']:.2f}"
        f" low-level runs per user for 3 stored demonstrations; mistaken saves "
        f"{result['mistaken_saves_per_run']:.4f} per training run "
        f"({result['mistaken_saves']} in {result['train_runs']} runs). False selections "
        f"while watching: low-level {lo['false_selections_per_min_watching']:.2f}/min, "
        f"hierarchical {hi['false_selections_per_min_watching']:.2f}/min, all trials "
        f"{cl['false_selections_per_min_watching']:.2f}/min. Path / shortest "
        f"route (median of successful trials): low-level {lo['path_ratio_median']:.2f}, "
        f"hierarchical {hi['path_ratio_median']:.2f}; at 100 % accuracy "
        f"{per['low_level_path_ratio']:.3f}."]
    if "selection_accuracy_mean" in cl:
        lines += ["", f"Closed loop: selections of the attended option "
                  f"{cl['selection_accuracy_mean']:.3f} (users' mean, SD "
                  f"{cl['selection_accuracy_sd']:.3f}); anticipated selection time "
                  f"{cl['selection_time_mean']:.2f} s; stimuli paused "
                  f"{cl['blank_share']:.1%} of the stream; "
                  + (f"drawn target-trial accuracy {cl['drawn_accuracy_mean']:.3f} (SD "
                     f"{cl['drawn_accuracy_sd']:.3f})." if "drawn_accuracy_mean" in cl
                     else "")]
    for subject, row in (result.get("per_subject") or {}).items():
        t = row["table"]
        cells = " | ".join(
            f"{t[m]['selections']['mean']:.1f} / {t[m]['task_time']['mean']:.0f} / "
            f"{t[m]['success_rate']:.2f}" for m in MODES)
        if subject == next(iter(result["per_subject"])):
            lines += ["", "| subject | low-level selections / task s / success | "
                      "hierarchical selections / task s / success | selection accuracy |",
                      "|---|---|---|---|"]
        lines.append(f"| {subject} | {cells} | "
                     f"{row['closed_loop'].get('selection_accuracy_mean', float('nan')):.3f} |")
    if result.get("replay"):
        lines += ["", "ReplaySelector (ssvep-exo, `TDCCASSVEP` fitted on session 1, session "
                  "2's recorded 5 s trials replayed, one user per subject: a lookup of "
                  "recorded outcomes, not a stream):", "",
                  "| subject | low-level selections / task s / nav s | hierarchical "
                  "selections / task s / nav s | success low / hier |", "|---|---|---|---|"]
        for row in result["replay"]:
            cells = []
            for mode in MODES:
                m = row[mode]
                cells.append(f"{m['selections']['mean']:.0f} / {m['task_time']['mean']:.0f}"
                             f" / {m['nav_time']['mean']:.0f}")
            lines.append(f"| {row['subject']} | {cells[0]} | {cells[1]} | "
                         f"{row['low_level']['success_rate']:.0f} / "
                         f"{row['hierarchical']['success_rate']:.0f} |")
    return "\n".join(lines)


# %% [markdown]
# ## Figures: Fig. 3 (demonstrations, learned field, autonomous run) and Table 1

# %%
def fig_field(out: Path, result: dict, title: str) -> None:
    """One user's stored demonstrations, the skill they train and its hierarchical run.

    The skill is rebuilt from the demonstrations the user stored (the session's GP
    template fitted on them: what the hierarchical run started from).
    """
    from bcicore_robot.policies import HeadingPolicy

    demos = [np.asarray(d) for d in result["trajectories"]["train"]]
    runs = result["trajectories"]["hierarchical"]
    if not demos or not runs:
        return
    room = Room.study1()
    pol = HeadingPolicy().fit(demos)
    gx, gy = np.meshgrid(np.linspace(0.2, room.width - 0.2, 28),
                         np.linspace(0.2, room.height - 0.2, 19))
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    free = room.clearance(grid) > 0.05
    h, sd = pol.predict(grid), pol.predict_std(grid)
    fig, ax = plt.subplots(figsize=(8, 5.5))
    q = ax.quiver(grid[free, 0], grid[free, 1], np.cos(h[free]), np.sin(h[free]), sd[free],
                  cmap="viridis_r", clim=(0, 1), scale=40, width=0.003)
    fig.colorbar(q, ax=ax, label=f"GP std (stop above {pol.std_threshold:.2f})")
    room.draw(ax)
    for i, d in enumerate(demos):
        ax.plot(d[:, 0], d[:, 1], "o-", ms=3, color="tab:orange", alpha=0.7,
                label="demonstrations (GPS, 0.5 Hz)" if i == 0 else None)
    hier = result["hierarchical"][0]
    traj = np.asarray(runs[0])
    ax.plot(traj[:, 1], traj[:, 2], "-", color="tab:red", lw=2,
            label=f"hierarchical run ({hier['auto_time']:.0f} s autonomous, "
                  f"{hier['interrupts']} interrupts)")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"Study I, user {result['seed']} ({title}): demonstrations, learned "
                 "heading field, autonomous run", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "study1_field.png", dpi=110)
    plt.close(fig)


def fig_paths(out: Path, results: list[dict]) -> None:
    """Low-level and hierarchical paths of the first users, over the room (Fig. 3)."""
    room = Room.study1()
    # tall enough for two equal-aspect rooms and their titles (4.2 in cut the titles)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.9))
    for ax, mode, color in zip(axes, MODES, ("0.3", "tab:blue"), strict=True):
        room.draw(ax)
        for r in results[:12]:
            for traj in r.get("trajectories", {}).get(mode, []):
                t = np.asarray(traj)
                ax.plot(t[:, 1], t[:, 2], "-", color=color, lw=0.8, alpha=0.6)
        ax.set_title(f"{mode.replace('_', '-')} runs (12 users)")
    fig.tight_layout()
    fig.savefig(out / "study1_paths.png", dpi=110, bbox_inches="tight")
    plt.close(fig)


def fig_table(out: Path, tab: dict) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(10, 3.2))
    for ax, k in zip(axes, METRICS, strict=True):
        m = [tab[mode][k]["mean"] for mode in MODES]
        ci = np.array([tab[mode][k]["ci95"] for mode in MODES])
        med = [tab[mode][k]["median"] for mode in MODES]
        ax.bar(["low-level", "hierarchical"], m, yerr=[m - ci[:, 0], ci[:, 1] - m],
               color=["0.6", "tab:blue"], capsize=4, label="mean, 95 % CI")
        ax.plot([0, 1], med, "wo", mec="k", label="median")
        ax.plot([0, 1], SEED_TABLE1[k], "k*", ms=10, label="seed (mean)")
        ax.set_title(k.replace("_", " ") + (" (s)" if "time" in k else ""))
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "study1_table1.png", dpi=110)
    plt.close(fig)


# %%
def replay(subjects, seed: int, n_jobs: int) -> list[dict]:
    try:
        from bcicore.io.datasets import dataset_path

        dataset_path("ssvep-exo")
    except Exception as exc:
        print(f"ssvep-exo not found ({exc}): skipping the ReplaySelector part. Get the data "
              "from github.com/sylvchev/dataset-ssvep-exoskeleton into ../shared/data.")
        return []
    rows = []
    for subject in subjects:
        res = run_batch(study1_user, [seed], n_jobs=n_jobs, desc=f"replay S{subject}",
                        make_selector=ReplayFactory(subject), selection_time=5.0)
        tab = {mode: summarize([t for r in res for t in r[mode]], METRICS, TIMEOUT,
                               n_boot=200) for mode in MODES}
        rows.append({"subject": subject, **tab})
        print(f"replay subject {subject}: low-level "
              f"{tab['low_level']['selections']['mean']:.0f} selections, hierarchical "
              f"{tab['hierarchical']['selections']['mean']:.0f}")
    return rows


def hold_attempts(sel, rest_min: float = 4.0, attempts: int = 8) -> dict:
    """False selections while watching and selection latency of one stream selector.

    ``rest_min`` minutes of watching (rest EEG) with ``sel.autonomous`` set (the robot
    drives itself), then ``attempts`` attempts per stimulus, each after 4 s of watching and
    at most 20 s long (a miss counts 20 s).
    """
    sel.autonomous = True
    false = sum(sel.step(None, 3, 0.25) is not None for _ in range(int(rest_min * 240)))
    lat, right, miss = [], 0, 0
    for k in range(attempts * 3):
        i = k % 3
        for _ in range(16):
            sel.step(None, 3, 0.25)
        t, got = 0.0, None
        while t < 20.0 and got is None:
            got = sel.step(i, 3, 0.25)
            t += 0.25
        sel.reset()
        miss += got is None
        right += got is not None and got.index == i
        lat.append(t if got is not None else 20.0)
    return {"false_per_min": false / rest_min, "false": int(false), "rest_min": rest_min,
            "median_latency": float(np.median(lat)), "mean_latency": float(np.mean(lat)),
            "right": right / (attempts * 3), "miss": miss, "held_back": sel.n_held_back}


def hold_grid(args) -> dict:
    """``StreamSelector.hold`` per ssvep-exo subject (``--hold-grid``): the grid the
    studies' default was chosen on, leave one subject out (docs/robot.md §5.4)."""
    from bcicore.simulate.stream_users import StreamUsers

    grid: dict = {}
    for subject in args.subjects:
        make = StreamUsers("real", subject=subject, data_path=exo_folder(args.data))
        grid[str(subject)] = {}
        for hold in args.hold_grid:
            sel = make(100, day=1)
            sel.hold = float(hold)
            grid[str(subject)][str(float(hold))] = hold_attempts(sel)
            print(subject, hold, grid[str(subject)][str(float(hold))])
    return grid


def hold_loso(grid: dict, bound: float = 0.5) -> dict:
    """The hold a new subject gets, chosen leave one subject out on ``grid``.

    Rule (fixed before the choice, in the spirit of a bounded false rate): the smallest
    hold whose worst training subject has at most ``bound`` false selections per minute
    of watching, else the one with the lowest worst case. Pooled rates get an exact
    Poisson 95 % CI.
    """
    from scipy.stats import chi2

    subjects = sorted(grid, key=int)
    holds = sorted(grid[subjects[0]], key=float)

    def worst(train, h):
        return max(grid[s][h]["false_per_min"] for s in train)

    def choose(train):
        ok = [h for h in holds if worst(train, h) <= bound + 1e-12]
        return ok[0] if ok else min(holds, key=lambda h: worst(train, h))

    def pooled(rows):
        f, m = sum(r["false"] for r in rows), sum(r["rest_min"] for r in rows)
        lo = chi2.ppf(0.025, 2 * f) / 2 if f else 0.0
        return {"per_min": f / m, "false": f, "minutes": m,
                "ci95": [float(lo / m), float(chi2.ppf(0.975, 2 * f + 2) / 2 / m)]}

    loso = {s: {"hold": float(h), **grid[s][h]}
            for s in subjects for h in [choose([t for t in subjects if t != s])]}
    return {"rule": f"smallest hold whose worst training subject has <= {bound} false "
                    "selections per minute of watching", "bound_per_min": bound,
            "holds": [float(h) for h in holds], "loso": loso,
            "chosen_all_subjects": float(choose(subjects)),
            "pooled": {h: pooled([grid[s][h] for s in subjects]) for h in holds},
            "pooled_loso": pooled(list(loso.values())),
            "median_latency_by_hold": {h: float(np.mean([grid[s][h]["median_latency"]
                                                          for s in subjects]))
                                       for h in holds}}


def study(args, seeds, make, desc: str) -> dict:
    """Study I for ``seeds`` with one selector factory: results and their summaries."""
    res = run_batch(study1_user, seeds, n_jobs=args.n_jobs, desc=desc,
                    accuracy=args.accuracy, selection_time=args.selection_time,
                    make_selector=make, keep_trajectories=not args.no_figures)
    train = [t for r in res for t in r["train"]]
    return {
        "results": res, "table": table(res), "closed_loop": closed_loop(res),
        "train_attempts_per_user": len(train) / max(len(res), 1),
        "train_runs": len(train),
        "mistaken_saves": int(sum(t["mistaken_saves"] for t in train)),
        "mistaken_saves_per_run": sum(t["mistaken_saves"] for t in train) / max(len(train), 1),
        "users_without_skill": sum(r["task"] is None for r in res),
    }


def per_user(res: list[dict]) -> list[dict]:
    """One flat row per user (for checks of the statistics by subsampling)."""
    rows = []
    for r in res:
        row = {"seed": r["seed"], "train_runs": len(r["train"]),
               "skill": r["task"] is not None, "selection_time": r["selection_time"]}
        for mode in MODES:
            t = r[mode][0]
            row.update({f"{mode}_{k}": charged(t, k, TIMEOUT) for k in METRICS})
            row.update({f"{mode}_success": bool(t["success"]),
                        f"{mode}_interrupts": int(t["interrupts"]),
                        f"{mode}_false": int(t["false_selections"]),
                        f"{mode}_watch_time": float(t["watch_time"])})
        sel = r.get("selector") or {}
        if sel.get("selections"):
            row["selection_accuracy"] = (sel["selections"] - sel["errors"] - sel["false"]) \
                / sel["selections"]
            if "accuracy" in sel.get("user", {}):
                row["drawn_accuracy"] = sel["user"]["accuracy"]
        rows.append(row)
    return rows


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(
        description="Study I of the hierarchical SSVEP seed in closed-loop simulation: "
                    "low-level vs hierarchical navigation (Table 1, Fig. 3), the BCI "
                    "driven by an EEG stream (synthetic users or real subjects) or by an "
                    "accuracy model.")
    parser.add_argument("--trials", type=int, default=40,
                        help="simulated users (one low-level and one hierarchical test "
                             "each); with --eeg real, users per subject")
    parser.add_argument("--seed", type=int, default=0, help="first user's seed")
    parser.add_argument("--json", default=None, help="write the results here (JSON)")
    parser.add_argument("--out", default="figures/hierarchical_navigation",
                        help="folder of the figures and table1.md")
    parser.add_argument("--eeg", choices=("synthetic", "real", "none"), default="synthetic",
                        help="synthetic: attention-driven synthetic EEG per user through the "
                             "detector and policy; real: ssvep-exo subjects' EEG spliced by "
                             "attention; none: the SimulatedSelector accuracy model")
    parser.add_argument("--subjects", type=int, nargs="+", default=list(range(1, 9)),
                        help="ssvep-exo subjects (--eeg real)")
    parser.add_argument("--data", type=Path, default=None,
                        help="folder holding ssvep-exo/, as BCICORE_DATA names it (--eeg "
                             "real; default: BCICORE_DATA or ../shared/data)")
    parser.add_argument("--detector", default="ssvep-cca-lr",
                        help="streaming detector plugin name (--eeg synthetic|real)")
    parser.add_argument("--detector-param", action="append",
                        default=[],
                        help="detector parameter NAME=JSON (repeatable), over the "
                             "self-paced configuration (window=2.0, and accumulate=false "
                             "where the detector has it: the policy accumulates)")
    parser.add_argument("--policy", default="evidence",
                        help="selection policy plugin name (--eeg synthetic|real)")
    parser.add_argument("--accuracy", type=float, default=0.775,
                        help="3-class accuracy of the accuracy model (--eeg none)")
    parser.add_argument("--selection-time", type=float, default=4.0,
                        help="seconds of attention per selection (--eeg none)")
    parser.add_argument("--n-jobs", type=int, default=2, help="joblib workers")
    parser.add_argument("--replay-subjects", type=int, nargs="*", default=[],
                        help="ssvep-exo subjects for the ReplaySelector check (a lookup of "
                             "recorded trials; --eeg none only; default: none)")
    parser.add_argument("--verify-users", type=int, default=0,
                        help="--eeg synthetic: measure the target-trial accuracy of this "
                             "many of the users' SNRs (pseudo-online, ~10 s each) against "
                             "the accuracy they were drawn for (default 0: skip)")
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")
    parser.add_argument("--hold-grid", type=float, nargs="*", default=None,
                        help="only measure false selections while watching and latency per "
                             "--subjects for these StreamSelector.hold values (s) and write "
                             "the grid to --json (the leave-one-subject-out choice of hold)")
    args = parser.parse_args(argv)
    skipped: dict = {}
    if args.eeg == "real" or args.hold_grid:
        # a real-EEG user calibrates on one session and streams the others: a subject
        # with one usable session is named and left out, not a crash of the whole run
        from bcicore.errors import DataNotFoundError, ValidationError
        from bcicore.io.datasets import load_ssvep_exo_subjects

        try:
            kept, skipped = load_ssvep_exo_subjects(args.subjects,
                                                    path=exo_folder(args.data))
        except (DataNotFoundError, ValidationError) as exc:  # needs usable recordings
            raise SystemExit(f"--eeg real: {exc}") from None
        for subject, why in skipped.items():
            print(f"subject {subject:02d} skipped: {why}")
        args.subjects = list(kept)
    if args.hold_grid:
        measured = hold_grid(args)
        grid = {"grid": measured, **hold_loso(measured), "date": time.strftime("%Y-%m-%d"),
                "command": "python examples/hierarchical_navigation.py " + " ".join(
                    argv if argv is not None else __import__("sys").argv[1:])}
        if args.json:
            Path(args.json).write_text(json.dumps(grid, indent=1))
        return grid
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    seeds = range(args.seed, args.seed + args.trials)
    per_subject: dict = {}
    if args.eeg == "real":
        runs = []
        for subject in args.subjects:
            got = study(args, seeds, selector_factory(args, subject), f"subject {subject}")
            per_subject[f"{subject:02d}"] = {k: v for k, v in got.items() if k != "results"}
            per_subject[f"{subject:02d}"]["users"] = per_user(got["results"])
            runs.append(got["results"])
        res = [r for rs in runs for r in rs]
        subjects = [s for s, rs in zip(args.subjects, runs, strict=True) for _ in rs]
        main_study = {"results": res, "table": table(res, groups=subjects),
                      "closed_loop": closed_loop(res)}
        train = [t for r in res for t in r["train"]]
        main_study.update({
            "train_attempts_per_user": len(train) / max(len(res), 1),
            "train_runs": len(train),
            "mistaken_saves": int(sum(t["mistaken_saves"] for t in train)),
            "mistaken_saves_per_run": sum(t["mistaken_saves"] for t in train)
            / max(len(train), 1),
            "users_without_skill": sum(r["task"] is None for r in res)})
    else:
        main_study = study(args, seeds, selector_factory(args), "study I")
        res = main_study["results"]
    perfect = run_batch(study1_user, range(args.seed, args.seed + min(args.trials, 5)),
                        n_jobs=args.n_jobs, desc="100% accuracy", accuracy=1.0,
                        selection_time=args.selection_time)
    make = selector_factory(args) if args.eeg != "real" else None  # real: one per subject
    verification = (verify_users(make, list(seeds)[:args.verify_users], args.detector,
                                 detector_params(args))
                    if args.verify_users and args.eeg == "synthetic" else None)
    result = {
        **{k: v for k, v in main_study.items() if k != "results"},
        "perfect": perfect_user(perfect), "seed_table1": SEED_TABLE1,
        "selector": (f"SimulatedSelector({args.accuracy}, {args.selection_time} s)"
                     if args.eeg == "none" else repr(make) if make is not None
                     else f"StreamUsers(real EEG, subjects {args.subjects})"),
        "eeg": args.eeg, "accuracy": args.accuracy, "selection_time": args.selection_time,
        "detector": args.detector, "detector_params": detector_params(args),
        "policy": args.policy, "trials": args.trials, "seed": args.seed,
        "stream_selector": ({"hold": 1.0, "max_wait": 10.0, "blank": "rest", "max_blank": 3.0}
                            if args.eeg != "none" else None),
        "user_model": {"max_selection_time": 4.0, "replan": True},
        "n_jobs": args.n_jobs, "timeout_s": TIMEOUT, "date": time.strftime("%Y-%m-%d"),
        "subjects": args.subjects if args.eeg == "real" else None,
        **({"skipped": {str(s): why for s, why in skipped.items()}} if skipped else {}),
        "per_subject": per_subject or None,
        "verification": verification,
        "users": per_user(res) if args.eeg != "real" else None,
        "replay": replay(args.replay_subjects, args.seed, args.n_jobs)
        if args.replay_subjects and args.eeg == "none" else [],
        "command": "python examples/hierarchical_navigation.py " + " ".join(
            argv if argv is not None else __import__("sys").argv[1:]),
    }
    result["seconds"] = time.perf_counter() - t0
    text = markdown(result)
    print(text)
    (out / "table1.md").write_text(text + "\n")
    if not args.no_figures:
        fig_table(out, result["table"])
        fig_paths(out, res)
        title = ("accuracy model" if args.eeg == "none" else f"{args.eeg} EEG"
                 + (f", subject {args.subjects[0]}" if args.eeg == "real" else ""))
        fig_field(out, res[0], title)
        print(f"figures written to {out.resolve()}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    return result


def exo_folder(data: Path | None) -> Path | None:
    """The ssvep-exo folder inside ``--data`` (the folder holding ssvep-exo/, as
    BCICORE_DATA), or None to let bcicore.datasets search."""
    return None if data is None else data / "ssvep-exo"


if __name__ == "__main__":
    main()
