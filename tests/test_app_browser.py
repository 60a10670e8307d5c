"""The live page in a real browser: headless Chromium over the DevTools protocol.

Skipped when no Chromium is installed (``apt-get install -y chromium``). Every test runs
its own server and tab for a few seconds; one browser serves the module.
"""

from __future__ import annotations

import http.server
import logging
import threading
import time

import numpy as np
import pytest

pytest.importorskip("aiohttp", reason="the page server and the browser driver need the app "
                                     "extra (aiohttp)")

from bcicore.app import AppServer, P300Grid, SsvepScreens  # noqa: E402
from bcicore.app.browser import Browser, find_chromium  # noqa: E402
from bcicore.app.drive import feed  # noqa: E402
from bcicore.app.measure import check_frame_log, frame_intervals  # noqa: E402
from bcicore.app.plant import grid_actions  # noqa: E402
from bcicore.protocols import Decision  # noqa: E402


def _navigation():
    """bcicore_robot's navigation plant (ours: imported plainly once its third-party
    dependency, pymunk of the robot extra, is there)."""
    pytest.importorskip("pymunk", reason="the navigation plant needs the robot extra (pymunk)")
    from bcicore_robot.plants import navigation

    return navigation

pytestmark = pytest.mark.skipif(
    find_chromium() is None,
    reason="headless browser tests need Chromium: apt-get install -y chromium "
           "(or BCICORE_CHROMIUM=/path/to/chrome)")

READY = ("window.bcicoreApp && bcicoreApp.role === 'controller' && bcicoreApp.refreshRate "
         "&& bcicoreApp.frameLog().length > 2")


#: A foreign name the browser resolves to this machine: DNS rebinding, without a DNS server.
REBOUND = "rebound.example"


@pytest.fixture(scope="module")
def browser():
    with Browser(flags=(f"--host-resolver-rules=MAP {REBOUND} 127.0.0.1",)) as b:
        yield b


def _open(browser, server, ready=READY):
    page = browser.new_page(server.url)
    page.wait_for(ready, timeout=40)  # a limit, not a claim: a busy machine is slow
    return page


def _page_options(page):
    return page.evaluate("[...document.querySelectorAll('.tile .label')].map(e => e.textContent)")


@pytest.mark.parametrize("freqs", [(12.0, 15.0, 20.0), (13.0, 21.0, 17.0)])
def test_every_tiles_frames_are_the_stimuli_sequence(browser, freqs):
    screens = SsvepScreens(freqs=freqs)
    screens.menu.select(0)  # New | Existing | Back: three tiles
    with AppServer(screens, markers=False) as server:
        page = _open(browser, server)
        time.sleep(2.5)
        # one evaluate runs between two frames: the last log row is what is on screen
        log, css = page.evaluate(
            "[bcicoreApp.frameLog(), [...document.querySelectorAll('.tile .stim')]"
            ".map(e => getComputedStyle(e).backgroundColor)]")
        page.close()
    rate = screens.refresh_rate
    check = check_frame_log(log, freqs, rate)
    assert check["tiles"] == 3 and check["frames"] >= 60
    assert check["mismatched_luminance"] == 0 and check["mismatched_levels"] == 0
    assert check["contiguous"]
    assert log[0][1] == 0  # frame 0 is the screen's onset
    last_levels = log[-1][6:9]
    assert css == [f"rgb({v}, {v}, {v})" for v in last_levels]
    timing = frame_intervals(np.array([r[2] for r in log]), rate)
    print(f"{freqs}: {check['frames']} frames at {rate} Hz, dropped {timing['dropped']}, "
          f"doubled {timing['doubled']}, jitter p99 {timing['jitter_ms_p99']:.3f} ms")


def test_an_injected_decision_changes_the_menu_on_the_page(browser, tmp_path):
    nav = _navigation()
    plant = nav.HomePlant(nav.Room.study1())
    plant.apply("stop")
    screens = SsvepScreens(feedback=0.4)
    with AppServer(screens, plant=plant, markers=False) as server:
        page = _open(browser, server)
        assert _page_options(page) == ["Train", "Test"]
        server.on_decision(Decision(12.0, np.ones(3), 0.0, True))
        # feedback: the selected tile is highlighted, then the next screen flickers
        assert page.wait_for("(document.querySelector('.tile.selected .label') || {})"
                             ".textContent") == "Train"
        page.wait_for("bcicoreApp.screen.screen === 1 && bcicoreApp.frameLog().length && "
                      "bcicoreApp.frameLog().slice(-1)[0][0] === 1")
        assert _page_options(page) == list(screens.menu.options) == ["New", "Existing", "Back"]
        assert page.evaluate("document.getElementById('title').textContent") == \
            screens.menu.title
        server.on_decision(Decision(12.0, np.ones(3), 0.0, True))   # New: the robot walks
        page.wait_for("bcicoreApp.screen.state === 'navigate'")
        page.wait_for("bcicoreApp.plant && bcicoreApp.plant.walking === true")
        x0 = page.evaluate("bcicoreApp.plant.x")
        page.wait_for(f"bcicoreApp.plant.x > {x0} + 0.05", timeout=5)   # live top view
        shot = page.screenshot(tmp_path / "ssvep.png")
        page.close()
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 5000


def test_the_page_draws_the_nao_arm_while_it_gestures(browser, tmp_path):
    _navigation()
    pytest.importorskip("pinocchio", reason="the NAO arm needs the robot extra (pin)")
    from bcicore.interface.menu import Command
    from bcicore.live.session import load_world

    world = load_world("bcicore_robot.live_grid:LiveGrid", store=str(tmp_path / "g.db"))
    try:
        with AppServer(SsvepScreens(feedback=0.0), plant=world.plant, markers=False) \
                as server:
            page = _open(browser, server)
            page.wait_for("document.getElementById('arm-state').textContent === "
                          "'arm: at rest'")
            world.execute(Command("robot", {"label": "*WAVE"}))  # once the page is there
            text = page.wait_for("(document.getElementById('arm-state').textContent"
                                 ".match(/gesture \\*WAVE \\d+ %/) || [''])[0]")
            assert text.startswith("gesture *WAVE")
            assert page.evaluate("getComputedStyle(document.getElementById('armview'))"
                                 ".display") != "none"
            assert page.evaluate("bcicoreApp.plant.arm.front.length") == 7  # torso..hand
            # the drawn arm is the one the server sent: its pixels are not the background
            lit = page.evaluate("(() => { const c = document.getElementById('armview'); "
                                "const d = c.getContext('2d').getImageData(0, 0, c.width, "
                                "c.height).data; let n = 0; for (let i = 0; i < d.length; "
                                "i += 4) if ((d[i] > 200 && d[i + 1] > 100 && d[i + 2] < 80) "
                                "|| (d[i] < 80 && d[i + 1] > 120 && d[i + 2] > 200)) n++; "
                                "return n; })()")
            assert lit > 50  # the arm's orange (gesturing) or blue (if it just ended) links
            page.wait_for("document.getElementById('arm-state').textContent === "
                          "'arm: still, after *WAVE'", timeout=60)
            page.close()
    finally:
        world.close()


def test_the_page_works_with_the_keyboard_only(browser):
    screens = SsvepScreens(feedback=0.0)
    with AppServer(screens, markers=False) as server:
        page = _open(browser, server)
        for key, state in (("1", "train"), ("1", "navigate"), ("2", "navigate"),
                           ("3", "save")):
            before = page.evaluate("bcicoreApp.screen.screen")
            page.press(key)
            page.wait_for(f"bcicoreApp.screen.screen > {before}")
            assert screens.menu.state == state
            assert _page_options(page) == list(screens.menu.options)
        assert page.evaluate("document.getElementById('help').textContent").startswith("keys")
        page.press(" ")   # pause: no frame is drawn
        page.wait_for("bcicoreApp.screen.paused === true")
        n = page.evaluate("bcicoreApp.frameLog().length")
        time.sleep(0.3)
        assert page.evaluate("bcicoreApp.frameLog().length") == n
        page.press(" ")   # resume: a new onset, frame 0 again
        page.wait_for(f"bcicoreApp.frameLog().length > {n} + 5")
        assert page.evaluate(f"bcicoreApp.frameLog()[{n}][1]") == 0
        page.close()


def test_a_second_tab_is_a_read_only_view(browser):
    screens = SsvepScreens(feedback=0.0)
    with AppServer(screens, markers=False) as server:
        a = _open(browser, server)
        b = browser.new_page(server.url)
        assert b.wait_for("window.bcicoreApp && bcicoreApp.role") == "viewer"
        assert "read-only" in b.wait_for("document.getElementById('banner').textContent")
        b.press("1")
        time.sleep(0.3)
        assert screens.menu.state == "top"
        a.press("1")
        b.wait_for("bcicoreApp.screen && bcicoreApp.screen.state === 'train'")
        assert _page_options(b) == ["New", "Existing", "Back"]
        assert b.evaluate("bcicoreApp.frameLog().length") == 0   # the viewer draws no flicker
        assert sorted(c["role"] for c in server.clients()) == ["controller", "viewer"]
        b.close()
        a.close()


def test_a_closed_websocket_reconnects_and_the_flicker_goes_on(browser):
    screens = SsvepScreens()
    with AppServer(screens, markers=False) as server:
        page = _open(browser, server)
        k0 = page.evaluate("bcicoreApp.frameLog().slice(-1)[0][1]")
        server.drop_connections()
        page.wait_for("bcicoreApp.connections >= 2 && bcicoreApp.connected", timeout=5)
        assert page.evaluate("bcicoreApp.role") == "controller"
        time.sleep(0.3)
        log = page.evaluate("bcicoreApp.frameLog()")
        ks = [r[1] for r in log if r[0] == 0]
        assert ks[-1] > k0 and np.all(np.diff(ks) == 1)  # same screen, frames counted on
        server.on_decision(Decision(12.0, np.ones(3), 0.0, True))
        page.wait_for("bcicoreApp.screen.state === 'train'")
        page.close()


def test_an_unrenderable_frequency_is_reported_on_the_page_and_in_the_log(browser, caplog):
    screens = SsvepScreens(freqs=(5.0, 7.0, 20.0))
    screens.menu.select(0)
    with caplog.at_level(logging.WARNING, logger="bcicore.app"):
        with AppServer(screens, markers=False, refresh_rate=30.0) as server:
            page = _open(browser, server)
            warnings = page.wait_for("[...document.querySelectorAll('#warnings li')]"
                                     ".map(e => e.textContent)")
            tile = page.evaluate("document.querySelectorAll('.tile')[2].className")
            page.close()
    assert any("20 Hz cannot be rendered at 30 Hz" in w
               and "nearest renderable frequency 10 Hz" in w for w in warnings)
    assert "unrenderable" in tile
    assert any("nearest renderable frequency 10 Hz" in r.getMessage() for r in caplog.records)
    assert server.warnings == [w for w in warnings]


def test_p300_flashes_follow_the_schedule_and_their_onsets_are_markers(browser, tmp_path):
    nav = _navigation()
    plant = nav.HomePlant(nav.Room.study2())
    grid = P300Grid(random_state=3, n_repetitions=1, decision_timeout=30.0,
                    actions=grid_actions(plant))
    with AppServer(grid, plant=plant, marker_name="bcicore-test-p300") as server:
        page = _open(browser, server, ready="window.bcicoreApp && bcicoreApp.role && "
                                            "bcicoreApp.flashLog.length > 0")
        codes = grid.schedule.codes.tolist()
        n = len(codes) * 12
        page.wait_for(f"bcicoreApp.flashLog.filter(r => r[0] === 1).length >= {n}")
        log = [r for r in page.evaluate("bcicoreApp.flashLog") if r[0] == 1][:n]
        time.sleep(0.2)
        h0 = plant.desired_heading
        server.on_decision(Decision("@TRHT", np.ones(16), 0.0, True))
        assert page.wait_for("document.querySelector('.cell.decoded') && "
                             "document.querySelector('.cell.decoded').textContent") == "@TRHT"
        text = page.evaluate("document.getElementById('decision').textContent")
        shot = page.screenshot(tmp_path / "p300.png")
        page.close()
    # frame k shows code[k // 12] for 6 frames, then nothing for 6
    want = [codes[fk // 12] if fk % 12 < 6 else 0 for fk in range(n)]
    assert [r[1] for r in log] == list(range(n)) and [r[3] for r in log] == want
    onsets = [(t, e) for t, e in server.markers.pushed if e["kind"] == "flash"]
    assert [e["code"] for _, e in onsets] == codes
    # Every marker is the page's frame time mapped through the clock offset known when it
    # was published; that estimate is within the marker's stated error (half the round
    # trip it comes from) of the true offset, one constant, since the page's clock and the
    # server's are both the machine's monotonic clock. So one offset lies within every
    # marker's error (the intervals intersect), and marker spacing equals frame spacing
    # within the two markers' errors. This holds however slow the round trips are (a busy
    # machine); how small the errors are is benchmarks/test_bench_app.py's claim.
    frame_t = np.array([r[2] for r in log if r[1] % 12 == 0]) / 1000.0
    marker_t = np.array([t for t, _ in onsets])
    # + 20 us: the stated error is rounded to 1 us, the page's clock to 5 us
    error = np.array([e["clock_error_ms"] for _, e in onsets]) / 1000.0 + 2e-5
    offset = marker_t - frame_t
    assert frame_t.size == marker_t.size == len(codes)
    assert np.max(offset - error) <= np.min(offset + error)
    assert np.all(np.abs(np.diff(marker_t) - np.diff(frame_t)) <= error[1:] + error[:-1])
    assert "turn right on the spot" in text  # the robot vocabulary's wording
    assert plant.desired_heading == pytest.approx(h0 - plant.turn_angle)
    assert shot.stat().st_size > 5000


def test_an_early_p300_decision_stops_its_schedules_flashes_on_the_page(browser):
    nav = _navigation()
    plant = nav.HomePlant(nav.Room.study2())
    # 3 repetitions of 8 codes, 0.2 s each: 4.8 s of flashes; decided after about one
    grid = P300Grid(random_state=3, n_repetitions=3, decision_timeout=30.0, feedback=2.0,
                    actions=grid_actions(plant))
    state = ("[bcicoreApp.flashLog.filter(r => r[0] === 1).length, "
             "document.querySelectorAll('.cell.flash').length, "
             "bcicoreApp.flashLog.some(r => r[0] === 2)]")
    with AppServer(grid, plant=plant, marker_name="bcicore-test-p300-stop") as server:
        page = _open(browser, server, ready="window.bcicoreApp && bcicoreApp.role && "
                                            "bcicoreApp.flashLog.length > 0")
        n_full = len(grid.schedule.codes)
        page.wait_for("bcicoreApp.flashLog.filter(r => r[0] === 1 && r[3]).length >= 6 * 6")
        server.on_decision(Decision("@TRHT", np.ones(16), 0.0, True))
        # schedule 1 has stopped once its frames stop coming (0.3 s without one, inside
        # the decoded cell's 2-s feedback); what the page shows then
        seen = [page.evaluate(state)]
        end = time.monotonic() + 20.0  # a limit for a busy machine, not a claim
        while len(seen) < 7 or seen[-1][0] != seen[-7][0]:
            assert time.monotonic() < end, "schedule 1 never stopped"
            time.sleep(0.05)
            seen.append(page.evaluate(state))
        _, lit, next_started = seen[-1]
        page.wait_for("bcicoreApp.flashLog.some(r => r[0] === 2)")  # the next schedule
        log = page.evaluate("bcicoreApp.flashLog")
        page.close()
    first = [r for r in log if r[0] == 1]
    onsets = [e for _, e in server.markers.pushed if e["kind"] == "flash" and e["id"] == 1]
    assert n_full == 24 and 6 <= len(onsets) < n_full - 4  # stopped, not played to its end
    assert not next_started and lit == 0  # none of its cells left lit in the feedback
    # the next selection's flashes begin after the feedback, not after the rest of the
    # schedule
    gap_s = (next(r[2] for r in log if r[0] == 2) - first[-1][2]) / 1000.0
    assert 1.9 <= gap_s < 2.0 + 0.2 * (n_full - len(onsets))


class _ArraySource:
    """An in-process Source: a recording in chunks, paced ``speed`` x real time."""

    def __init__(self, data, sfreq, chunk=32, speed=8.0):
        self.data, self.sfreq, self.chunk, self.speed = data, float(sfreq), chunk, speed
        self.ch_names = [f"ch{i}" for i in range(data.shape[0])]
        self._i = 0

    def read(self, timeout=None):
        i = self._i
        self._i += self.chunk
        time.sleep(self.chunk / self.sfreq / self.speed)
        return self.data[:, i:i + self.chunk], (np.arange(i, i + self.chunk) / self.sfreq)

    def close(self):
        pass


def _drive_from_stream(browser, data, sfreq, freqs):
    from bcicore.ssvep.welch import WelchSSVEP

    screens = SsvepScreens(freqs=freqs, feedback=0.0)
    decisions = []

    def on_decision(d):
        decisions.append(d)
        server.on_decision(d)

    with AppServer(screens, markers=False) as server:
        page = _open(browser, server)
        n = feed(_ArraySource(data, sfreq), WelchSSVEP(sfreq=sfreq, freqs=freqs),
                 on_decision, duration=data.shape[1] / sfreq - 0.2)
        time.sleep(0.5)
        screen = page.wait_for(f"bcicoreApp.screen.screen === {screens.screen} && "
                               "bcicoreApp.screen")
        page.close()
    # the same decisions through a fresh menu, offline: the page saw every selection
    offline = SsvepScreens(freqs=freqs)
    for d in decisions:
        offline.decision(d)
    assert n == len(decisions) > 10
    assert screens.screen == offline.screen > 0
    assert screen["state"] == offline.menu.state and screen["options"] == list(
        offline.menu.options)


def test_a_replayed_ssvep_exo_stream_drives_the_page(browser, ssvep_exo_path):
    from bcicore.io.datasets import load_ssvep_exo

    session = load_ssvep_exo(1, path=ssvep_exo_path)[0]
    start = int(session.onsets[session.freqs > 0][0])  # from the first flicker trial on
    data = session.data[:, start:start + int(16 * session.sfreq)]
    _drive_from_stream(browser, data, session.sfreq, (13.0, 21.0, 17.0))


def test_a_synthetic_stream_drives_the_page(browser):
    from bcicore.simulate.ssvep import ssvep_eeg

    data = np.concatenate([ssvep_eeg(f, 5.0, random_state=i)
                           for i, f in enumerate((13.0, 17.0, 21.0))], axis=1)
    _drive_from_stream(browser, data, 256.0, (13.0, 21.0, 17.0))


class _ForeignSite:
    """Another origin on this machine (any web page the person's browser opens): it knows
    the token (the worst case: leaked) and tries the WebSocket and /status with it."""

    def __init__(self, target):
        script = (
            "window.results = {};"
            f"const ws = new WebSocket('{target.ws_url}');"
            "ws.onopen = () => { results.ws = 'open'; ws.send(JSON.stringify("
            "{type: 'hello', tab: 'evil', refresh_measured: 60})); };"
            "ws.onclose = (e) => { results.ws = results.ws || 'closed ' + e.code; };"
            f"fetch('{target.base_url}status?token={target.token}')"
            ".then(r => { results.fetch = 'status ' + r.status; })"
            ".catch(e => { results.fetch = 'failed'; });")
        body = f"<!doctype html><title>foreign</title><script>{script}</script>".encode()

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):  # noqa: N802 - http.server's name
                self.send_response(200)
                self.send_header("Content-Type", "text/html")
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args):
                pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


def test_a_foreign_page_in_the_browser_gets_nothing_even_with_the_token(browser):
    screens = SsvepScreens(feedback=0.0)
    with AppServer(screens, markers=False) as server:
        site = _ForeignSite(server)
        try:
            evil = browser.new_page(site.url)
            results = evil.wait_for("window.results && results.ws && results.fetch && "
                                    "results", timeout=20)
            evil.close()
        finally:
            site.close()
        assert results["ws"].startswith("closed") and results["fetch"] in ("failed",
                                                                           "status 403")
        assert server.refused["origin"] >= 2 and server.clients() == []
        page = _open(browser, server)   # the person's own tab: controls as before
        page.press("1")
        page.wait_for("bcicoreApp.screen.state === 'train'")
        page.close()


def test_a_rebound_name_is_refused_and_the_page_stays_usable(browser):
    """DNS rebinding: a foreign name resolving to 127.0.0.1 makes the server the foreign
    page's own origin; its Host header still names the foreign name."""
    screens = SsvepScreens(feedback=0.0)
    with AppServer(screens, markers=False) as server:
        rebound = server.url.replace("127.0.0.1", REBOUND)
        page = browser.new_page(rebound)
        text = page.wait_for("document.body && document.body.innerText", timeout=20)
        assert "is not this server's" in text and server.token not in text
        assert page.evaluate("typeof window.bcicoreApp") == "undefined"
        # the rebound page's own script: same origin for the browser, refused by the Host
        page.evaluate(f"window.r = null; const w = new WebSocket('{server.ws_url}'"
                      f".replace('127.0.0.1', '{REBOUND}')); w.onopen = () => r = 'open';"
                      "w.onclose = (e) => r = r || 'closed'; true")
        assert page.wait_for("window.r", timeout=10) == "closed"
        page.close()
        assert server.refused["host"] >= 2 and server.clients() == []
        own = _open(browser, server)
        own.press("1")
        own.wait_for("bcicoreApp.screen.state === 'train'")
        assert own.evaluate("location.search") == ""  # the token left the address bar
        own.close()


def test_a_reloaded_page_gets_in_with_its_cookie_and_keeps_control(browser):
    screens = SsvepScreens(feedback=0.0)
    # a grace that outlasts a reload on a busy machine (it measures 90 frames first)
    with AppServer(screens, markers=False, controller_grace=60.0) as server:
        page = _open(browser, server)
        viewer = browser.new_page(server.url)
        assert viewer.wait_for("window.bcicoreApp && bcicoreApp.role") == "viewer"
        page.call("Page.bringToFront")  # a hidden tab draws no frames: it would not connect
        page.call("Page.reload")   # the address has no token any more: the cookie lets in
        page.wait_for(READY, timeout=40)
        assert page.evaluate("bcicoreApp.role") == "controller"  # its resume key
        assert viewer.evaluate("bcicoreApp.role") == "viewer"
        page.press("1")
        page.wait_for("bcicoreApp.screen.state === 'train'")
        viewer.close()
        page.close()
