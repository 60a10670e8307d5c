"""``bcicore app``: serve the live page and print its address.

Hooked into the ``bcicore`` console script with::

    from bcicore.app.cli import add_app_parser, run_app   # in bcicore/cli.py
    add_app_parser(subparsers)                             # sets func=run_app

and runnable alone as ``python -m bcicore.app``. This module imports without aiohttp (the
parser is part of ``bcicore --help`` with the core install alone); :func:`run_app` says
which extra to install and returns 3 when it is missing. The printed address carries the
run's random token (``?token=...``, as Jupyter's): the page, its files and its WebSocket
refuse a request without it, or with a Host/Origin that is not this server's. The
keyboard of the controlling tab drives the page; a stream drives it through
:meth:`bcicore.app.AppServer.on_decision` (the online runner, or
:func:`bcicore.app.drive.feed`).

The robot's top view needs a plant, built through the plugin registry (kind
``"plant"``): ``--plant home --plant-param room=study1`` builds plugin ``plant:home``
(the navigation plant that ``bcicore_robot`` registers through its entry point,
installed with the ``robot`` extra) in that room; ``--plant NAME`` any other registered
plant, with its own ``--plant-param KEY=VALUE``. What a selection does to the robot is
the plant's vocabulary (``plant.vocabulary``). bcicore never imports ``bcicore_robot``
by name.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import signal
import sys
import threading
from typing import Any

from .._cli_common import HelpFormatter, add_page_options, add_plant_options
from ..errors import BcicoreError
from .plant import grid_actions
from .plant_factory import make_plant, parse_plant_params

__all__ = ["add_app_parser", "run_app", "build_parser", "main", "make_plant",
           "missing_extra", "EXIT_MISSING_EXTRA"]

#: Exit status when the app extra is missing (that of ``bcicore.cli`` for every extra).
EXIT_MISSING_EXTRA = 3


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--paradigm", choices=("ssvep", "p300"), default="ssvep",
                   help="ssvep: the hierarchical menu as flickering tiles; p300: the 4x4 "
                        "command grid with row/column flashes (default: ssvep)")
    add_page_options(p, url_file=False)
    p.add_argument("--allow-host", action="append", default=[], metavar="NAME",
                   help="a host name the page may also be reached by (repeatable; "
                        "localhost, 127.0.0.1, [::1] and --host always are): e.g. the "
                        "machine's LAN name with --host 0.0.0.0. Others are refused "
                        "(DNS rebinding)")
    p.add_argument("--max-clients", type=int, default=8,
                   help="open page connections at most (default 8)")
    p.add_argument("--freqs", type=float, nargs="+", default=[12.0, 15.0, 20.0],
                   help="SSVEP: one frequency (Hz) per tile position (default: the seed's "
                        "12 15 20; the ssvep-exo recordings: 13 21 17)")
    p.add_argument("--method", choices=("auto", "square", "sine"), default="auto",
                   help="SSVEP flicker: frame counting when refresh/f is whole (auto), "
                        "always (square) or a sampled sinusoid (sine)")
    p.add_argument("--gamma", default="srgb",
                   help="display transfer function for grey levels: 'srgb' or a measured "
                        "gamma such as 2.2 (default srgb)")
    p.add_argument("--refresh-rate", type=float, default=None,
                   help="compute stimuli for this refresh rate (Hz) instead of the one the "
                        "page measures at start")
    p.add_argument("--feedback", type=float, default=None,
                   help="seconds a selection stays highlighted (default 0.5 for SSVEP, "
                        "1.0 for P300)")
    p.add_argument("--repetitions", type=int, default=3,
                   help="P300: row/column repetitions per selection (default 3)")
    p.add_argument("--seed", type=int, default=None,
                   help="P300: random seed of the flash orders (default: fresh)")
    add_plant_options(p)  # no plant by default: the page without a robot
    p.add_argument("--no-markers", action="store_true",
                   help="do not publish stimulus onsets as LSL markers")
    p.add_argument("--measure", action="store_true",
                   help="instead of serving: measure frame log, jitter and decision -> page "
                        "latency in headless Chromium and print them as JSON")
    p.add_argument("--probe", action="store_true",
                   help="instead of serving: attack a fresh server on loopback (token, "
                        "Host/Origin, second controller, bad messages, caps) and print "
                        "what it refused as JSON")
    p.add_argument("--json", default=None, metavar="PATH",
                   help="with --measure or --probe: also write the figures to PATH")
    p.add_argument("--duration", type=float, default=10.0,
                   help="with --measure: seconds of flicker per frame-log run (default 10)")
    p.add_argument("--decisions", type=int, default=300,
                   help="with --measure: decisions injected for the latency (default 300)")
    p.add_argument("--images", default=None, metavar="DIR",
                   help="with --measure: save screenshots to DIR")
    p.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")


def add_app_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``app`` subcommand to a ``bcicore`` subparsers object (``func=run_app``)."""
    p = subparsers.add_parser(
        "app", formatter_class=HelpFormatter,
        help="serve the live stimulus page (SSVEP menu or P300 grid)",
        description="Serve the live page: SSVEP menu tiles or the P300 grid, the robot's "
                    "top view, stimulus onsets as LSL markers; open the printed address "
                    "in a browser. The first tab controls, later tabs are read-only.")
    _add_arguments(p)
    p.set_defaults(func=run_app)
    return p


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m bcicore.app", formatter_class=HelpFormatter,
                                description="Serve the bcicore live stimulus page.")
    _add_arguments(p)
    return p


def _gamma(value: str) -> str | float:
    return value if value == "srgb" else float(value)


def _screens(args: argparse.Namespace, plant: Any = None):
    from .screens import P300Grid, SsvepScreens

    if args.paradigm == "ssvep":
        kw = {} if args.feedback is None else {"feedback": args.feedback}
        return SsvepScreens(freqs=args.freqs, method=args.method, gamma=_gamma(args.gamma),
                            **kw)
    kw = {} if args.feedback is None else {"feedback": args.feedback}
    return P300Grid(n_repetitions=args.repetitions, random_state=args.seed,
                    actions=grid_actions(plant), **kw)


def _plant(args: argparse.Namespace) -> Any:
    """The plant of ``--plant`` / ``--plant-param`` (ValidationError naming a bad one)."""
    return make_plant(args.plant, parse_plant_params(args.plant_param))


def missing_extra() -> str | None:
    """Why ``bcicore app`` cannot run here (the app extra is not installed), or None."""
    if importlib.util.find_spec("aiohttp") is None:
        return ("bcicore app needs the 'app' extra (aiohttp is not installed): pip install "
                "'bcicore[app]'")
    return None


def run_app(args: argparse.Namespace) -> int:
    """Serve until Ctrl-C (or measure with ``--measure``); returns the exit status.

    :data:`EXIT_MISSING_EXTRA` (3, as every ``bcicore`` subcommand), with the reason on
    stderr and no traceback, when the app extra (aiohttp) is not installed; 2 for a bad
    option or a port that cannot be listened on.
    """
    problem = missing_extra()
    if problem is not None:
        print(problem, file=sys.stderr)
        return EXIT_MISSING_EXTRA
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if args.probe:
        from .probe import probe

        result = probe(args.json)
        print(json.dumps(result, indent=2))
        return 0 if result["refused"] == result["tried"] and result["usable_after_each"] \
            else 1
    if args.measure:
        from .measure import measure

        result = measure(args.json, duration=args.duration, n_decisions=args.decisions,
                         images=args.images)
        print(json.dumps(result, indent=2))
        return 0
    from .server import AppServer  # aiohttp: the app extra

    try:
        plant = _plant(args)
        server = AppServer(_screens(args, plant), plant=plant,
                           host=args.host, port=args.port, refresh_rate=args.refresh_rate,
                           markers=not args.no_markers, marker_name=args.marker_name,
                           max_clients=args.max_clients,
                           allowed_hosts=tuple(args.allow_host))
        url = server.start()
    except BcicoreError as exc:  # a bad option or plant, the port taken: said, not a traceback
        print(f"bcicore app: {exc}", file=sys.stderr)
        return 2
    # the token is the key to the robot: print it where the user is, log it nowhere else
    print(f"bcicore {args.paradigm} page at {url}", flush=True)
    if server.markers.stream_names:
        print("LSL markers: " + ", ".join(server.markers.stream_names), flush=True)
    print("open it in a browser (first tab controls, others are read-only); Ctrl-C stops",
          flush=True)
    done = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: done.set())
    try:
        signal.signal(signal.SIGTERM, lambda *_: done.set())
        while not done.wait(0.5):
            if not server.running:
                break
    finally:
        signal.signal(signal.SIGINT, previous)
        server.stop()
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_app(build_parser().parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
