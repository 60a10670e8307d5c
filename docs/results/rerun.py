"""List every measured figure of docs/results with the command that regenerates it, rerun
some of them into a scratch folder and compare them with the committed files.

Every JSON here names its command in its ``"command"`` field (docs/results/README.md).
This script never writes into docs/results: a rerun's paths (``--json``, ``--out``,
``--images``, ``BCICORE_TEST_RESULTS``, ``BCICORE_BENCH_JSON``...) are redirected to a
temporary folder, and the new file is compared with the committed one leaf by leaf
(numbers to a relative tolerance, strings exactly). Leaves that are not figures of the
method (dates, versions, machine, wall-clock times, the command itself) are ignored.

Usage::

    python docs/results/rerun.py                 # list: file, cost class, command
    python docs/results/rerun.py menu arm_checks # rerun those two and compare
    python docs/results/rerun.py --cheap         # rerun every file marked cheap

Run it from the repository root (``PYTHONPATH=src`` for a worktree). Timing files
(``wall`` below) measure this machine, not the method: they are listed, never compared.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]

#: How expensive a rerun is on one core, and whether its figures are comparable:
#: ``cheap`` (minutes), ``long`` (tens of minutes to hours), ``wall`` (wall-clock
#: timings of this machine: not comparable between runs).
COST: dict[str, str] = {
    "app": "wall", "app_security": "cheap", "arm_checks": "cheap", "benchmarks": "wall",
    "fuzz": "cheap", "grid_session": "long", "learners_gmm_start_cv": "long",
    "learners_gmr": "long", "learners_gmr_heldout": "long",
    "learners_gmr_reg_time_cv": "long", "learners_gp_fit": "wall",
    "live_lsl_replay": "wall", "menu": "cheap", "moabb": "long", "nao_gestures": "long",
    "navigation_plant": "cheap", "p300": "long", "self_paced": "long",
    "self_paced_window4": "long", "soak": "wall", "ssvep": "long",
    "study1_accuracy_model": "long", "study1_stream_real": "long",
    "study1_stream_synthetic": "long", "study2_accuracy_model": "long",
    "study2_stream": "long", "study_stream_snr": "long",
}

#: Differences found by a rerun and where they come from (2026-12-23, branch contract).
KNOWN: dict[str, str] = {
    "menu": "before 2026-12-23 (regenerated then): replay rows (real EEG through "
            "ssvep-tdcca) changed with 41895f4 (tdcca's learned filters and windows, "
            "2026-12-15, after the file was written); the simulated-user tables reproduced "
            "exactly",
    "study2_accuracy_model": "this machine gives other day-2 figures than the file "
                             "even at the commit that wrote it (b56b279): the closed loop is "
                             "chaotic across CPUs (docs/robot.md); main and this branch give "
                             "the same figures as b56b279 does here",
    "study2_stream": "regenerated 2026-12-24: success up (GP 0.989 -> 0.994), false "
                     "selections per minute watching up (GP 0.12 -> 1.19, GRNN 0.11 -> "
                     "0.72). Bisected (8 users) to 604b1fb, the loop's bounds; one factor "
                     "off at a time: the re-planning user (replan) makes nearly all of "
                     "them (1.32 -> 0.04 / min without it), hold none, max_wait a quarter "
                     "(docs/robot.md section 6.1)",
    "study1_stream_synthetic": "regenerated 2026-12-24: the file was of Dec 15, before "
                               "the loop's bounds (604b1fb); the re-run differs as Study "
                               "II does (closed-loop false selections 27 -> 269, the "
                               "re-planning user) and in the steering figures",
    "grid_session": "regenerated 2026-12-24: bisected to 5cefb3e (issue 19: a P300 "
                    "epoch scored only after the quality monitor's 125 ms lookahead, "
                    "confident only when the posterior is decisive); seed run 18 -> 20 "
                    "selections, accuracy 0.778 -> 0.750, 40/40 users complete "
                    "(docs/grid_session.md)",
    "study_stream_snr": "re-run 2026-12-24: equal (only the commands, with their "
                        "redirected paths, differed: now ignored)",
    "ssvep": "re-run 2026-12-24: equal",
    "study1_accuracy_model": "re-run 2026-12-24: equal",
    "nao_gestures": "one IK error differs by 3e-9 relative (1.5e-12 rad): floating-point "
                    "noise of the iterative solver; equal at --rtol 1e-8",
    "self_paced": "re-run 2026-12-24 on b57cfe9: every figure equal but one: "
                  "adapt_rest S06 n_unscored 10 -> 9 (a selection outside every scored "
                  "window). Cause, bisected: 610ac53 (streaming detectors project each "
                  "chunk in a fixed per-sample summation order) moves the threshold "
                  "adapt_rest sets from a rest evidence value by 1.6e-14 "
                  "(0.9910670867263539 -> ...699), and a comparison at equality flips. "
                  "Regenerated the same day with the one-standard-error LOSO rule "
                  "(issue 22): only loso changes (S02's choice)",
    "self_paced_window4": "regenerated 2026-12-24: the file was of the earlier fit rule "
                          "(point estimate of the false rate, no floor or margin: 168 "
                          "settings per fit, now 192); nested 78.4 % at 1.97 / min -> "
                          "66.1 % at 0.66 / min; adds loso and adapt_rest",
    "p300": "re-run 2026-12-24: every figure equal; only the calibration_s wall-clock "
            "timings differ",
    "fuzz": "regenerated 2026-12-24: the counts follow what is registered (plant:grid "
            "added: 18 plugins, 182 parameters) and the policies keyed on the class index "
            "(issue 20: selection ok 28 -> 41); every outcome is still ok or a bcicore "
            "error, as the suite asks",
}

#: Keys whose values describe the run, not the method's figures.
IGNORED_KEYS = {"command", "commands", "date", "tests", "numpy", "scipy", "sklearn",
                "machine", "cpus", "python", "platform", "versions", "elapsed_s", "wall_s",
                "seconds", "time_s_wall", "duration_s"}
#: Keys that hold wall-clock measurements inside otherwise comparable files.
TIMING = re.compile(r"(^|_)(ms|us|wall|elapsed|latency|cost|per_s|fit_s|seconds|runtime)"
                    r"($|_)")


def entries() -> list[tuple[str, str]]:
    """(name, command) of every JSON in docs/results."""
    out = []
    for path in sorted(HERE.glob("*.json")):
        data = json.loads(path.read_text())
        cmd = data.get("command", "") if isinstance(data, dict) else ""
        out.append((path.stem, cmd))
    return out


def redirect(command: str, scratch: Path) -> str:
    """``command`` with every output path moved from the repository into ``scratch``."""
    cmd = command.replace("docs/results", str(scratch))
    for flag in ("--out", "--images"):
        cmd = re.sub(rf"{flag} (\S+)", lambda m, f=flag: f"{f} {scratch / 'files'}", cmd)
    return cmd


def _leaves(obj: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(obj, dict):
        out: dict[str, Any] = {}
        for k, v in obj.items():
            if k in IGNORED_KEYS or TIMING.search(str(k)):
                continue
            out.update(_leaves(v, f"{prefix}/{k}"))
        return out
    if isinstance(obj, list):
        out = {}
        for i, v in enumerate(obj):
            out.update(_leaves(v, f"{prefix}[{i}]"))
        return out
    return {prefix: obj}


def compare(old: Any, new: Any, rtol: float = 1e-9) -> list[str]:
    """Leaf paths whose values differ (numbers beyond ``rtol``), missing or added."""
    a, b = _leaves(old), _leaves(new)
    diffs = []
    for key in sorted(a.keys() | b.keys()):
        if key not in b:
            diffs.append(f"{key}: {a[key]!r} -> (missing)")
        elif key not in a:
            diffs.append(f"{key}: (new) -> {b[key]!r}")
        else:
            x, y = a[key], b[key]
            if isinstance(x, int | float) and isinstance(y, int | float) \
                    and not isinstance(x, bool) and not isinstance(y, bool):
                if not (math.isclose(x, y, rel_tol=rtol, abs_tol=1e-12)
                        or (math.isnan(x) and math.isnan(y))):
                    diffs.append(f"{key}: {x!r} -> {y!r}")
            elif x != y:
                diffs.append(f"{key}: {x!r} -> {y!r}")
    return diffs


def rerun(name: str, command: str, rtol: float = 1e-9) -> dict[str, Any]:
    """Run ``command`` into a scratch folder; the comparison with the committed file."""
    with tempfile.TemporaryDirectory(prefix=f"rerun-{name}-") as tmp:
        scratch = Path(tmp)
        cmd = redirect(command, scratch)
        env = {**os.environ, "OMP_NUM_THREADS": "1"}
        env.setdefault("PYTHONPATH", str(ROOT / "src"))
        t0 = time.monotonic()
        exe = shlex.quote(sys.executable)
        cmd = re.sub(r"(^|&& |=\S+ )python ", lambda m: f"{m.group(1)}{exe} ", cmd)
        done = subprocess.run(["bash", "-c", cmd], cwd=ROOT, env=env, capture_output=True,
                              text=True)
        seconds = time.monotonic() - t0
        new_path = scratch / f"{name}.json"
        if done.returncode != 0 or not new_path.exists():
            return {"name": name, "status": "failed", "returncode": done.returncode,
                    "seconds": seconds, "stderr": done.stderr[-2000:]}
        old = json.loads((HERE / f"{name}.json").read_text())
        diffs = compare(old, json.loads(new_path.read_text()), rtol)
        return {"name": name, "status": "equal" if not diffs else "different",
                "seconds": round(seconds, 1), "differences": diffs}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("names", nargs="*", help="files (without .json) to rerun and compare")
    p.add_argument("--cheap", action="store_true", help="rerun every file marked cheap")
    p.add_argument("--json", default=None, help="write the comparisons to this file")
    p.add_argument("--rtol", type=float, default=1e-9,
                   help="relative tolerance of numbers (default 1e-9)")
    args = p.parse_args(argv)
    table = dict(entries())
    names = list(args.names) + ([n for n in table if COST.get(n) == "cheap"]
                                if args.cheap else [])
    if not names:
        for name, cmd in table.items():
            print(f"{name:28s} {COST.get(name, '?'):6s} {cmd}")
            if name in KNOWN:
                print(f"{'':35s}known difference: {KNOWN[name]}")
        return 0
    unknown = [n for n in names if n not in table]
    if unknown:
        p.error(f"names: expected some of {sorted(table)}, got {unknown}")
    results = []
    for name in names:
        if COST.get(name) == "wall":
            results.append({"name": name, "status": "not compared (wall-clock timings)"})
        else:
            results.append(rerun(name, table[name], args.rtol))
        r = results[-1]
        print(f"{name}: {r['status']}" + (f" ({r['seconds']} s)" if "seconds" in r else ""),
              flush=True)
        diffs = r.get("differences", [])
        for d in diffs[:40]:
            print("   ", d)
        if len(diffs) > 40:  # the rest in --json: a difference is never silently dropped
            print(f"    ... and {len(diffs) - 40} more")
        if r["status"] == "failed":
            print(r["stderr"])
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0 if all(r["status"] in ("equal", "not compared (wall-clock timings)")
                    for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
