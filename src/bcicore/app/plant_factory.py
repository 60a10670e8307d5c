"""The plant the page shows: built through the plugin registry from ``--room`` /
``--plant`` (``bcicore app`` and the measurement harness share it)."""

from __future__ import annotations

from typing import Any

from .. import plugins
from ..errors import PluginError

__all__ = ["make_plant"]


def make_plant(room: str | None = None, plant: str | None = None) -> Any:
    """The plant of ``--room`` / ``--plant``, stopped until a command starts it."""
    if plant is None and room is None:
        return None
    name = plant or "home"
    params = {} if room is None else {"room": room}
    try:
        obj = plugins.create("plant", name, **params)
    except PluginError as exc:
        raise SystemExit(f"--plant: {exc} (the navigation plant needs bcicore[robot])"
                         ) from None
    if callable(getattr(obj, "apply", None)):
        try:
            obj.apply("stop")  # the robot waits for the first command, as in a session
        except Exception:  # a plant without "stop" simply starts as it is
            pass
    return obj
