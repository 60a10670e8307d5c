"""Headless Chromium over the Chrome DevTools Protocol: load the page, read it, press keys.

Used by the tests, the benchmark and ``python -m bcicore.app --measure``: a real browser
renders the page with its own ``requestAnimationFrame`` clock, so frame logs, onsets and
update latencies are measured where they happen. The DevTools WebSocket is driven with
aiohttp's client (no browser download, no extra package): the system's Chromium is used
(``apt-get install -y chromium``), found through ``$BCICORE_CHROMIUM`` or the ``PATH``.
"""

from __future__ import annotations

import asyncio
import base64
import itertools
import json
import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import aiohttp

from .errors import AppError

__all__ = ["find_chromium", "Browser", "Page", "CHROMIUM_FLAGS"]

#: Flags for a quiet, reproducible headless browser (no network besides the page).
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-renderer-backgrounding", "--disable-background-timer-throttling",
    "--disable-backgrounding-occluded-windows", "--mute-audio", "--hide-scrollbars",
)


def find_chromium() -> str | None:
    """Path of a Chromium/Chrome executable, or None."""
    env = os.environ.get("BCICORE_CHROMIUM")
    if env:
        return env if Path(env).is_file() else None
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


_KEYS = {  # key -> (code, windowsVirtualKeyCode, text)
    "Enter": ("Enter", 13, "\r"), " ": ("Space", 32, " "), "ArrowUp": ("ArrowUp", 38, ""),
    "ArrowDown": ("ArrowDown", 40, ""), "ArrowLeft": ("ArrowLeft", 37, ""),
    "ArrowRight": ("ArrowRight", 39, ""),
}


class Page:
    """One browser tab: evaluate JavaScript, wait for a condition, screenshot, type."""

    def __init__(self, browser: Browser, target_id: str, ws: aiohttp.ClientWebSocketResponse):
        self.browser = browser
        self.target_id = target_id
        self._ws = ws
        self._ids = itertools.count(1)
        self._waiting: dict[int, asyncio.Future] = {}
        self._reader = asyncio.run_coroutine_threadsafe(self._read(), browser._loop)

    async def _read(self) -> None:
        async for msg in self._ws:
            if msg.type != aiohttp.WSMsgType.TEXT:
                continue
            data = json.loads(msg.data)
            fut = self._waiting.pop(data.get("id", -1), None)
            if fut is not None and not fut.done():
                fut.set_result(data)

    async def _call(self, method: str, params: dict[str, Any]) -> dict[str, Any]:
        i = next(self._ids)
        fut = asyncio.get_running_loop().create_future()
        self._waiting[i] = fut
        await self._ws.send_str(json.dumps({"id": i, "method": method, "params": params}))
        data = await fut
        if "error" in data:
            raise AppError(f"DevTools {method} failed: {data['error']}")
        return data.get("result", {})

    def call(self, method: str, timeout: float = 20.0, **params: Any) -> dict[str, Any]:
        """Send one DevTools command and return its result."""
        return self.browser._run(self._call(method, params), timeout)

    def evaluate(self, expression: str, timeout: float = 20.0) -> Any:
        """Value of a JavaScript expression in the page (JSON-serialisable)."""
        res = self.call("Runtime.evaluate", timeout=timeout, expression=expression,
                        returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in res:
            raise AppError(f"JavaScript error in {expression[:80]!r}: "
                           f"{res['exceptionDetails'].get('text')} "
                           f"{res['exceptionDetails'].get('exception', {}).get('description')}")
        return res.get("result", {}).get("value")

    def wait_for(self, expression: str, timeout: float = 10.0, poll: float = 0.02) -> Any:
        """Poll ``expression`` until it is truthy; returns its value."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                # a call may stall while a busy machine starts the tab's renderer: retry
                # until the deadline rather than spend it all on one call
                value = self.evaluate(expression,
                                      timeout=max(1.0, min(5.0, deadline - time.monotonic())))
            except AppError as exc:  # the page is still loading: no context to run in
                if "context" not in str(exc) or time.monotonic() > deadline:
                    raise
                value = None
            except TimeoutError:
                if time.monotonic() > deadline:
                    raise
                value = None
            if value:
                return value
            if time.monotonic() > deadline:
                raise AppError(f"timed out after {timeout} s waiting for {expression!r} "
                               f"(last value {value!r})")
            time.sleep(poll)

    def navigate(self, url: str) -> None:
        self.call("Page.navigate", url=url)

    def press(self, key: str) -> None:
        """Type one key (a character, ``"Enter"``, ``" "``, ``"ArrowUp"``...)."""
        code, vk, text = _KEYS.get(key, (f"Key{key.upper()}" if key.isalpha() else
                                         f"Digit{key}", ord(key.upper()[0]), key))
        self.call("Input.dispatchKeyEvent", type="keyDown", key=key, code=code, text=text,
                  windowsVirtualKeyCode=vk, nativeVirtualKeyCode=vk)
        self.call("Input.dispatchKeyEvent", type="keyUp", key=key, code=code,
                  windowsVirtualKeyCode=vk, nativeVirtualKeyCode=vk)

    def screenshot(self, path: str | os.PathLike) -> Path:
        """Save a PNG of the viewport."""
        res = self.call("Page.captureScreenshot", format="png")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(base64.b64decode(res["data"]))
        return path

    def close(self) -> None:
        try:
            self.browser._run(self._ws.close(), 5.0)
        finally:
            self.browser._http_get(f"/json/close/{self.target_id}")


class Browser:
    """A headless Chromium process with a fresh profile, driven over DevTools.

    Parameters
    ----------
    executable : str, optional
        Default: :func:`find_chromium`.
    width, height : int
        Viewport in CSS pixels.
    timeout : float
        Seconds to wait for the browser to come up.
    flags : tuple of str
        More command-line flags (after :data:`CHROMIUM_FLAGS`).
    """

    def __init__(self, executable: str | None = None, width: int = 1280, height: int = 800,
                 timeout: float = 30.0, flags: tuple[str, ...] = ()):
        found = executable or find_chromium()
        if found is None:
            raise AppError("no Chromium found: apt-get install -y chromium (or set "
                           "BCICORE_CHROMIUM to a Chrome/Chromium executable)")
        self.executable: str = found
        self.width, self.height = int(width), int(height)
        self.timeout = float(timeout)
        self.flags = tuple(flags)
        self._proc: subprocess.Popen | None = None
        self._profile: tempfile.TemporaryDirectory | None = None
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True,
                                        name="bcicore-cdp")
        self._session: aiohttp.ClientSession | None = None
        self._port = 0
        self.pages: list[Page] = []

    def _run(self, coro, timeout: float) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout)

    def start(self) -> Browser:
        self._profile = tempfile.TemporaryDirectory(prefix="bcicore-chromium-")
        args = [self.executable, *CHROMIUM_FLAGS, *self.flags,
                f"--user-data-dir={self._profile.name}",
                f"--window-size={self.width},{self.height}", "--remote-debugging-port=0",
                "about:blank"]
        # its own process group: close() stops the renderer and helper processes too,
        # which otherwise may still write into the profile while it is being removed
        self._proc = subprocess.Popen(args, stdin=subprocess.DEVNULL,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                      text=True, start_new_session=True)
        port_file = Path(self._profile.name) / "DevToolsActivePort"
        deadline = time.monotonic() + self.timeout
        while not (port_file.is_file() and port_file.read_text().strip()):
            if self._proc.poll() is not None:
                err = self._proc.stderr.read() if self._proc.stderr else ""
                raise AppError(f"Chromium exited with {self._proc.returncode}: {err[-500:]}")
            if time.monotonic() > deadline:
                self.close()
                raise AppError(f"Chromium did not open DevTools within {self.timeout} s")
            time.sleep(0.05)
        self._port = int(port_file.read_text().split()[0])
        # stderr is not read from here on: let it go nowhere rather than fill a pipe
        threading.Thread(target=self._drain, daemon=True).start()
        self._thread.start()

        async def _session() -> aiohttp.ClientSession:
            return aiohttp.ClientSession()

        self._session = self._run(_session(), 10.0)
        return self

    def _drain(self) -> None:
        if self._proc is not None and self._proc.stderr is not None:
            for _ in self._proc.stderr:
                pass

    def _http_get(self, path: str, method: str = "GET") -> Any:
        async def _get() -> Any:
            assert self._session is not None
            async with self._session.request(method, f"http://127.0.0.1:{self._port}{path}"
                                             ) as r:
                text = await r.text()
                try:
                    return json.loads(text)
                except json.JSONDecodeError:
                    return text

        return self._run(_get(), 20.0)

    def new_page(self, url: str = "about:blank") -> Page:
        """Open a tab (``url`` loaded) and attach to it."""
        target = self._http_get(f"/json/new?{url}", method="PUT")

        async def _attach() -> aiohttp.ClientWebSocketResponse:
            assert self._session is not None
            return await self._session.ws_connect(target["webSocketDebuggerUrl"],
                                                  max_msg_size=0)

        page = Page(self, target["id"], self._run(_attach(), 20.0))
        page.call("Emulation.setDeviceMetricsOverride", width=self.width, height=self.height,
                  deviceScaleFactor=1, mobile=False)
        page.call("Page.bringToFront")
        self.pages.append(page)
        return page

    def close(self) -> None:
        """Stop the browser and remove its profile (idempotent)."""
        if self._session is not None and self._loop.is_running():
            try:
                self._run(self._session.close(), 5.0)
            except Exception:  # closing anyway
                pass
            self._session = None
        if self._proc is not None:
            self._signal_group(15)  # SIGTERM to the browser and its helpers
            try:
                self._proc.wait(10)
            except subprocess.TimeoutExpired:
                self._signal_group(9)
                self._proc.wait(5)
            self._signal_group(9)  # helpers that outlived the main process
            self._proc = None
        if self._loop.is_running():
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(5)
        if self._profile is not None:
            self._remove_profile()

    def _signal_group(self, sig: int) -> None:
        assert self._proc is not None
        try:
            os.killpg(self._proc.pid, sig)
        except (ProcessLookupError, PermissionError):  # the group is gone already
            pass

    def _remove_profile(self) -> None:
        # a helper killed an instant ago may still be flushing a file: retry briefly
        assert self._profile is not None
        for attempt in range(20):
            try:
                self._profile.cleanup()
                break
            except OSError:
                time.sleep(0.05 * (attempt + 1))
        else:
            shutil.rmtree(self._profile.name, ignore_errors=True)
        self._profile = None

    def __enter__(self) -> Browser:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
