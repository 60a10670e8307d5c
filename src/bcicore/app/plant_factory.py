"""The plant the page shows: built through the plugin registry from ``--plant NAME`` and
``--plant-param KEY=VALUE`` (``bcicore app``, ``bcicore session`` and the measurement
harness share it; :func:`bcicore._cli_common.add_plant_options` adds the two options).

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
    ValidationError
        ``argument`` ``"--plant"`` for an unknown plant, ``"--plant-param"`` (``"--plant-param
        KEY"`` for a value the plant refuses) for parameters without a plant or parameters
        the plant does not take: a command says it as a bad option (``bcicore app``,
        ``bcicore session``: exit status 2, no traceback).
    """
    params = dict(params or {})
    if plant is None:
        if params:
            raise ValidationError("--plant-param", "a plant to pass it to (--plant NAME)",
                                  params)
        return None
    hint = "the navigation plant 'home' needs bcicore[robot]"
    try:
        known = plugins.available("plant")
    except PluginError as exc:  # a plant package that does not load says who it is
        raise ValidationError("--plant", f"plant plugins that load ({hint})",
                              str(exc)) from None
    if plant not in known:
        raise ValidationError("--plant", f"one of {known} ({hint})", plant)
    try:
        obj = plugins.create("plant", plant, **params)
    except ValidationError as exc:  # a parameter value the plant refuses (a room it lacks)
        raise ValidationError(f"--plant-param {exc.argument}", exc.expected,
                              exc.actual) from None
    except BcicoreError as exc:
        raise ValidationError("--plant-param", f"parameters plant {plant!r} accepts ({exc})",
                              params) from None
    except TypeError as exc:  # a parameter the plant's factory does not take
        raise ValidationError("--plant-param", f"parameters of plant {plant!r} ({exc})",
                              sorted(params)) from None
    try:
        obj.apply("stop")  # the robot waits for the first command, as in a session
    except Exception:  # a plant without "stop" simply starts as it is
        pass
    return obj
