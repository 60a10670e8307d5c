# %% [markdown]
# # Self-paced SSVEP selection on continuous recordings (ssvep-exo)
#
# A self-paced BCI is never told when a trial starts: the detector runs on the whole
# recording and a *selection policy* decides from its decisions alone when the user means a
# selection, and must stay silent while the user rests. Here every held-out session of
# ssvep-exo is streamed **from its first sample to its last** (leave one session out,
# within subject) through a detector fitted on the other session and a policy whose
# parameters were chosen on out-of-fold decision streams of that training session only.
#
# Scoring: a target trial succeeds when the first selection in [cue + grace, cue + 5 s] is
# its stimulus (grace = the policy's refractory time, 1 s); every selection inside a rest
# trial [cue, cue + 5 s] is a false selection, counted per minute of rest.
#
# Two figures: *nested within subject* (the evidence policy with its defaults, fitted on
# each subject's training session) and **leave one subject out** (LOSO): the policy's
# `rest_margin` chosen for each subject among `--margins` on the other subjects' results
# only, then fitted on the subject's own training session — the figure a new user can
# expect. A third run adapts the rest model on the held-out session's first
# `--adapt-rest-trials` rest trials (then not scored).
#
# Without the recordings it runs on synthetic sessions from `bcicore.simulate.attention`.
#
# Run: `python examples/self_paced_ssvep.py --json docs/results/self_paced.json`, then
# `python docs/render.py` (about 20 min of one core for 8 subjects). The docs' figures:
# `--from-json docs/results/self_paced.json --out docs/images/self_paced_ssvep`.

# %%
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import bcicore.plugins as plugins  # noqa: E402
from bcicore.cli import parse_param  # noqa: E402
from bcicore.errors import DataNotFoundError, ValidationError  # noqa: E402
from bcicore.evaluation.selfpaced import (  # noqa: E402
    choose_leave_one_subject_out,
    score_streams,
    session_streams,
    summarize_subject,
)
from bcicore.evaluation.split import leave_one_session_out  # noqa: E402
from bcicore.io.datasets import EXO_FREQS, dataset_path, load_ssvep_exo_subjects  # noqa: E402
from bcicore.simulate.attention import (  # noqa: E402
    SyntheticSSVEPStream,
    attention_session,
    draw_users,
    fit_accuracy_curve,
    measure_accuracy,
    self_paced_params,
)

CURVES = {"evidence": (0.5, 0.7, 0.8, 0.9, 0.95, 0.98, 0.99, 0.995, 0.999),
          "dwell": (1, 2, 3, 4, 5, 6, 8, 10, 12, 16)}


# %%
parser = argparse.ArgumentParser(description="Self-paced SSVEP selection on the continuous "
                                 "ssvep-exo recordings: detector + selection policy, leave "
                                 "one session out, trade-off curve and fit's operating point.")
parser.add_argument("--data", type=Path, default=None,
                    help="folder holding ssvep-exo/ (as BCICORE_DATA does); default: searched")
parser.add_argument("--subjects", type=int, nargs="+", default=None,
                    help="subject numbers (default: every subjectNN folder present)")
parser.add_argument("--detector", default="ssvep-cca-lr",
                    help="detector plugin name (kind 'detector')")
parser.add_argument("--detector-param", type=parse_param, action="append", default=None,
                    metavar="KEY=VALUE", help="detector parameter (JSON value), repeatable; "
                    "over the self-paced configuration: window=2.0, and accumulate=false "
                    "where the detector has it (the evidence policy accumulates)")
parser.add_argument("--policy", default="evidence", help="selection policy plugin evaluated")
parser.add_argument("--baseline", default="dwell",
                    help="baseline selection policy plugin ('' for none)")
parser.add_argument("--n-folds", type=int, default=8,
                    help="folds of the nested calibration inside each training session")
parser.add_argument("--margins", type=float, nargs="*", default=[0.0, 0.5, 1.25, 2.0],
                    help="rest_margin candidates (log-odds) of the evidence policy; with "
                    "--min-thresholds they span the candidates among which the "
                    "leave-one-subject-out choice is made for each subject on the other "
                    "subjects' results (none: no leave-one-subject-out figure)")
parser.add_argument("--min-thresholds", type=float, nargs="+", default=[0.0, 0.9, 0.95, 0.98],
                    help="min_threshold candidates of the evidence policy (0: no floor)")
parser.add_argument("--adapt-rest-trials", type=int, default=4,
                    help="also run the policy with the rest model adapted to the held-out "
                    "session on its first K rest trials (not scored then); 0: not run")
parser.add_argument("--within-se", type=float, default=1.0,
                    help="leave-one-subject-out choice: standard errors of the paired "
                         "target-success difference within which the candidate with fewer "
                         "false selections is preferred (0: the highest success)")
parser.add_argument("--json", type=Path, default=None, help="write the results here")
parser.add_argument("--from-json", type=Path, default=None,
                    help="skip the evaluation: draw figures and tables from this JSON")
parser.add_argument("--out", type=Path, default=Path("figures/self_paced_ssvep"),
                    help="folder of the PNG figures")
parser.add_argument("--calibrate-snr", action="store_true",
                    help="instead: measure the synthetic users' accuracy-vs-SNR curve")
parser.add_argument("--snrs", type=float, nargs="+",
                    default=[float(v) for v in np.geomspace(0.04, 0.5, 12)],
                    help="SNRs of --calibrate-snr")
parser.add_argument("--users-per-snr", type=int, default=8,
                    help="synthetic users per SNR in --calibrate-snr")
parser.add_argument("--seed", type=int, default=1000,
                    help="seed of --calibrate-snr (SNR i uses seed + i)")
parser.add_argument("--verify-users", type=int, default=0,
                    help="instead: draw this many users from the stored accuracy curve "
                    "(mean 77.5 %%, SD 10 points) and measure their accuracy")
args, _ = parser.parse_known_args()
args.out.mkdir(parents=True, exist_ok=True)
os.environ.setdefault("OMP_NUM_THREADS", "1")
# the self-paced configuration of the detector, with what --detector-param overrides
detector_params = {**self_paced_params(args.detector), **dict(args.detector_param or [])}

# %% [markdown]
# ## (Optional) the synthetic users' accuracy curve
#
# `--calibrate-snr` measures, for each SNR, the pseudo-online target-trial accuracy of the
# detector (fit on one synthetic session, the other's shuffled trials scored at cue + 4 s)
# over several users; the result is what `bcicore.simulate.attention.ACCURACY_CURVE` holds.

# %%
def _merge_json(path: Path | None, update) -> None:
    if path is None:
        return
    data = json.loads(path.read_text()) if path.exists() else {"commands": []}
    update(data)
    data["commands"].append("python examples/self_paced_ssvep.py " + " ".join(sys.argv[1:]))
    data["command"] = " && ".join(data["commands"])
    path.write_text(json.dumps(data, indent=1))


if args.calibrate_snr:
    run = {"seed": args.seed, "snr": [], "accuracy": [], "per_user": []}
    for i, snr in enumerate(args.snrs):
        acc = measure_accuracy(snr, args.users_per_snr, args.detector, detector_params,
                               random_state=args.seed + i)
        run["snr"].append(float(snr))
        run["accuracy"].append(float(acc.mean()))
        run["per_user"].append(acc.round(4).tolist())
        print(f"SNR {snr:.4f}: accuracy {acc.mean():.3f} (users {np.round(acc, 2).tolist()})",
              flush=True)

    def add_run(data):
        data.setdefault("runs", []).append(run)
        rows = sorted((s, a, u) for r in data["runs"]
                      for s, a, u in zip(r["snr"], r["accuracy"], r["per_user"]))
        data.update(detector=args.detector, detector_params=detector_params,
                    snr=[r[0] for r in rows], accuracy=[r[1] for r in rows],
                    per_user=[r[2] for r in rows])
        # the logistic curve through every user (what ACCURACY_CURVE holds)
        data["fit"] = fit_accuracy_curve([r[0] for r in rows for _ in r[2]],
                                         [u for r in rows for u in r[2]])
        print(f"fit: {data['fit']}")

    _merge_json(args.json, add_run)
    sys.exit(0)

if args.verify_users:
    accuracy, snr = draw_users(args.verify_users, random_state=args.seed)
    measured = np.array([measure_accuracy(float(s), 1, args.detector, detector_params,
                                          random_state=args.seed + 7919 * (k + 1))[0]
                         for k, s in enumerate(snr)])
    verification = {"n_users": args.verify_users, "mean": 0.775, "sd": 0.10,
                    "drawn_mean": float(accuracy.mean()), "drawn_sd": float(accuracy.std()),
                    "measured_mean": float(measured.mean()),
                    "measured_sd": float(measured.std()),
                    "snr_min": float(snr.min()), "snr_max": float(snr.max()),
                    "drawn": accuracy.round(4).tolist(), "measured": measured.round(4).tolist()}
    print(f"drawn {accuracy.mean():.3f} +- {accuracy.std():.3f}, measured "
          f"{measured.mean():.3f} +- {measured.std():.3f}")
    _merge_json(args.json, lambda data: data.update(verification=verification))
    sys.exit(0)

# %% [markdown]
# ## Data: the real recordings, or synthetic sessions laid out the same way

# %%
def load_subjects(subjects):
    path = None if args.data is None else args.data / "ssvep-exo"
    try:
        dataset_path("ssvep-exo", path)
    except DataNotFoundError as exc:  # no recordings at all: the synthetic smoke run
        print(f"{exc}\n-> running on synthetic sessions from bcicore.simulate instead.")
        out = {}
        for s in subjects or [1, 2]:
            stream = SyntheticSSVEPStream(EXO_FREQS, snr=0.09 + 0.02 * s, random_state=s)
            out[s] = [attention_session(stream, n_per_class=8, session=k, subject=s,
                                        random_state=100 * s + k) for k in (1, 2)]
        return out, "synthetic"
    try:
        kept, skipped = load_ssvep_exo_subjects(subjects or None, path=path)
    except (DataNotFoundError, ValidationError) as exc:  # a subject missing or unusable
        raise SystemExit(str(exc)) from None
    for subject, why in skipped.items():  # leave one session out needs two
        print(f"subject {subject:02d} skipped: {why}")
    SKIPPED.update(skipped)
    return kept, "ssvep-exo"


SKIPPED: dict[int, str] = {}
if args.from_json is None:
    data, source = load_subjects(args.subjects)
    print(f"data: {source}, subjects {list(data)}")

# %% [markdown]
# ## The evaluation: every held-out session streamed whole

# %%
def make_detector():
    return plugins.create("detector", args.detector, sfreq=256.0, freqs=EXO_FREQS,
                          **detector_params)


def mean_ci(values, rng, n_boot=10_000):
    """Mean over subjects and its bootstrap 95 % CI (subjects resampled)."""
    v = np.asarray(values, dtype=np.float64)
    boots = rng.choice(v, size=(n_boot, v.size)).mean(axis=1)
    return float(v.mean()), [float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))]


def summarize(policy_name, per_subject_results):
    per_subject = {}
    for subject, results in per_subject_results.items():
        per_subject[str(subject)] = summarize_subject(results)
    rng = np.random.default_rng(0)
    out = {"policy": policy_name, "per_subject": per_subject}
    for key in ("target_success", "false_per_min", "median_latency_s"):
        out[key], out[f"{key}_ci95"] = mean_ci([p[key] for p in per_subject.values()], rng)
    curves = [p["curve"] for p in per_subject.values() if "curve" in p]
    if curves:
        out["curve"] = {"parameter": plugins.get_factory("selection", policy_name)
                        .curve_parameter, "values": curves[0]["values"],
                        "target_success": np.mean([c["target_success"] for c in curves],
                                                  axis=0).tolist(),
                        "false_per_min": np.mean([c["false_per_min"] for c in curves],
                                                 axis=0).tolist()}
    return out


def _line(subject, name, s):
    chosen = [{k: v for k, v in p.items() if k != "session"} for p in s["operating_points"]]
    return (f"  S{subject:02d} {name}: success {s['target_success']:.3f}, "
            f"{s['false_per_min']:.2f} false/min ({s['n_false']} in {s['rest_s']:.0f} s), "
            f"{s['n_extra']} extra, median latency {s['median_latency_s']:.2f} s, "
            f"fit chose {chosen}")


def _key(margin, floor):
    return f"rest_margin={margin:g}, min_threshold={'None' if floor is None else f'{floor:g}'}"


def _conservative(key):
    """How readily a candidate selects, a priori: a wider rest margin, then a higher
    threshold floor, selects less readily (larger = more conservative)."""
    params = dict(part.split("=") for part in key.split(", "))
    floor = params["min_threshold"]
    return (float(params["rest_margin"]), 0.0 if floor == "None" else float(floor))


def _margin_candidates(policy_name):
    factory = plugins.get_factory("selection", policy_name)
    params = factory().get_params()
    if "rest_margin" not in params or not args.margins:
        return {}
    default = _key(params["rest_margin"], params.get("min_threshold"))
    floors = [None if f <= 0 else f for f in args.min_thresholds]
    out = {}
    for m in args.margins:
        for f in floors:
            if _key(m, f) != default:
                out[_key(m, f)] = (lambda m=m, f=f: plugins.create(
                    "selection", policy_name, rest_margin=m, min_threshold=f))
    return out, default


def evaluate(policy_names):
    # every policy sees the same detector streams (one nested calibration per session)
    main_name = policy_names[0]
    makers = {name: (lambda name=name: plugins.create("selection", name))
              for name in policy_names}
    found = _margin_candidates(main_name)
    candidates, default_key = found if found else ({}, None)
    per_policy: dict = {name: {} for name in policy_names}
    per_candidate: dict = {}
    adapted: dict = {}
    for subject, sessions in data.items():
        t0 = time.perf_counter()
        streams = leave_one_session_out(
            sessions, lambda train, test: session_streams(make_detector, train, test,
                                                          n_folds=args.n_folds))
        for name in policy_names:
            per_policy[name][subject] = [score_streams(st, makers[name], CURVES.get(name))
                                         for st in streams]
            print(_line(subject, name, summarize_subject(per_policy[name][subject])),
                  flush=True)
        if candidates:
            per_candidate.setdefault(default_key, {})[subject] = [
                summarize_subject(per_policy[main_name][subject])]
            for key, make in candidates.items():
                per_candidate.setdefault(key, {})[subject] = [
                    summarize_subject([score_streams(st, make) for st in streams])]
        if args.adapt_rest_trials and hasattr(makers[main_name](), "adapt_rest"):
            adapted[subject] = [score_streams(st, makers[main_name],
                                              adapt_rest_trials=args.adapt_rest_trials)
                                for st in streams]
            print(_line(subject, f"{main_name} + adapt_rest({args.adapt_rest_trials} rest "
                        "trials)", summarize_subject(adapted[subject])), flush=True)
        print(f"  ({time.perf_counter() - t0:.0f} s)", flush=True)
    out = {name: summarize(name, per_policy[name]) for name in policy_names}
    if candidates and len(data) >= 2:
        out["loso"] = leave_one_subject_out({k: {s: v[0] for s, v in c.items()}
                                             for k, c in per_candidate.items()}, default_key,
                                            args.within_se)
    if adapted:
        out["adapt_rest"] = {**summarize(main_name, adapted),
                             "rest_trials": args.adapt_rest_trials}
    return out


def leave_one_subject_out(summaries, default_key, within_se):
    chosen = choose_leave_one_subject_out(summaries, within_se=within_se,
                                          conservative=_conservative)
    per_subject = {str(s): {**summaries[c][s], "chosen": c} for s, c in chosen.items()}
    # how the figure depends on k: the same choice under other numbers of standard errors
    sweep = {}
    for k in (0.0, 0.5, 1.0, 1.5, 2.0, 3.0):
        pick = choose_leave_one_subject_out(summaries, within_se=k,
                                            conservative=_conservative)
        rows = [summaries[c][s] for s, c in pick.items()]
        sweep[f"{k:g}"] = {"target_success": float(np.mean([r["target_success"]
                                                             for r in rows])),
                           "false_per_min": float(np.mean([r["false_per_min"] for r in rows])),
                           "max_subject_false_per_min": float(max(r["false_per_min"]
                                                                  for r in rows))}
    rng = np.random.default_rng(0)
    out = {"rule": "for each subject, among the candidates whose results on the OTHER "
                   "subjects average <= 1.0 false selection / min of rest with none above "
                   "2.0, the most conservative (widest rest margin, then highest threshold "
                   "floor) of those whose mean target success is within "
                   f"{within_se:g} standard error(s) of the paired differences of the best "
                   "one's (one-standard-error rule; else the lowest worst-subject false "
                   "rate); the subject's own policy then fitted on its calibration session "
                   "with the chosen candidate",
           "within_se": within_se, "within_se_sweep": sweep,
           "default": default_key, "per_subject": per_subject,
           "candidates": {k: {"target_success": float(np.mean(
               [v["target_success"] for v in c.values()])),
               "false_per_min": float(np.mean([v["false_per_min"] for v in c.values()])),
               "max_subject_false_per_min": float(max(v["false_per_min"]
                                                      for v in c.values()))}
               for k, c in summaries.items()},
           # every candidate's result on every subject: the choice re-derives from these
           # (--from-json --within-se K) without re-running the evaluation
           "candidate_results": {k: {str(s): v for s, v in c.items()}
                                 for k, c in summaries.items()}}
    for key in ("target_success", "false_per_min", "median_latency_s"):
        out[key], out[f"{key}_ci95"] = mean_ci([p[key] for p in per_subject.values()], rng)
    out["max_subject_false_per_min"] = float(max(p["false_per_min"]
                                                 for p in per_subject.values()))
    for s, p in per_subject.items():
        print(f"  LOSO S{int(s):02d} ({p['chosen']}): success {p['target_success']:.3f}, "
              f"{p['false_per_min']:.2f} false/min, {p['n_extra']} extra", flush=True)
    return out


if args.from_json is None:
    t_start = time.perf_counter()
    evaluated = evaluate([args.policy] + ([args.baseline] if args.baseline else []))
    main = evaluated[args.policy]
    baseline = evaluated.get(args.baseline) if args.baseline else None
    main["max_subject_false_per_min"] = float(max(p["false_per_min"]
                                                  for p in main["per_subject"].values()))
    results = {
        "command": "python examples/self_paced_ssvep.py " + " ".join(sys.argv[1:]),
        "source": source,
        "subjects": list(data),
        **({"skipped": {str(k): why for k, why in SKIPPED.items()}} if SKIPPED else {}),
        "protocol": "within subject, leave one session out; the held-out session streamed "
                    "from its first to its last sample in chunks of 32 samples; policy "
                    f"parameters chosen on {args.n_folds}-fold out-of-fold decision streams "
                    "of the training session(s); target trial: first selection in "
                    "[cue + grace, cue + 5 s] right; rest: selections in [cue, cue + 5 s] "
                    "of rest trials per minute; means over subjects, bootstrap CI over "
                    "subjects",
        "grace_s": 1.0,
        "detector": {"plugin": args.detector, "params": detector_params},
        "n_folds": args.n_folds,
        **{k: v for k, v in main.items()},
        "baseline": baseline,
        "loso": evaluated.get("loso"),
        "adapt_rest": evaluated.get("adapt_rest"),
        "targets": {"target_success": 0.80, "false_per_min": 1.0,
                    "max_subject_false_per_min": 2.0},
        "seconds": time.perf_counter() - t_start,
    }
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=1))
else:
    results = json.loads(args.from_json.read_text())
    stored = (results.get("loso") or {}).get("candidate_results")
    if stored:  # the leave-one-subject-out choice again (this --within-se, this rule)
        results["loso"] = leave_one_subject_out(stored, results["loso"]["default"],
                                                args.within_se)

print(f"{results['policy']} (nested within subject): target success "
      f"{results['target_success']:.3f} {results['target_success_ci95']}, "
      f"{results['false_per_min']:.2f} false/min {results['false_per_min_ci95']}, median "
      f"latency {results['median_latency_s']:.2f} s")
if results.get("loso"):
    lo = results["loso"]
    print(f"{results['policy']} (leave one subject out): target success "
          f"{lo['target_success']:.3f} {lo['target_success_ci95']}, "
          f"{lo['false_per_min']:.2f} false/min {lo['false_per_min_ci95']}, worst subject "
          f"{lo['max_subject_false_per_min']:.2f}/min")

# %% [markdown]
# ## The trade-off curve and fit's operating point

# %%
fig, ax = plt.subplots(figsize=(6.5, 4.5))
for entry, color in ((results, "C0"), (results.get("baseline"), "C1")):
    if not entry:
        continue
    c = entry.get("curve")
    if c:
        ax.plot(c["false_per_min"], c["target_success"], "o-", color=color, ms=4,
                label=f"{entry['policy']}: {c['parameter']} swept (same for every subject)")
        for x, y, v in zip(c["false_per_min"], c["target_success"], c["values"]):
            ax.annotate(f"{v:g}", (x, y), textcoords="offset points", xytext=(3, 3),
                        fontsize=7, color=color)
    ax.plot(entry["false_per_min"], entry["target_success"], "*", color=color, ms=14,
            markeredgecolor="k", label=f"{entry['policy']}: fit's operating point")
if results.get("loso"):
    lo = results["loso"]
    ax.plot(lo["false_per_min"], lo["target_success"], "D", color="C0", ms=8,
            markeredgecolor="k", label=f"{results['policy']}: chosen leave one subject out")
# the figures the design must reach (issue 22): success and mean false rate
targets = results.get("targets", {"target_success": 0.8, "false_per_min": 1.0})
ax.axhline(targets["target_success"], color="grey", ls=":", lw=1)
ax.axvline(targets["false_per_min"], color="grey", ls=":", lw=1)
ax.set(xlabel="false selections per minute of rest (mean over subjects)",
       ylabel="target trials with a right first selection",
       title=f"Self-paced SSVEP, {results['source']}, subjects {results['subjects']}")
ax.set_xlim(left=0)
ax.set_ylim(0, 1)
ax.legend(fontsize=8, loc="lower right")
fig.tight_layout()
fig.savefig(args.out / "trade_off.png", dpi=130)

fig, (ax, ax_false) = plt.subplots(1, 2, figsize=(11, 3.6))
subjects = list(results["per_subject"])
rows = [(results, "C0", results["policy"] + " (nested)")]
if results.get("loso"):
    rows.append((results["loso"], "C2", results["policy"] + " (leave one subject out)"))
if results.get("baseline"):
    rows.append((results["baseline"], "C1", results["baseline"]["policy"] + " (nested)"))
width = 0.8 / len(rows)
for k, (entry, color, label) in enumerate(rows):
    x = np.arange(len(subjects)) + (k - (len(rows) - 1) / 2) * width
    ax.bar(x, [entry["per_subject"][s]["target_success"] for s in subjects], width,
           color=color, label=label)
    ax_false.bar(x, [entry["per_subject"][s]["false_per_min"] for s in subjects], width,
                 color=color, label=label)
for a in (ax, ax_false):
    a.set_xticks(np.arange(len(subjects)), [f"S{int(s):02d}" for s in subjects])
ax.axhline(targets["target_success"], color="grey", ls=":", lw=1)
ax_false.axhline(targets.get("max_subject_false_per_min", 2.0), color="grey", ls=":", lw=1)
ax.set(ylabel="target success", ylim=(0, 1), title="Per subject: target trials right first")
ax_false.set(ylabel="false selections per minute of rest",
             title="Per subject: false selections (dotted: every subject's bound)")
ax.legend(fontsize=7, loc="lower left")
fig.tight_layout()
fig.savefig(args.out / "per_subject.png", dpi=130)
print(f"figures in {args.out}")

# %% [markdown]
# The tables of docs/self_paced.md are generated from the JSON by `python docs/render.py`.
