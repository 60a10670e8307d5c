"""``bcicore calibrate``: the SSVEP and the P300 calibration runs, recorded, fitted,
saved and reported.

Imported by the command's handler (:func:`bcicore.live.commands.run_calibrate`) once the
``app`` and ``lsl`` extras are known to be there. What both calibrations share is here
once: the page served and the EEG and the page's markers recorded while a driver runs
the protocol (:func:`record_on_page`), and how a run that stopped early ends
(:func:`stopped_status`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from .. import plugins
from .._validation import check_int
from ..app.calibration import CalibrationScreens, P300CalibrationGrid
from ..app.server import AppServer
from ..errors import BcicoreError, ValidationError
from ..persistence import save_decoder, save_policy
from ..stream.recorder import Recorder
from ..stream.sources import LSLMarkerSource, LSLSource
from .calibrate import CalibrationProtocol, calibration_trials, run_trials
from .calibrate_p300 import P300CalibrationProtocol, p300_flashes, run_sequences
from .fitting import DEFAULT_DETECTOR, fit_calibration, write_report
from .fitting_p300 import DEFAULT_CLASSIFIER, fit_p300_calibration, write_p300_report
from .folders import check_out_folder, write_url

__all__ = ["calibrate", "record_on_page", "stopped_status"]


def record_on_page(args: argparse.Namespace, screens: Any, protocol: Any, drive: Any,
                    period: float, on_trial: Any) -> tuple[Any, list[str]]:
    """Serve ``screens``, record the EEG and the page's markers to OUT/recording while
    ``drive`` runs ``protocol`` on the page (what both calibrations share)."""
    out = Path(args.out)
    source = LSLSource(args.stream, timeout=args.timeout, stall_timeout=args.stall_timeout)
    server = AppServer(screens, host=args.host, port=args.port,
                       marker_name=args.marker_name)
    markers = None
    try:
        url = server.start()
        write_url(args.url_file, url)
        print(f"calibration page: {url}", flush=True)
        markers = LSLMarkerSource(f"{args.marker_name}-events", timeout=10.0)
        with Recorder.for_source(out / "recording", source, protocol=protocol.to_dict(),
                                 expected_duration=protocol.n_trials * period) as rec:
            print(f"recording {source.name!r} ({len(source.ch_names)} channels at "
                  f"{source.sfreq:g} Hz) to {rec.folder}; {protocol.n_trials} trials of "
                  f"{period:g} s", flush=True)
            result = drive(server, screens, protocol, source=rec.tee(source),
                           markers=rec.tee_markers(markers), page_timeout=args.page_timeout,
                           on_trial=on_trial)
    finally:
        server.stop()
        source.close()
        if markers is not None:
            markers.close()
    return result, list(source.ch_names)


def stopped_status(result: Any, kept: int, what: str, folder: Path) -> int | None:
    """Exit status 130 for Ctrl-C, an error for a stalled run, None to go on fitting."""
    if result.stopped is None:
        return None
    if result.stopped == "interrupted":
        print("calibration interrupted: the recording is closed and readable; "
              "nothing fitted", file=sys.stderr)
        return 130
    raise BcicoreError(f"calibration stopped after trial {result.n_shown}: "
                       f"{result.stopped}; {kept} complete {what} kept in {folder} (run "
                       f"the calibration again to fit)")


def _check_paradigm_options(args: argparse.Namespace) -> None:
    """Refuse an option of the other paradigm's calibration (instead of ignoring it)."""
    if args.paradigm == "p300":
        if args.detector not in (None, "p300-stream"):
            raise ValidationError("--detector", "p300-stream (or nothing) with --paradigm "
                                  "p300; its classifier is --classifier", args.detector)
        if args.param:
            raise ValidationError("--param", "no detector parameters with --paradigm p300 "
                                  "(choose the --classifier)", dict(args.param))
    elif args.classifier is not None:
        raise ValidationError("--classifier", "--paradigm p300 (the SSVEP decoder is "
                              "--detector)", args.classifier)


def calibrate(args: argparse.Namespace) -> int:
    """``bcicore calibrate`` (its extras checked by the caller): SSVEP or P300."""
    _check_paradigm_options(args)
    if args.paradigm == "p300":
        return _calibrate_p300(args)
    protocol = CalibrationProtocol(tuple(args.freqs), args.trials_per_class,
                                   not args.no_rest, args.duration,
                                   3.0 if args.pause is None else args.pause, args.cue,
                                   args.seed)
    out = Path(args.out)
    check_out_folder(out)
    screens = CalibrationScreens(protocol.freqs)
    result, ch_names = record_on_page(
        args, screens, protocol, run_trials,
        protocol.cue + protocol.duration + protocol.pause,
        lambda k, n, c: print(f"trial {k}/{n}: {'rest' if c is None else protocol.freqs[c]}",
                              flush=True))
    kept = calibration_trials(out / "recording", protocol.duration)
    print(f"{len(kept.onsets)} complete trials of {protocol.n_trials} recorded "
          f"({kept.page_onset.sum()} with the page's onset) in {out / 'recording'}",
          flush=True)
    status = stopped_status(result, len(kept.onsets), "trials", out / "recording")
    if status is not None:
        return status
    t0 = time.monotonic()
    fit = fit_calibration(out / "recording", protocol, args.detector or DEFAULT_DETECTOR,
                          args.policy, args.folds, dict(args.param))
    meta = {"calibration": str(out / "recording"), **fit.summary}
    save_decoder(fit.detector, out / "decoder", ch_names=ch_names, meta=meta)
    save_policy(fit.policy, out / "policy", meta={"calibration": str(out / "recording")})
    write_report(out / "report.html", fit, protocol)
    fit.summary["fit_seconds"] = time.monotonic() - t0
    (out / "calibration.json").write_text(json.dumps(fit.summary, indent=1))
    lo, hi = fit.summary["cv_accuracy_ci95"]
    print(f"CV accuracy {fit.summary['cv_accuracy']:.1%} (95 % CI {lo:.1%}-{hi:.1%}); "
          f"operating point {fit.summary['operating_point']}, expected "
          f"{fit.summary['expected_false_per_min']:.2f} false selections/min; saved "
          f"{out / 'decoder.json'}, {out / 'policy.json'}, {out / 'report.html'}",
          flush=True)
    check = fit.summary["marker_check"]
    print(("marker check: " if check["status"] == "ok" else "WARNING, marker check: ")
          + check["message"], flush=True)
    return 0


def _calibrate_p300(args: argparse.Namespace) -> int:
    classifier = args.classifier or DEFAULT_CLASSIFIER
    if classifier not in plugins.available("classifier"):
        raise ValidationError("--classifier", "a registered classifier plugin: "
                              + ", ".join(sorted(plugins.available("classifier"))),
                              classifier)
    protocol = P300CalibrationProtocol(args.sequences, args.repetitions, args.cue,
                                       1.0 if args.pause is None else args.pause,
                                       args.flash_duration, args.isi, args.min_gap,
                                       args.seed)
    if args.folds < 2 or args.folds > protocol.n_sequences:
        raise ValidationError("--folds", f"2 to --sequences = {protocol.n_sequences} folds "
                              "(the cross-validation holds out whole sequences)", args.folds)
    check_int(args.carry, "--carry", 0, 1000)  # the detector's range, before recording
    out = Path(args.out)
    check_out_folder(out)
    screens = P300CalibrationGrid(protocol.grid, protocol.n_repetitions,
                                  protocol.flash_duration, protocol.isi, protocol.min_gap,
                                  random_state=protocol.random_state)
    result, ch_names = record_on_page(
        args, screens, protocol, run_sequences, protocol.sequence_seconds,
        lambda k, n, cell: print(f"sequence {k}/{n}: {cell}", flush=True))
    flashes = p300_flashes(out / "recording", grid=protocol.grid)
    n_seq = len(set(flashes.trial.tolist()))
    print(f"{len(flashes.onsets)} flashes of {n_seq} sequences ({protocol.n_sequences} "
          f"cued) recorded in {out / 'recording'}", flush=True)
    status = stopped_status(result, n_seq, "sequences", out / "recording")
    if status is not None:
        return status
    t0 = time.monotonic()
    fit = fit_p300_calibration(out / "recording", protocol, classifier, args.folds,
                               carry=args.carry)
    meta = {"calibration": str(out / "recording"), **fit.summary}
    save_decoder(fit.detector, out / "decoder", ch_names=ch_names, meta=meta)
    write_p300_report(out / "report.html", fit, protocol, fit.detector.sfreq)
    fit.summary["fit_seconds"] = time.monotonic() - t0
    (out / "calibration.json").write_text(json.dumps(fit.summary, indent=1))
    s = fit.summary
    lo, hi = s["cv_auc_ci95"]
    reps = ", ".join(f"{k}: {v['accuracy']:.0%}" for k, v in
                     s["accuracy_vs_repetitions"].items())
    print(f"CV AUC {s['cv_auc']:.3f} (95 % CI {lo:.3f}-{hi:.3f}); selection accuracy by "
          f"repetitions {reps}; saved {out / 'decoder.json'}, {out / 'report.html'}",
          flush=True)
    return 0
