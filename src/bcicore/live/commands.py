"""``bcicore calibrate``, ``bcicore virtual-subject`` and ``bcicore session``: parsers and
handlers.

This module imports with the core install alone (argparse and the plant factory); each
handler checks its extras first (``app``: aiohttp, ``lsl``: mne-lsl, ``robot``: pymunk)
and raises :class:`bcicore.cli.MissingExtraError` (exit status 3) when one is missing.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .._cli_common import (
    HelpFormatter,
    add_page_options,
    add_plant_options,
    parse_param,
    require_extra,
)
from ..app.plant_factory import make_plant, parse_plant_params
from .folders import check_out_folder

__all__ = ["add_live_parsers", "run_calibrate", "run_virtual_subject", "run_session",
           "check_out_folder"]

#: The robot side of a session and the virtual subject's user model ("module:attribute",
#: configuration as an entry point is: bcicore never imports the robot package).
WORLD = "bcicore_robot.live:LiveNavigation"
ATTENTION = "bcicore_robot.live:PlannerAttention"
#: Their P300 counterparts: the grid robot's world and the Fig. 4 user.
GRID_WORLD = "bcicore_robot.live_grid:LiveGrid"
GRID_ATTENTION = "bcicore_robot.live_grid:GridTaskAttention"


class _Default(str):
    """A default value that can be told from the same value given on the command line
    (``--plant``: ``home`` for the SSVEP session, ``grid`` for the P300 one)."""


_HOME = _Default("home")


def _formatter() -> Any:
    return HelpFormatter


def _add_stream_options(parser: argparse.ArgumentParser) -> None:
    """The EEG of ``calibrate`` and ``session``: which LSL stream, how long to wait for it."""
    parser.add_argument("--stream", default="bcicore-virtual",
                        help="name of the LSL EEG stream (an amplifier, or bcicore "
                             "virtual-subject)")
    parser.add_argument("--timeout", type=float, default=20.0,
                        help="seconds to wait for the EEG stream to appear")


def add_live_parsers(sub: Any) -> None:
    """Add ``calibrate``, ``virtual-subject`` and ``session`` to the ``bcicore`` sub-parsers."""
    fmt = _formatter()
    cp = sub.add_parser(
        "calibrate", formatter_class=fmt,
        help="run a cued SSVEP or P300 calibration on the page, record it, fit and save "
             "the decoder (and the SSVEP selection policy; needs the 'app' and 'lsl' "
             "extras)",
        description="SSVEP (default): cued trials on the live page (cue: which tile, or "
        "rest = look at the cross; flicker; pause); the decoder is fitted on the "
        "recording, the selection policy's operating point chosen by nested "
        "cross-validation, both saved (OUT/decoder.json+npz, OUT/policy.json). P300 "
        "(--paradigm p300): the seed's copy-spelling calibration on the 4x4 grid (a cued "
        "cell, then --repetitions repetitions of every row and column flash, a pause; "
        "--sequences cued cells); the p300-stream detector is fitted with a calibrated "
        "--classifier, its AUC and selection accuracy vs repetitions cross-validated by "
        "sequence, and saved (OUT/decoder.json+npz). Both: the EEG stream and the "
        "page's markers are recorded as they arrive to OUT/recording (FIF + JSON "
        "sidecar), a summary (OUT/calibration.json) and a report (OUT/report.html) "
        "written. Ctrl-C (exit 130) or a stalled stream stops it with the recording "
        "readable.")
    cp.add_argument("--paradigm", choices=("ssvep", "p300"), default="ssvep",
                    help="what is calibrated")
    _add_stream_options(cp)
    cp.add_argument("--out", required=True, metavar="FOLDER",
                    help="new folder for the recording, the decoder, the policy and the "
                         "report (created; must not hold a recording)")
    cp.add_argument("--freqs", type=float, nargs="+", default=[13.0, 17.0, 21.0],
                    help="ssvep: one tile per frequency (Hz)")
    cp.add_argument("--trials-per-class", type=int, default=8,
                    help="ssvep: trials of each class, rest included")
    cp.add_argument("--no-rest", action="store_true",
                    help="ssvep: no rest trials (the selection policy then cannot be "
                         "calibrated: rest trials measure false selections)")
    cp.add_argument("--duration", type=float, default=5.0,
                    help="ssvep: seconds of flicker a trial")
    cp.add_argument("--sequences", type=int, default=5,
                    help="p300: cued cells, one sequence of flashes each")
    cp.add_argument("--repetitions", type=int, default=3,
                    help="p300: repetitions of every row and column flash in a sequence "
                         "(also the saved detector's repetitions per decision)")
    cp.add_argument("--carry", type=int, default=2,
                    help="p300: unconfident decisions in a row whose evidence the next "
                         "flashes build on (the session selects only confident ones; 0: "
                         "every decision starts afresh, a weak user may never select)")
    cp.add_argument("--flash-duration", type=float, default=0.1,
                    help="p300: seconds a row or column is lit")
    cp.add_argument("--isi", type=float, default=0.1,
                    help="p300: seconds between two flashes")
    cp.add_argument("--min-gap", type=float, default=0.6,
                    help="p300: seconds between two flashes of one row or column at least")
    cp.add_argument("--classifier", default=None,
                    help="p300: classifier plugin (kind 'classifier') of the detector, "
                         "calibrated to log-likelihood ratios (default: p300-ensemble, "
                         "the strongest measured)")
    cp.add_argument("--pause", type=float, default=None,
                    help="seconds of pause after a trial's stimulation (default: 3 for "
                         "ssvep, 1 for p300)")
    cp.add_argument("--cue", type=float, default=1.0, help="seconds the cue is shown "
                    "before the flicker or the flashes")
    cp.add_argument("--seed", type=int, default=0,
                    help="seed of the trial order (p300: the cued cells and the flash "
                         "orders)")
    cp.add_argument("--detector", default=None,
                    help="ssvep: detector plugin fitted on the recording (default: "
                         "ssvep-cca-lr; p300 fits p300-stream)")
    cp.add_argument("--param", type=parse_param, action="append", default=[],
                    metavar="KEY=VALUE", help="ssvep: detector parameter (JSON value), "
                    "repeatable; ssvep-cca-lr defaults to window=2.0 accumulate=false "
                    "(the self-paced configuration docs/self_paced.md evaluates)")
    cp.add_argument("--policy", default="evidence",
                    help="ssvep: selection policy plugin")
    cp.add_argument("--folds", type=int, default=4, help="folds of the cross-validation "
                    "(ssvep: every class needs at least this many trials; p300: folds by "
                    "sequence, at least this many complete sequences)")
    add_page_options(cp)
    cp.add_argument("--stall-timeout", type=float, default=5.0,
                    help="seconds without EEG before the calibration stops (amplifier "
                         "unplugged)")
    cp.add_argument("--page-timeout", type=float, default=120.0,
                    help="seconds to wait for a browser tab to open the page")
    cp.set_defaults(func=run_calibrate)

    vp = sub.add_parser(
        "virtual-subject", formatter_class=fmt,
        help="a simulated person and amplifier: follows the page, publishes "
             "attention-driven EEG on LSL (needs the 'app' and 'lsl' extras)",
        description="Follow the live page as a read-only tab (the same state a viewer "
        "gets), attend what a person would (the cued tile in a calibration; in a session "
        "the option a route-planning user would choose, with the 'robot' extra), and "
        "publish synthetic EEG of that attention on an LSL outlet at an amplifier's rate "
        "and chunking.")
    src = vp.add_mutually_exclusive_group(required=True)
    src.add_argument("--url", help="the page's address with its token")
    src.add_argument("--url-file", metavar="PATH", help="read the address from this file "
                     "(waits for it: bcicore calibrate/session --url-file writes it)")
    vp.add_argument("--paradigm", choices=("ssvep", "p300"), default="ssvep",
                    help="what the subject's EEG responds to: flickering tiles, or the "
                         "flashes of the P300 grid")
    vp.add_argument("--task", choices=("calibration", "session"), default="calibration",
                    help="what the subject does: attend cues, or (ssvep) use the menu to "
                         "drive the robot to the goal, (p300) select the grid commands of "
                         "the Fig. 4 task in order, correcting the robot's errors")
    vp.add_argument("--name", default="bcicore-virtual", help="LSL stream name")
    vp.add_argument("--freqs", type=float, nargs="+", default=[13.0, 17.0, 21.0],
                    help="frequencies (Hz) the subject responds to (the page's)")
    vp.add_argument("--accuracy", type=float, default=0.775,
                    help="the subject's accuracy, which sets its SNR (default: %(default)s; "
                         "ssvep: 3-class detector accuracy, Study I's mean; p300: "
                         "selection accuracy at the seed's detector settings)")
    vp.add_argument("--snr", type=float, default=None,
                    help="the subject's SSVEP or P300 SNR instead of --accuracy")
    vp.add_argument("--markers", default="bcicore-app",
                    help="p300: prefix of the page's marker streams (bcicore calibrate "
                         "--marker-name); the flashes are read from PREFIX-flashes")
    vp.add_argument("--latency", type=float, default=0.3,
                    help="p300: seconds each sample is published after its time stamp "
                         "(an amplifier's buffer: the flash markers are in first)")
    vp.add_argument("--sfreq", type=float, default=256.0, help="sampling rate (Hz)")
    vp.add_argument("--channels", type=int, default=8, help="EEG channels")
    vp.add_argument("--chunk", type=int, default=8, help="samples per push")
    vp.add_argument("--seed", type=int, default=0, help="seeds the subject and its EEG")
    vp.add_argument("--duration", type=float, default=None,
                    help="stop after this many seconds (default: until Ctrl-C)")
    vp.add_argument("--log", default=None, metavar="PATH",
                    help="append every change of attention here (JSON lines: LSL time, Hz)")
    vp.add_argument("--attention", default=None, metavar="MODULE:ATTR",
                    help="--task session: the user model (a callable of the page view; "
                         f"default: {ATTENTION}, with --paradigm p300 {GRID_ATTENTION})")
    vp.add_argument("--selection-time", type=float, default=4.0,
                    help="--task session: seconds the user expects a selection to take")
    vp.set_defaults(func=run_virtual_subject)

    sp = sub.add_parser(
        "session", formatter_class=fmt,
        help="the live hierarchical session: EEG -> saved decoder -> policy -> menu -> "
             "robot in real time, recorded (needs the 'app', 'lsl' and 'robot' extras)",
        description="Serve the hierarchical menu and the robot on the page; the live EEG "
        "goes through the online runner, the saved decoder (refused on a sampling-rate or "
        "montage mismatch before anything moves) and the saved policy to the menu; "
        "commands drive the robot in wall-clock time; demonstrations and skills go to the "
        "skill store (day 2: the same command and store). Everything is recorded in OUT. "
        "The robot stops (and the page says why) when the EEG stalls or its quality fails "
        "for more than --stall/--quality s, when the controlling tab closes or loses "
        "focus, or on Escape; it resumes on the next selection. --paradigm p300: the 4x4 "
        "grid of the robot's commands flashes (one schedule of the decoder's repetitions "
        "a selection), the page's flash onsets and the EEG go to the saved P300 decoder "
        "(bcicore calibrate --paradigm p300), each decided cell is a command the grid "
        "robot (--plant grid) carries out in real time; a cell decided while the robot is "
        "busy is dropped and counted (no stacking). Same safety stops and recording.")
    sp.add_argument("--paradigm", choices=("ssvep", "p300"), default="ssvep",
                    help="ssvep: the hierarchical menu's flickering tiles and a navigation "
                         "robot; p300: the command grid's flashes and the grid robot")
    sp.add_argument("--decoder", required=True, metavar="PATH",
                    help="saved decoder (bcicore calibrate's OUT/decoder)")
    sp.add_argument("--policy", default=None, metavar="PATH",
                    help="ssvep: saved selection policy (default: policy.json beside the "
                         "decoder)")
    _add_stream_options(sp)
    sp.add_argument("--out", required=True, metavar="FOLDER",
                    help="new folder for the session's recording and summary")
    sp.add_argument("--store", required=True, metavar="PATH",
                    help="skill store (SQLite file; the same one on day 2; p300: the "
                         "robot's learned gestures)")
    # the robot is a plant plugin with its own parameters (the room of 'home'): the core
    # names no room, the world drives whatever navigation plant it is given
    add_plant_options(sp, default=_HOME)
    plant_action = next(a for a in sp._actions if a.dest == "plant")
    plant_action.help = f"{plant_action.help} (--paradigm p300: grid)"
    sp.add_argument("--world", default=None, metavar="MODULE:ATTR",
                    help="the robot side of the session (it drives the --plant; default: "
                         f"{WORLD}, with --paradigm p300 {GRID_WORLD})")
    sp.add_argument("--trials", type=int, default=None,
                    help="end after this many trials (default: until Ctrl-C)")
    sp.add_argument("--duration", type=float, default=None,
                    help="end after this many seconds (default: until Ctrl-C)")
    sp.add_argument("--seed", type=int, default=0,
                    help="seed of the world (the robot's noise, where it has any, is the "
                         "plant's: --plant-param random_state=N)")
    sp.add_argument("--max-trial-time", type=float, default=600.0,
                    help="seconds after which a trial fails (timeout) and the robot is "
                         "put back at the start")
    sp.add_argument("--stall", type=float, default=1.0,
                    help="seconds without a decision (p300: without EEG samples) before "
                         "the robot stops")
    sp.add_argument("--quality", type=float, default=1.0,
                    help="seconds of bad EEG windows (p300: non-finite samples) before "
                         "the robot stops")
    sp.add_argument("--flash-duration", type=float, default=0.1,
                    help="p300: seconds a row or column is lit (as calibrated)")
    sp.add_argument("--isi", type=float, default=0.1,
                    help="p300: seconds between two flashes (as calibrated)")
    sp.add_argument("--min-gap", type=float, default=0.6,
                    help="p300: seconds between two flashes of one row or column at least")
    sp.add_argument("--feedback", type=float, default=1.0,
                    help="p300: seconds the decoded cell is shown before the next flashes")
    add_page_options(sp)
    sp.add_argument("--replay-check", action="store_true",
                    help="at the end, replay the recording through the decoder and report "
                         "whether it gives the live decisions")
    sp.set_defaults(func=run_session)


def run_calibrate(args: argparse.Namespace) -> int:
    require_extra("calibrate", "app", "aiohttp")
    require_extra("calibrate", "lsl", "mne_lsl")
    from .calibrate_command import calibrate

    return calibrate(args)


def _url_source(args: argparse.Namespace) -> Any:
    """The page's address, or a callable that reads ``--url-file`` once it is there (the
    EEG flows meanwhile: the calibration connects to the stream before serving the page,
    and a session writes a new address file each run)."""
    if args.url:
        return str(args.url)
    path = Path(args.url_file)

    def read() -> str | None:
        try:
            return path.read_text().strip() or None
        except OSError:
            return None

    return read


def run_virtual_subject(args: argparse.Namespace) -> int:
    require_extra("virtual-subject", "app", "aiohttp")
    require_extra("virtual-subject", "lsl", "mne_lsl")
    from .virtual_subject import VirtualSubject

    if args.paradigm == "p300":
        return _run_virtual_p300(args)
    attention = None
    if args.task == "session":
        from .session import load_world

        require_extra("virtual-subject --task session", "robot", "pymunk")
        attention = load_world(args.attention or ATTENTION,
                               selection_time=args.selection_time)
    subject = VirtualSubject(_url_source(args), freqs=tuple(args.freqs), snr=args.snr,
                             accuracy=args.accuracy, attention=attention, name=args.name,
                             sfreq=args.sfreq, n_channels=args.channels, chunk=args.chunk,
                             random_state=args.seed, log=args.log)
    print(f"virtual subject: SNR {subject.snr:.3f}, publishing {args.name!r} "
          f"({args.channels} channels at {args.sfreq:g} Hz, {args.chunk} samples a push)",
          flush=True)
    try:
        subject.run(args.duration)
    except KeyboardInterrupt:
        pass
    print(f"published {subject.n_samples} samples, {subject.n_switches} attention "
          f"switches", flush=True)
    return 0


def run_session(args: argparse.Namespace) -> int:
    require_extra("session", "app", "aiohttp")
    require_extra("session", "lsl", "mne_lsl")
    require_extra("session", "robot", "pymunk")
    if args.paradigm == "p300":
        from .session_p300_command import run_p300_session

        plant = "grid" if isinstance(args.plant, _Default) else args.plant
        return run_p300_session(args, plant, args.world or GRID_WORLD)
    from ..persistence import load_decoder, load_policy
    from ..stream.recorder import Recorder
    from ..stream.sources import LSLSource
    from .session import LiveSession, check_decoder_paradigm, load_world, replay_session
    from .session_cli import serve_session, write_summary

    # the robot first: a bad --plant or --plant-param is refused before anything is made
    params = parse_plant_params(args.plant_param)
    plant = make_plant(args.plant, params)
    room = getattr(getattr(plant, "room", None), "name", None)  # the room the page draws
    robot = {"name": args.plant, "params": params, "room": room}
    out = Path(args.out)
    check_out_folder(out)
    check_decoder_paradigm(args.decoder, "ssvep")  # a P300 decoder: refused here
    policy_path = Path(args.policy) if args.policy else \
        Path(args.decoder).with_suffix("").parent / "policy.json"
    policy = load_policy(policy_path)  # a foreign or corrupt file: refused here
    # a plant the world cannot drive is refused here, before waiting for the stream
    world = load_world(args.world or WORLD, plant=plant, store=args.store,
                       random_state=args.seed,
                       max_trial_time=args.max_trial_time)
    source = None
    live = None
    try:
        source = LSLSource(args.stream, timeout=args.timeout, stall_timeout=2.0)
        saved = load_decoder(args.decoder, source=source)  # rate/montage: before any move
        protocol = {"paradigm": "ssvep", "kind": "session", "decoder": str(args.decoder),
                    "policy": str(policy_path), "store": str(args.store), "plant": robot,
                    "operating_point": policy.operating_point()}
        with Recorder.for_source(out / "recording", source, protocol=protocol) as rec:
            live = LiveSession(source, saved.detector, policy, world, recorder=rec,
                               stall=args.stall, quality=args.quality, host=args.host,
                               port=args.port, marker_name=args.marker_name)
            summary = serve_session(live, args, "session page")
    finally:
        if source is not None:
            source.close()
        world.close()
    write_summary(summary, robot, out, (lambda: replay_session(
        out / "recording", args.decoder)) if args.replay_check else None)
    ok = sum(t["success"] for t in summary["trials"])
    print(f"{len(summary['trials'])} trials ({ok} successful), {summary['selections']} "
          f"selections, {summary['halts']} safety stops; sample->command p99 "
          f"{summary['latency_ms']['sample_to_command']['p99']} ms"
          + (f"; replay matches live: {summary['replay']['matches']}"
             if "replay" in summary else ""), flush=True)
    return 0


def _run_virtual_p300(args: argparse.Namespace) -> int:
    from .virtual_p300 import P300VirtualSubject, session_attention

    attention = None
    if args.task == "session":
        require_extra("virtual-subject --task session", "robot", "pymunk")
        attention = session_attention(args.attention or GRID_ATTENTION)
    subject = P300VirtualSubject(_url_source(args), snr=args.snr, accuracy=args.accuracy,
                                 attention=attention,
                                 markers=args.markers, latency=args.latency,
                                 name=args.name, sfreq=args.sfreq,
                                 n_channels=args.channels, chunk=args.chunk,
                                 random_state=args.seed, log=args.log)
    print(f"virtual subject (p300): SNR {subject.snr:.3f}, publishing {args.name!r} "
          f"({args.channels} channels at {args.sfreq:g} Hz, {args.chunk} samples a push, "
          f"{subject.latency:g} s behind), flashes from {subject.markers!r}", flush=True)
    try:
        subject.run(args.duration)
    except KeyboardInterrupt:
        pass
    print(f"published {subject.n_samples} samples, {subject.n_flashes} flashes, "
          f"{subject.n_switches} attention switches", flush=True)
    return 0
