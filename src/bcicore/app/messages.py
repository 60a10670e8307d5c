"""What a page may send the server: a size, depth and schema check before anything else.

Every WebSocket message from a page goes through :func:`parse_message` before the server
looks at it: at most ``max_bytes`` bytes (aiohttp refuses a bigger frame before buffering
it), JSON nested at most :data:`MAX_DEPTH` deep (checked on the raw text, so a deeply
nested array is refused without :class:`RecursionError`), no ``NaN``/``Infinity``, and
exactly the fields of its type in :data:`SCHEMAS` with the right types and bounds. A
message that fails is answered with an ``error`` message and changes nothing.

Bounds are generous for a real page (the page's own messages are a few hundred bytes)
but tight enough that nothing a page says can make the server plan for a 1 MHz display,
publish an unbounded marker or keep a huge object.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from .errors import AppError

__all__ = ["MessageError", "parse_message", "SCHEMAS", "MAX_DEPTH", "MAX_BYTES",
           "REFRESH_RANGE"]

#: Deepest nesting of objects/arrays a message may have (the page's: 2).
MAX_DEPTH = 4
#: Default cap of one message, in bytes (the page's largest is under 2 KB).
MAX_BYTES = 64 * 1024
#: Refresh rates (Hz) a page may report: a display's, not a typo's.
REFRESH_RANGE = (20.0, 1000.0)
_BIG = 2.0**53  # integers and times beyond this are no page's


class MessageError(AppError, ValueError):
    """A page's message that is not one the protocol allows (the reason is its text)."""


Check = Callable[[Any, str], None]


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _fail(where: str, expected: str, value: Any) -> MessageError:
    return MessageError(f"{where}: expected {expected}, got {_short(value)}")


def _int(lo: float = 0, hi: float = _BIG) -> Check:
    def check(v: Any, where: str) -> None:
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise _fail(where, f"an integer in [{lo:g}, {hi:g}]", v)
    return check


def _num(lo: float = -_BIG, hi: float = _BIG) -> Check:
    def check(v: Any, where: str) -> None:
        if isinstance(v, bool) or not isinstance(v, int | float) \
                or not (math.isfinite(v) and lo <= v <= hi):
            raise _fail(where, f"a number in [{lo:g}, {hi:g}]", v)
    return check


def _str(max_len: int) -> Check:
    def check(v: Any, where: str) -> None:
        if not isinstance(v, str) or len(v) > max_len:
            raise _fail(where, f"a string of at most {max_len} characters", v)
    return check


def _bool(v: Any, where: str) -> None:
    if not isinstance(v, bool):
        raise _fail(where, "true or false", v)


def _one_of(*values: str) -> Check:
    def check(v: Any, where: str) -> None:
        if v not in values:
            raise _fail(where, f"one of {list(values)}", v)
    return check


def _list(item: Check, max_len: int) -> Check:
    def check(v: Any, where: str) -> None:
        if not isinstance(v, list) or len(v) > max_len:
            raise _fail(where, f"a list of at most {max_len} items", v)
        for i, x in enumerate(v):
            item(x, f"{where}[{i}]")
    return check


def _or_null(inner: Check) -> Check:
    def check(v: Any, where: str) -> None:
        if v is not None:
            inner(v, where)
    return check


def _object(fields: dict[str, tuple[Check, bool]]) -> Check:
    """Exactly these fields (``name: (check, required)``), no others."""
    def check(v: Any, where: str) -> None:
        if not isinstance(v, dict):
            raise _fail(where, "an object", v)
        for name in v:
            if name not in fields:
                raise MessageError(f"{where}: unexpected field {_short(name)}")
        for name, (inner, required) in fields.items():
            if name in v:
                inner(v[name], f"{where}.{name}")
            elif required:
                raise MessageError(f"{where}: missing field {name!r}")
    return check


_TIME = _num()  # page clock, ms (performance.now(); a test page may shift it)
_REQ, _OPT = True, False
_ONSETS: dict[str, dict[str, tuple[Check, bool]]] = {
    "ssvep_start": {"screen": (_int(), _REQ), "state": (_str(64), _OPT),
                    "options": (_list(_str(256), 64), _OPT),
                    "freqs": (_list(_num(0, REFRESH_RANGE[1]), 64), _OPT)},
    "ssvep_stop": {"screen": (_int(), _REQ), "frames": (_int(), _OPT)},
    "flash": {"id": (_int(), _REQ), "index": (_int(), _REQ), "code": (_int(0, 2**31 - 1), _REQ),
              "frame": (_int(), _OPT)},
}

#: Fields of every message type a page may send: ``name: (check, required)``.
SCHEMAS: dict[str, dict[str, tuple[Check, bool]]] = {
    "hello": {"tab": (_str(64), _OPT),
              "refresh_measured": (_or_null(_num(*REFRESH_RANGE)), _OPT),
              "user_agent": (_str(512), _OPT), "resume": (_or_null(_str(128)), _OPT),
              # a program that only watches (the virtual subject): never the controller
              "viewer": (_bool, _OPT)},
    "pong": {"id": (_int(), _REQ), "page": (_TIME, _REQ)},
    "key": {"key": (_str(32), _REQ)},
    "onset": {"kind": (_one_of(*_ONSETS), _REQ), "t": (_TIME, _REQ)},  # + the kind's
    "ack": {"seq": (_int(), _REQ), "applied": (_TIME, _OPT), "painted": (_TIME, _OPT),
            "frame_time": (_TIME, _OPT)},
    "stats": {"stats": (_object({"frames": (_int(), _REQ), "dropped": (_int(), _REQ),
                                 "doubled": (_int(), _REQ),
                                 "refresh_measured": (_or_null(_num(*REFRESH_RANGE)), _OPT)}),
                        _REQ)},
    "flashes_done": {"id": (_int(), _REQ)},
    # the controlling tab's visibility and keyboard focus (a session's safety rule)
    "focus": {"focused": (_bool, _REQ), "visible": (_bool, _REQ)},
}


def nesting_depth(text: str) -> int:
    """Deepest ``[``/``{`` nesting of a JSON text, outside its strings.

    A text with at most :data:`MAX_DEPTH` brackets in all returns their count (an upper
    bound; the page's messages have three at most) without a scan. Otherwise the scan is
    vectorised and linear in the text (no recursion, no regular expression that escaped
    quotes could make quadratic): quotes preceded by an odd run of backslashes are
    escaped; the others toggle "inside a string"; brackets outside strings count.
    """
    if text.count("[") + text.count("{") <= MAX_DEPTH:  # the page's messages: no scan
        return text.count("[") + text.count("{")
    b = np.frombuffer(text.encode("utf-8", "surrogatepass"), dtype=np.uint8)
    pos = np.arange(b.size)
    backslash = b == 92
    # index of the last non-backslash at or before each position
    last_plain = np.maximum.accumulate(np.where(backslash, -1, pos))
    quotes = np.flatnonzero(b == 34)
    run = quotes - 1 - last_plain[np.maximum(quotes - 1, 0)]  # backslashes before each "
    run[quotes == 0] = 0
    toggles = np.zeros(b.size, dtype=np.int8)
    toggles[quotes[run % 2 == 0]] = 1
    inside = (np.cumsum(toggles) % 2).astype(bool)  # a quote itself counts as inside
    step = np.where(((b == 91) | (b == 123)) & ~inside, 1,
                    np.where(((b == 93) | (b == 125)) & ~inside, -1, 0))
    return int(np.cumsum(step).max(initial=0))


def _no_constant(name: str) -> Any:
    raise MessageError(f"message: {name} is not JSON")


def parse_message(text: str) -> dict[str, Any]:
    """The message of one WebSocket text frame, checked against :data:`SCHEMAS`.

    Raises
    ------
    MessageError
        Not JSON, nested deeper than :data:`MAX_DEPTH`, not an object, an unknown
        ``type``, or a field missing, unexpected, of the wrong type or out of bounds.
    """
    depth = nesting_depth(text)
    if depth > MAX_DEPTH:  # before json.loads, whose recursion it would exhaust
        raise MessageError(f"message: nested {depth} deep, at most {MAX_DEPTH} allowed")
    try:
        data = json.loads(text, parse_constant=_no_constant)
    except MessageError:
        raise
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, a 5000-digit number
        raise MessageError(f"message: not JSON ({str(exc)[:80]})") from None
    if not isinstance(data, dict):
        raise _fail("message", "a JSON object", data)
    kind = data.get("type")
    if not isinstance(kind, str) or kind not in SCHEMAS:
        raise _fail("message.type", f"one of {sorted(SCHEMAS)}", kind)
    fields = {"type": (_str(32), _REQ), **SCHEMAS[kind]}
    if kind == "onset" and data.get("kind") in _ONSETS:
        fields.update(_ONSETS[data["kind"]])
    _object(fields)(data, kind)
    return data
