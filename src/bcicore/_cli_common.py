"""What every ``bcicore`` subcommand shares: the help formatter, ``KEY=VALUE`` options,
and the missing-extra error (exit status 3). Its own module so that the subcommands'
modules (:mod:`bcicore.live.commands`) and :mod:`bcicore.cli` both import it without a
cycle."""

from __future__ import annotations

import argparse
import importlib.util
import json
from typing import Any

from .errors import BcicoreError

__all__ = ["EXIT_MISSING_EXTRA", "MissingExtraError", "require_extra", "parse_param",
           "HelpFormatter"]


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
        if "%(default)" in text or "default" in text.lower() \
                or action.default in (None, False, [], argparse.SUPPRESS):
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
