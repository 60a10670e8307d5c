"""What every ``bcicore`` subcommand shares: the help formatter, ``KEY=VALUE`` options,
the missing-extra error (exit status 3), and the option blocks of the commands that serve
the live page (``bcicore app``, ``calibrate``, ``session``: where the page listens, its
markers, the robot's plant). Its own module so that the subcommands' modules
(:mod:`bcicore.live.commands`, :mod:`bcicore.app.cli`) and :mod:`bcicore.cli` all import
it without a cycle."""

from __future__ import annotations

import argparse
import importlib.util
import json
from typing import Any

from .errors import BcicoreError

__all__ = ["EXIT_MISSING_EXTRA", "MissingExtraError", "require_extra", "parse_param",
           "HelpFormatter", "add_page_options", "add_plant_options"]


#: Exit status of a subcommand whose optional extra is not installed.
EXIT_MISSING_EXTRA = 3


class MissingExtraError(BcicoreError):
    """A subcommand needs an optional extra that is not installed."""

    def __init__(self, command: str, extra: str, module: str):
        self.command, self.extra, self.module = command, extra, module
        super().__init__(f"bcicore {command} needs the {extra!r} extra ({module} is not "
                         f"installed): pip install 'bcicore[{extra}]'")


def require_extra(command: str, extra: str, *modules: str) -> None:
    """Raise :class:`MissingExtraError` unless every module of ``modules`` is importable."""
    for module in modules:
        if importlib.util.find_spec(module) is None:
            raise MissingExtraError(command, extra, module)


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows every option's default (``--help``), once: help texts that already say
    ``(default: ...)`` are left as they are, and empty defaults (None, False, []) are not
    shown."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        # by identity: a default of 0 (a seed) is shown, though 0 == False
        empty = action.default is None or action.default is False \
            or action.default is argparse.SUPPRESS or action.default == []
        if "%(default)" in text or "default" in text.lower() or empty:
            return text
        return super()._get_help_string(action) or text


def parse_param(text: str) -> tuple[str, Any]:
    """``"KEY=VALUE"`` -> ``(KEY, VALUE)``, the value parsed as JSON where it is JSON (a bare
    string otherwise): the ``--param``-style options of the command and the examples."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value  # a bare string


def add_page_options(parser: argparse.ArgumentParser, *, url_file: bool = True) -> None:
    """``--host``, ``--port``, ``--marker-name`` (and ``--url-file``) of a command that
    serves the live page; the defaults are shown by :class:`HelpFormatter`."""
    parser.add_argument("--host", default="127.0.0.1",
                        help="address the page listens on (default: %(default)s, this "
                             "machine only)")
    parser.add_argument("--port", type=int, default=8765,
                        help="port the page listens on; 0 picks a free one")
    if url_file:
        parser.add_argument("--url-file", default=None, metavar="PATH",
                            help="also write the page's address (with its token) here, for "
                                 "bcicore virtual-subject --url-file")
    parser.add_argument("--marker-name", default="bcicore-app",
                        help="prefix of the page's LSL marker streams")


def add_plant_options(parser: argparse.ArgumentParser, *, default: str | None = None) -> None:
    """``--plant NAME`` and ``--plant-param KEY=VALUE``: the robot, a plant plugin built
    through the registry (:func:`bcicore.app.plant_factory.make_plant`). What its
    parameters are (the room of plant ``home``) is the plant's business, not an option of
    the command."""
    none = "" if default is not None else " (default: none, the page without a robot)"
    parser.add_argument("--plant", default=default, metavar="NAME",
                        help="the robot: the registered plant plugin NAME (kind 'plant'), "
                             "e.g. 'home', the navigation robot of bcicore[robot]" + none)
    # strings here, read as a whole by parse_plant_params (which refuses a key given twice)
    parser.add_argument("--plant-param", action="append", default=[], metavar="KEY=VALUE",
                        help="a parameter of the plant (repeatable; JSON values), e.g. "
                             "room=study2 or speed=0.3 for plant 'home' (default: the "
                             "plant's own; room study1 for 'home')")
