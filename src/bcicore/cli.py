"""The ``bcicore`` command line: serve recordings over LSL, run detectors on live streams.

``bcicore replay RECORDING``
    Serve a FIF file, a BCI2000 ``.dat`` run or a synthetic session as a live LSL EEG
    stream (``mne_lsl``'s player) with its events on the marker stream
    ``NAME-annotations``, until Ctrl-C or the end of the recording.

``bcicore run --detector NAME --stream NAME``
    Connect to a live EEG stream (and a marker stream), build the detector plugin at the
    stream's sampling rate (calibrated on a recording with ``--calibrate`` when it needs
    it), and print every decision with its end-to-end latency until Ctrl-C.

``bcicore app``
    The live stimulus page (:mod:`bcicore.app.cli`, the ``app`` extra).

``bcicore calibrate --out FOLDER``
    A cued SSVEP calibration on the page, recorded, fitted and saved
    (:mod:`bcicore.live`, the ``app`` and ``lsl`` extras).

``bcicore virtual-subject --url-file PATH``
    A simulated person and amplifier that follow the page and publish EEG on LSL.

``bcicore bids RECORDING --root ROOT --subject S``
    A recording folder into a BIDS dataset (:mod:`bcicore.stream.bids`, the ``bids``
    extra).

Run ``bcicore replay -h`` / ``bcicore run -h`` for the options. ``bcicore`` and every
``--help`` work with the core install alone; a subcommand whose optional extra is missing
says which extra to install and exits with status 3 (no traceback). Library logs (mne,
mne-lsl, liblsl) stay quiet unless ``-v`` is given.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import math
import sys
import time
import warnings
from typing import Any

import numpy as np

from . import plugins
from ._cli_common import EXIT_MISSING_EXTRA, MissingExtraError, parse_param, require_extra
from ._cli_common import HelpFormatter as _Formatter
from .errors import BcicoreError, StreamTimeoutError, ValidationError
from .io.datasets import EXO_EVENT_FREQS, load_bci2000
from .live.commands import add_live_parsers  # argparse only: no extra needed
from .stream.bids import write_bids  # mne-bids is imported when it writes

__all__ = ["main", "build_parser", "build_detector", "calibration_epochs", "parse_param",
           "MissingExtraError", "require_extra"]

def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``bcicore`` (sub-commands ``replay`` and ``run``)."""
    parser = argparse.ArgumentParser(
        prog="bcicore", formatter_class=_Formatter,
        description="Serve EEG recordings over LSL, run bcicore detectors on live LSL "
        "streams, serve the live stimulus page.")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="show the libraries' log messages (mne, mne-lsl, liblsl)")
    sub = parser.add_subparsers(dest="command", required=True)

    rp = sub.add_parser("replay", help="serve a recording as a live LSL stream "
                        "(needs the 'lsl' extra)", formatter_class=_Formatter,
                        description="Serve a recording as a live LSL EEG stream with its "
                        "events as string markers on NAME-annotations (needs the 'lsl' "
                        "extra: pip install 'bcicore[lsl]').")
    rp.add_argument("recording", help="a .fif file (events from its annotations or the "
                    "-eve.fif beside it), a BCI2000 .dat run (or a run name such as "
                    "eeg3_2), a folder bcicore recorded (its markers as they were sent), "
                    "or synthetic / synthetic-ssvep / synthetic-p300")
    rp.add_argument("--name", default="bcicore-replay", help="EEG stream name "
                    "(default: %(default)s)")
    rp.add_argument("--source-id", default=None, help="LSL source id (default: the name)")
    rp.add_argument("--chunk-size", type=int, default=8, help="samples per push "
                    "(default: %(default)s)")
    rp.add_argument("--repeat", type=float, default=1, help="passes over the recording, "
                    "inf to loop (default: %(default)s)")
    rp.add_argument("--crop", type=float, nargs=2, metavar=("TMIN", "TMAX"),
                    help="serve only [TMIN, TMAX) seconds of the recording")
    rp.add_argument("--duration", type=float, default=None,
                    help="stop after this many seconds (default: the recording's length)")

    rn = sub.add_parser("run", help="run a detector on a live LSL stream (needs the "
                        "'lsl' extra)", formatter_class=_Formatter,
                        description="Run a detector plugin on a live LSL EEG stream and "
                        "print its decisions and their end-to-end latency, until the "
                        "stream ends for good (--wait: keep waiting for it), --duration "
                        "or Ctrl-C (needs the 'lsl' extra: pip install 'bcicore[lsl]').")
    rn.add_argument("--detector", required=True, help="detector plugin name, e.g. "
                    "ssvep-tdcca, ssvep-welch, ssvep-cca-lr, ssvep-rest, p300-stream")
    rn.add_argument("--stream", required=True, help="name of the LSL EEG stream")
    rn.add_argument("--markers", default=None, help="name of the LSL marker stream "
                    "(P300 flashes, cues); e.g. STREAM-annotations from bcicore replay")
    rn.add_argument("--freqs", type=float, nargs="+", default=None,
                    help="SSVEP target frequencies in Hz (default: those of the "
                    "--calibrate recording, else the detector's)")
    rn.add_argument("--param", type=parse_param, action="append", default=[],
                    metavar="KEY=VALUE", help="further detector parameter (JSON value), "
                    "repeatable, e.g. --param window=2.0 --param 'channels=[0,1]'")
    rn.add_argument("--calibrate", default=None, metavar="RECORDING",
                    help="fit the detector (p300-stream: its classifier) on this "
                    "recording first (same forms as for replay); its target frequencies "
                    "and channels (by name, in the live stream) are the run's")
    rn.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the "
                    "stream to appear (default: %(default)s)")
    rn.add_argument("--stall-timeout", type=float, default=2.0, help="seconds of silence "
                    "before reconnecting (default: %(default)s)")
    rn.add_argument("--end-timeout", type=float, default=5.0, help="after a stall, "
                    "seconds to wait for the stream to come back before the run ends "
                    "(default: %(default)s)")
    rn.add_argument("--wait", action="store_true", help="keep waiting for a stream that "
                    "stopped, until Ctrl-C (default: end when it is gone for good)")
    rn.add_argument("--duration", type=float, default=None, help="stop after this many "
                    "seconds (default: until Ctrl-C)")
    rn.add_argument("--confident-only", action="store_true",
                    help="print only confident decisions with a label")
    rn.add_argument("--json", default=None, metavar="PATH",
                    help="write the run's counters and latency percentiles here")

    _add_app_parser(sub)
    add_live_parsers(sub)
    _add_bids_parser(sub)
    return parser


def _add_bids_parser(sub: Any) -> None:
    """``bcicore bids``: a recording folder into a BIDS dataset (the ``bids`` extra)."""
    bp = sub.add_parser("bids", help="write a recording (calibration or session) into a "
                        "BIDS dataset (needs the 'bids' extra)", formatter_class=_Formatter,
                        description="Write a folder recorded by bcicore calibrate or "
                        "bcicore session into a BIDS dataset: the EEG as BrainVision, "
                        "every page marker a row of _events.tsv (its fields as columns), "
                        "the protocol in _eeg.json, the bcicore folder itself under "
                        "sourcedata/ (needs the 'bids' extra: pip install 'bcicore[bids]').")
    bp.add_argument("recording", help="the recording folder (e.g. OUT/recording of "
                    "bcicore calibrate, or the session's recording/)")
    bp.add_argument("--root", required=True, help="the BIDS dataset's root folder "
                    "(created when missing; other subjects' files are kept)")
    bp.add_argument("--subject", required=True, help="BIDS subject label (letters and "
                    "digits, e.g. 01)")
    bp.add_argument("--session", default=None, help="BIDS session label (e.g. 1 for day 1)")
    bp.add_argument("--task", default=None, help="BIDS task label (default: paradigm and "
                    "phase from the recording, e.g. ssvepcalibration, p300session)")
    bp.add_argument("--run", default=None, help="BIDS run index (digits)")
    bp.add_argument("--line-freq", type=float, default=None, help="mains frequency in Hz "
                    "for PowerLineFrequency (default: n/a)")
    bp.add_argument("--no-sourcedata", action="store_true", help="do not copy the bcicore "
                    "folder (exact samples, decisions, event streams) under sourcedata/")
    bp.add_argument("--overwrite", action="store_true", help="replace this subject/"
                    "session/task/run's files if they exist")
    bp.set_defaults(func=_bids)


def _bids(args: argparse.Namespace) -> int:
    require_extra("bids", "bids", "mne_bids", "pybv")
    out = write_bids(args.recording, args.root, subject=args.subject, session=args.session,
                     task=args.task, run=args.run, line_freq=args.line_freq,
                     sourcedata=not args.no_sourcedata, overwrite=args.overwrite)
    print(out)
    return 0


def _add_app_parser(sub: Any) -> None:
    """``bcicore app``: its options come from :mod:`bcicore.app.cli`, which imports without
    the app extra; if even that is missing, a stand-in says which extra to install."""
    try:
        from .app.cli import add_app_parser
    except ImportError:
        ap = sub.add_parser("app", help="serve the live stimulus page (needs the 'app' "
                            "extra)", description="Serve the live stimulus page (needs "
                            "the 'app' extra: pip install 'bcicore[app]').")
        ap.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)

        def missing(args: argparse.Namespace) -> int:
            raise MissingExtraError("app", "app", "aiohttp")

        ap.set_defaults(func=missing)
        return
    add_app_parser(sub)


def calibration_epochs(recording, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Training epochs of a recording: SSVEP 0-5 s after cues (Hz labels, 0 = rest) or
    P300 0-0.6 s after flashes (1 = target)."""

    data, sf = recording.raw.get_data(), recording.sfreq
    if kind == "p300":
        if recording.targets is None:
            raise ValidationError("calibrate", "a P300 recording with target flashes",
                                  recording.source)
        n = int(round(0.6 * sf))
        ok = recording.samples + n <= data.shape[1]
        X = np.stack([data[:, s:s + n] for s in recording.samples[ok]])
        return X, recording.targets[ok].astype(np.int64)

    n = int(round(5.0 * sf))
    keep = [i for i, (s, c) in enumerate(zip(recording.samples, recording.codes))
            if c in EXO_EVENT_FREQS and s + n <= data.shape[1]]
    if not keep:
        raise ValidationError("calibrate", "an SSVEP recording with cue events 1-4",
                              recording.source)
    X = np.stack([data[:, recording.samples[i]:recording.samples[i] + n] for i in keep])
    y = np.array([EXO_EVENT_FREQS[recording.codes[i]] for i in keep])
    return X, y


def _stream_layout(X: np.ndarray, rec_names: list[str], stream_names: list[str] | None,
                   params: dict) -> np.ndarray:
    """Calibration epochs laid out as the live stream's channels.

    The detector sees the stream's channels at run time, so it is fitted on epochs in
    the same layout: the recording's channels are found by name in the stream, and
    ``channels`` (unless the user gave it) selects them; the stream's other channels are
    never read. A stream without some of the recording's channels is refused.
    """

    if stream_names is None or list(stream_names) == list(rec_names):
        return X
    missing = [n for n in rec_names if n not in stream_names]
    if missing:
        if len(stream_names) == len(rec_names) and not set(rec_names) & set(stream_names):
            # unnamed channels (an amplifier that sends 0, 1, 2 ...): the same order
            logging.getLogger(__name__).warning(
                "calibration channels %s and stream channels %s share no name; assuming "
                "the same order", rec_names, list(stream_names))
            return X
        raise ValidationError("calibrate", "a recording whose channels the stream has "
                              f"(stream: {list(stream_names)})", f"missing {missing}")
    index = [list(stream_names).index(n) for n in rec_names]
    if params.get("channels") is None:
        params["channels"] = index
    out = np.zeros((X.shape[0], len(stream_names), X.shape[2]))
    out[:, index] = X
    return out


def build_detector(name: str, sfreq: float, freqs=None, params=None, calibrate=None,
                   ch_names: list[str] | None = None):
    """The detector plugin ``name`` at ``sfreq``, fitted on ``calibrate`` when given.

    With a calibration recording, an SSVEP detector's target frequencies default to the
    recording's (its cue codes say which it holds) and its channels to the recording's,
    found by name in ``ch_names`` (the live stream's channel names).
    """

    params = dict(params or {})
    from .replay import load_recording  # see _replay: the simulators load with it

    rec = load_recording(calibrate) if calibrate is not None else None
    if rec is not None and not math.isclose(rec.sfreq, sfreq):

        raise ValidationError("calibrate", f"a recording at the stream's {sfreq:g} Hz",
                              f"{rec.sfreq:g} Hz in {rec.source}")
    if name == "p300-stream":
        # bcicore.p300 compiles numba kernels at import (seconds): only a P300 run pays it,
        # so that `bcicore --help` and the SSVEP commands start at once
        from .p300.speller import CommandGrid


        if rec is None and "classifier" not in params:

            raise ValidationError("calibrate", "a P300 recording to fit the classifier on "
                                  "(p300-stream needs a fitted classifier)", None)
        if rec is not None:
            X, y = calibration_epochs(rec, "p300")
            clf = plugins.create("classifier", params.pop("classifier_name", "p300-seed"),
                                 sfreq=sfreq)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                params["classifier"] = clf.fit(X, y)
            if rec.source.endswith(".dat"):

                s = load_bci2000(rec.source)
                if s.grid is not None and s.n_rows and s.n_cols:
                    params.setdefault("grid", CommandGrid.from_flat(s.grid, s.n_rows,
                                                                    s.n_cols))
        return plugins.create("detector", name, sfreq=sfreq, **params)
    epochs = None
    if rec is not None:
        X_rec, y_rec = calibration_epochs(rec, "ssvep")
        epochs = (_stream_layout(X_rec, list(rec.raw.ch_names), ch_names, params), y_rec)
        if freqs is None and "freqs" not in params:
            freqs = sorted({float(f) for f in y_rec if f != 0.0})
    if freqs is not None:
        params["freqs"] = tuple(freqs)
    det = plugins.create("detector", name, sfreq=sfreq, **params)
    if epochs is not None:
        det.fit(*epochs)
    return det


def _replay(args) -> int:
    require_extra("replay", "lsl", "mne_lsl")

    # bcicore.replay brings the synthetic sessions (and with them the P300 stack's numba
    # kernels, seconds to load): imported by the commands that serve or fit recordings
    from .replay import Replay, load_recording

    rec = load_recording(args.recording)
    if args.crop:
        rec = rec.crop(*args.crop)
    replay = Replay(rec, name=args.name, source_id=args.source_id,
                    chunk_size=args.chunk_size, n_repeat=args.repeat)
    length = rec.raw.n_times / rec.sfreq * args.repeat
    duration = length if args.duration is None else min(args.duration, length)
    print(f"serving {rec.source} ({rec.sfreq:g} Hz, {len(rec.raw.ch_names)} channels, "
          f"{len(rec.codes)} events) as LSL stream {replay.name!r}"
          + (f" with markers on {replay.marker_name!r}" if replay.marker_name else "")
          + ("; Ctrl-C to stop" if math.isinf(duration) else f" for {duration:.1f} s"),
          flush=True)
    with replay:
        try:
            end = time.monotonic() + duration
            while time.monotonic() < end:
                time.sleep(min(0.2, max(0.0, end - time.monotonic())))
        except KeyboardInterrupt:
            print("stopped", flush=True)
    return 0


def _run(args) -> int:
    require_extra("run", "lsl", "mne_lsl")
    # the runtime (scikit-learn, numba) loads with the command that runs, not with --help
    from .stream.runner import OnlineRunner
    from .stream.sources import LSLMarkerSource, LSLSource

    source = LSLSource(args.stream, timeout=args.timeout, stall_timeout=args.stall_timeout)
    markers = None
    try:
        if args.markers:
            markers = LSLMarkerSource(args.markers, timeout=args.timeout)
        detector = build_detector(args.detector, source.sfreq, args.freqs,
                                  dict(args.param), args.calibrate,
                                  ch_names=list(source.ch_names))

        def show(live) -> None:
            d = live.decision
            if args.confident_only and not (d.confident and d.label is not None):
                return
            print(f"t={live.timestamp:.3f}  label={d.label!s:<8} "
                  f"confident={d.confident!s:<5} latency={live.latency * 1e3:6.1f} ms",
                  flush=True)

        print(f"running {args.detector} on {source!r}" + (" with markers "
              f"{args.markers!r}" if markers else "") + "; Ctrl-C to stop", flush=True)
        end_timeout = None if args.wait else args.end_timeout
        with OnlineRunner(source, detector, show, markers=markers,
                          reconnect_timeout=end_timeout) as runner:
            try:
                stats = runner.run(duration=args.duration)
            except StreamTimeoutError as exc:  # gone for good (not back in end_timeout)
                stats = runner.stats
                print(f"stream ended: {exc}", flush=True)
        summary = stats.to_dict()
        lat = summary["latency_ms"]
        print(f"{stats.n_decisions} decisions ({stats.n_confident} confident), "
              f"{stats.n_gaps} gaps, {stats.n_reconnects} reconnects; latency p50 "
              f"{lat['p50']:.1f} ms, p99 {lat['p99']:.1f} ms", flush=True)
        if args.json:
            with open(args.json, "w") as f:
                json.dump(summary, f, indent=1)
    finally:
        source.close()
        if markers is not None:
            markers.close()
    return 0


def quiet_libraries(verbose: bool) -> None:
    """Library logs at WARNING and above (INFO with ``verbose``); liblsl's own log, which
    prints INFO and ERR lines of its network threads, at fatal only unless ``verbose``."""
    level = logging.INFO if verbose else logging.WARNING
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    for name in ("mne", "mne_lsl", "bcicore"):
        logging.getLogger(name).setLevel(level)
    if importlib.util.find_spec("mne_lsl") is not None:
        try:
            from mne_lsl import set_log_level
            from mne_lsl.lsl import set_config_content

            set_log_level("INFO" if verbose else "ERROR")
            set_config_content(f"[log]\nlevel = {0 if verbose else -3}\n")
        except Exception as exc:  # an older liblsl without in-memory configuration
            logging.getLogger(__name__).debug("liblsl log level not set: %s", exc)
    if not verbose:
        # mne-lsl warns "End of file reached" when a replayed recording ends: the run
        # reports the end itself
        warnings.filterwarnings("ignore", message=".*[Ee]nd of file.*")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``bcicore`` console script; returns the exit status."""
    args = build_parser().parse_args(argv)
    quiet_libraries(args.verbose)
    try:
        if args.command == "replay":
            return _replay(args)
        if args.command == "run":
            return _run(args)
        return int(args.func(args))  # subcommands that bring their own handler
    except MissingExtraError as exc:
        print(f"bcicore: {exc}", file=sys.stderr)
        return EXIT_MISSING_EXTRA
    except BcicoreError as exc:
        print(f"bcicore {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
