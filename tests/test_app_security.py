"""The page server attacked from outside, on loopback: token, Host/Origin, roles, messages.

Each attack runs against the real aiohttp server (HTTP with urllib, WebSockets with
aiohttp's client and, for a frame header that announces 64 MB, a raw socket) and is
followed by the check that matters: the app is still usable (a tab becomes or stays the
controller, a key selects, the menu moved only by the controller). The rules themselves
(:class:`Guard`, :func:`parse_message`, :class:`Roles`) are also tested without a server.
"""

from __future__ import annotations

import asyncio
import base64
import json
import os
import socket
import struct
import urllib.error
import urllib.request

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bcicore.app.messages import MAX_DEPTH, MessageError, nesting_depth, parse_message
from bcicore.app.roles import Client, Roles
from bcicore.app.screens import SsvepScreens
from bcicore.app.security import Guard, split_host
from bcicore.errors import ValidationError

aiohttp = pytest.importorskip("aiohttp", reason="the page server needs the app extra "
                                                "(aiohttp)")

from bcicore.app import AppServer  # noqa: E402
from bcicore.app.probe import BAD_MESSAGES, probe  # noqa: E402


def _run(coro):
    return asyncio.run(asyncio.wait_for(coro, 60))


def _get(url, headers=None):
    """(status, body, headers) of a GET; 4xx/5xx included."""
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, r.read().decode(), r.headers
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode(), e.headers


async def _hello(ws, tab="t", rate=60.0, resume=None):
    msg = {"type": "hello", "tab": tab, "refresh_measured": rate}
    if resume is not None:
        msg["resume"] = resume
    await ws.send_json(msg)


async def _until(ws, kind, timeout=5.0):
    """The next message of type ``kind`` (pings and others skipped)."""
    async def read():
        while True:
            msg = await ws.receive()
            if msg.type != aiohttp.WSMsgType.TEXT:
                return {"type": "closed", "code": ws.close_code, "msg": msg}
            data = json.loads(msg.data)
            if data["type"] == kind:
                return data
    return await asyncio.wait_for(read(), timeout)


async def _usable(server, session, key_holder=None):
    """The app still works: the controller (or a new tab) selects with a key."""
    state = server.screens.menu.state
    ws = key_holder
    if ws is None:
        ws = await session.ws_connect(server.ws_url)
        await _hello(ws, "fresh")
        welcome = await _until(ws, "welcome")
        assert welcome["role"] == "controller", welcome
    await ws.send_json({"type": "key", "key": "1"})
    screen = await _until(ws, "screen")
    while not screen.get("selected"):
        screen = await _until(ws, "screen")
    assert server.screens.menu.state != state
    return ws


# ---------------------------------------------------------------------- the token

def test_every_request_needs_the_token_and_the_token_url_sets_a_cookie():
    with AppServer(SsvepScreens(), markers=False) as server:
        base, token = server.base_url, server.token
        assert len(token) >= 43 and server.url == f"{base}?token={token}"
        wrong = token[:-1] + ("A" if token[-1] != "A" else "B")
        for path in ("", "status", "static/app.js", "static/style.css", "ws"):
            for query in ("", f"?token={wrong}", "?token=", f"?token={token[:8]}"):
                status, body, _ = _get(base + path + query)
                assert status == 403 and "token" in body and token not in body, (path, query)
        assert server.refused["token"] == 20
        status, page, headers = _get(server.url)
        assert status == 200 and f'content="{token}"' in page
        cookie = headers["Set-Cookie"]
        assert f"bcicore-token-{server.port}={token}" in cookie
        assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
        assert headers["X-Frame-Options"] == "DENY" and "frame-ancestors 'none'" in \
            headers["Content-Security-Policy"]
        # the page's own later requests: the cookie, or a header from a program
        assert _get(base + "static/app.js",
                    {"Cookie": f"bcicore-token-{server.port}={token}"})[0] == 200
        assert _get(base + "status", {"Authorization": f"token {token}"})[0] == 200
        assert _get(base + "status", {"Authorization": f"Bearer {token}"})[0] == 200
        assert _get(base + "status", {"Cookie": f"bcicore-token-1={token}"})[0] == 403

        async def scenario():
            async with aiohttp.ClientSession() as s:
                with pytest.raises(aiohttp.WSServerHandshakeError) as exc:
                    await s.ws_connect(base.replace("http", "ws") + "ws")
                assert exc.value.status == 403
                await _usable(server, s)
        _run(scenario())


def test_two_servers_have_different_tokens():
    with AppServer(SsvepScreens(), markers=False) as a, \
            AppServer(SsvepScreens(), markers=False) as b:
        assert a.token != b.token
        assert _get(a.base_url + f"status?token={b.token}")[0] == 403


# ---------------------------------------------------------------------- Host, Origin

def test_a_foreign_host_or_origin_is_refused_even_with_the_token():
    with AppServer(SsvepScreens(), markers=False) as server:
        port, q = server.port, f"?token={server.token}"
        url = f"http://127.0.0.1:{port}/status{q}"
        # DNS rebinding: a foreign name that resolves to 127.0.0.1 still says its name
        for host in (f"evil.example:{port}", f"127.0.0.1.evil.example:{port}",
                     f"127.0.0.1:{port + 1}", "127.0.0.1", f"localhost.:{port}",
                     f"127.0.0.1:{port}@evil.example", ""):
            status, body, _ = _get(url, {"Host": host})
            assert status == 403 and "Host" in body, host
        for host in (f"localhost:{port}", f"127.0.0.1:{port}", f"[::1]:{port}",
                     f"LOCALHOST:{port}"):
            assert _get(url, {"Host": host})[0] == 200, host
        for origin in (f"http://evil.example:{port}", "null", f"https://127.0.0.1:{port}",
                       f"http://127.0.0.1:{port + 1}", "file://"):
            status, body, _ = _get(url, {"Origin": origin})
            assert status == 403 and "Origin" in body, origin
        assert _get(url, {"Origin": f"http://localhost:{port}"})[0] == 200
        assert server.refused["host"] == 7 and server.refused["origin"] == 5

        async def scenario():
            async with aiohttp.ClientSession() as s:
                for headers in ({"Origin": f"http://evil.example:{port}"},
                                {"Origin": "null"}, {"Host": f"evil.example:{port}"}):
                    with pytest.raises(aiohttp.WSServerHandshakeError) as exc:
                        await s.ws_connect(server.ws_url, headers=headers)
                    assert exc.value.status == 403
                ws = await s.ws_connect(server.ws_url,
                                        headers={"Origin": f"http://127.0.0.1:{port}"})
                await _hello(ws)
                assert (await _until(ws, "welcome"))["role"] == "controller"
                await _usable(server, s, ws)
        _run(scenario())


def test_allowed_hosts_extend_the_names_and_nothing_else():
    with AppServer(SsvepScreens(), markers=False, allowed_hosts=("bci-lab.local",)) as server:
        url = f"{server.base_url}status?token={server.token}"
        assert _get(url, {"Host": f"bci-lab.local:{server.port}"})[0] == 200
        assert _get(url, {"Host": f"bci-lab.local.evil.example:{server.port}"})[0] == 403


# ---------------------------------------------------------------------- the controller

def test_no_second_client_can_become_controller_while_one_is_connected():
    screens = SsvepScreens(feedback=0.0)
    with AppServer(screens, markers=False) as server:
        async def scenario():
            async with aiohttp.ClientSession() as s:
                a = await s.ws_connect(server.ws_url)
                await _hello(a, "tab-a")
                welcome = await _until(a, "welcome")
                assert welcome["role"] == "controller"
                key = welcome["resume"]
                status = _get(f"{server.base_url}status?token={server.token}")[1]
                assert "tab-a" not in status and key not in status
                assert json.loads(status)["controller"] is True
                # the controller's tab id, its key, a guessed key: all viewers
                for tab, resume in (("tab-a", None), ("tab-a", key), ("x", "guess" * 9)):
                    b = await s.ws_connect(server.ws_url)
                    await _hello(b, tab, resume=resume)
                    w = await _until(b, "welcome")
                    assert w["role"] == "viewer" and "resume" not in w
                    await b.send_json({"type": "key", "key": "1"})   # ignored
                    await b.send_json({"type": "hello", "tab": "tab-a"})  # once only
                    assert "already" in (await _until(b, "error"))["error"]
                    await b.close()
                await asyncio.sleep(0.1)
                assert screens.menu.state == "top"
                assert [c["role"] for c in server.clients()] == ["controller"]
                await _usable(server, s, a)
        _run(scenario())


def test_a_failed_hello_leaves_no_dead_controller():
    """The issue's lock-up: one hello claiming a 1 MHz display."""
    with AppServer(SsvepScreens(), markers=False) as server:
        async def scenario():
            async with aiohttp.ClientSession() as s:
                z = await s.ws_connect(server.ws_url)
                await z.send_json({"type": "hello", "tab": "z", "refresh_measured": 1e6})
                assert "refresh_measured" in (await _until(z, "error"))["error"]
                assert server.clients() == [] and server.screens.refresh_rate is None
                await z.close()
                others = []
                for i in range(3):   # every later tab gets its welcome and stays open
                    ws = await s.ws_connect(server.ws_url)
                    await _hello(ws, f"t{i}")
                    others.append((ws, await _until(ws, "welcome")))
                assert [w["role"] for _, w in others] == ["controller", "viewer", "viewer"]
                await asyncio.sleep(0.3)
                assert not any(ws.closed for ws, _ in others)
                assert server.screens.refresh_rate == 60.0
                await _usable(server, s, others[0][0])
        _run(scenario())


class _FailingScreens(SsvepScreens):
    """Planning fails at one rate (as an unforeseen bug would): the hello must fail
    cleanly."""

    def configure(self, refresh_rate):
        if refresh_rate == 75.0:
            raise RuntimeError("planning failed")
        return super().configure(refresh_rate)


def test_a_hello_whose_setup_fails_changes_nothing_and_the_next_one_controls():
    screens = _FailingScreens()
    with AppServer(screens, markers=False) as server:
        async def scenario():
            async with aiohttp.ClientSession() as s:
                bad = await s.ws_connect(server.ws_url)
                await _hello(bad, "bad", rate=75.0)
                assert "failed" in (await _until(bad, "error"))["error"]
                assert server.clients() == [] and screens.refresh_rate is None
                await _hello(bad, "bad", rate=60.0)   # the same socket may try again
                assert (await _until(bad, "welcome"))["role"] == "controller"
                await _usable(server, s, bad)
        _run(scenario())


# ---------------------------------------------------------------------- messages

def test_malformed_messages_are_answered_with_an_error_and_change_nothing():
    screens = SsvepScreens()
    with AppServer(screens, markers=False) as server:
        async def scenario():
            async with aiohttp.ClientSession() as s:
                pre = await s.ws_connect(server.ws_url)
                await pre.send_json({"type": "key", "key": "1"})  # before any hello
                assert "hello first" in (await _until(pre, "error"))["error"]
                a = await s.ws_connect(server.ws_url)
                await _hello(a, "a")
                await _until(a, "welcome")
                await asyncio.sleep(0.3)
                before = (screens.menu.state, screens.refresh_rate, dict(server.frame_stats),
                          len(server.markers.pushed), len(server.latencies))
                for text in BAD_MESSAGES:
                    await a.send_str(text)
                    reply = await _until(a, "error")
                    assert reply["error"] and len(reply["error"]) < 300, text[:40]
                await a.send_bytes(b"\x00" * 10)
                assert "binary" in (await _until(a, "error"))["error"]
                after = (screens.menu.state, screens.refresh_rate, dict(server.frame_stats),
                         len(server.markers.pushed), len(server.latencies))
                assert after == before and not a.closed
                assert server.refused["message"] == len(BAD_MESSAGES) + 1
                assert [c["role"] for c in server.clients()] == ["controller"]
                await _usable(server, s, a)
        _run(scenario())


def _raw_websocket(port, token, origin=None):
    """A WebSocket handshake on a plain socket (to send frames aiohttp's client won't)."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    key = base64.b64encode(os.urandom(16)).decode()
    lines = [f"GET /ws?token={token} HTTP/1.1", f"Host: 127.0.0.1:{port}",
             "Upgrade: websocket", "Connection: Upgrade", f"Sec-WebSocket-Key: {key}",
             "Sec-WebSocket-Version: 13"] + ([f"Origin: {origin}"] if origin else [])
    sock.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += sock.recv(4096)
    assert head.startswith(b"HTTP/1.1 101"), head[:100]
    return sock, head.split(b"\r\n\r\n", 1)[1]


def test_an_oversized_message_is_refused_before_it_is_read_and_the_app_stays_usable():
    with AppServer(SsvepScreens(), markers=False) as server:
        async def scenario():
            async with aiohttp.ClientSession() as s:
                a = await s.ws_connect(server.ws_url)
                await _hello(a, "a")
                key = (await _until(a, "welcome"))["resume"]
                await a.send_str(json.dumps({"type": "key", "key": "x" * 70_000}))
                closed = await _until(a, "never", timeout=5)
                assert closed["type"] == "closed" and closed["code"] == 1009
                # a frame header announcing 64 MB, then only 1 KB: refused at the header
                # (buffering it would wait for 64 MB that never come)
                sock, rest = await asyncio.to_thread(_raw_websocket, server.port,
                                                     server.token)
                header = struct.pack("!BBQ", 0x81, 0x80 | 127, 64 * 2**20) + b"mask"
                await asyncio.to_thread(sock.sendall, header + b"x" * 1024)
                data = rest + await asyncio.to_thread(sock.recv, 64)
                sock.close()
                assert data[0] == 0x88 and struct.unpack("!H", data[2:4])[0] == 1009, data
                for _ in range(100):  # the server counts once its handler has seen the end
                    if server.refused["oversized"] == 2:
                        break
                    await asyncio.sleep(0.02)
                assert server.refused["oversized"] == 2
                # the controller's page reconnects with its key and goes on
                a2 = await s.ws_connect(server.ws_url)
                await _hello(a2, "a", resume=key)
                assert (await _until(a2, "welcome"))["role"] == "controller"
                await _usable(server, s, a2)
        _run(scenario())


def test_connections_are_capped_and_a_socket_without_hello_is_closed():
    with AppServer(SsvepScreens(), markers=False, max_clients=3, hello_timeout=0.5) as server:
        async def scenario():
            async with aiohttp.ClientSession() as s:
                silent = [await s.ws_connect(server.ws_url) for _ in range(3)]
                with pytest.raises(aiohttp.WSServerHandshakeError) as exc:
                    await s.ws_connect(server.ws_url)
                assert exc.value.status == 503
                for ws in silent:   # no hello within hello_timeout: closed (1008)
                    closed = await _until(ws, "never", timeout=5)
                    assert closed["code"] == 1008
                await asyncio.sleep(0.1)
                assert server.refused["busy"] == 1 and server.refused["hello"] == 3
                await _usable(server, s)
        _run(scenario())


def test_the_probe_of_the_docs_finds_every_attack_refused_and_the_app_usable(tmp_path):
    result = probe(tmp_path / "app_security.json")
    assert json.loads((tmp_path / "app_security.json").read_text()) == result
    assert result["tried"] == sum(r["tried"] for r in result["rows"]) >= 59
    for row in result["rows"]:
        assert row["refused"] == row["tried"] and row["usable_after"], row
    assert result["usable_after_each"] and result["server_refusals_by_kind"]["token"] >= 13


# ---------------------------------------------------------------------- the rules alone

def test_the_guard_rules_without_a_server():
    g = Guard("127.0.0.1", 8765)
    assert g.host_ok("127.0.0.1:8765") and g.host_ok("[0:0::1]:8765")
    assert not g.host_ok(None) and not g.host_ok("::1:8765") and not g.host_ok("[::1]")
    assert g.origin_ok(None) and not g.origin_ok("null") and not g.origin_ok("http://x:8765")
    assert g.token_ok(g.token) and not g.token_ok(g.token + "x") and not g.token_ok(None)
    assert not g.token_ok("é" * 43)
    assert split_host("[::1]:80") == ("[::1]", 80) and split_host("a:99999") == ("a", 99999)
    assert split_host("a:123456") is None and split_host("a b:1") is None
    wide = Guard("0.0.0.0", 1)
    assert "0.0.0.0" not in wide.names and wide.host_ok("localhost:1")
    with pytest.raises(ValidationError, match="token"):
        Guard("127.0.0.1", 1, token="short")


def test_the_roles_never_crown_a_second_controller():
    roles = Roles(grace=1.0)
    a, b, c = Client(None, "a"), Client(None, "b"), Client(None, "c")
    assert roles.may_control(None)
    key = roles.crown(a)
    roles.admit(b)
    assert not roles.may_control(key) and not roles.may_control(None)
    with pytest.raises(AssertionError):
        roles.crown(b)
    b.resume = key
    assert roles.leave(a, now=10.0) is b          # the key holder, already here
    assert not roles.may_control(None, now=10.5)  # grace: only the key
    assert roles.may_control(key, now=10.5) and not roles.may_control("k" * 43, now=10.5)
    assert roles.successor(now=10.5) is None and roles.successor(now=11.5) is b
    assert roles.may_control(None, now=11.5)      # lease over
    roles.crown(c)
    assert roles.controller is c and not roles.key_ok(key)


def _depth(value):
    if isinstance(value, dict | list):
        items = value.values() if isinstance(value, dict) else value
        return 1 + max((_depth(v) for v in items), default=0)
    return 0


_TRICKY = st.sampled_from(['"', "\\", "[", "]", "{", "}", "é", "a"])  # dumps escapes " and \\
_JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.text(_TRICKY, max_size=6),
    lambda inner: st.lists(inner, max_size=3)
    | st.dictionaries(st.text(_TRICKY, max_size=4), inner, max_size=3), max_leaves=30)


@settings(max_examples=300, deadline=None)
@given(_JSON, st.booleans())
def test_nesting_depth_is_the_structures_depth(value, ascii_only):
    text = json.dumps(value, ensure_ascii=ascii_only)
    if text.count("[") + text.count("{") > MAX_DEPTH:  # else an upper bound, unscanned
        assert nesting_depth(text) == _depth(value)
    else:
        assert nesting_depth(text) >= _depth(value)


def test_valid_messages_pass_unchanged():
    for msg in ({"type": "hello", "tab": "x", "refresh_measured": None, "resume": None},
                {"type": "onset", "kind": "ssvep_start", "t": 1.5, "screen": 0,
                 "state": "top", "options": ["Train", "[x]"], "freqs": [12.0, 15]},
                {"type": "stats", "stats": {"frames": 3, "dropped": 0, "doubled": 0,
                                            "refresh_measured": 60.01}}):
        assert parse_message(json.dumps(msg)) == msg
    with pytest.raises(MessageError, match="nested"):
        parse_message('{"type": "key", "key": "1", "x": [[[[[1]]]]]}')
