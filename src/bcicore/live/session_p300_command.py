"""``bcicore session --paradigm p300``: the live P300 grid session, recorded and checked.

Imported by the command's handler (:func:`bcicore.live.commands.run_session`) once the
``app``, ``lsl`` and ``robot`` extras are known to be there. The order is that of the
SSVEP session: the robot (a grid robot plant plugin, ``plant:grid`` by default) and the
world first, then the decoder (a P300 one, checked against the stream's rate and
montage before anything moves), then the page, the runner and the recording.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..app.plant_factory import make_plant, parse_plant_params
from ..errors import ValidationError
from ..persistence import load_decoder
from ..stream.recorder import Recorder
from ..stream.sources import LSLSource
from .folders import check_out_folder
from .session import load_world
from .session_cli import serve_session, write_summary
from .session_p300 import (
    LiveP300Session,
    check_decoder_paradigm,
    check_p300_detector,
    replay_p300_session,
)

__all__ = ["run_p300_session", "GRID_PLANT"]

#: The robot of a P300 session when ``--plant`` is not given.
GRID_PLANT = "grid"


def run_p300_session(args: argparse.Namespace, plant_name: str, world_target: str) -> int:
    """``bcicore session --paradigm p300`` (its extras checked by the caller)."""
    for option in ("policy",):
        if getattr(args, option, None) is not None:
            raise ValidationError(f"--{option}", "no selection policy with --paradigm p300 "
                                  "(the P300 decoder decides by itself)", getattr(args, option))
    params = parse_plant_params(args.plant_param)  # the robot first, as ssvep's
    plant = make_plant(plant_name, params)
    check_decoder_paradigm(args.decoder, "p300")  # an SSVEP decoder: refused here
    robot = {"name": plant_name, "params": params,
             "room": getattr(getattr(plant, "room", None), "name", None)}
    out = Path(args.out)
    check_out_folder(out)
    world = load_world(world_target, plant=plant, store=args.store, random_state=args.seed,
                       max_trial_time=args.max_trial_time)  # not a grid robot: refused
    source = live = None
    try:
        source = LSLSource(args.stream, timeout=args.timeout, stall_timeout=2.0)
        saved = load_decoder(args.decoder, source=source)  # rate/montage: before any move
        detector = check_p300_detector(saved.detector, "--decoder")
        protocol = {"paradigm": "p300", "kind": "session", "decoder": str(args.decoder),
                    "store": str(args.store), "plant": robot, "world": world_target,
                    "n_repetitions": detector.n_repetitions,
                    "threshold": detector.threshold, "flash_duration": args.flash_duration,
                    "isi": args.isi, "min_gap": args.min_gap, "feedback": args.feedback,
                    "grid": [list(r) for r in world.layout]}
        with Recorder.for_source(out / "recording", source, protocol=protocol) as rec:
            live = LiveP300Session(source, detector, world, recorder=rec, stall=args.stall,
                                   quality=args.quality, flash_duration=args.flash_duration,
                                   isi=args.isi, min_gap=args.min_gap,
                                   feedback=args.feedback, random_state=args.seed,
                                   host=args.host, port=args.port,
                                   marker_name=args.marker_name)
            summary = serve_session(live, args, "P300 session page")
    finally:
        if source is not None:
            source.close()
        world.close()
    write_summary(summary, robot, out, (lambda: replay_p300_session(
        out / "recording", args.decoder)) if args.replay_check else None)
    print(f"{summary['selections']} selections ({summary['executed']} carried out, "
          f"{summary['dropped']} dropped: robot busy), {summary['decisions']} decisions, "
          f"{summary['halts']} safety stops; sample->command p99 "
          f"{summary['latency_ms']['sample_to_command']['p99']} ms"
          + (f"; replay matches live: {summary['replay']['matches']}"
             if "replay" in summary else ""), flush=True)
    return 0
