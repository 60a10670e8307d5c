"""Attack a live page server from outside and count what it refuses (docs/app.md's table).

``python -m bcicore.app --probe --json docs/results/app_security.json`` starts a server
on loopback, connects "the person" (the controlling tab) and throws at it what an
attacker or a broken page would: requests without the token or with a wrong one, foreign
Host headers (DNS rebinding) and Origins, a second client trying to become controller,
the hello that locked the app, malformed and oversized messages, more sockets than the
cap. Each row says how many were tried, how many were refused as they must be, and
whether the app was usable after them (the person's key still selects, or the next tab
becomes the controller). The same catalogue is asserted in ``tests/test_app_security.py``.
"""

from __future__ import annotations

import asyncio
import json
import os
import platform
import struct
from pathlib import Path
from typing import Any

import aiohttp

from .screens import SsvepScreens
from .server import AppServer

__all__ = ["BAD_MESSAGES", "probe"]

#: Messages no page sends: each must be answered with an error and change nothing.
BAD_MESSAGES = [
    "not json", "", "[" * 60_000, '{"type": "key", "key": ' + "[" * 5000 + "]" * 5000 + "}",
    "[]", "3", "null", '"hello"', '{"type": "launch"}', '{"key": "1"}',
    '{"type": "key"}', '{"type": "key", "key": 1}', '{"type": "key", "key": "1", "x": 0}',
    '{"type": "key", "key": "' + "1" * 100 + '"}',
    '{"type": "pong", "id": 1, "page": NaN}', '{"type": "pong", "id": 1, "page": Infinity}',
    '{"type": "pong", "id": true, "page": 1}', '{"type": "pong", "id": 1, "page": 1e400}',
    '{"type": "pong", "id": 1, "page": 1' + "0" * 5000 + "}",
    '{"type": "onset", "kind": "flash", "t": 1, "id": 1, "index": 0}',
    '{"type": "onset", "kind": "flash", "t": 1, "id": 1, "index": 0, "code": 3, '
    '"payload": "into the recording"}',
    '{"type": "onset", "kind": "boom", "t": 1}',
    '{"type": "stats", "stats": {"frames": -1, "dropped": 0, "doubled": 0}}',
    '{"type": "stats", "stats": {"frames": 1, "dropped": 0, "doubled": 0, "x": {}}}',
    '{"type": "ack", "seq": "1"}', '{"type": "hello", "refresh_measured": 1e6}',
]


async def _next(ws: aiohttp.ClientWebSocketResponse, kind: str, timeout: float = 5.0
                ) -> dict[str, Any]:
    async def read() -> dict[str, Any]:
        while True:
            msg = await ws.receive()
            if msg.type != aiohttp.WSMsgType.TEXT:
                return {"type": "closed", "code": ws.close_code}
            data = json.loads(msg.data)
            if data["type"] == kind:
                return data
    try:
        return await asyncio.wait_for(read(), timeout)
    except TimeoutError:
        return {"type": "timeout"}


async def _hello(ws: aiohttp.ClientWebSocketResponse, tab: str, **extra: Any) -> None:
    await ws.send_json({"type": "hello", "tab": tab, "refresh_measured": 60.0, **extra})


async def _attacks(server: AppServer) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    base, token, port = server.base_url, server.token, server.port
    screens = server.screens
    assert isinstance(screens, SsvepScreens)
    person: list[aiohttp.ClientWebSocketResponse] = []

    async def usable() -> bool:
        if not person:  # nobody controls yet: the status answers with the token
            async with s.get(f"{base}status?token={token}") as r:
                return r.status == 200
        before = screens.screen
        await person[0].send_json({"type": "key", "key": "1"})
        reply = await _next(person[0], "screen")
        while reply.get("type") == "screen" and not reply.get("selected"):
            reply = await _next(person[0], "screen")  # the welcome's snapshot, before
        return reply.get("type") == "screen" and screens.screen == before + 1

    async def row(attack: str, tried: int, refused: int) -> None:
        rows.append({"attack": attack, "tried": tried, "refused": refused,
                     "usable_after": await usable()})

    async def status_of(url: str, headers: dict[str, str] | None = None) -> int:
        async with s.get(url, headers=headers or {}) as r:
            return r.status

    async def handshake(url: str, headers: dict[str, str] | None = None) -> int:
        try:
            ws = await s.ws_connect(url, headers=headers or {})
        except aiohttp.WSServerHandshakeError as exc:
            return exc.status
        await ws.close()
        return 101

    async with aiohttp.ClientSession() as s:
        wrong = token[:-1] + ("A" if token[-1] != "A" else "B")
        codes = [await status_of(base + path + query)
                 for path in ("", "status", "static/app.js", "ws")
                 for query in ("", f"?token={wrong}", f"?token={token[:8]}")]
        codes.append(await handshake(base.replace("http", "ws") + "ws"))
        await row("no token, a wrong or a truncated one (HTTP and WebSocket)", len(codes),
                  codes.count(403))
        url = f"{base}status?token={token}"
        hosts = [f"evil.example:{port}", f"127.0.0.1.evil.example:{port}",
                 f"127.0.0.1:{port + 1}", "127.0.0.1", f"localhost.:{port}"]
        codes = [await status_of(url, {"Host": h}) for h in hosts]
        codes.append(await handshake(server.ws_url, {"Host": hosts[0]}))
        await row("foreign Host, valid token (DNS rebinding)", len(codes), codes.count(403))
        origins = [f"http://evil.example:{port}", "null", f"https://127.0.0.1:{port}",
                   f"http://127.0.0.1:{port + 1}"]
        codes = [await status_of(url, {"Origin": o}) for o in origins]
        codes += [await handshake(server.ws_url, {"Origin": o}) for o in origins[:2]]
        await row("foreign Origin, valid token (HTTP and WebSocket)", len(codes),
                  codes.count(403))

        z = await s.ws_connect(server.ws_url)
        await z.send_json({"type": "hello", "tab": "z", "refresh_measured": 1e6})
        refused = (await _next(z, "error"))["type"] == "error" and not server.clients()
        await z.close()
        person.append(await s.ws_connect(server.ws_url))
        await _hello(person[0], "person")
        welcome = await _next(person[0], "welcome")
        refused &= welcome.get("role") == "controller"
        await row("the hello that locked the app (refresh_measured 1e6)", 1, int(refused))

        viewers = 0
        for extra in ({"tab": "person"}, {"tab": "person", "resume": welcome["resume"]},
                      {"tab": "x", "resume": "guess" * 9}):
            b = await s.ws_connect(server.ws_url)
            await b.send_json({"type": "hello", "refresh_measured": 60.0, **extra})
            viewers += (await _next(b, "welcome")).get("role") == "viewer"
            await b.send_json({"type": "key", "key": "2"})
            await b.close()
        await row("a second client claiming control (tab id, its key, a guess)", 3, viewers)

        before = (screens.screen, screens.refresh_rate, len(server.markers.pushed))
        answered = 0
        for text in BAD_MESSAGES:
            await person[0].send_str(text)
            answered += (await _next(person[0], "error"))["type"] == "error"
        await person[0].send_bytes(b"\0" * 8)
        answered += (await _next(person[0], "error"))["type"] == "error"
        after = (screens.screen, screens.refresh_rate, len(server.markers.pushed))
        same = before == after
        await row("malformed messages (state unchanged, socket open)", len(BAD_MESSAGES) + 1,
                  answered if same and not person[0].closed else 0)

        big = await s.ws_connect(server.ws_url)
        await _hello(big, "big")
        await big.send_str(json.dumps({"type": "key", "key": "x" * 70_000}))
        closed = [(await _next(big, "never")).get("code") == 1009]
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        writer.write((f"GET /ws?token={token} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
                      "Upgrade: websocket\r\nConnection: Upgrade\r\n"
                      "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                      "Sec-WebSocket-Version: 13\r\n\r\n").encode())
        head = await reader.readuntil(b"\r\n\r\n")
        writer.write(struct.pack("!BBQ", 0x81, 0xFF, 64 * 2**20) + b"mask" + b"x" * 1024)
        frame = await asyncio.wait_for(reader.read(4), 5.0)
        writer.close()
        closed.append(head.startswith(b"HTTP/1.1 101") and frame[:1] == b"\x88"
                      and struct.unpack("!H", frame[2:4])[0] == 1009)
        await row("oversized: a 70 KB message, a header announcing 64 MB", 2, sum(closed))

        extra_sockets = [await s.ws_connect(server.ws_url)
                         for _ in range(server.max_clients - len(server._sockets))]
        code = await handshake(server.ws_url)
        for ws in extra_sockets:
            await ws.close()
        await row(f"a socket over the cap (max_clients={server.max_clients})", 1,
                  int(code == 503))
        await person[0].close()
    return rows


def probe(json_path: str | Path | None = None) -> dict[str, Any]:
    """Run every attack against a fresh server; the rows (written to ``json_path``)."""
    with AppServer(SsvepScreens(feedback=0.0), markers=False, max_clients=4) as server:
        rows = asyncio.run(asyncio.wait_for(_attacks(server), 120))
        refused = dict(server.refused)
    result = {
        "command": "python -m bcicore.app --probe --json docs/results/app_security.json",
        "machine": platform.platform(), "cpus": os.cpu_count(),
        "rows": rows, "tried": sum(r["tried"] for r in rows),
        "refused": sum(r["refused"] for r in rows),
        "usable_after_each": all(r["usable_after"] for r in rows),
        "server_refusals_by_kind": refused,
    }
    if json_path is not None:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(result, indent=2) + "\n")
    return result
