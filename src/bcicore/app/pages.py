"""The page server's HTTP side: every request checked, then the page, its files, /status.

:func:`http_app` builds the aiohttp application of an :class:`~.server.AppServer`: a
middleware refuses (HTTP 403, counted in ``server.refused``) any request whose Host,
Origin or token :class:`~.security.Guard` rejects, the WebSocket handshake included;
opening the token address sets the token cookie the page's later requests carry. The
page gets the token written into it for its WebSocket. ``/status`` gives counts only.
"""

from __future__ import annotations

import html
import logging
from importlib import resources
from typing import TYPE_CHECKING, Any

from aiohttp import web

if TYPE_CHECKING:
    from .server import AppServer

__all__ = ["http_app", "security_headers"]

logger = logging.getLogger("bcicore.app")

_STATIC = resources.files("bcicore.app") / "static"
_TYPES = {".js": "application/javascript", ".css": "text/css"}


def security_headers() -> dict[str, str]:
    """Headers of every response."""
    # cross-origin isolation gives the page 5 us timers instead of 100 us ones; the page
    # may not be framed (a foreign page could not capture its keys), loads and connects
    # only to itself, and sends no Referer (the token is in its address)
    return {"Cross-Origin-Opener-Policy": "same-origin",
            "Cross-Origin-Embedder-Policy": "require-corp",
            "Cache-Control": "no-store", "X-Content-Type-Options": "nosniff",
            "X-Frame-Options": "DENY", "Referrer-Policy": "no-referrer",
            "Content-Security-Policy": "default-src 'self'; connect-src 'self'; "
                                       "frame-ancestors 'none'; base-uri 'none'"}


def http_app(server: AppServer, websocket: Any) -> web.Application:
    """The aiohttp application of ``server``; ``websocket`` handles ``/ws``."""
    guard = server.guard

    @web.middleware
    async def check(request: web.Request, handler: Any) -> web.StreamResponse:
        """Host, Origin and token of every request (the WebSocket handshake included)."""
        refusal = guard.refusal(request.headers, request.query, request.cookies)
        if refusal is not None:
            kind, reason = refusal
            server.refused[kind] += 1
            logger.warning("refused %s %s from %s: %s", request.method, request.path,
                           request.remote, reason)
            return web.Response(status=403, text=f"bcicore: {reason}\n",
                                headers=security_headers())
        response = await handler(request)
        if request.path == "/" and guard.token_ok(request.query.get("token")):
            # the page's own requests (scripts, a reload without the token) carry this
            response.set_cookie(guard.cookie_name, guard.token, httponly=True,
                                samesite="Strict", path="/")
        return response

    async def index(request: web.Request) -> web.Response:
        page = (_STATIC / "index.html").read_text(encoding="utf-8")
        # the page's script opens its WebSocket with the token (the handshake is checked)
        page = page.replace("{{token}}", html.escape(guard.token, quote=True))
        return web.Response(text=page, content_type="text/html", headers=security_headers())

    async def static(request: web.Request) -> web.Response:
        name = request.match_info["name"]
        ext = name[name.rfind("."):] if "." in name else ""
        if "/" in name or "\\" in name or ext not in _TYPES:
            raise web.HTTPNotFound()
        path = _STATIC / name
        if not path.is_file():
            raise web.HTTPNotFound()
        return web.Response(text=path.read_text(encoding="utf-8"), content_type=_TYPES[ext],
                            headers=security_headers())

    async def status(request: web.Request) -> web.Response:
        # counts only: no tab id, no key (nothing here lets a client claim a role)
        return web.json_response({
            "paradigm": server.screens.paradigm, "clients": len(server.roles.tabs),
            "controller": server.roles.controller is not None,
            "refresh_rate": server.screens.refresh_rate, "frame_stats": server.frame_stats,
            "warnings": server.warnings, "markers": list(server.markers.stream_names),
            "refused": dict(server.refused)}, headers=security_headers())

    app = web.Application(middlewares=[check], client_max_size=4096)
    app.router.add_get("/", index)
    app.router.add_get("/ws", websocket)
    app.router.add_get("/static/{name}", static)
    app.router.add_get("/status", status)
    return app
