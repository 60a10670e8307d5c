"""The page server over its real WebSocket (aiohttp client as the tab), LSL on loopback.

These tests speak the page's protocol from Python: roles, reconnection, read-only tabs,
onsets -> LSL markers on the clock-synchronised time, acks -> latencies. The browser tests
(test_app_browser.py) run the real page; test_app_security.py attacks the server.
"""

from __future__ import annotations

import asyncio
import json
import time

import numpy as np
import pytest

aiohttp = pytest.importorskip("aiohttp", reason="the page server needs the app extra "
                                                "(aiohttp)")

from bcicore.app import AppError, AppServer, P300Grid, SsvepScreens  # noqa: E402
from bcicore.app.markers import ClockSync, clock  # noqa: E402
from bcicore.errors import ValidationError  # noqa: E402
from bcicore.interface.events import EventBus  # noqa: E402
from bcicore.protocols import Decision, Selection  # noqa: E402


class Tab:
    """A minimal page: says hello (with a resume key if given), answers pings, collects
    messages."""

    def __init__(self, session, server, tab, rate=60.0, resume=None):
        self.session, self.server, self.tab, self.rate = session, server, tab, rate
        self.resume = resume
        self.messages: list[dict] = []
        self.ws = None

    async def open(self):
        self.ws = await self.session.ws_connect(self.server.ws_url)
        hello = {"type": "hello", "tab": self.tab, "refresh_measured": self.rate}
        if self.resume is not None:
            hello["resume"] = self.resume
        await self.ws.send_json(hello)
        self._task = asyncio.ensure_future(self._read())
        return self

    @property
    def key(self):
        """The resume key of this tab's (last) controller welcome."""
        return next(m["resume"] for m in reversed(self.messages)
                    if m["type"] == "welcome" and m["role"] == "controller")

    async def _read(self):
        async for msg in self.ws:
            data = json.loads(msg.data)
            self.messages.append(data)
            if data["type"] == "ping":
                await self.ws.send_json({"type": "pong", "id": data["id"],
                                         "page": 1000.0 * (clock() - 100.0)})

    async def wait(self, pred, timeout=5.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for m in self.messages:
                if pred(m):
                    return m
            await asyncio.sleep(0.01)
        raise AssertionError(f"no such message; got {[m['type'] for m in self.messages]}")

    async def send(self, **msg):
        await self.ws.send_json(msg)


def _run(coro):
    return asyncio.run(asyncio.wait_for(coro, 30))


def test_first_tab_controls_a_second_tab_is_read_only():
    screens = SsvepScreens()
    with AppServer(screens, markers=False) as server:
        async def scenario():
            async with aiohttp.ClientSession() as s:
                a = await Tab(s, server, "tab-a").open()
                await a.wait(lambda m: m["type"] == "welcome" and m["role"] == "controller")
                screen = await a.wait(lambda m: m["type"] == "screen")
                assert len(screen["tiles"][0]["levels"]) == 5  # 12 Hz at 60 Hz
                b = await Tab(s, server, "tab-b", rate=144.0).open()
                await b.wait(lambda m: m["type"] == "welcome" and m["role"] == "viewer")
                vscreen = await b.wait(lambda m: m["type"] == "screen")
                assert "levels" not in vscreen["tiles"][0]  # viewers draw no stimuli
                assert screens.refresh_rate == 60.0  # the viewer's 144 Hz is not used
                await b.send(type="key", key="1")   # ignored: read-only
                await b.send(type="onset", kind="ssvep_start", screen=0, t=5.0)
                await asyncio.sleep(0.3)
                assert screens.menu.state == "top"
                await a.send(type="key", key="1")
                sel = await b.wait(lambda m: m["type"] == "screen" and m.get("selected"))
                assert sel["options"] == ["New", "Existing", "Back"]
                assert screens.menu.state == "train"
                roles = sorted(c["role"] for c in server.clients())
                assert roles == ["controller", "viewer"]
        _run(scenario())


def test_a_controller_that_reconnects_keeps_its_role_and_the_lease_expires():
    with AppServer(SsvepScreens(), markers=False, controller_grace=0.5) as server:
        async def scenario():
            async with aiohttp.ClientSession() as s:
                a = await Tab(s, server, "tab-a").open()
                await a.wait(lambda m: m.get("role") == "controller")
                b = await Tab(s, server, "tab-b").open()
                await b.wait(lambda m: m.get("role") == "viewer")
                assert "resume" not in next(m for m in b.messages if m["type"] == "welcome")
                key = a.key
                await a.ws.close()
                # within the grace: the controller's tab id alone claims nothing ...
                thief = await Tab(s, server, "tab-a").open()
                await thief.wait(lambda m: m.get("role") == "viewer")
                # ... its resume key does: the page reconnecting
                a2 = await Tab(s, server, "tab-a", resume=key).open()
                await a2.wait(lambda m: m.get("role") == "controller")
                assert a2.key != key  # a new lease, a new key
                await thief.ws.close()
                await b.ws.close()
                b2 = await Tab(s, server, "tab-b").open()
                await b2.wait(lambda m: m.get("role") == "viewer")
                await a2.ws.close()   # the controller leaves for good
                await b2.wait(lambda m: m.get("role") == "controller", timeout=3.0)
                old = await Tab(s, server, "tab-a", resume=a2.key).open()  # too late
                await old.wait(lambda m: m.get("role") == "viewer")
                c = await Tab(s, server, "tab-c").open()
                await c.wait(lambda m: m.get("role") == "viewer")
                assert [x["role"] for x in server.clients()].count("controller") == 1
        _run(scenario())


def test_a_controller_that_reconnects_before_its_old_socket_closed_gets_its_role_back():
    """The key holder waits as a viewer while the old socket is open, then takes over at
    once (not the oldest viewer after the grace)."""
    with AppServer(SsvepScreens(), markers=False, controller_grace=30.0) as server:
        async def scenario():
            async with aiohttp.ClientSession() as s:
                a = await Tab(s, server, "tab-a").open()
                await a.wait(lambda m: m.get("role") == "controller")
                b = await Tab(s, server, "tab-b").open()  # the oldest viewer
                await b.wait(lambda m: m.get("role") == "viewer")
                a2 = await Tab(s, server, "tab-a", resume=a.key).open()
                await a2.wait(lambda m: m.get("role") == "viewer")  # a is still here
                await a.ws.close()
                await a2.wait(lambda m: m.get("role") == "controller", timeout=3.0)
                assert sorted(c["role"] for c in server.clients()) == ["controller",
                                                                       "viewer"]
                assert [m.get("role") for m in b.messages if m["type"] == "welcome"] == [
                    "viewer"]
        _run(scenario())


def test_drop_connections_closes_every_socket():
    with AppServer(SsvepScreens(), markers=False) as server:
        async def scenario():
            async with aiohttp.ClientSession() as s:
                a = await Tab(s, server, "tab-a").open()
                await a.wait(lambda m: m.get("role") == "controller")
                await asyncio.get_running_loop().run_in_executor(None,
                                                                 server.drop_connections)
                await asyncio.sleep(0.2)
                assert a.ws.closed and server.clients() == []
        _run(scenario())


def test_decisions_from_another_thread_and_the_bus_reach_the_page_with_latencies():
    screens = SsvepScreens()
    bus = EventBus()
    commands = []
    bus.subscribe("menu.command", lambda e: commands.append(e.payload.name), policy="queue")
    with AppServer(screens, markers=False) as server:
        server.attach(bus)

        async def scenario():
            async with aiohttp.ClientSession() as s:
                a = await Tab(s, server, "tab-a").open()
                await a.wait(lambda m: m.get("role") == "controller")
                await a.wait(lambda m: m["type"] == "ping")
                await asyncio.sleep(0.1)
                t0 = clock()
                server.on_decision(Decision(12.0, np.ones(3), 1.0, True))     # Train
                t1 = clock()
                up = await a.wait(lambda m: m["type"] == "screen" and m.get("seq"))
                t_applied = clock()  # the tab's clock is the server's minus 100 s
                await a.send(type="ack", seq=up["seq"], applied=1000.0 * (t_applied - 100.0),
                             painted=1000.0 * (t_applied - 100.0))
                bus.publish("bci.selection", Selection(0, 0, 1.0))            # New
                up2 = await a.wait(lambda m: m["type"] == "screen" and m.get("seq", 0)
                                   > up["seq"])
                assert up2["state"] == "navigate"
                await asyncio.sleep(0.2)
                # read while the tab is connected: once it closes it is no client any more
                return t0, t1, t_applied, server.clients()[0]["rtt_ms"]
        t0, t1, t_applied, rtt_ms = _run(scenario())
        assert bus.join(2.0)
        assert commands == ["new_task", "start_demonstration", "walk"]
        [row] = list(server.latencies)
        # the latency is the interval from the call to the page's update, on the server's
        # clock through the sync (error <= half its round trip)
        err = rtt_ms / 2 + 1e-6
        assert row["source"] == "decision"
        assert 1000 * (t_applied - t1) - err <= row["applied_ms"] <= 1000 * (t_applied - t0) + err
        assert row["painted_ms"] == row["applied_ms"] and row["server_ms"] >= 0
    bus.close()
    with pytest.raises(AppError, match="not running"):
        server.on_decision(Decision(12.0, np.ones(3), 1.0, True))
    with pytest.raises(ValidationError, match="decision"):
        server.on_decision({"label": 12.0})


def test_onsets_are_pushed_as_lsl_markers_on_the_synchronised_clock():
    from mne_lsl.lsl import StreamInlet, resolve_streams

    grid = P300Grid(random_state=0, decision_timeout=30.0)
    with AppServer(grid, marker_name="bcicore-test-onsets") as server:
        [info] = resolve_streams(timeout=5.0, name="bcicore-test-onsets-flashes")
        inlet = StreamInlet(info)
        inlet.open_stream(timeout=5.0)

        async def scenario():
            async with aiohttp.ClientSession() as s:
                a = await Tab(s, server, "tab-a").open()
                plan = await a.wait(lambda m: m["type"] == "flashes")
                # the tab's clock is the server's minus 100 s (see Tab._read)
                await a.wait(lambda m: m["type"] == "ping")
                await asyncio.sleep(0.2)
                t0 = clock()
                for j, code in enumerate(plan["codes"][:5]):
                    await a.send(type="onset", kind="flash", id=plan["id"], index=j,
                                 code=code, t=1000.0 * (t0 - 100.0 + 0.2 * j))
                await asyncio.sleep(0.3)
                return plan, t0
        plan, t0 = _run(scenario())
        samples, stamps = inlet.pull_chunk(timeout=2.0)
        inlet.close_stream()
    assert np.asarray(samples).ravel().tolist() == plan["codes"][:5]
    # timestamps are the frame times mapped through the clock sync (sub-ms on loopback)
    np.testing.assert_allclose(stamps, t0 + 0.2 * np.arange(5), atol=2e-3)
    events = [e for _, e in server.markers.pushed]
    assert [e["code"] for e in events] == plan["codes"][:5]


def test_clock_sync_keeps_the_fastest_round_trip():
    sync = ClockSync()
    with pytest.raises(AppError, match="no clock-sync round trip"):
        sync.to_server(0.0)
    sync.add(10.0, 500.0, 10.2)   # slow round trip
    sync.add(11.0, 1499.0, 11.002)
    sync.add(12.0, 2000.0, 11.0)  # negative round trip: ignored
    assert sync.offset == pytest.approx(11.001 - 1.499)
    assert sync.to_server(2000.0) == pytest.approx(2.0 + 9.502)


def test_bad_server_arguments_are_refused():
    with pytest.raises(ValidationError, match="screens"):
        AppServer("ssvep")
    with pytest.raises(ValidationError, match="refresh_rate"):
        AppServer(SsvepScreens(), refresh_rate=0.0)
    with pytest.raises(ValidationError, match="on_command"):
        AppServer(SsvepScreens(), on_command="print")
    with pytest.raises(ValidationError, match="plant_rate"):
        AppServer(SsvepScreens(), plant_rate=0)
    for bad in ({"max_clients": 0}, {"max_message_bytes": 10}, {"hello_timeout": 0},
                {"controller_grace": float("nan")}, {"port": 70000}, {"host": 1},
                {"allowed_hosts": ["evil.example:80"]}, {"allowed_hosts": [3]}):
        with pytest.raises(ValidationError, match=next(iter(bad))):
            AppServer(SsvepScreens(), **bad)
    with AppServer(SsvepScreens(), markers=False) as server:
        with pytest.raises(AppError, match="could not listen"):
            AppServer(SsvepScreens(), markers=False, port=server.port).start()
