"""Regenerate the measured tables in docs/ and README.md from docs/results/*.json.

Every measured table lives between two markers in a Markdown file::

    <!-- BEGIN results: study1.json table1 -->
    ... (generated: do not edit) ...
    <!-- END results -->

``study1.json`` is a file in ``docs/results/`` written by the command that measured it
(its ``"command"`` field names that command) and ``table1`` a view: a function below
that turns the JSON into rows. The name ``all.json`` stands for every file at
once (summaries such as the README's, whose rows name their own commands).
``python docs/render.py`` rewrites every block; ``python docs/render.py --check``
exits with status 1 and names the stale blocks (the test suite runs it, so a figure in
the docs can never differ from its JSON).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "docs" / "results"
BLOCK = re.compile(
    r"(<!-- BEGIN results: (?P<file>[\w.-]+\.json) (?P<view>[\w-]+) -->\n)"
    r"(?P<body>.*?)"
    r"(<!-- END results -->)",
    re.S,
)

View = Callable[[dict], tuple[Sequence[str], Iterable[Sequence[Any]]]]
VIEWS: dict[tuple[str, str], View] = {}


def view(file: str, name: str) -> Callable[[View], View]:
    """Register ``func(data) -> (header, rows)`` as the view ``name`` of ``file``."""

    def deco(func: View) -> View:
        VIEWS[(file, name)] = func
        return func

    return deco


def fmt(value: Any, digits: int = 3) -> str:
    """A cell: floats with ``digits`` significant decimals, None as an em dash."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def pct(value: float | None, digits: int = 1) -> str:
    """A fraction in [0, 1] as a percentage."""
    return "—" if value is None else f"{100.0 * value:.{digits}f} %"


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    for row in rows:
        lines.append("| " + " | ".join(c if isinstance(c, str) else fmt(c) for c in row) + " |")
    return "\n".join(lines) + "\n"


def load(file: str) -> dict:
    path = RESULTS / file
    if not path.exists():
        raise SystemExit(f"docs/render.py: {path} does not exist (run the command that "
                         "measures it)")
    return json.loads(path.read_text())


ALL = "all.json"  # not a file: the views of ALL read every file of docs/results at once


def load_all() -> dict:
    """Every result file, by name: for summaries that quote several measurements."""
    return {path.name: json.loads(path.read_text()) for path in sorted(RESULTS.glob("*.json"))}


def render_block(file: str, name: str) -> str:
    if (file, name) not in VIEWS:
        raise SystemExit(f"docs/render.py: no view {name!r} for {file} (known: "
                         f"{sorted(VIEWS)})")
    data = load_all() if file == ALL else load(file)
    header, rows = VIEWS[(file, name)](data)
    command = data.get("command")
    out = markdown_table(header, rows)
    if command:
        out += f"\nMeasured by `{command}` (`docs/results/{file}`).\n"
    return out


def render_text(text: str) -> str:
    """``text`` with every results block regenerated."""
    return BLOCK.sub(lambda m: m.group(1) + render_block(m["file"], m["view"])
                     + m.group(5), text)


def documents() -> list[Path]:
    return [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))


def stale() -> list[str]:
    """Markdown files whose results blocks differ from what the JSON gives."""
    return [str(p.relative_to(ROOT)) for p in documents()
            if render_text(p.read_text()) != p.read_text()]


# ---------------------------------------------------------------------------------------
# Views: one per table. Each reads the JSON its command wrote; keep them small.


@view("app.json", "frames")
def _app_frames(d: dict):
    header = ["run", "refresh (measured)", "frames", "luminance / level mismatches",
              "dropped", "doubled", "interval p50 / p99 (ms)", "jitter p50 / p99 (ms)"]
    rows = []
    for key, name in (("ssvep_seed", "SSVEP 12/15/20 Hz (square)"),
                      ("ssvep_exo", "SSVEP 13/21/17 Hz (sine)")):
        r = d[key]
        rows.append([name, f"{r['refresh_rate_hz']:g} Hz ({r['refresh_measured_hz']:.2f})",
                     r["frames"], f"{r['mismatched_luminance']} / {r['mismatched_levels']}",
                     r["dropped"], r["doubled"],
                     f"{r['interval_ms_p50']:.2f} / {r['interval_ms_p99']:.2f}",
                     f"{r['jitter_ms_p50']:.3f} / {r['jitter_ms_p99']:.3f}"])
    return header, rows


@view("app.json", "latency")
def _app_latency(d: dict):
    r, p = d["latency"], d["p300"]
    header = ["figure", "value"]
    return header, [
        ["decisions injected / page updates", f"{r['decisions']} / {r['updates']}"],
        ["decision -> DOM update p50 / p99 (ms)",
         f"{r['applied_ms_p50']:.1f} / {r['applied_ms_p99']:.1f}"],
        ["decision -> painted frame p50 / p99 / max (ms)",
         f"{r['painted_ms_p50']:.1f} / {r['painted_ms_p99']:.1f} / {r['painted_ms_max']:.1f}"],
        ["P300 flashes / frames / frames off-plan",
         f"{p['flashes']} / {p['frames']} / {p['frames_wrong']}"],
        ["P300 onsets published as LSL markers", p["onsets_published"]],
    ]


@view("app_security.json", "attacks")
def _app_security(d: dict):
    header = ["attack", "tried", "refused", "app usable after"]
    rows = [[r["attack"], r["tried"], r["refused"], fmt(r["usable_after"])]
            for r in d["rows"]]
    rows.append(["**all**", d["tried"], d["refused"], fmt(d["usable_after_each"])])
    return header, rows


# -- p300.json (examples/p300_evaluation.py) ------------------------------------------


def _auc_ci(c: dict) -> str:
    """An AUC with its 95 % interval."""
    return f"{c['auc']:.4f} ({c['ci95'][0]:.3f}-{c['ci95'][1]:.3f})"


@view("p300.json", "auc")
def _p300_auc(d: dict):
    loso = d["loso"]
    extra = [s for s in loso["subjects"] if not s.startswith("S")]
    unicorn = [s for s in loso["subjects"] if s.startswith("S")]  # "S1", ... as recorded
    n_unicorn = len(unicorn)
    header = ["classifier", *unicorn, "mean", *extra,
              f"mean of {len(loso['subjects'])}", "chosen LOSO for"]
    order = sorted(d["auc"], key=lambda n: -d["auc_mean"][n])
    rows = []
    for n in order:
        folds = loso["fold_auc"].get(n) or {s: f for s, f in
                                            loso["anchor_fold_auc"].items()}
        mean_all = math.fsum(math.fsum(folds[s]) / len(folds[s])
                             for s in loso["subjects"]) / len(loso["subjects"])
        chosen = [s for s in loso["subjects"] if loso["choice"][s] == n]
        rows.append([f"`{n}`", *[fmt(v, 4) for v in d["auc"][n]],
                     f"**{fmt(d['auc_mean'][n], 4)}**" if n == "p300-ensemble"
                     else fmt(d["auc_mean"][n], 4),
                     *[fmt(math.fsum(folds[s]) / len(folds[s]), 4) for s in extra],
                     fmt(mean_all, 4), ", ".join(chosen) or "—"])
    pick = [loso["loso"][s]["auc"] for s in loso["subjects"]]
    rows.append(["**design chosen leave-one-subject-out**",
                 *[fmt(v, 4) for v in pick[:n_unicorn]],
                 f"**{fmt(loso['mean_unicorn']['loso']['auc'], 4)}**",
                 *[fmt(v, 4) for v in pick[n_unicorn:]],
                 f"**{fmt(loso['mean']['loso']['auc'], 4)}**",
                 "(each subject: the design best on the others)"])
    return header, rows


@view("p300.json", "loso")
def _p300_loso(d: dict):
    loso = d["loso"]
    header = ["subject", "per subject: design chosen on all dev subjects", "AUC (95 % CI)",
              "LOSO: design chosen on the other subjects", "AUC (95 % CI)",
              "anchor AUC (95 % CI)"]
    rows = [[s, f"`{loso['per_subject'][s]['design']}`", _auc_ci(loso["per_subject"][s]),
             f"`{loso['loso'][s]['design']}`", _auc_ci(loso["loso"][s]),
             _auc_ci(loso["anchor"][s])]
            for s in loso["subjects"]]
    for key in ("mean_unicorn", "mean"):
        m = loso[key]
        if key == "mean_unicorn" and m["subjects"] == loso["mean"]["subjects"]:
            continue  # no subject besides p300-unicorn's
        rows.append([f"**mean {', '.join(m['subjects'])}**", "", _auc_ci(m["per_subject"]),
                     "", f"**{_auc_ci(m['loso'])}**", _auc_ci(m["anchor"])])
    return header, rows


@view("p300.json", "bci2000-stopping")
def _p300_bci2000(d: dict):
    b = d["bci2000"]
    header = ["evidence", "threshold", "selected (target 6MK?)", "repetitions", "mean",
              "right", "s/flash", "pause (s)", "ITR (bits/min)"]
    labels = {"seed_uncalibrated_p99": "seed, raw scores summed (before)",
              "ensemble_calibrated_p99": "ensemble, calibrated",
              "ensemble_calibrated_itr_optimal": "ensemble, calibrated, ITR-optimal "
                                                 "threshold learned on eeg3_1"}
    return header, [[label, f"{b[k]['threshold']:g}", f"`{b[k]['selected']}`",
                     ", ".join(map(str, b[k]["repetitions"])),
                     fmt(b[k]["repetitions_mean"], 2), pct(b[k]["accuracy"], 0),
                     fmt(b["seconds_per_flash"], 3), fmt(b["pause_s"], 2),
                     fmt(b[k]["itr_bits_per_min"], 1)] for k, label in labels.items()]


@view("p300.json", "unicorn-stopping")
def _p300_unicorn(d: dict):
    header = ["subject", "threshold", "selections", "accuracy", "mean repetitions",
              "s/flash", "pause (s)", "ITR (bits/min)"]
    rows = []
    for r in d["unicorn_stopping"]:
        for key, label in (("safe", f"{r['safe_threshold']:g}"),
                           ("itr", "ITR-optimal per fold: "
                            + ", ".join(f"{t:g}" for t in r["itr_thresholds"]))):
            rows.append([f"S{r['subject']}", label, r[f"{key}_n_selections"],
                         pct(r[f"{key}_accuracy"]), fmt(r[f"{key}_repetitions_mean"], 2),
                         fmt(r["seconds_per_flash"], 3), fmt(r["pause_s"], 2),
                         fmt(r[f"{key}_itr_bits_per_min"], 1)])
    return header, rows


@view("p300.json", "calibration-time")
def _p300_calibration(d: dict):
    header = ["subject", "epochs", "`p300-seed`", "seed features + LogisticRegressionCV",
              "calibrated ensemble"]
    return header, [[f"S{r['subject']}", r["n_epochs"], f"{r['p300_seed_s']:.2f} s",
                     f"{r['lrcv_s']:.2f} s", f"{r['calibrated_ensemble_s']:.1f} s"]
                    for r in d["calibration_s"]]


# -- p300_calibration_size.json (examples/p300_calibration_size.py) --------------------


@view("p300_calibration_size.json", "curve")
def _p300_calibration_size(d: dict):
    curves = d["curves"]
    sizes = sorted({n for per in curves.values() for r in per.values() for n in r["sizes"]})
    header = ["classifier", "subject", *[f"{n} char." for n in sizes],
              "gain of the last doubling", f"AUC {d['target']:g} needs at least"]
    rows = []
    for name, per in curves.items():
        for subject, r in per.items():
            auc = dict(zip(r["sizes"], r["auc"], strict=True))
            need = r["characters_for_target"]
            needs = ("reached" if need <= r["sizes"][-1] else "never (no gain)"
                     if math.isinf(need) else
                     f"{math.ceil(need)} characters "
                     f"({math.ceil(need) * r['flashes_per_character']:.0f} flashes)")
            rows.append([f"`{name}`", subject,
                         *[fmt(auc[n], 4) if n in auc else "" for n in sizes],
                         f"{r['gain_per_doubling']:+.4f}", needs])
        n = _common_calibration(per.values(), d["target"])
        rows.append([f"`{name}`", f"**mean of {len(per)}**",
                     *[fmt(math.fsum(r["auc"][r["sizes"].index(s)] for r in per.values())
                           / len(per), 4) if all(s in r["sizes"] for r in per.values())
                       else "" for s in sizes], "",
                     f"**{n} characters each**" if n is not None else "never"])
    return header, rows


def _common_calibration(rows, target: float, limit: int = 100_000) -> int | None:
    """The fewest characters ``n``, the same for every subject, at which the mean over
    the subjects of the optimistic extrapolation (each subject's last gain per doubling
    kept for every further doubling, capped at 1) reaches ``target``."""
    rows = list(rows)
    start = max(r["sizes"][-1] for r in rows)
    for n in range(start, limit):
        mean = math.fsum(min(1.0, r["auc"][-1] + max(r["gain_per_doubling"], 0.0)
                             * math.log2(n / r["sizes"][-1])) for r in rows) / len(rows)
        if mean >= target:
            return n
    return None


# -- learners_*.json (benchmarks/test_bench_learners.py, examples/pbd_gmr_lasa.py) ------


@view("learners_gp_fit.json", "fit")
def _learners_gp_fit(d: dict):
    header = ["n", "ours fit", "scikit-learn fit", "ratio", "ours fit + precision + "
              "first query", "scikit-learn fit + first query", "ratio", "rounds"]
    return header, [[r["n"], f"{r['ours_fit_ms']:.0f} ms", f"{r['sklearn_fit_ms']:.0f} ms",
                     f"**{r['ratio_fit']:.2f}x**", f"{r['ours_fit_precision_query_ms']:.0f} ms",
                     f"{r['sklearn_fit_query_ms']:.0f} ms",
                     f"{r['ratio_fit_first_query']:.2f}x", r["rounds"]] for r in d["rows"]]


_GMR_STARTS = ("ours", "ours_kmeans", "ours_kmeans_n5", "ours_kmeanspp_n5",
               "ours_plain", "sklearn_same_init")


def _at_most(a: float, b: float) -> bool:
    return round(a, 3) <= round(b, 3)  # as printed: 3 decimals (um)


@view("learners_gmr.json", "rmse")
@view("learners_gmr_heldout.json", "rmse")
def _learners_gmr(d: dict):
    header = ["shape", "K", "ours (default: time-bins, reg_time)", "kmeans",
              "kmeans, n_init=5", "kmeans++, n_init=5", "plain mixture (kmeans, reg_time 0)",
              "sklearn, same start", "sklearn, own start",
              "ours, median over seeds", "sklearn own, median over seeds", "spread raw",
              "spread aligned"]
    rows = d["rows"]
    out: list[list] = [[r["shape"], r["K"], *[r[c] for c in _GMR_STARTS],
                        r["sklearn_own_init"], r["ours_median_seeds"],
                        r["sklearn_own_median_seeds"], fmt(r["spread_raw"], 2),
                        fmt(r["spread_aligned"], 2)] for r in rows]
    n = len(rows)
    counts = [f"{sum(_at_most(r[c], r['sklearn_own_init']) for r in rows)}/{n}"
              for c in _GMR_STARTS]
    med = sum(_at_most(r["ours_median_seeds"], r["sklearn_own_median_seeds"]) for r in rows)
    out.append(["**rows <= sklearn own start**", "", *[f"**{c}**" for c in counts], "",
                f"**{med}/{n}**", "", "", ""])
    return header, out


_CV_OPTIONS = ("ours", "ours_kmeans", "ours_kmeans_n5", "ours_kmeanspp_n5",
               "sklearn_own_init")


def _start_reg(option: str) -> tuple[str, float]:
    start, _, c = option.partition(" reg_time=")
    return start, float(c)


@view("learners_gmr_reg_time_cv.json", "summary")
def _learners_reg_time_summary(d: dict):
    header = ["start", "reg_time", "held-out MSE - plain mixture (mm^2)",
              "95% CI (bootstrap over rows)", "rows better than the plain mixture",
              "chosen"]
    chosen = (d["chosen_start"], d["chosen"])
    rows = sorted((_start_reg(r["option"]), r) for r in d["summary"])
    return header, [[f"`{start}`", f"{c:g}", f"{r['mean_diff']:+.4f}",
                     f"[{r['ci_low']:+.4f}, {r['ci_high']:+.4f}]",
                     f"{r['rows_better']}/{r['rows']}",
                     "**yes**" if (start, c) == chosen else ""] for (start, c), r in rows]


@view("learners_gmr_reg_time_cv.json", "loso")
def _learners_reg_time_loso(d: dict):
    header = ["left-out shape", "K", "start, reg_time chosen on the other shapes",
              "its held-out MSE (mm^2)", "plain mixture (mm^2)"]
    return header, [[r["left_out"], r["K"], f"`{r['chosen_start']}`, {r['chosen']:g}",
                     r["heldout_mse"], r["heldout_mse_reg_time_0"]]
                    for r in d["leave_one_shape_out"]]


@view("learners_gmm_start_cv.json", "rows")
def _learners_cv_rows(d: dict):
    by = {(r["shape"], r["K"], r["option"]): r["heldout_mse"] for r in d["rows"]}
    keys = list(dict.fromkeys((r["shape"], r["K"]) for r in d["rows"]))
    keys.sort(key=lambda k: k[1])
    header = ["shape", "K", *[f"`{o}`" for o in _CV_OPTIONS]]
    return header, [[s, k, *[by[(s, k, o)] for o in _CV_OPTIONS]] for s, k in keys]


@view("learners_gmm_start_cv.json", "summary")
def _learners_cv_summary(d: dict):
    summary = {r["option"]: r for r in d["summary"]}
    header = ["start", "held-out MSE - default (mm^2)", "95% CI (bootstrap over rows)",
              "rows better than the default"]
    return header, [[f"`{o}`", f"{summary[o]['mean_diff']:+.4f}",
                     f"[{summary[o]['ci_low']:+.4f}, {summary[o]['ci_high']:+.4f}]",
                     f"{summary[o]['rows_better']}/{summary[o]['rows']}"]
                    for o in _CV_OPTIONS]


# Study I and II of the hierarchical SSVEP seed (docs/robot.md): the JSON of
# examples/hierarchical_navigation.py and examples/uncertainty_multitasking.py.

_S1_NAMES = {"selections": "selections", "task_time": "task time (s)",
             "nav_time": "navigation time (s)"}


def _mci(s: dict, digits: int = 1) -> str:
    lo, hi = s["ci95"]
    return f"{s['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _study1_table1(d: dict):
    t, per = d["table"], d["perfect"]
    header = ["metric", "low-level mean [95 % CI]", "median", "std",
              "hierarchical mean [95 % CI]", "median", "std", "low − hier [95 % CI]",
              "low / hier [95 % CI] (seed)", "100 %: low / hier"]
    rows = []
    for k, name in _S1_NAMES.items():
        lo, hi, diff, ratio = t["low_level"][k], t["hierarchical"][k], t["difference"][k], \
            t["ratios"][k]
        rows.append([name, _mci(lo), f"{lo['median']:.1f}", f"{lo['std']:.1f}", _mci(hi),
                     f"{hi['median']:.1f}", f"{hi['std']:.1f}",
                     f"{diff['difference']:.1f} [{diff['ci95'][0]:.1f}, {diff['ci95'][1]:.1f}]",
                     f"{ratio['ours']:.2f} [{ratio['ci95'][0]:.2f}, {ratio['ci95'][1]:.2f}] "
                     f"({ratio['seed']:.2f})",
                     f"{per['low_level_' + k]:.0f} / {per['hierarchical_' + k]:.0f}"])
    lo, hi = t["low_level"], t["hierarchical"]
    rows.append(["success rate [95 % CI]",
                 f"{lo['success_rate']:.3f} [{lo['success_ci95'][0]:.3f}, "
                 f"{lo['success_ci95'][1]:.3f}]", "", "",
                 f"{hi['success_rate']:.3f} [{hi['success_ci95'][0]:.3f}, "
                 f"{hi['success_ci95'][1]:.3f}]", "", "", "", "",
                 "all" if per["success"] else "not all"])
    return header, rows


def _fails(s: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(s["failures"].items())) or "none"


def _study1_details(d: dict):
    t, per = d["table"], d["perfect"]
    lo, hi = t["low_level"], t["hierarchical"]
    cl = d.get("closed_loop") or {}
    rows = [
        ["users (one trial per mode each), every trial counted", lo["n"], hi["n"]],
        ["failures (charged the timeout)", _fails(lo), _fails(hi)],
        ["hierarchical lower in median (selections / task / nav time)", "",
         " / ".join("yes" if t["difference"][k]["hierarchical_lower_in_median"] else "no"
                    for k in _S1_NAMES)],
        ["interrupts (asks) per trial", "", f"{hi['interrupts_per_trial']:.2f}"],
        ["false selections per minute watching (test trials)",
         f"{lo['false_selections_per_min_watching']:.2f}",
         f"{hi['false_selections_per_min_watching']:.2f}"],
        *([["false selections per minute watching [95 % CI] (false / minutes)",
             *(f"{m['false_per_min_watching']['per_min']:.2f} "
               f"[{m['false_per_min_watching']['ci95'][0]:.2f}, "
               f"{m['false_per_min_watching']['ci95'][1]:.2f}] "
               f"({m['false_per_min_watching']['false']} / "
               f"{m['false_per_min_watching']['minutes']:.1f})" for m in (lo, hi))]]
          if "false_per_min_watching" in hi else []),
        ["path / shortest route, median of successful trials (100 % accuracy)",
         f"{lo['path_ratio_median']:.2f} ({per['low_level_path_ratio']:.3f})",
         f"{hi['path_ratio_median']:.2f}"],
        ["training: low-level runs per user for 3 demonstrations",
         f"{d['train_attempts_per_user']:.2f}", ""],
        ["training: mistaken saves per run (saved / runs)",
         f"{d['mistaken_saves_per_run']:.4f} ({d['mistaken_saves']} / {d['train_runs']})", ""],
        ["users who never stored a demonstration", d["users_without_skill"], ""],
    ]
    if "selection_accuracy_mean" in cl:
        rows += [
            ["closed loop, every trial: selections of the attended option, users' mean "
             "[95 % CI] (SD)",
             f"{cl['selection_accuracy_mean']:.3f} [{cl['selection_accuracy_ci95'][0]:.3f}, "
             f"{cl['selection_accuracy_ci95'][1]:.3f}] ({cl['selection_accuracy_sd']:.3f})", ""],
            ["closed loop, every trial: false selections per minute watching (false / "
             "minutes)", f"{cl['false_selections_per_min_watching']:.2f} "
             f"({cl['false_selections']} / {cl['watch_minutes']:.0f})", ""],
            ["anticipated selection time (calibration median latency), users' mean (s)",
             f"{cl['selection_time_mean']:.2f}", ""],
            ["stimuli paused after selections (share of the EEG streamed)",
             f"{cl['blank_share']:.3f}", ""],
        ]
        if "timeouts" in cl:
            rows.append(["stream selector: max_wait timeouts / choices held back while the "
                         "robot drove itself (every trial)", f"{cl['timeouts']} / "
                         f"{cl['held_back']}", ""])
        if "drawn_accuracy_mean" in cl:
            rows.append(["users' drawn target-trial accuracy, mean (SD)",
                         f"{cl['drawn_accuracy_mean']:.3f} ({cl['drawn_accuracy_sd']:.3f})",
                         ""])
    v = d.get("verification")
    if v:
        rows.append([f"users' target-trial accuracy: drawn / measured pseudo-online at "
                     f"their SNR, mean of {v['users']} [95 % CI]",
                     f"{v['drawn_mean']:.3f} / {v['measured_mean']:.3f} "
                     f"[{v['measured_ci95'][0]:.3f}, {v['measured_ci95'][1]:.3f}]", ""])
    rows.append(["selector; seconds (n_jobs)", d["selector"],
                 f"{d['seconds']:.0f} ({d['n_jobs']})"])
    return ["figure", "low-level", "hierarchical"], rows


for _file in ("study1_stream_synthetic.json", "study1_stream_real.json",
              "study1_accuracy_model.json"):
    view(_file, "table1")(_study1_table1)
    view(_file, "details")(_study1_details)


@view("study_stream_snr.json", "curve")
def _study_stream_snr(d: dict):
    """The stream users' accuracy-vs-SNR points and the logistic fit through them."""
    from math import exp, log

    f = d["fit"]
    rows = []
    for snr, acc, users in zip(d["snr"], d["accuracy"], d["per_user"], strict=True):
        fitted = f["lo"] + (1 - f["lo"]) / (1 + exp(-(log(snr) - f["mu"]) / f["scale"]))
        rows.append([f"{snr:.3f}", len(users), f"{acc:.3f}", f"{min(users):.2f}-{max(users):.2f}",
                     f"{fitted:.3f}"])
    rows.append([f"fit: lo {f['lo']:.3f}, mu {f['mu']:.3f}, scale {f['scale']:.3f}",
                 "", "", "", f"residual sd {f['residual_sd']:.3f}"])
    return ["SNR", "users", "target-trial accuracy (mean)", "range", "logistic fit"], rows


@view("study1_stream_real.json", "subjects")
def _study1_real_subjects(d: dict):
    header = ["subject", "runs", "low-level selections mean / median", "hierarchical "
              "selections mean / median", "low-level task s mean / median",
              "hierarchical task s mean / median", "success low / hier",
              "users with a skill", "selections of the attended option",
              "false / min watching", "anticipated selection time (s)"]
    rows = []
    for subject, r in d["per_subject"].items():
        t, cl = r["table"], r["closed_loop"]
        lo, hi = t["low_level"], t["hierarchical"]
        rows.append([
            subject, lo["n"],
            f"{lo['selections']['mean']:.1f} / {lo['selections']['median']:.1f}",
            f"{hi['selections']['mean']:.1f} / {hi['selections']['median']:.1f}",
            f"{lo['task_time']['mean']:.0f} / {lo['task_time']['median']:.0f}",
            f"{hi['task_time']['mean']:.0f} / {hi['task_time']['median']:.0f}",
            f"{lo['success_rate']:.2f} / {hi['success_rate']:.2f}",
            f"{lo['n'] - r['users_without_skill']} / {lo['n']}",
            f"{cl.get('selection_accuracy_mean', float('nan')):.3f}",
            f"{cl['false_selections_per_min_watching']:.2f}",
            f"{cl['selection_time_mean']:.2f}"])
    return header, rows


@view("study1_hold_loso.json", "loso")
def _study1_hold_loso(d: dict):
    """StreamSelector.hold per ssvep-exo subject and its leave-one-subject-out choice."""
    holds = [str(h) for h in d["holds"]]
    header = ["subject", *(f"hold {h} s: false / min, median latency s" for h in holds),
              "LOSO: chosen hold (s) -> false / min"]
    rows = []
    for subject in sorted(d["grid"], key=int):
        g = d["grid"][subject]
        loso = d["loso"][subject]
        rows.append([subject, *(f"{g[h]['false_per_min']:.2f}, {g[h]['median_latency']:.2f}"
                                for h in holds),
                     f"{loso['hold']:.1f} -> {loso['false_per_min']:.2f}"])
    p = d["pooled"]
    rows.append(["pooled [95 % CI]", *(f"{p[h]['per_min']:.2f} [{p[h]['ci95'][0]:.2f}, "
                                       f"{p[h]['ci95'][1]:.2f}], "
                                       f"{d['median_latency_by_hold'][h]:.2f}" for h in holds),
                 f"{d['pooled_loso']['per_min']:.2f} [{d['pooled_loso']['ci95'][0]:.2f}, "
                 f"{d['pooled_loso']['ci95'][1]:.2f}] (all 8: {d['chosen_all_subjects']:.1f} s)"])
    return header, rows


@view("study1_accuracy_model.json", "replay")
def _study1_replay(d: dict):
    header = ["ssvep-exo subject", "low-level selections / task s / nav s",
              "hierarchical selections / task s / nav s", "success low / hier"]
    rows = []
    for r in d["replay"]:
        cells = [f"{r[m]['selections']['mean']:.0f} / {r[m]['task_time']['mean']:.0f} / "
                 f"{r[m]['nav_time']['mean']:.0f}" for m in ("low_level", "hierarchical")]
        rows.append([r["subject"], *cells, f"{r['low_level']['success_rate']:.0f} / "
                     f"{r['hierarchical']['success_rate']:.0f}"])
    return header, rows


def _study2_learners(d: dict):
    gp, grnn, diff = d["gp"], d["grnn"], d["gp_minus_grnn"]

    def rate(s: dict) -> str:
        return (f"{s['success_rate']:.3f} [{s['success_ci95'][0]:.3f}, "
                f"{s['success_ci95'][1]:.3f}]")

    rows = [
        ["users; test trials (both days)", f"{d['trials']}; {gp['test_trials']}",
         f"{d['trials']}; {grnn['test_trials']}"],
        ["success rate, users' means [95 % CI] (seed Fig. 6)", rate(gp), rate(grnn)],
        ["GP − GRNN success rate [95 % CI]",
         f"{diff['difference']:.3f} [{diff['ci95'][0]:.3f}, {diff['ci95'][1]:.3f}]", ""],
        ["failed test trials", _fails(gp), _fails(grnn)],
        ["light switches while the skill drove (total)", gp["multitasking"],
         grnn["multitasking"]],
        ["users who never stored a demonstration", gp["users_without_skill"],
         grnn["users_without_skill"]],
    ]
    cl = d.get("closed_loop") or {}
    if cl:
        rows += [
            ["closed loop, both days: false selections per minute watching (false / "
             "minutes)"] + [f"{cl[k]['false_selections_per_min_watching']:.2f} "
                            f"({cl[k]['false_selections']} / {cl[k]['watch_minutes']:.0f})"
                            for k in ("gp", "grnn")]]
        if "selection_accuracy_mean" in cl["gp"]:
            rows.append(["closed loop: selections of the attended option (users' mean)"]
                        + [f"{cl[k]['selection_accuracy_mean']:.3f}" for k in ("gp", "grnn")])
    rows.append(["selector; seconds (n_jobs)", d["selector"],
                 f"{d['seconds']:.0f} ({d['n_jobs']})"])
    return ["figure", "GP", "GRNN"], rows


def _study2_days(d: dict):
    rows = []
    for learner in ("gp", "grnn"):
        for day in ("day1", "day2"):
            s = d[learner][day]
            lo, hi = s["hierarchical_time_share_ci95"]
            rows.append([f"{learner.upper()} {day.replace('day', 'day ')}",
                         f"{s['nav_time']['low_level']:.1f}",
                         f"{s['nav_time']['hierarchical']:.1f}",
                         f"{s['hierarchical_time_share']:.3f} [{lo:.3f}, {hi:.3f}]",
                         f"{s['selections']['low_level']:.1f}",
                         f"{s['selections']['hierarchical']:.1f}",
                         f"{s['success_rate']:.3f}", f"{s['interrupts']:.2f}",
                         f"{s['lights_while_driving']:.2f}",
                         f"{s['false_selections_per_min_watching']:.2f}"])
    return ["learner, day", "nav time low-level (s)", "nav time hierarchical (s)",
            "hierarchical share of nav time [95 % CI]", "selections low-level",
            "selections hierarchical", "success rate", "asks per trial",
            "light switches while driving", "false selections / min watching"], rows


for _file in ("study2_stream.json", "study2_accuracy_model.json"):
    view(_file, "learners")(_study2_learners)
    view(_file, "days")(_study2_days)


@view("menu.json", "confirmations")
def _menu_confirmations(d: dict):
    header = ["goal", "accuracy", "selections, default confirmations", "selections, none",
              "unwanted, default", "unwanted, none"]
    rows = []
    for goal in ("run 'door'", "save a demo"):
        for i, acc in enumerate(d["accuracies"]):
            dflt = d["confirmations"][f"{goal} | default confirmations"][str(acc)]
            none = d["confirmations"][f"{goal} | no confirmations"][str(acc)]
            rows.append([goal if i == 0 else "", f"{acc:g}", f"{dflt[0]:.1f}",
                         f"{none[0]:.1f}", pct(dflt[1]), pct(none[1])])
    return header, rows


@view("menu.json", "replay")
def _menu_replay(d: dict):
    header = ["subject", "selections per goal", "correct", "no selection",
              "confident non-rest decisions per minute of rest", "source"]
    return header, [[r["subject"], f"{r['selections_per_goal']:.1f}", pct(r["accuracy"]),
                     pct(r["no_selection"]), f"{r['false_activations_per_min']:.0f}",
                     r["source"]] for r in d["replay"]]


@view("grid_session.json", "main")
def _grid_main(d: dict):
    header = ["EEG", "completed", "selections", "dropped", "accuracy", "repetitions",
              "ITR (bits/min)", "time (s)"]
    return header, [[d["settings"]["eeg"], fmt(d["completed"]), d["selections"],
                     d["dropped_events"], fmt(d["accuracy"]), fmt(d["repetitions_mean"], 2),
                     fmt(d["itr_bits_per_min"], 1), fmt(d["time_s"], 1)]]


@view("grid_session.json", "synthetic")
def _grid_synthetic(d: dict):
    syn = d["study"]["synthetic"]
    s = syn["summary"]
    lo, hi = s["completion_ci95"]
    header = ["target accuracy", "SNR", "runs", "completed", "completion (95 % CI)",
              "selection accuracy (mean of users; pooled)", "selections (median)",
              "time s (median)", "repetitions (mean)", "ITR bits/min (median)", "dropped (mean)"]
    return header, [[pct(syn["accuracy_target"], 0), fmt(syn["snr"]), s["runs"],
                     s["completed"], f"{pct(s['completion_rate'])} ({pct(lo)}-{pct(hi)})",
                     f"{pct(s['selection_accuracy_mean'])}; "
                     f"{pct(s['selection_accuracy_pooled'])}", fmt(s["selections_median"], 1),
                     fmt(s["time_s_median"], 1), fmt(s["repetitions_mean"], 2),
                     fmt(s["itr_bits_per_min_median"], 1), fmt(s["dropped_events_mean"], 1)]]


@view("grid_session.json", "real")
def _grid_real(d: dict):
    names = {"crossfit": "cross-fitted (5 folds by character)",
             "split1": "split (train on character 1, replay 2-5)"}
    header = ["classifier protocol", "subject", "completed", "selections", "accuracy",
              "repetitions", "ITR (bits/min)", "dropped", "time (s)", "recording (s)"]
    rows = []
    for protocol, subjects in d["study"]["real"].items():
        for subject, r in subjects.items():
            if "error" in r:
                rows.append([names.get(protocol, protocol), subject, r["error"]]
                            + ["—"] * 7)
                continue
            rows.append([names.get(protocol, protocol), subject, fmt(r["completed"]),
                         r["selections"], fmt(r["accuracy"]), fmt(r["repetitions_mean"], 2),
                         fmt(r["itr_bits_per_min"], 1), r["dropped_events"],
                         fmt(r["time_s"], 1), fmt(r["replay_s"], 1)])
    return header, rows


@view("grid_session.json", "gestures")
def _grid_gestures(d: dict):
    header = ["gesture", "points", "duration (s)", "IK success", "max limit violation (rad)"]
    return header, [[name, g["points"], fmt(g["duration_s"], 2), pct(g["ik_success_rate"]),
                     fmt(g["max_limit_violation"], 1)] for name, g in d["gestures"].items()]


@view("grid_session.json", "snr_map")
def _grid_snr_map(d: dict):
    header = ["SNR (P3 peak / background sd)", "selection accuracy", "repetitions (mean)"]
    return header, [[fmt(snr, 2), pct(acc), fmt(reps, 2)]
                    for snr, acc, reps in d["snr_accuracy_table"]]


# -- live_lsl_replay.json (examples/live_lsl_replay.py), soak.json (benchmarks) ------


@view("live_lsl_replay.json", "live")
def _live_lsl(d: dict):
    lat = d["latency_ms"]
    return (["decisions", "latency p50 (ms)", "latency p99 (ms)", "gaps", "live = offline"],
            [[d["decisions"], f"{lat['p50']:.1f}", f"{lat['p99']:.1f}", d["gaps"],
              fmt(d["matches_offline"])]])


@view("soak.json", "soak")
def _soak(d: dict):
    return (["stream", "wall time", "memory growth", "decisions / selections",
             "latency p50 / p99 (ms)", "p99 first / last 10 min (ms)", "load average"],
            [[f"{d['stream_s']:.0f} s", f"{d['wall_s']:.0f} s",
              f"{d['memory_growth_mb']:.4f} MB", f"{d['decisions']} / {d['selections']}",
              f"{d['latency_p50_ms']:.2f} / {d['latency_p99_ms']:.1f}",
              f"{d['first10_p99_ms']:.1f} / {d['last10_p99_ms']:.1f}",
              f"{d['load_average'][0]:.1f}"]])


# -- quality.json (tests/test_quality.py) ----------------------------------------------


@view("quality.json", "dead")
def _quality_dead(d: dict):
    kinds = sorted(k for k in d if k.startswith("dead_"))
    names = sorted({n for k in kinds for n in d[k] if n != "chunks"})
    rows = [[k[len("dead_"):]] + [f"{d[k][n]['confident']} / {d[k][n]['decisions']}"
                                  for n in names] for k in kinds]
    good = d.get("good_input_chunk32")
    if good:
        rows.append(["good EEG (chunks of 32)"]
                    + [f"{good[n]['confident']} / {good[n]['decisions']}" for n in names])
    header = (["input (chunks " + ", ".join(map(str, d[kinds[0]]["chunks"])) + ")"]
              + [f"{n}: confident / decisions" for n in names])
    return header, rows


@view("quality.json", "rate")
def _quality_rate(d: dict):
    keys = sorted((k for k in d if k.startswith("rate_")),
                  key=lambda k: float(k.split("_")[1]))
    rows = [[f"{k.split('_')[1]} Hz", f"{d[k]['measured']:.2f} Hz",
             f"{d[k]['flagged_at']:.2f} s", d[k]["decisions"], d[k]["withheld"]]
            for k in keys]
    return ["true rate (declared 256 Hz)", "measured", "flagged at", "decisions delivered",
            "decisions withheld"], rows


@view("quality.json", "real")
def _quality_real(d: dict):
    r = d["real_recordings"]
    amp = ", ".join(f"{k} {v:.3g}" for k, v in sorted(r["max_abs"].items()))
    return (["recordings", "samples", "flagged samples", "largest abs(x) (their units)"],
            [[r["recordings"], r["samples"], r["flagged_samples"], amp]])


# -- self_paced.json (examples/self_paced_ssvep.py) ------------------------------------


def _self_paced_entries(d: dict) -> list[dict]:
    return [e for e in (d, d.get("baseline")) if e]


def _ci(entry: dict, key: str, digits: int) -> str:
    lo, hi = entry[f"{key}_ci95"]
    return f"{entry[key]:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _self_paced_summary(d: dict):
    header = ["policy", "target success [95 % CI]", "false selections / min of rest "
              "[95 % CI]", "worst subject (false / min)", "median latency (s)"]
    rows = []
    for e in _self_paced_entries(d):
        worst = max(p["false_per_min"] for p in e["per_subject"].values())
        rows.append([f"`{e['policy']}`, nested within subject", _ci(e, "target_success", 3),
                     _ci(e, "false_per_min", 2), fmt(worst, 2), fmt(e["median_latency_s"], 2)])
        if e is d and d.get("loso"):
            lo = d["loso"]
            rows.append([f"`{e['policy']}`, **leave one subject out**",
                         _ci(lo, "target_success", 3), _ci(lo, "false_per_min", 2),
                         fmt(lo["max_subject_false_per_min"], 2),
                         fmt(lo["median_latency_s"], 2)])
        if e is d and d.get("adapt_rest"):
            a = d["adapt_rest"]
            worst = max(p["false_per_min"] for p in a["per_subject"].values())
            rows.append([f"`{e['policy']}`, nested, rest adapted on the held-out session's "
                         f"first {a['rest_trials']} rest trials (not scored)",
                         _ci(a, "target_success", 3), _ci(a, "false_per_min", 2),
                         fmt(worst, 2), fmt(a["median_latency_s"], 2)])
    return header, rows


def _self_paced_chosen(points: list[dict]) -> str:
    return "; ".join(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                               for k, v in p.items() if k != "session")
                     for p in points)


def _subject_ci(p: dict, key: str, digits: int) -> str:
    ci = p.get(f"{key}_ci95")
    value = fmt(p[key], digits)
    return value if ci is None else f"{value} [{ci[0]:.{digits}f}, {ci[1]:.{digits}f}]"


def _self_paced_subjects(d: dict):
    header = ["subject", "policy", "success [95 % CI]", "right / wrong (of which the "
              "previous stimulus) / missed", "false (rest s)",
              "false / min [95 % CI]", "median latency (s)", "extra in target trials",
              "fit chose (per held-out session)"]
    rows = []
    for s in d["per_subject"]:
        entries = [(f"`{e['policy']}`", e["per_subject"][s]) for e in _self_paced_entries(d)]
        if d.get("loso"):
            lo = d["loso"]["per_subject"][s]
            entries.insert(1, (f"`{d['policy']}` LOSO ({lo['chosen']})", lo))
        for name, p in entries:
            rows.append([f"S{int(s):02d}", name, _subject_ci(p, "target_success", 3),
                         f"{p['n_correct']} / {p['n_wrong']} ({p.get('n_wrong_previous', '—')})"
                         f" / {p['n_missed']}",
                         f"{p['n_false']} ({p['rest_s']:.0f})",
                         _subject_ci(p, "false_per_min", 2),
                         fmt(p["median_latency_s"], 2), p["n_extra"],
                         _self_paced_chosen(p["operating_points"])])
    return header, rows


def _self_paced_candidates(d: dict):
    lo = d["loso"]
    header = ["candidate", "mean target success (all subjects, nested)", "mean false / min",
              "worst subject false / min", "chosen for (leave one subject out)"]
    return header, [[f"`{k}`" + (" (default)" if k == lo["default"] else ""),
                     fmt(c["target_success"]), fmt(c["false_per_min"], 2),
                     fmt(c["max_subject_false_per_min"], 2),
                     ", ".join(f"S{int(s):02d}" for s, p in lo["per_subject"].items()
                               if p["chosen"] == k) or "—"]
                    for k, c in lo["candidates"].items()]


def _self_paced_within_se(d: dict):
    lo = d["loso"]
    sweep = lo["within_se_sweep"]
    header = ["k (standard errors)", *[f"{k}" + (" (used)" if float(k) == lo["within_se"]
                                                 else "") for k in sweep]]
    return header, [["target success", *[fmt(v["target_success"]) for v in sweep.values()]],
                    ["false / min (mean)", *[fmt(v["false_per_min"], 2)
                                             for v in sweep.values()]],
                    ["worst subject false / min",
                     *[fmt(v["max_subject_false_per_min"], 2) for v in sweep.values()]]]


def _self_paced_curve(policy: str):
    def _view(d: dict):
        e = next(e for e in _self_paced_entries(d) if e["policy"] == policy)
        c = e["curve"]
        header = [f"`{policy}` {c['parameter']}", *[f"{v:g}" for v in c["values"]]]
        return header, [["target success", *[fmt(v) for v in c["target_success"]]],
                        ["false / min", *[fmt(v, 2) for v in c["false_per_min"]]]]
    return _view


view("self_paced.json", "candidates")(_self_paced_candidates)
view("self_paced.json", "within-se")(_self_paced_within_se)
# the seeds of the detector's calibration shuffle (docs/self_paced.md) read like the main run
for _file in ("self_paced.json", "self_paced_window4.json", "self_paced_rs1.json",
              "self_paced_rs2.json"):
    view(_file, "summary")(_self_paced_summary)
    view(_file, "per-subject")(_self_paced_subjects)
    for _policy in ("evidence", "dwell"):
        view(_file, f"curve-{_policy}")(_self_paced_curve(_policy))


@view("study_stream_snr.json", "per-user")
def _self_paced_snr(d: dict):
    header = ["SNR", "accuracy (mean of users)", "users (target-trial accuracy each)"]
    return header, [[f"{s:.4f}", fmt(a), ", ".join(f"{u:.2f}" for u in users)]
                    for s, a, users in zip(d["snr"], d["accuracy"], d["per_user"])]


@view("study_stream_snr.json", "users")
def _self_paced_users(d: dict):
    v = d["verification"]
    header = ["users", "target mean / SD", "drawn accuracy mean / SD",
              "measured accuracy mean / SD", "SNR range"]
    return header, [[v["n_users"], f"{v['mean']:.3f} / {v['sd']:.3f}",
                     f"{v['drawn_mean']:.3f} / {v['drawn_sd']:.3f}",
                     f"{v['measured_mean']:.3f} / {v['measured_sd']:.3f}",
                     f"{v['snr_min']:.3f} - {v['snr_max']:.3f}"]]


# ---- ssvep.json (examples/ssvep_exo_evaluation.py; owner: SSVEP decoding) ---------------


def _ssvep_ci(ci) -> str:
    return "—" if ci is None else f"[{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


@view("ssvep.json", "detectors")
def _ssvep_detectors(d: dict):
    header = (["detector"] + [f"S{s:02d}" for s in d["subjects"]]
              + ["**4-class @ 4 s** (95 % CI)", "4-class @ 2 s (95 % CI)",
                 "3-class @ 4 s (95 % CI)", "median delay"])
    loso = _ssvep_loso_cell(d)
    if loso:
        header.append("leave-one-subject-out design (95 % CI)")
    rows = []
    for label, r in d["detectors"].items():
        row = [f"{label} (`{r['plugin']}`)"] + [f"{a:.2f}" for a in r["acc4"]] + [
            f"{pct(r['acc4_mean'])} {_ssvep_ci(r['ci4'])}",
            f"{pct(r['acc4_mean_at']['2.0'])} {_ssvep_ci(r['ci2'])}",
            "—" if r["acc3_mean"] is None else f"{pct(r['acc3_mean'])} {_ssvep_ci(r['ci3'])}",
            "—" if r["delay_median"] is None else f"{r['delay_median']:.2f} s"]
        if loso:  # on the first row of the plugin (the choice covers all its designs)
            row.append(loso.pop(r["plugin"], "—"))
        rows.append(row)
    return header, rows


def _ssvep_loso_cell(d: dict) -> dict[str, str]:
    """Per plugin, the leave-one-subject-out figure of its design choice (the calibrated
    one: 4-class @ 4 s and @ 2 s; the training-free TD-CCA: 3-class @ 4 s)."""
    cells = {}
    l4, l3 = d.get("loso4"), d.get("loso3")
    if l4 and "ci4" in l4:
        cells["ssvep-cca-lr"] = (f"4-class @ 4 s {pct(l4['acc4_mean'])} {_ssvep_ci(l4['ci4'])}"
                                 f", @ 2 s {pct(l4['acc2_mean'])} {_ssvep_ci(l4['ci2'])}")
    if l3 and l4 and "ci4" in l4:
        cells["ssvep-tdcca"] = f"3-class @ 4 s {pct(l3['acc_mean'])}"
    return cells


@view("ssvep.json", "timecourse")
def _ssvep_timecourse(d: dict):
    header = ["detector"] + [f"cue + {t:g} s" for t in d["score_at"]]
    rows = [[label] + [pct(r["acc4_mean_at"][str(t)]) for t in d["score_at"]]
            for label, r in d["detectors"].items()]
    if "mean_at" in d.get("loso4", {}):
        rows.append(["CCA + LR, design chosen leave-one-subject-out"]
                    + [pct(d["loso4"]["mean_at"][str(t)]) for t in d["score_at"]])
    return header, rows


@view("ssvep.json", "variants4")
def _ssvep_variants4(d: dict):
    header = (["calibrated variant (4 classes)", "@ 2 s", "@ 4 s", "mean of both"]
              + [f"S{s:02d} @ 2 / 4 s" for s in d["subjects"]])
    rows = []
    for label, v in d["variants4"].items():
        a2, a4 = v["acc_at"]["2.0"], v["acc_at"]["4.0"]
        rows.append([label, pct(v["mean_at"]["2.0"]), pct(v["mean_at"]["4.0"]),
                     pct((v["mean_at"]["2.0"] + v["mean_at"]["4.0"]) / 2)]
                    + [f"{x:.2f} / {z:.2f}" for x, z in zip(a2, a4)])
    return header, rows


@view("ssvep.json", "variants3")
def _ssvep_variants3(d: dict):
    header = (["training-free variant (3 classes, @ 4 s)", "mean"]
              + [f"S{s:02d}" for s in d["subjects"]])
    return header, [[label, pct(v["mean"])] + [f"{a:.2f}" for a in v["acc"]]
                    for label, v in d["variants3"].items()]


@view("ssvep.json", "loso")
def _ssvep_loso(d: dict):
    l4, l3 = d["loso4"], d["loso3"]
    header = ["design chosen on the other 7 subjects, measured on the 8th", "value"]
    ci2 = f" {_ssvep_ci(l4['ci2'])}" if "ci2" in l4 else ""
    ci4 = f" {_ssvep_ci(l4['ci4'])}" if "ci4" in l4 else ""
    rows = [["4-class @ 2 s (mean over subjects)", pct(l4["acc2_mean"]) + ci2],
            ["4-class @ 4 s (mean over subjects)", pct(l4["acc4_mean"]) + ci4],
            ["3-class @ 4 s (mean over subjects)", pct(l3["acc_mean"])]]
    if "worse_at_4s" in l4:
        worse = ", ".join(f"S{s:02d}" for s in l4["worse_at_4s"]) or "none"
        rows.append(["subjects decided worse at 4 s than at 2 s", worse])
    if "variants4" in d:
        # the same objective as the per-subject choice, over all the subjects: the design
        # a new user would be given
        v4 = d["variants4"]
        best = max(v4, key=lambda v: sum(v4[v]["acc_at"]["2.0"]) + sum(v4[v]["acc_at"]["4.0"]))
        rows.append(["for a new user: the design chosen on all the subjects",
                     f"{best} ({pct(v4[best]['mean_at']['2.0'])} @ 2 s, "
                     f"{pct(v4[best]['mean_at']['4.0'])} @ 4 s here)"])
    for i, (s, c4, c3) in enumerate(zip(d["subjects"], l4["chosen"], l3["chosen"])):
        rows.append([f"S{s:02d}: chosen designs", f"{c4}; {c3}"])
        if "acc_at" in l4:
            rows.append([f"S{s:02d}: 4-class @ 2 / 4 s, 3-class @ 4 s",
                         f"{l4['acc2'][i]:.2f} / {l4['acc4'][i]:.2f}, {l3['acc'][i]:.2f}"])
    return header, rows


@view("ssvep.json", "adaptation")
def _ssvep_adaptation(d: dict):
    header = (["cross-session adaptation (with minus without, 4-class @ 2 / 4 s)",
               "helps every subject?"] + [f"S{s:02d}" for s in d["subjects"]])
    rows = []
    for name, a in d.get("adaptation", {}).items():
        verdict = ("yes" if a["helps_every_subject"] else "no: not on " + ", ".join(
            f"S{s:02d}" for s in a["not_helped"]))
        rows.append([f"{name} (vs {a['without']})", verdict]
                    + [f"{100 * g2:+.1f} / {100 * g4:+.1f}"
                       for g2, g4 in zip(a["gain2"], a["gain4"])])
    return header, rows


@view("ssvep.json", "targets")
def _ssvep_targets(d: dict):
    """Issue 13's SSVEP targets against the best registered detector of this JSON."""
    det = d["detectors"].values()
    n_trials = sum(64 for _ in d["subjects"])  # 64 trials per subject (48 target + 16 rest)
    best4 = max(det, key=lambda r: r["acc4_mean"])
    best2 = max(det, key=lambda r: r["acc4_mean_at"]["2.0"])
    best3 = max((r for r in det if r["acc3_mean"] is not None and r["plugin"] in
                 ("ssvep-tdcca", "ssvep-welch")), key=lambda r: r["acc3_mean"])
    worst = max(row["64"]["share_of_hop"] for row in d["cost"]["detectors"].values())
    worst256 = max(row["256"]["share_of_hop"] for row in d["cost"]["detectors"].values())

    def margin(value: float, target: float) -> str:
        if value < target:
            return f"no, short by {(target - value) * n_trials:.1f} trials of {n_trials}"
        return f"yes, by {(value - target) * n_trials:.1f} trials of {n_trials}"

    header = ["issue 13 target", "measured", "reached?"]
    return header, [
        ["4-class ≥ 88 % at cue + 4 s, best registered detector",
         f"`{best4['plugin']}` {pct(best4['acc4_mean'])}", margin(best4["acc4_mean"], 0.88)],
        ["4-class ≥ 75 % at cue + 2 s, best registered detector",
         f"`{best2['plugin']}` {pct(best2['acc4_mean_at']['2.0'])}",
         margin(best2["acc4_mean_at"]["2.0"], 0.75)],
        ["3-class training-free ≥ 90 %", f"`{best3['plugin']}` {pct(best3['acc3_mean'])}",
         "yes" if best3["acc3_mean"] >= 0.90 else "no"],
        ["cost ≤ 10 % of the hop at 64 channels, ≤ 50 % at 256, every registered detector",
         f"at most {pct(worst)} at 64, {pct(worst256)} at 256",
         "yes" if worst <= 0.10 and worst256 <= 0.50 else "no"]]


@view("ssvep.json", "targets22")
def _ssvep_targets22(d: dict):
    """Issue 22's 4-class targets, on the leave-one-subject-out figure of the design."""
    l4 = d["loso4"]
    n_trials = 64 * len(d["subjects"])
    worse = [f"S{s:02d}" for s in l4["worse_at_4s"]]

    def margin(value: float, target: float) -> str:
        if value < target:
            return f"no, short by {(target - value) * n_trials:.1f} trials of {n_trials}"
        return f"yes, by {(value - target) * n_trials:.1f} trials of {n_trials}"

    header = ["issue 22 target (design chosen leave-one-subject-out)", "measured", "reached?"]
    return header, [
        ["4-class ≥ 88 % at cue + 4 s", f"{pct(l4['acc4_mean'])} {_ssvep_ci(l4['ci4'])}",
         margin(l4["acc4_mean"], 0.88)],
        ["4-class ≥ 80 % at cue + 2 s", f"{pct(l4['acc2_mean'])} {_ssvep_ci(l4['ci2'])}",
         margin(l4["acc2_mean"], 0.80)],
        ["never worse at cue + 4 s than at cue + 2 s, on average",
         f"{pct(l4['acc4_mean'])} vs {pct(l4['acc2_mean'])}",
         "yes" if l4["acc4_mean"] >= l4["acc2_mean"] else "no"],
        ["... and on every subject", "worse at 4 s: " + (", ".join(worse) or "none"),
         "no" if worse else "yes"]]


@view("ssvep_seeds.json", "seeds")
def _ssvep_seeds(d: dict):
    """The default detector per calibration shuffle, and the spread over them."""
    times = [f"{t:g}" for t in d["score_at"]]
    header = ["`random_state` (calibration shuffle)",
              *[f"cue + {t} s (target {pct(d['targets'][t], 0)})" for t in times],
              "subjects worse at cue + 4 s than at cue + 2 s"]
    rows = [[f"{seed}" + (" (the default)" if seed == "0" else ""),
             *[pct(r[f"mean{t}"]) for t in times],
             ", ".join(f"S{s:02d}" for s in r["worse_at_4s"]) or "none"]
            for seed, r in d["per_seed"].items()]
    s = d["summary"]
    rows.append([f"**mean (sd) over {len(d['seeds'])} seeds**",
                 *[f"**{pct(s[f'mean{t}']['mean'])}** ({pct(s[f'mean{t}']['sd'])})"
                   for t in times],
                 "with every seed: " + (", ".join(f"S{x:02d}" for x in
                                                  d["worse_at_4s_every_seed"]) or "none")])
    rows.append(["range over the seeds", *[
        f"{pct(s[f'mean{t}']['min'])} - {pct(s[f'mean{t}']['max'])}" for t in times],
        "one subject's largest range: " + ", ".join(
            f"{100 * max(d['subject_range'][t]):.1f} points at {t} s" for t in times)])
    return header, rows


@view("ssvep_timing.json", "onsets")
def _ssvep_timing(d: dict):
    """The response's onset relative to each session's markers; every subject's accuracy
    with its recorded markers, a flagged subject's with its moved markers, and the means
    over the subjects with each flagged subject's markers moved."""
    times = " / ".join(f"{t:g}" for t in d["score_at"])

    def accuracies(acc) -> str:
        return "not evaluated" if acc is None else \
            " / ".join(f"{100 * a:.1f}" for a in acc.values()) + " %"

    def onset(x) -> str:
        if x.get("censored"):
            return "before the range"
        return "none" if x["onset"] is None else f"{x['onset']:+.2f}"

    header = ["subject", "onset per session (window centre, s)", "median",
              f"flagged (more than {d['flag']:g} s from the others' median)",
              f"accuracy at cue + {times} s, recorded markers",
              "... markers moved by"]
    per_subject = d.get("per_subject", {})
    rows = []
    for s, sessions in d["sessions"].items():
        median = d["subject_onset"][s]
        flag = d["flagged"].get(s)
        recorded = per_subject.get(s, flag["recorded"] if flag else None)
        rows.append([
            f"S{int(s):02d}",
            ", ".join(onset(x) for x in sessions),
            "none" if median is None else f"{median:+.2f}",
            f"**{flag['lag']:+.2f} s**" if flag else "no",
            accuracies(recorded) if s in per_subject or flag else "",
            "; ".join(f"{k} s: {accuracies(v)}" for k, v in flag["moved"].items())
            if flag else ""])
    means = d.get("means", {})
    if means.get("recorded") is not None:
        moved = [(name, acc) for name, acc in means.items() if name != "recorded"]
        rows.append([f"mean of {len(per_subject)}", "", "", "",
                     accuracies(means["recorded"]),
                     "; ".join(f"{name.replace('moved by ', '')}: {accuracies(acc)}"
                               for name, acc in moved if acc is not None)])
    return header, rows


@view("ssvep.json", "cost")
def _ssvep_cost(d: dict):
    c = d["cost"]
    header = ["detector"] + [f"{n} channels: ms (share of hop)" for n in c["channels"]]
    return header, [[f"`{name}`"] + [
        f"{1e3 * row[str(n)]['seconds']:.2f} ({pct(row[str(n)]['share_of_hop'])})"
        for n in c["channels"]] for name, row in c["detectors"].items()]


def _clopper_pearson_low(k: int, n: int) -> float:
    """Lower bound of the two-sided 95 % Clopper-Pearson interval of ``k`` in ``n``."""
    from scipy.stats import beta

    return 0.0 if k == 0 else float(beta.ppf(0.025, k, n - k + 1))


@view("nao_gestures.json", "weights")
def _arm_weights(d: dict):
    study = d["weight_study"]
    gestures = list(study)
    weights = list(study[gestures[0]])
    names = {"1": "1 (equal)", "0.001": "**1e-3** (default)"}
    header = ["$w_o$"] + gestures
    rows = []
    for w in weights:
        cells = []
        for g in gestures:
            r = study[g][w]
            cells.append(f"{r['ik_success']:.3f}, {1e3 * r['median_position_error_m']:.3f}"
                         f" / {1e3 * r['max_position_error_m']:.2f}, "
                         f"{math.degrees(r['max_orientation_error_rad']):.2f}")
        rows.append([names.get(w, f"{float(w):.0e}".replace("e-0", "e-"))] + cells)
    return header, rows


@view("nao_gestures.json", "summary")
def _arm_summary(d: dict):
    header = ["gesture", "points", "IK success", "95 % CI lower bound",
              "median / max position error", "max orientation error", "max limit violation"]
    rows = []
    for g, r in d["summary"].items():
        k, n = r["ik_successes"], r["n_points"]
        ori = r["max_orientation_error_rad"]
        rows.append([g, n, f"{k} ({k / n:.3f})", f"{_clopper_pearson_low(k, n):.3f}",
                     f"{1e3 * r['median_position_error_m']:.3f} / "
                     f"{1e3 * r['max_position_error_m']:.3f} mm",
                     f"{ori:.3f} rad ({math.degrees(ori):.1f} deg)",
                     fmt(r["max_limit_violation_rad"], 1) if r["max_limit_violation_rad"]
                     else "0"])
    return header, rows


def _seconds(t: float) -> str:
    """A duration with a readable unit."""
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("µs", 1e-6)):
        if t >= scale:
            return f"{t / scale:.3g} {unit}"
    return f"{t / 1e-9:.3g} ns"


def _ratio_cell(r: dict) -> str:
    cell = f"{r['ratio']:.2f}x"
    if len(r["attempts"]) > 1:  # a load burst: the earlier attempts are shown
        cell += " (attempts: " + ", ".join(f"{a:.2f}" for a in r["attempts"]) + ")"
    return cell


def _bench_view(module: str | None) -> View:
    def render(d: dict):
        header = ["benchmark", "ours", "anchor", "ratio (anchor / ours)", "floor asserted"]
        rows = [[r["label"] or r["test"], _seconds(r["ours_s"]), _seconds(r["anchor_s"]),
                 _ratio_cell(r), f">= {r['min_ratio']:g}x"]
                for r in d["rows"] if module is None or f"test_bench_{module}.py" in r["test"]]
        return header, rows

    return render


for _module in ("learners", "arm", "navigation", "p300", "session", "ssvep", "selection"):
    view("benchmarks.json", _module)(_bench_view(_module))
view("benchmarks.json", "all")(_bench_view(None))


def _wilson(k: int, n: int) -> str:
    """``k/n`` with its 95 % Wilson interval."""
    z, p = 1.959963984540054, k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return f"{p:.3f} ({centre - half:.3f}-{centre + half:.3f})"


@view("arm_checks.json", "cold_start")
def _arm_cold_start(d: dict):
    header = ["$w_o$", "middle of the ranges only", "+ up to 5 random restarts",
              "failed first tries: median position / orientation error",
              "max limit violation"]
    rows = []
    for key in sorted((k for k in d if k.startswith("cold_start_")),
                      key=lambda k: d[k]["orientation_weight"]):
        r = d[key]
        w = f"{r['orientation_weight']:.0e}".replace("e-0", "e-")
        rows.append(["**1e-3** (default)" if w == "1e-3" else w,
                     _wilson(r["successes_first_try"], r["targets"]),
                     _wilson(r["successes"], r["targets"]),
                     f"{1e3 * r['failed_first_median_position_m']:.1f} mm / "
                     f"{r['failed_first_median_orientation_rad']:.2f} rad",
                     fmt(r["max_limit_violation"], 1) if r["max_limit_violation"] else "0"])
    return header, rows


@view("arm_checks.json", "fk")
def _arm_fk(d: dict):
    r = d["fk_vs_urdf"]
    return [f"compared (over {r['configurations']} configurations)", "max abs difference"], [
        ["every joint origin (5 joints)", f"{r['joints_m']:.2g} m"],
        ["hand frame position, model with HandOffsetZ = 12.13 mm (the URDF's value)",
         f"{r['hand_position_m']:.2g} m"],
        ["hand frame rotation matrix, same", f"{r['hand_rotation']:.2g}"],
        ["documented HandOffsetZ = 12.31 mm: hand minus URDF hand minus 0.18 mm along the "
         "wrist's -z", f"{r['documented_offset_m']:.2g} m"],
        ["joint limits, URDF vs documented degrees (the URDF rounds to 6 digits)",
         f"{r['limits_rad']:.2g} rad"]]


@view("navigation_plant.json", "safety")
def _plant_safety(d: dict):
    header = ["room", "avoidance", "commands", "runs x minutes", "collisions",
              "max penetration", "min clearance", "time < 5 cm from a surface",
              "engine steps"]
    return header, [[r["room"], "on" if r["avoidance"] else "off (guard only)", r["commands"],
                     f"{r['runs']} x {r['minutes']:g}", r["collisions"],
                     f"{r['max_penetration_m']:.3g} m", f"{r['min_clearance_m']:.3f} m",
                     pct(r["share_within_5cm"], 2), pct(r["engine_step_share"])]
                    for r in d["safety"]]


def _cmd(data: dict) -> str:
    return f"`{data['command']}`"


def _seed_spread(d: dict) -> str:
    """The default's spread over calibration shuffles, for the README's SSVEP row."""
    s = d["summary"]
    return (f"; over {len(d['seeds'])} calibration shuffles {pct(s['mean4']['mean'])} / "
            f"{pct(s['mean2']['mean'])} (ranges {pct(s['mean4']['min'])}-"
            f"{pct(s['mean4']['max'])} / {pct(s['mean2']['min'])}-{pct(s['mean2']['max'])})")


def _summary_rows(r: dict) -> list[list[str]]:
    rows = []
    if "ssvep.json" in r:
        d = r["ssvep.json"]
        cca, td = d["detectors"]["CCA + LR (calibrated)"], d["detectors"]["TD-CCA"]
        seed = d["detectors"]["seed FFT (Oz)"]
        n = len(d["subjects"])
        rows += [[f"SSVEP, 4 classes (rest + 3 frequencies), pseudo-online, leave one session "
                  f"out, {n} subjects", f"{pct(cca['acc4_mean'])} at cue + 4 s, "
                  f"{pct(cca['acc4_mean_at']['2.0'])} at cue + 2 s"
                  + (f" (design chosen leave-one-subject-out: {pct(d['loso4']['acc4_mean'])}"
                     f" / {pct(d['loso4']['acc2_mean'])})" if "ci4" in d.get("loso4", {})
                     else "")
                  + (_seed_spread(r["ssvep_seeds.json"]) if "ssvep_seeds.json" in r else ""),
                  f"seed FFT {pct(seed['acc4_mean'])}", "[ssvep](docs/ssvep.md)", _cmd(d)],
                 [f"SSVEP, 3 classes, training-free (time-delay CCA), {n} subjects",
                  pct(td["acc3_mean"])
                  + (f" (design chosen leave-one-subject-out: {pct(d['loso3']['acc_mean'])})"
                     if "acc_mean" in d.get("loso3", {}) else ""),
                  f"seed FFT {pct(seed['acc3_mean'])}",
                  "[ssvep](docs/ssvep.md)", _cmd(d)]]
    if "moabb.json" in r:
        d = r["moabb.json"]
        pipes = d["classes"]["4"]["pipelines"]
        best = max((k for k, v in pipes.items() if v["origin"] == "moabb"),
                   key=lambda k: pipes[k]["mean"])
        rows.append([f"SSVEP inside MOABB (Kalunga2016 / ssvep-exo, {len(d['subjects'])} "
                     "subjects, MOABB's within-session 5-fold), 4 classes",
                     f"{pct(pipes['bcicore ssvep-cca-lr']['mean'])} (`ssvep-cca-lr`)",
                     f"MOABB's best {best} {pct(pipes[best]['mean'])} on the same folds "
                     f"(results page: {pct(d['published'][best])}, 12 subjects)",
                     "[moabb](docs/moabb.md)", _cmd(d)])
    if "self_paced.json" in r:
        d = r["self_paced.json"]
        loso = d.get("loso")
        rows.append([f"self-paced SSVEP on the continuous recordings ({d['policy']} policy, "
                     "operating point chosen by nested CV"
                     + (", design chosen leave one subject out)" if loso else ")"),
                     (f"{pct(loso['target_success'])} of target trials right at "
                      f"{loso['false_per_min']:.2f} false selections / min of rest (leave one "
                      f"subject out; nested within subject {pct(d['target_success'])} at "
                      f"{d['false_per_min']:.2f})" if loso else
                      f"{pct(d['target_success'])} of target trials right at "
                      f"{d['false_per_min']:.2f} false selections / min of rest"),
                     f"plain dwell {pct(d['baseline']['target_success'])} at "
                     f"{d['baseline']['false_per_min']:.2f} / min",
                     "[self-paced](docs/self_paced.md)", _cmd(d)])
    if "study1_stream_synthetic.json" in r:
        d = r["study1_stream_synthetic.json"]
        t = d["table"]
        lo, hi = t["low_level"], t["hierarchical"]
        ratio = t["ratios"]["selections"]
        rows.append([f"Study I on the stream: {lo['n']} synthetic-EEG users (drawn at "
                     f"{pct(d['accuracy'], 1)} mean accuracy) through the real detector and "
                     "policy, every trial counted",
                     f"selections {lo['selections']['mean']:.1f} -> "
                     f"{hi['selections']['mean']:.1f} (ratio {ratio['ours']:.2f}, 95 % CI "
                     f"{ratio['ci95'][0]:.2f}-{ratio['ci95'][1]:.2f}); hierarchical success "
                     f"{pct(hi['success_rate'], 0)}",
                     f"seed ratio {ratio['seed']:.1f}", "[robot](docs/robot.md)", _cmd(d)])
    if "study2_stream.json" in r:
        d = r["study2_stream.json"]
        gp, grnn, day2 = d["gp"], d["grnn"], d["gp"]["day2"]
        lo, hi = day2["hierarchical_time_share_ci95"]
        rows.append(["Study II on the stream: GP vs GRNN skills, day 2 from the SQLite store",
                     f"success GP {pct(gp['success_rate'])} vs GRNN "
                     f"{pct(grnn['success_rate'])}; day-2 hierarchical share of navigation "
                     f"time {day2['hierarchical_time_share']:.2f} ({lo:.2f}-{hi:.2f})",
                     "seed Fig. 5: most of day 2 hierarchical", "[robot](docs/robot.md)",
                     _cmd(d)])
    if "p300.json" in r:
        d = r["p300.json"]
        auc = d["auc_mean"]
        loso = d["loso"]
        rows.append(["P300 ROC AUC, character-grouped 5-fold CV, 3 subjects (p300-unicorn)",
                     f"{auc['p300-ensemble']:.3f} (`p300-ensemble`; design chosen "
                     f"leave-one-subject-out: {loso['mean_unicorn']['loso']['auc']:.3f}, "
                     f"{loso['mean']['loso']['auc']:.3f} over {len(loso['subjects'])} "
                     "subjects with BCI2000 eeg3)",
                     f"pyRiemann anchor {auc['anchor (pyriemann, causal filter)']:.3f}",
                     "[p300](docs/p300.md)", _cmd(d)])
        b = d["bci2000"]
        cal, seed99 = b["ensemble_calibrated_itr_optimal"], b["seed_uncalibrated_p99"]
        rows.append(["P300 speller, BCI2000 eeg3_2 spelled after training on eeg3_1, "
                     "calibrated stopping",
                     f"{pct(cal['accuracy'], 0)} right, {cal['repetitions_mean']:.1f} "
                     f"repetitions, {cal['itr_bits_per_min']:.1f} bits/min",
                     "p > 0.99 stopping without calibration: "
                     f"{seed99['repetitions_mean']:.2f} repetitions",
                     "[p300](docs/p300.md)", _cmd(d)])
    if "grid_session.json" in r:
        d = r["grid_session.json"]
        s = d["study"]["synthetic"]["summary"]
        rows.append([f"P300 4x4 robot grid + NAO arm, {s['runs']} simulated users at "
                     f"{pct(d['study']['synthetic']['accuracy_target'], 0)} target accuracy",
                     f"{s['completed']}/{s['runs']} complete the task", "—",
                     "[grid session](docs/grid_session.md)", _cmd(d)])
    if "live_lsl_replay.json" in r:
        d = r["live_lsl_replay.json"]
        rows.append(["live LSL stream (loopback), decisions equal to the offline ones",
                     f"p99 latency {d['latency_ms']['p99']:.1f} ms, "
                     f"matches offline: {fmt(d['matches_offline'])}", "—",
                     "[online](docs/online.md)", _cmd(d)])
    for name, what in (("live_experiment.json", "calibrate, Study I day 1 and day 2"),
                       ("live_experiment_p300.json", "P300: calibrate, the Fig. 4 task")):
        if name in r:
            d = r[name]
            lat = d["latency_ms"]["sample_to_command"]
            rows.append([f"live experiment, {d['subjects']} virtual subjects in wall-clock "
                         f"time ({what}; Chromium, LSL, SQLite)",
                         f"success {pct(d['success_rate'])} (in memory, same users: "
                         f"{pct(d['simulation']['success_rate'])}), sample -> command p99 "
                         f"{fmt(lat['p99'], 1)} ms, replay = live: "
                         f"{fmt(d['replay_matches_live'])}, agrees with the simulation: "
                         f"{fmt(d['agrees_with_simulation'])}", "—",
                         "[live](docs/live.md)", _cmd(d)])
    if "app.json" in r:
        d = r["app.json"]
        f, lat = d["ssvep_exo"], d["latency"]
        rows.append(["stimulus app in headless Chromium, 60 Hz",
                     f"{f['frames'] - f['mismatched_luminance']}/{f['frames']} frames "
                     f"right, decision to paint p99 {lat['painted_ms_p99']:.1f} ms", "—",
                     "[app](docs/app.md)", _cmd(d)])
    if "learners_gp_fit.json" in r:
        d = r["learners_gp_fit.json"]
        ratios = ", ".join(f"{row['ratio_fit']:.1f}x at n = {row['n']}" for row in d["rows"])
        rows.append(["GP fit vs scikit-learn (same kernel, one BLAS thread)",
                     f"{ratios} faster", "scikit-learn GaussianProcessRegressor",
                     "[learners](docs/learners.md)",
                     _cmd(d)])
    for name, label in (("learners_gmr.json", "5 dev shapes"),
                        ("learners_gmr_heldout.json", "21 held-out shapes")):
        if name in r:
            rs = r[name]["rows"]
            ours = sum(x["ours"] for x in rs) / len(rs)
            sk = sum(x["sklearn_own_init"] for x in rs) / len(rs)
            n_le = sum(_at_most(x["ours"], x["sklearn_own_init"]) for x in rs)
            rows.append([f"DTW + GMM-GMR reproduction of LASA handwriting, {label}, K = 8 "
                         "and 10", f"mean RMSE {ours:.3f} mm; at or below scikit-learn on "
                         f"{n_le}/{len(rs)} rows", f"scikit-learn GaussianMixture {sk:.3f} mm",
                         "[learners](docs/learners.md)", _cmd(r[name])])
    return rows


def _moabb_ci(p: dict) -> str:
    return f"{pct(p['mean'])} [{100 * p['ci'][0]:.1f}, {100 * p['ci'][1]:.1f}]"


def _moabb_order(entry: dict) -> list[str]:
    """Pipelines of one class count, MOABB's first, each group by mean accuracy."""
    pipes = entry["pipelines"]
    return sorted(pipes, key=lambda k: (pipes[k]["origin"] != "moabb", -pipes[k]["mean"]))


@view("moabb.json", "subjects4")
def _moabb_subjects4(d: dict):
    return _moabb_subjects(d, "4")


@view("moabb.json", "subjects3")
def _moabb_subjects3(d: dict):
    return _moabb_subjects(d, "3")


def _moabb_subjects(d: dict, n: str):
    entry = d["classes"][n]
    header = (["pipeline", "from", "folds run by"] + [f"S{s:02d}" for s in d["subjects"]]
              + [f"**mean** (95 % CI), {len(d['subjects'])} subjects"])
    rows = []
    for name in _moabb_order(entry):
        p = entry["pipelines"][name]
        how = "MOABB" if p["evaluation"].startswith("MOABB WithinSession") else \
            "MOABB's splitter, by hand (all bands)"
        rows.append([name, p["origin"], how] + [f"{a:.2f}" for a in p["acc"]]
                    + [_moabb_ci(p)])
    return header, rows


@view("moabb.json", "summary")
def _moabb_summary(d: dict):
    four, three = d["classes"]["4"], d["classes"]["3"]
    header = ["pipeline", f"4 classes here ({len(d['subjects'])} subjects)",
              "4 classes, MOABB's results page (12 subjects)",
              "4 classes, MOABB 1.7.2's evaluation as shipped (first band only)",
              f"3 classes here ({len(d['subjects'])} subjects)",
              "bcicore minus best MOABB (4 / 3 classes, same folds)"]
    rows = []
    names = _moabb_order(four) + [k for k in _moabb_order(three)
                                  if k not in four["pipelines"]]
    for name in names:
        p4, p3 = four["pipelines"].get(name), three["pipelines"].get(name)
        first = four["moabb_first_band_only_mean"].get(name)
        gain = "—"
        if p4 is not None and "minus_best_moabb" in p4:
            gain = " / ".join(
                f"{100 * p['minus_best_moabb']:+.1f} [{100 * p['minus_best_moabb_ci'][0]:+.1f}, "
                f"{100 * p['minus_best_moabb_ci'][1]:+.1f}]" for p in (p4, p3))
        rows.append([name, "— (refuses rest)" if p4 is None else _moabb_ci(p4),
                     pct(d["published"].get(name)), pct(first),
                     "—" if p3 is None else _moabb_ci(p3), gain])
    return header, rows


@view(ALL, "moabb-bcicore")
def _moabb_bcicore(r: dict):
    """bcicore's decoders in MOABB's protocol next to bcicore's own (docs/ssvep.md)."""
    m, own = r["moabb.json"], r["ssvep.json"]["detectors"]
    # the registered defaults (rows without parameters), as MOABB runs them
    by_plugin = {v["plugin"]: v for v in own.values() if not v["params"]}
    header = ["decoder", "MOABB within-session 5-fold, cue + 2-4 s: 4 / 3 classes",
              "bcicore leave-one-session-out, streamed, cue + 2 s: 4 classes",
              "same, cue + 4 s: 4 / 3 classes"]
    rows = []
    for name, p4 in m["classes"]["4"]["pipelines"].items():
        if p4["origin"] != "bcicore":
            continue
        plugin = name.split()[-1]
        o = by_plugin.get(plugin)
        p3 = m["classes"]["3"]["pipelines"][name]
        rows.append([f"`{plugin}`", f"{pct(p4['mean'])} / {pct(p3['mean'])}",
                     "—" if o is None else pct(o["acc4_mean_at"]["2.0"]),
                     "—" if o is None else f"{pct(o['acc4_mean'])} / {pct(o['acc3_mean'])}"])
    return header, rows


@view(ALL, "summary")
def _summary(r: dict):
    return (["capability", "measured", "reference", "page", "measured by"],
            _summary_rows(r))


@view("fuzz.json", "plugins")
def _fuzz_plugins(d: dict):
    """Per plugin: calls made by the fuzz suite and how they ended."""
    header = ["plugin", "calls", "constructor", "inputs", "clear errors", "results",
              "raw errors", "invalid accepted"]
    rows = []
    for key, c in d["plugins"].items():
        clear = sum(v for k, v in c.items() if k.startswith("clear:"))
        raw = sum(v for k, v in c.items() if k.startswith("raw:"))
        rows.append([f"`{key}`", c.get("calls", 0), c.get("constructor", 0),
                     c.get("input", 0), clear, c.get("ok", 0), raw,
                     c.get("accepted-invalid", 0)])
    return header, rows


@view("fuzz.json", "errors")
def _fuzz_errors(d: dict):
    """Per kind: outcomes by exception type."""
    header = ["kind", "calls", "outcome", "count"]
    rows = []
    for kind, c in d["kinds"].items():
        for k, v in sorted(c.items()):
            if k.startswith(("clear:", "raw:")) or k in ("ok", "accepted-invalid"):
                rows.append([kind, c.get("calls", 0), k, v])
    return header, rows


def ci(v) -> str:
    """A live experiment's bootstrap interval, as two decimals (a dash when none)."""
    return "—" if not v or v[0] is None else f"{v[0]:.2f}-{v[1]:.2f}"


@view("live_experiment.json", "main")
def _live_experiment(d: dict):
    lat, sim, sel = d["latency_ms"], d["simulation"], d["selections"]
    header = ["figure", "live (wall clock)", "in-memory Study I, same users"]
    return header, [
        ["subjects / trials", f"{d['subjects']} / {d['trials']}",
         f"{d['subjects']} / {sim['trials']}"],
        ["success rate (95 % CI)", f"{pct(d['success_rate'])} ({ci(d['success_ci95'])})",
         f"{pct(sim['success_rate'])} ({ci(sim['success_ci95'])})"],
        ["selections per trial: mean, median (95 % CI of the mean)",
         f"{fmt(sel['mean'], 1)}, {fmt(sel['median'], 1)} ({ci(sel['ci95'])})",
         f"{fmt(sim['selections_mean'], 1)} ({ci(sim['selections_ci95'])})"],
        *([["selections per trial with those after the task was done (mean)",
            fmt(sel["with_post_task_mean"], 1), "—"]]
          if sel.get("with_post_task_mean") is not None else []),
        ["calibration CV accuracy (mean)", pct(d["calibration_accuracy"]), "—"],
        ["online accuracy of selections", pct(d["online_accuracy"]), "—"],
        ["false selections per minute watching", fmt(d["false_per_min_watching"], 2), "—"],
        ["sample -> command p50 / p99 (ms)",
         f"{fmt(lat['sample_to_command']['p50'], 1)} / "
         f"{fmt(lat['sample_to_command']['p99'], 1)}", "—"],
        ["command -> painted frame p50 / p99 (ms)",
         f"{fmt(lat['command_to_paint']['p50'], 1)} / "
         f"{fmt(lat['command_to_paint']['p99'], 1)}", "—"],
        ["replay of every session gives the live decisions", fmt(d["replay_matches_live"]),
         "—"],
        ["live agrees with the simulation (CIs overlap)", fmt(d["agrees_with_simulation"]),
         "—"],
    ]


@view("live_experiment_p300.json", "main")
def _live_experiment_p300(d: dict):
    lat, sim, sel = d["latency_ms"], d["simulation"], d["selections"]

    def p50_99(key: str) -> str:
        return f"{fmt(lat[key]['p50'], 1)} / {fmt(lat[key]['p99'], 1)}"

    header = ["figure", "live (wall clock)", "in-memory grid session, same users"]
    return header, [
        ["subjects / Fig. 4 task runs", f"{d['subjects']} / {d['trials']}",
         f"{d['subjects']} / {sim['trials']}"],
        ["task completed (95 % CI)", f"{pct(d['success_rate'])} ({ci(d['success_ci95'])})",
         f"{pct(sim['success_rate'])} ({ci(sim['success_ci95'])})"],
        ["selections per run: mean, median (95 % CI of the mean)",
         f"{fmt(sel['mean'], 1)}, {fmt(sel['median'], 1)} ({ci(sel['ci95'])})",
         f"{fmt(sim['selections_mean'], 1)} ({ci(sim['selections_ci95'])})"],
        ["calibration CV AUC (mean)", fmt(d["calibration_accuracy"], 3), "—"],
        ["selections the task wanted (all / carried out)",
         f"{pct(d['online_accuracy'])} / {pct(d.get('online_accuracy_carried_out'))}", "—"],
        ["false selections per minute attending no cell",
         fmt(d["false_per_min_watching"], 2), "—"],
        ["sample -> command p50 / p99 (ms)", p50_99("sample_to_command"), "—"],
        ["epoch's last sample -> command p50 / p99 (ms)", p50_99("epoch_to_command"), "—"],
        ["command -> painted frame p50 / p99 (ms)", p50_99("command_to_paint"), "—"],
        ["replay of every session gives the live decisions", fmt(d["replay_matches_live"]),
         "—"],
        ["live agrees with the simulation (CIs overlap)", fmt(d["agrees_with_simulation"]),
         "—"],
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="only report stale blocks (exit status 1 if any)")
    args = parser.parse_args(argv)
    if args.check:
        bad = stale()
        for name in bad:
            print(f"stale results table in {name}: run python docs/render.py")
        return 1 if bad else 0
    for path in documents():
        text = path.read_text()
        new = render_text(text)
        if new != text:
            path.write_text(new)
            print(f"rewrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
