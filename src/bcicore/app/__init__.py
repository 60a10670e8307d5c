"""The live page (optional extra ``app``): stimuli in a browser, driven by decisions.

:class:`AppServer` serves a local web page (aiohttp: HTTP + WebSocket) that shows either
the hierarchical SSVEP menu as frame-locked flickering tiles (:class:`SsvepScreens`) or
the P300 command grid with its row/column flashes (:class:`P300Grid`), the robot's top
view live, and reports the frame time of every stimulus onset back, published as LSL
markers. Anything that makes decisions drives it through :meth:`AppServer.on_decision`
/ :meth:`AppServer.on_selection` or an :class:`~bcicore.interface.events.EventBus`
(:meth:`AppServer.attach`); the keyboard drives it for a demo. Every request carries the
run's token and every message is checked (:mod:`bcicore.app.security`,
:mod:`bcicore.app.messages`).

Console: ``bcicore app --paradigm ssvep|p300`` (or ``python -m bcicore.app``).

Only the server and the browser driver need aiohttp: the names below are loaded on first
use, so ``bcicore.app.cli`` (the subcommand's parser) and the state machines import
without the extra, and ``bcicore.app.AppServer`` without it raises an ``ImportError``
that names the extra.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

from .errors import AppError

if TYPE_CHECKING:  # what the lazy names are, for type checkers and IDEs
    from .screens import P300Grid, SsvepScreens, Update
    from .server import AppServer
    from .stimulus import encode_levels, nominal_refresh_rate, plan_flashes, plan_tiles

__all__ = ["AppServer", "AppError", "SsvepScreens", "P300Grid", "Update", "plan_tiles",
           "plan_flashes", "encode_levels", "nominal_refresh_rate"]

_LAZY = {"AppServer": ".server", "SsvepScreens": ".screens", "P300Grid": ".screens",
         "Update": ".screens", "plan_tiles": ".stimulus", "plan_flashes": ".stimulus",
         "encode_levels": ".stimulus", "nominal_refresh_rate": ".stimulus"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
