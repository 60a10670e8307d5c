"""Who may talk to the page server: a per-run token, and only this server's Host/Origin.

The page drives a robot next to a person, and a server on ``127.0.0.1`` is reachable by
every program on the machine and, through the person's browser, by every web page it
opens: a foreign page can point a WebSocket at ``ws://127.0.0.1:PORT``, and DNS rebinding
makes a foreign name (``evil.example``) resolve to ``127.0.0.1`` so that the browser treats
the server as that page's own origin. So, as Jupyter does:

- every run draws a random token (:func:`secrets.token_urlsafe`, 256 bits); the command
  prints the address with ``?token=...``; every HTTP request and the WebSocket handshake
  must carry it (query ``token``, header ``Authorization: token ...``/``Bearer ...``, or
  the cookie the page gets when it is opened from the token address), compared in
  constant time (:func:`hmac.compare_digest`);
- the ``Host`` header must name this server: its port, and ``localhost``, ``127.0.0.1``,
  ``[::1]``, the address it listens on or a name allowed explicitly (``allowed_hosts``);
  a rebound foreign name is refused whatever it resolves to;
- an ``Origin`` header (browsers send one on every WebSocket handshake and cross-origin
  request) must be ``http://`` + such a host and port; ``null`` (sandboxed frames,
  ``file://``) is refused. Programs that send no Origin are not browsers: the token is
  what they need.

:class:`Guard` holds these rules and checks plain header/query/cookie mappings, so it is
tested without a server.
"""

from __future__ import annotations

import hmac
import ipaddress
import secrets
from collections.abc import Iterable, Mapping

from ..errors import ValidationError

__all__ = ["Guard", "LOOPBACK_NAMES", "split_host", "new_token"]

#: Host names that reach this machine's loopback interface.
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "[::1]")
_WILDCARDS = ("", "0.0.0.0", "::", "[::]")


def new_token() -> str:
    """A fresh random token: 32 bytes, URL-safe base64 (43 characters)."""
    return secrets.token_urlsafe(32)


def _normal_name(name: str) -> str:
    """Lower-case host name; IPv6 literals in brackets (``::1`` -> ``[::1]``)."""
    name = name.strip().lower()
    if ":" in name and not name.startswith("["):
        try:
            return f"[{ipaddress.IPv6Address(name).compressed}]"
        except ValueError:
            return name
    if name.startswith("[") and name.endswith("]"):
        try:
            return f"[{ipaddress.IPv6Address(name[1:-1]).compressed}]"
        except ValueError:
            return name
    return name


def split_host(value: str, default_port: int = 80) -> tuple[str, int] | None:
    """``"name:port"`` / ``"[v6]:port"`` / ``"name"`` -> ``(name, port)``; None if malformed."""
    value = value.strip()
    if not value or any(c in value for c in "/@?#\\ \t"):
        return None
    if value.startswith("["):
        end = value.find("]")
        if end < 0:
            return None
        name, rest = value[:end + 1], value[end + 1:]
        if rest and not rest.startswith(":"):
            return None
        port_text = rest[1:] if rest else None
    else:
        name, sep, port_text = value.rpartition(":")
        if not sep:
            name, port_text = value, None
        elif ":" in name:  # a bare IPv6 address is not a Host header
            return None
    if port_text is None:
        port = default_port
    elif port_text.isascii() and port_text.isdigit() and len(port_text) <= 5:
        port = int(port_text)
    else:
        return None
    return _normal_name(name), port


class Guard:
    """The token, Host and Origin rules of one page server.

    Parameters
    ----------
    host : str
        The address the server listens on.
    port : int
        Its port (set :attr:`port` again once a port 0 is bound).
    allowed_hosts : iterable of str
        More host names or addresses the page may be reached by (a LAN name when the
        server listens on ``0.0.0.0``).
    token : str, optional
        Default: :func:`new_token`.
    """

    def __init__(self, host: str, port: int, allowed_hosts: Iterable[str] = (),
                 token: str | None = None):
        if not isinstance(host, str):
            raise ValidationError("host", "an address or host name to listen on", host)
        if isinstance(allowed_hosts, str):
            allowed_hosts = (allowed_hosts,)
        names = []
        for name in allowed_hosts:
            norm = _normal_name(name) if isinstance(name, str) else ""
            parsed = split_host(norm)
            if not norm or parsed is None or parsed[0] != norm:  # a name, no port
                raise ValidationError("allowed_hosts", "host names or addresses (no port)",
                                      name)
            names.append(norm)
        if token is None:
            token = new_token()
        if not (isinstance(token, str) and len(token) >= 16 and token.isascii()):
            raise ValidationError("token", "an ASCII string of at least 16 characters",
                                  "<hidden>")
        self.token = token
        self.port = int(port)
        own = _normal_name(host)
        self.names = frozenset([*LOOPBACK_NAMES, *names,
                                *([own] if own not in _WILDCARDS else [])])

    @property
    def cookie_name(self) -> str:
        """Cookies are not port-scoped: one name per port keeps two servers apart."""
        return f"bcicore-token-{self.port}"

    def token_ok(self, given: str | None) -> bool:
        """Whether ``given`` is the token (constant-time)."""
        if not isinstance(given, str) or not given:
            return False
        return hmac.compare_digest(given.encode("utf-8", "replace"), self.token.encode())

    def host_ok(self, value: str | None) -> bool:
        """Whether a ``Host`` header names this server."""
        parsed = split_host(value) if isinstance(value, str) else None
        return parsed is not None and parsed[0] in self.names and parsed[1] == self.port

    def origin_ok(self, value: str | None) -> bool:
        """Whether an ``Origin`` header is this page's (absent: not a browser, allowed)."""
        if value is None:
            return True
        scheme, sep, rest = value.partition("://")
        if scheme.lower() != "http" or not sep:
            return False
        return self.host_ok(rest)

    def tokens_in(self, query: Mapping[str, str], headers: Mapping[str, str],
                  cookies: Mapping[str, str]) -> list[str]:
        """The token candidates a request carries (query, Authorization, cookie)."""
        found = []
        if "token" in query:
            found.append(query["token"])
        auth = headers.get("Authorization", "")
        scheme, _, value = auth.partition(" ")
        if scheme.lower() in ("token", "bearer") and value:
            found.append(value.strip())
        if self.cookie_name in cookies:
            found.append(cookies[self.cookie_name])
        return found

    def refusal(self, headers: Mapping[str, str], query: Mapping[str, str],
                cookies: Mapping[str, str]) -> tuple[str, str] | None:
        """``(kind, reason)`` why a request is refused (kind: host, origin, token), or None."""
        host = headers.get("Host")
        if not self.host_ok(host):
            return ("host", f"Host {str(host)[:80]!r} is not this server's (only "
                            f"{', '.join(sorted(self.names))} on port {self.port})")
        if not self.origin_ok(headers.get("Origin")):
            return ("origin", f"Origin {str(headers.get('Origin'))[:80]!r} is not this "
                              "page's")
        if not any(self.token_ok(t) for t in self.tokens_in(query, headers, cookies)):
            return ("token", "no valid token: open the address the command printed (it "
                             "ends in ?token=...)")
        return None
