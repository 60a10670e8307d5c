"""The plant the page shows: built through the plugin registry from ``--plant NAME`` and
``--plant-param KEY=VALUE`` (``bcicore app`` and the measurement harness share it).

The plant's own package says what its parameters are (``plant:home`` of
``bcicore_robot``: ``room=study1``, ``speed=0.3``, ...) and what its commands mean (its
vocabulary, :class:`bcicore.protocols.CommandedPlant`): nothing about rooms or commands
is written here.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

from .. import plugins
from ..errors import BcicoreError, PluginError, ValidationError

__all__ = ["make_plant", "parse_plant_params"]


def parse_plant_params(items: Sequence[str] | None) -> dict[str, Any]:
    """``["room=study1", "speed=0.3"]`` -> ``{"room": "study1", "speed": 0.3}``.

    A value is read as JSON when it is JSON (numbers, true/false, lists), else kept as
    the string written.

    Raises
    ------
    ValidationError
        For an item without ``=`` or with an empty key, or a key given twice.
    """
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, raw = str(item).partition("=")
        key = key.strip()
        if not sep or not key or not key.isidentifier():
            raise ValidationError("--plant-param", "KEY=VALUE with KEY a parameter name "
                                  "(e.g. room=study1)", item)
        if key in out:
            raise ValidationError("--plant-param", f"{key!r} given once", item)
        try:
            value: Any = json.loads(raw)
        except ValueError:
            value = raw
        out[key] = value
    return out


def make_plant(plant: str | None = None, params: Mapping[str, Any] | None = None) -> Any:
    """The plant plugin ``plant`` built with ``params``, stopped until a command starts it
    (None without a plant).

    Raises
    ------
    SystemExit
        Naming the option, what was expected and what was given, for an unknown plant,
        parameters without a plant, or parameters the plant refuses.
    """
    params = dict(params or {})
    if plant is None:
        if params:
            raise SystemExit(f"--plant-param: expected a plant to pass it to (--plant "
                             f"NAME), got parameters {params} without --plant")
        return None
    try:
        obj = plugins.create("plant", plant, **params)
    except PluginError as exc:
        raise SystemExit(f"--plant: {exc} (the navigation plant 'home' needs "
                         f"bcicore[robot])") from None
    except BcicoreError as exc:  # a parameter value the plant refuses (a room it lacks)
        raise SystemExit(f"--plant-param: {exc}") from None
    except TypeError as exc:  # a parameter the plant's factory does not take
        raise SystemExit(f"--plant-param: expected parameters of plant {plant!r}, got "
                         f"{sorted(params)} ({exc})") from None
    try:
        obj.apply("stop")  # the robot waits for the first command, as in a session
    except Exception:  # a plant without "stop" simply starts as it is
        pass
    return obj
