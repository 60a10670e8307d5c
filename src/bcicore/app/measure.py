"""Measure the page in a real (headless) browser: frame log, jitter, drops, latency.

The numbers of ``docs/app.md`` come from :func:`measure` (``python -m bcicore.app
--measure --json docs/results/app.json``):

- **SSVEP frame log**: the page runs the seed's three tiles (12, 15, 20 Hz: frame
  counting) or any frequencies for ``duration`` seconds; every logged frame's luminance
  and grey level are compared with :func:`bcicore.interface.stimuli.flicker` at the
  refresh rate the page measured, and frame intervals give the jitter (p50/p99 of
  ``|interval - 1/R|``), dropped frames (intervals > 1.5 periods, counted as the
  frames missed) and doubled ones (< 0.5 period).
- **P300 flashes**: one schedule played; every flash onset must sit at its planned
  frame.
- **Decision -> page update**: ``n_decisions`` decisions injected from another thread
  through :meth:`AppServer.on_decision`; the delay to the page's DOM update and to the
  next frame (painted), on the server's clock through the page's clock sync.
"""

from __future__ import annotations

import json
import os
import platform
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..interface.stimuli import flicker
from ..protocols import Decision
from .browser import Browser
from .plant import grid_actions
from .plant_factory import make_plant
from .screens import P300Grid, SsvepScreens
from .server import AppServer
from .stimulus import encode_levels

__all__ = ["check_frame_log", "frame_intervals", "measure_ssvep", "measure_latency",
           "measure_p300", "measure_marker_clock", "screenshots", "measure"]


def check_frame_log(log: list[list[Any]], freqs: tuple[float, ...], refresh_rate: float,
                    method: str = "auto", gamma: str | float = "srgb") -> dict[str, Any]:
    """Compare a page's SSVEP frame log with :mod:`bcicore.interface.stimuli`.

    ``log`` rows are ``[screen, k, t_ms, lum_0..lum_{n-1}, level_0..level_{n-1}]`` (the
    page's ``bcicoreApp.frameLog()``). Returns counts of frames checked and mismatches
    (luminance beyond 1e-9, grey level different), and whether the frame index ``k`` of
    each screen runs 0, 1, 2, ... without a gap.
    """
    rows = [r for r in log if r]
    n_tiles = (len(rows[0]) - 3) // 2 if rows else 0
    mismatched_lum = mismatched_level = 0
    contiguous = True
    by_screen: dict[int, list[list[Any]]] = {}
    for r in rows:
        by_screen.setdefault(int(r[0]), []).append(r)
    for screen_rows in by_screen.values():
        ks = np.array([r[1] for r in screen_rows], dtype=np.int64)
        contiguous &= bool(np.all(np.diff(ks) == 1))
        for i in range(n_tiles):
            lum = np.array([np.nan if r[3 + i] is None else r[3 + i] for r in screen_rows])
            lev = np.array([-1 if r[3 + n_tiles + i] is None else r[3 + n_tiles + i]
                            for r in screen_rows])
            want = flicker(freqs[i], int(ks.max()) + 1, refresh_rate, method)[ks]
            mismatched_lum += int(np.sum(~(np.abs(lum - want) <= 1e-9)))
            mismatched_level += int(np.sum(lev != encode_levels(want, gamma)))
    return {"frames": len(rows), "tiles": n_tiles, "mismatched_luminance": mismatched_lum,
            "mismatched_levels": mismatched_level, "contiguous": contiguous}


def frame_intervals(times_ms: np.ndarray, refresh_rate: float) -> dict[str, Any]:
    """Jitter, dropped and doubled frames from the frame times of a run (ms)."""
    dt = np.diff(np.asarray(times_ms, dtype=float))
    period = 1000.0 / refresh_rate
    jitter = np.abs(dt - period)
    dropped = int(np.sum(np.where(dt > 1.5 * period, np.rint(dt / period) - 1, 0)))
    return {
        "intervals": int(dt.size),
        "interval_ms_p50": float(np.percentile(dt, 50)),
        "interval_ms_p99": float(np.percentile(dt, 99)),
        "jitter_ms_p50": float(np.percentile(jitter, 50)),
        "jitter_ms_p99": float(np.percentile(jitter, 99)),
        "dropped": dropped,
        "doubled": int(np.sum(dt < 0.5 * period)),
        "dropped_ratio": dropped / max(1, dt.size + dropped),
    }


def _open(browser: Browser, server: AppServer):
    page = browser.new_page(server.url)
    page.wait_for("window.bcicoreApp && bcicoreApp.role === 'controller' && "
                  "bcicoreApp.refreshRate", timeout=20)
    return page


def measure_ssvep(browser: Browser, freqs=(12.0, 15.0, 20.0), duration: float = 10.0,
                  screenshot: str | Path | None = None, plant: Any = None) -> dict[str, Any]:
    """Run one SSVEP screen for ``duration`` s; the frame log checked, intervals measured."""
    screens = SsvepScreens(freqs=freqs, feedback=0.0)
    screens.menu.select(0)  # "Train": the three-option screen New | Existing | Back
    with AppServer(screens, plant=plant, markers=False) as server:
        page = _open(browser, server)
        page.wait_for("bcicoreApp.frameLog().length > 0")
        page.evaluate("bcicoreApp.clearLog(), true")
        page.evaluate("bcicoreApp.stats.dropped = 0, bcicoreApp.stats.doubled = 0, true")
        time.sleep(duration)
        log = page.evaluate("bcicoreApp.frameLog()")
        measured = page.evaluate("bcicoreApp.refreshMeasured")
        if screenshot is not None:
            page.screenshot(screenshot)
        page.close()
    rate = float(screens.refresh_rate or 60.0)
    result = check_frame_log(log, tuple(freqs), rate)
    result.update(frame_intervals(np.array([r[2] for r in log]), rate))
    result.update({"duration_s": duration, "refresh_measured_hz": measured,
                   "refresh_rate_hz": rate, "freqs": list(freqs)})
    return result


def measure_latency(browser: Browser, n_decisions: int = 300, period: float = 0.05,
                    freqs=(12.0, 15.0, 20.0), n_warmup: int = 20) -> dict[str, Any]:
    """Inject decisions from another thread; delay until the page updated and painted."""
    screens = SsvepScreens(freqs=freqs, feedback=0.0)
    with AppServer(screens, markers=False) as server:
        page = _open(browser, server)
        page.wait_for("bcicoreApp.frameLog().length > 10")
        time.sleep(1.5)  # a few clock-sync round trips
        for _ in range(n_warmup):  # the page's first updates run cold (JIT, layout)
            server.on_decision(Decision(freqs[0], np.ones(len(freqs)), 0.0, True))
            time.sleep(period)
        time.sleep(0.2)
        server.latencies.clear()

        def inject() -> None:
            # option 0 all the way: Train -> New -> Left, Left, ... (the steering screen
            # keeps its options, so every decision is one page update)
            for _ in range(n_decisions):
                server.on_decision(Decision(freqs[0], np.ones(len(freqs)), 0.0, True))
                time.sleep(period)

        t = threading.Thread(target=inject)
        t.start()
        t.join()
        deadline = time.monotonic() + 5
        while len(server.latencies) < n_decisions and time.monotonic() < deadline:
            time.sleep(0.05)
        page.close()
        rows = list(server.latencies)
    server_ms = np.array([r["server_ms"] for r in rows])
    applied = np.array([r["applied_ms"] for r in rows if "applied_ms" in r])
    painted = np.array([r["painted_ms"] for r in rows if "painted_ms" in r])
    return {
        "decisions": n_decisions, "updates": len(rows),
        "server_ms_p50": float(np.percentile(server_ms, 50)),
        "server_ms_p99": float(np.percentile(server_ms, 99)),
        "applied_ms_p50": float(np.percentile(applied, 50)),
        "applied_ms_p99": float(np.percentile(applied, 99)),
        "painted_ms_p50": float(np.percentile(painted, 50)),
        "painted_ms_p99": float(np.percentile(painted, 99)),
        "painted_ms_max": float(painted.max()),
    }


def measure_p300(browser: Browser, screenshot: str | Path | None = None,
                 plant: Any = None) -> dict[str, Any]:
    """Play one flash schedule; compare every onset frame with the plan."""
    grid = P300Grid(random_state=0, decision_timeout=30.0)
    with AppServer(grid, plant=plant) as server:
        page = _open(browser, server)
        page.wait_for("bcicoreApp.flashLog.length > 0", timeout=10)
        first = page.evaluate("bcicoreApp.flashLog[0][0]")
        n_flashes = len(grid.schedule.codes) if grid.schedule is not None else 0
        page.wait_for(f"bcicoreApp.flashLog.filter(r => r[0] === {first}).length >= "
                      f"{n_flashes * 12}", timeout=20)
        log = [r for r in page.evaluate("bcicoreApp.flashLog") if r[0] == first]
        onsets = [e for _, e in list(server.markers.pushed)
                  if e.get("kind") == "flash" and e.get("id") == first]
        if screenshot is not None:
            server.on_selection("@LEFT")
            page.wait_for("document.querySelector('.cell.decoded') !== null")
            page.screenshot(screenshot)
        page.close()
        plan = server.screens  # P300Grid
        rate = float(plan.refresh_rate or 60.0)
    assert grid.schedule is not None
    soa = int(round(0.2 * rate))
    on = int(round(0.1 * rate))
    codes = grid.schedule.codes
    wrong = sum(int(code != (codes[fk // soa] if fk % soa < on else 0))
                for fk, code in ((r[1], r[3]) for r in log))
    return {"flashes": n_flashes, "frames": len(log), "frames_wrong": wrong,
            "onsets_published": len(onsets),
            **{f"flash_{k}": v for k, v in frame_intervals(
                np.array([r[2] for r in log]), rate).items() if k in ("dropped", "doubled")}}


def measure_marker_clock(browser: Browser, n_flashes: int = 48) -> dict[str, Any]:
    """Play P300 schedules back to back; the clock error each published flash states.

    A marker's stated error is half the round trip its page-to-server clock offset comes
    from (the fastest of the last 20 pings), a bound on how far its timestamp can be from
    the frame's true time on the LSL clock.
    """
    grid = P300Grid(random_state=0, decision_timeout=0.0, feedback=0.0)
    with AppServer(grid) as server:
        page = _open(browser, server)
        deadline = time.monotonic() + 60 + n_flashes * 0.5
        errors: list[float] = []
        while time.monotonic() < deadline:
            errors = [e["clock_error_ms"] for _, e in list(server.markers.pushed)
                      if e.get("kind") == "flash"]
            if len(errors) >= n_flashes:
                break
            time.sleep(0.1)
        page.close()
    err = np.array(errors[:n_flashes], dtype=float)
    if err.size == 0:
        return {"flashes": 0}
    return {"flashes": int(err.size), "clock_error_ms_p50": float(np.median(err)),
            "clock_error_ms_p90": float(np.percentile(err, 90)),
            "clock_error_ms_max": float(err.max())}


def screenshots(browser: Browser, images: str | Path) -> list[Path]:
    """PNGs of both modes with the robot in view (needs ``bcicore[robot]`` for the room)."""

    images = Path(images)
    out = []
    screens = SsvepScreens(feedback=0.0)
    plant = make_plant("home", {"room": "study1"})
    with AppServer(screens, plant=plant, markers=False) as server:
        page = _open(browser, server)
        for _ in range(2):  # Train, New: the robot walks; the steering screen flickers
            server.on_selection(0)
            time.sleep(0.2)
        server.on_selection(0)  # Left, highlighted
        time.sleep(2.5)
        out.append(page.screenshot(images / "app_ssvep.png"))
        viewer = browser.new_page(server.url)
        viewer.wait_for("window.bcicoreApp && bcicoreApp.role === 'viewer' && "
                        "bcicoreApp.screen")
        time.sleep(0.5)
        out.append(viewer.screenshot(images / "app_ssvep_viewer.png"))
        viewer.close()
        page.close()
    plant = make_plant("home", {"room": "study2"})
    grid = P300Grid(random_state=0, decision_timeout=30.0, actions=grid_actions(plant))
    with AppServer(grid, plant=plant, markers=False) as server:
        page = _open(browser, server)
        page.wait_for("bcicoreApp.flashLog.length > 30")
        server.on_selection("@LEFT")
        page.wait_for("document.querySelector('.cell.decoded') !== null")
        page.wait_for("document.querySelector('.cell.flash') !== null")
        out.append(page.screenshot(images / "app_p300.png"))
        page.close()
    return out


def measure(json_path: str | Path | None = None, duration: float = 10.0,
            n_decisions: int = 300, images: str | Path | None = None) -> dict[str, Any]:
    """All figures of docs/app.md; written to ``json_path`` when given."""
    with Browser() as browser:
        version = browser.executable
        if images is not None:
            screenshots(browser, images)
        load = [os.getloadavg()[0]]
        ssvep = measure_ssvep(browser, duration=duration)
        exo = measure_ssvep(browser, freqs=(13.0, 21.0, 17.0), duration=duration)
        load.append(os.getloadavg()[0])
        latency = measure_latency(browser, n_decisions=n_decisions)
        load.append(os.getloadavg()[0])
        p300 = measure_p300(browser)
    result = {
        "command": "python -m bcicore.app --measure --json docs/results/app.json "
                   "--images docs/images",
        "browser": "headless Chromium (" + str(version) + ")",
        "machine": platform.platform(),
        "cpus": os.cpu_count(),
        # 1-minute load average before/between/after the runs: a shared machine's other
        # processes take CPU from the browser, which shows in the tails
        "load_average": [round(v, 2) for v in load + [os.getloadavg()[0]]],
        "ssvep_seed": ssvep, "ssvep_exo": exo, "latency": latency, "p300": p300,
    }
    if json_path is not None:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(result, indent=2) + "\n")
    return result
