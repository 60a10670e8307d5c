"""What ``bcicore session`` does around either live session (SSVEP's
:class:`~bcicore.live.session.LiveSession`, P300's
:class:`~bcicore.live.session_p300.LiveP300Session`): serve the page and run until the
trials or the time are done, Ctrl-C included, and write the summary with its latencies.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..stream.sources import LSLMarkerSource
from .folders import write_url
from .session_base import percentiles

__all__ = ["serve_session", "write_summary"]


def serve_session(live: Any, args: argparse.Namespace, title: str) -> dict[str, Any]:
    """Start ``live`` with the page's marker stream, print (and ``--url-file``) its page
    address, run for ``--duration`` s or ``--trials`` trials; Ctrl-C stops the robot and
    keeps the recording. Returns ``live.close()``'s figures."""
    live.markers = LSLMarkerSource(f"{args.marker_name}-events", timeout=10.0)
    url = live.start()
    write_url(args.url_file, url)
    print(f"{title}: {url}", flush=True)
    want = args.trials

    def done(s: Any) -> bool:
        return want is not None and len(s.world.trials) >= want

    try:
        live.run(args.duration, until=done)
    except KeyboardInterrupt:
        print("session interrupted: the robot stops; the recording is kept", file=sys.stderr)
    finally:
        summary = live.close()
        if live.markers is not None:
            live.markers.close()
    return summary


def write_summary(summary: dict[str, Any], robot: dict[str, Any], out: Path,
                  replay: Callable[[], dict[str, Any]] | None) -> dict[str, Any]:
    """Add the robot, the latency percentiles and (``replay``) the replay check to
    ``summary``; write it as ``out/session.json``."""
    summary["plant"] = robot
    summary["latency_ms"] = {"sample_to_command": percentiles(summary["sample_to_command_ms"]),
                             "command_to_paint": percentiles(summary["command_to_paint_ms"])}
    if "epoch_to_command_ms" in summary:  # P300: from the epoch's last sample
        summary["latency_ms"]["epoch_to_command"] = percentiles(
            summary["epoch_to_command_ms"])
    if replay is not None:
        summary["replay"] = replay()
    (out / "session.json").write_text(json.dumps(summary, indent=1, default=str))
    return summary
