# %% [markdown]
# # Study II: uncertainty-aware skills and multitasking (GP vs GRNN)
#
# The second study of the hierarchical SSVEP seed (Chung et al., IJCAI 2011) in
# closed-loop simulation. The Study-II room (`Room.study2()`, 2.25x the Study-I area,
# furniture, six starts S1-S6, two overhead lights) and a simulated user whose BCI is
# driven by an EEG stream (`--eeg synthetic`, default: the user's attention drives
# synthetic SSVEP EEG through the real detector `ssvep-cca-lr` and the `evidence`
# selection policy, calibrated on the user's own calibration session; users' accuracies
# drawn with mean 77.5 % and SD 10 points, `bcicore.simulate.stream_users.StreamUsers`;
# the same user, calibration and SNR on both days, new EEG noise on day 2;
# `--eeg real --subject N`: an ssvep-exo subject's EEG spliced by attention; `--eeg none`:
# the accuracy model `SimulatedSelector(0.775, 4 s)`):
#
# - **Day 1**: alternate training and testing: a low-level demonstration from S1, a
#   hierarchical test from S2, train S3, test S4, train S5, test S6. In a test the skill
#   drives; the GP skill stops and asks (Guide | Exit) where its std is above threshold or
#   the demonstrations disagree; the user guides the robot to the goal and the guidance
#   is saved and added to the skill (`partial_fit`).
# - **Day 2**: a new session; the skill is loaded from the skill store
#   (`bcicore.skills.SkillStore`, SQLite, no pickle) and tested from all six starts.
# - While the skill drives, the user switches both lights on through the menu
#   (multitasking: the BCI is free because the robot needs no steering). False
#   selections while the user watches the robot reach it through the policy (a false
#   Stop stops the skill) and are reported per minute of watching.
#
# The same protocol runs with a GRNN (Matlab `newgrnn`, the seed's "RBF network"), which
# has no notion of uncertainty and never asks. Reported: success rate per learner with
# bootstrap 95 % CIs (users resampled) and the CI of the paired GP - GRNN difference (seed
# Fig. 6), navigation time and selections in low-level vs hierarchical mode per day and
# the share of navigation time that is hierarchical (Fig. 5), the light switches, and
# trajectories over the GP's confidence region (Fig. 4). No data folder is needed.
#
# Run: `python examples/uncertainty_multitasking.py --trials 20 --n-jobs 1
# --json docs/results/study2_stream.json --out docs/images/study2_stream` (`--eeg none
# --trials 40 --json docs/results/study2_accuracy_model.json --out
# docs/images/study2_accuracy_model` for the accuracy model),
# then `python docs/render.py` (the tables of docs/robot.md come from the JSON)

# %%
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bcicore.cli import parse_param  # noqa: E402
from bcicore.skills import SkillStore  # noqa: E402
from bcicore_robot.plants.navigation import Room  # noqa: E402
from bcicore_robot.studies import (  # noqa: E402
    bootstrap_ci,
    mean_difference,
    run_batch,
    study2_user,
    summarize,
)

LEARNERS = ("gp", "grnn")
DAYS = ("day1", "day2")
TIMEOUT = 600.0


# %%
def tests(result: dict, day: str | None = None) -> list[dict]:
    days = DAYS if day is None else (day,)
    return [t for d in days for t in result[d] if t["phase"] == "test"]


def day_summary(results: list[dict], day: str) -> dict:
    """Per test trial: navigation time and selections by mode, the hierarchical share."""
    trials = [t for r in results for t in tests(r, day)]
    if not trials:
        return {"n": 0}
    users = np.array([r["seed"] for r in results for _ in tests(r, day)])
    guided = np.array([t["guided_time"] for t in trials])
    auto = np.array([t["auto_time"] for t in trials])
    low = np.array([t["low_level_selections"] for t in trials], dtype=float)
    high = np.array([t["selections"] - t["low_level_selections"] for t in trials], float)

    def share(idx: np.ndarray) -> float:
        a, g = auto[idx].sum(), guided[idx].sum()
        return float(a / (a + g)) if a + g > 0 else float("nan")

    # bootstrap over users of the ratio of sums (users resampled, trials kept together)
    rng = np.random.default_rng(0)
    uniq = np.unique(users)
    members = [np.flatnonzero(users == u) for u in uniq]
    boots = [share(np.concatenate([members[i] for i in rng.integers(0, len(uniq),
                                                                    len(uniq))]))
             for _ in range(2000)]
    s = summarize(trials, ("selections", "task_time", "nav_time"), TIMEOUT, groups=users)
    return {
        "n": len(trials), "users": len(uniq),
        "nav_time": {"low_level": float(guided.mean()), "hierarchical": float(auto.mean())},
        "selections": {"low_level": float(low.mean()), "hierarchical": float(high.mean())},
        "hierarchical_time_share": share(np.arange(len(trials))),
        "hierarchical_time_share_ci95": [float(q) for q in np.quantile(boots, [0.025, 0.975])],
        "success_rate": s["success_rate"], "success_ci95": s["success_ci95"],
        "interrupts": float(np.mean([t["interrupts"] for t in trials])),
        "lights_while_driving": float(np.mean([t["lights_autonomous"] for t in trials])),
        "false_selections_per_min_watching": s["false_selections_per_min_watching"],
        "summary": s,
    }


def parse_params(pairs: list[str]) -> dict:
    """``["window=2.0"]`` -> ``{"window": 2.0}`` (values parsed as JSON where they are)."""
    return dict(parse_param(pair) for pair in pairs)


def detector_params(args) -> dict:
    """The self-paced configuration of ``--detector``, overridden by ``--detector-param``."""
    from bcicore.simulate.attention import self_paced_params

    return {**self_paced_params(args.detector), **parse_params(args.detector_param)}


def closed_loop(results: list[dict]) -> dict:
    """What the stream selectors measured over both days of every user (training too)."""
    trials = [t for r in results for d in DAYS for t in r[d]]
    watch = sum(t["watch_time"] for t in trials)
    false = int(sum(t["false_selections"] for t in trials))
    out: dict = {"users": len(results), "false_selections": false,
                 "watch_minutes": watch / 60.0,
                 "false_selections_per_min_watching": false / (watch / 60.0) if watch else 0.0,
                 "selection_time_mean": float(np.mean([r["selection_time"] for r in results]))}
    stats = [r["selector"][d] for r in results for d in DAYS if r.get("selector")]
    stats = [s for s in stats if s.get("selections")]
    if stats:
        acc = [(s["selections"] - s["errors"] - s["false"]) / s["selections"] for s in stats]
        out.update({"selection_accuracy_mean": float(np.mean(acc)),
                    "blank_share": float(sum(s["blank_time"] for s in stats)
                                         / sum(s["time"] for s in stats)),
                    "stream_hours": float(sum(s["time"] for s in stats) / 3600.0)})
        drawn = [s["user"]["accuracy"] for s in stats if "accuracy" in s.get("user", {})]
        if drawn:
            out["drawn_accuracy_mean"] = float(np.mean(drawn))
    return out


def user_success(results: list[dict]) -> np.ndarray:
    """Each user's success rate over its test trials of both days (every trial counted)."""
    return np.array([np.mean([t["success"] for t in tests(r)]) for r in results])


def learner_summary(results: list[dict]) -> dict:
    rates = user_success(results)
    trials = [t for r in results for t in tests(r)]
    fails: dict[str, int] = {}
    for t in trials:
        if t["failure"]:
            fails[t["failure"]] = fails.get(t["failure"], 0) + 1
    return {"success_rate": float(rates.mean()), "success_ci95": list(bootstrap_ci(rates)),
            "test_trials": len(trials), "failures": fails,
            "users_without_skill": sum(r["task"] is None for r in results),
            "multitasking": int(sum(t["lights_autonomous"] for t in trials)),
            "day1": day_summary(results, "day1"), "day2": day_summary(results, "day2")}


def markdown(result: dict) -> str:
    """The result as markdown tables (printed; docs/robot.md's come from docs/render.py)."""
    gp, grnn, diff = result["gp"], result["grnn"], result["gp_minus_grnn"]
    lines = [f"Measured {result['date']}: {result['trials']} simulated users per learner "
             f"(seeds {result['seed']}-{result['seed'] + result['trials'] - 1}), "
             f"{result['selector']}, `--n-jobs {result['n_jobs']}`, "
             f"{result['seconds']:.0f} s.", "",
             "| | GP | GRNN |", "|---|---|---|"]
    lines.append(f"| success rate, all test trials [95 % CI] (seed Fig. 6) | "
                 f"{gp['success_rate']:.3f} [{gp['success_ci95'][0]:.3f}, "
                 f"{gp['success_ci95'][1]:.3f}] | {grnn['success_rate']:.3f} "
                 f"[{grnn['success_ci95'][0]:.3f}, {grnn['success_ci95'][1]:.3f}] |")
    lines += [f"| failures (test trials, of {gp['test_trials']}) | {gp['failures'] or 'none'} "
              f"| {grnn['failures'] or 'none'} |",
              f"| light switches while the skill drove (total) | {gp['multitasking']} | "
              f"{grnn['multitasking']} |", "",
              f"GP − GRNN success rate: {diff['difference']:.3f} [{diff['ci95'][0]:.3f}, "
              f"{diff['ci95'][1]:.3f}] (users resampled).", "",
              "Per test trial, GP (seed Fig. 5):", "",
              "| | day 1 | day 2 |", "|---|---|---|"]
    d1, d2 = gp["day1"], gp["day2"]
    rows = (("navigation time (s), low-level", lambda d: f"{d['nav_time']['low_level']:.1f}"),
            ("navigation time (s), hierarchical",
             lambda d: f"{d['nav_time']['hierarchical']:.1f}"),
            ("selections, low-level", lambda d: f"{d['selections']['low_level']:.1f}"),
            ("selections, hierarchical", lambda d: f"{d['selections']['hierarchical']:.1f}"),
            ("hierarchical share of navigation time [95 % CI]",
             lambda d: f"{d['hierarchical_time_share']:.3f} "
                       f"[{d['hierarchical_time_share_ci95'][0]:.3f}, "
                       f"{d['hierarchical_time_share_ci95'][1]:.3f}]"),
            ("success rate", lambda d: f"{d['success_rate']:.3f}"),
            ("interrupts (asks)", lambda d: f"{d['interrupts']:.2f}"),
            ("light switches while the skill drove", lambda d: f"{d['lights_while_driving']:.2f}"),
            ("false selections per minute watching",
             lambda d: f"{d['false_selections_per_min_watching']:.2f}"))
    for name, f in rows:
        lines.append(f"| {name} | {f(d1)} | {f(d2)} |")
    return "\n".join(lines)


# %% [markdown]
# ## Figures

# %%
def fig_confidence(out: Path, seed: int, accuracy: float, make=None) -> None:
    """Day-2 trajectories over the GP's confidence region after day 1 (seed Fig. 4)."""
    room = Room.study2()
    with tempfile.TemporaryDirectory() as tmp:
        path = str(Path(tmp) / "skills.db")
        res = study2_user(seed, "gp", accuracy=accuracy, store_path=path,
                          keep_trajectories=True, make_selector=make)
        if res["task"] is None:
            return
        with SkillStore(path) as store:
            # the newest model of day 1 is the one day 2 started from
            day1 = [m.version for m in store.models(res["task"]) if m.meta.get("day") == 1]
            pol = store.load_model(res["task"], version=day1[-1])
    gx, gy = np.meshgrid(np.linspace(0, room.width, 91), np.linspace(0, room.height, 61))
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    std = pol.predict_std(grid).reshape(gx.shape)
    fig, ax = plt.subplots(figsize=(9, 6))
    im = ax.imshow(std, origin="lower", extent=(0, room.width, 0, room.height),
                   cmap="Greys", vmin=0, vmax=1, alpha=0.8)
    ax.contour(gx, gy, std, levels=[pol.std_threshold], colors="tab:blue", linewidths=1.5)
    fig.colorbar(im, ax=ax, label=f"GP std (blue: threshold {pol.std_threshold})")
    room.draw(ax)
    for traj in res["trajectories"]["day2"]:
        t = np.asarray(traj)
        ax.plot(t[:, 1], t[:, 2], "-", lw=1.8)
    ax.set_title("Study II: day-2 runs over the GP's confidence region (low std = white)")
    fig.tight_layout()
    fig.savefig(out / "study2_confidence.png", dpi=110)
    plt.close(fig)


def fig_bars(out: Path, result: dict) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
    m = [result[k]["success_rate"] for k in LEARNERS]
    ci = np.array([result[k]["success_ci95"] for k in LEARNERS])
    axes[0].bar(["GP", "GRNN"], m, yerr=[m - ci[:, 0], ci[:, 1] - m],
                color=["tab:blue", "0.6"], capsize=4)
    axes[0].set_ylim(0, 1.05)
    axes[0].set_title("success rate, 95 % CI (Fig. 6)")
    gp = result["gp"]
    for ax, key, unit in ((axes[1], "nav_time", " (s)"), (axes[2], "selections", "")):
        low = [gp[d][key]["low_level"] for d in DAYS]
        high = [gp[d][key]["hierarchical"] for d in DAYS]
        ax.bar(DAYS, low, color="0.6", label="low-level")
        ax.bar(DAYS, high, bottom=low, color="tab:blue", label="hierarchical")
        ax.set_title(f"GP: {key.replace('_', ' ')} per test trial{unit} (Fig. 5)")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "study2_fig5_fig6.png", dpi=110)
    plt.close(fig)


# %%
def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(
        description="Study II of the hierarchical SSVEP seed in closed-loop simulation: "
                    "GP vs GRNN skills over two days, multitasking (Figs. 4-6).")
    parser.add_argument("--trials", type=int, default=20, help="simulated users per learner")
    parser.add_argument("--seed", type=int, default=0, help="first user's seed")
    parser.add_argument("--json", default=None, help="write the results here (JSON)")
    parser.add_argument("--out", default="figures/uncertainty_multitasking",
                        help="folder of the figures")
    parser.add_argument("--eeg", choices=("synthetic", "real", "none"), default="synthetic",
                        help="synthetic: attention-driven synthetic EEG per user through the "
                             "detector and policy; real: an ssvep-exo subject's EEG spliced "
                             "by attention (--subject); none: the SimulatedSelector accuracy "
                             "model")
    parser.add_argument("--subject", type=int, default=3, help="ssvep-exo subject (--eeg real)")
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
    parser.add_argument("--n-jobs", type=int, default=2, help="joblib workers")
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    seeds = range(args.seed, args.seed + args.trials)
    make = None
    if args.eeg != "none":
        from bcicore.simulate.stream_users import StreamUsers

        make = StreamUsers(args.eeg, subject=args.subject if args.eeg == "real" else None,
                           detector=(args.detector, detector_params(args)),
                           policy=(args.policy, {}), data_path=exo_folder(args.data))
    res = {learner: run_batch(study2_user, seeds, n_jobs=args.n_jobs, desc=learner,
                              learner=learner, accuracy=args.accuracy, make_selector=make)
           for learner in LEARNERS}
    result: dict = {k: learner_summary(v) for k, v in res.items()}
    # the same users (seeds) learn with each learner: a paired difference
    result["gp_minus_grnn"] = mean_difference(user_success(res["gp"]),
                                              user_success(res["grnn"]), paired=True)
    result.update({"trials": args.trials, "seed": args.seed, "accuracy": args.accuracy,
                   "n_jobs": args.n_jobs, "date": time.strftime("%Y-%m-%d"),
                   "selector": (f"SimulatedSelector({args.accuracy}, 4.0 s)"
                                if make is None else repr(make)),
                   "eeg": args.eeg, "closed_loop": {k: closed_loop(v) for k, v in res.items()},
                   "timeout_s": TIMEOUT,
                   "command": "python examples/uncertainty_multitasking.py " + " ".join(
                       argv if argv is not None else __import__("sys").argv[1:])})
    result["seconds"] = time.perf_counter() - t0
    print(markdown(result))
    if not args.no_figures:
        fig_bars(out, result)
        fig_confidence(out, args.seed, args.accuracy, make)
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
