"""Who controls the page: one controller at most, a lease that only its own tab can take.

The controller's refresh rate sets the stimuli, its frames are the onsets published as
markers and its keys drive the menu (and so the robot): the role must belong to the
person in front of the screen. :class:`Roles` is that rule as a state machine without
I/O (the server does the sending):

- while a controller is connected, every new tab is a viewer, whatever its hello says;
- the controller gets a fresh random *resume key* (never shown to anyone else: not in
  ``/status``, not to viewers); when its socket closes it keeps the role for ``grace``
  seconds for the tab that presents that key, and a tab already connected with that key
  (it reconnected before its old socket was seen closing) takes it at once;
- after the grace, the oldest viewer is promoted (with a new key).
"""

from __future__ import annotations

import hmac
from dataclasses import dataclass, field
from typing import Any

from .markers import ClockSync, clock
from .security import new_token

__all__ = ["Client", "Roles"]


@dataclass(eq=False)
class Client:
    """One page's WebSocket and what the server knows about it."""

    ws: Any
    tab: str = ""
    role: str | None = None  # None until its hello is accepted; then viewer/controller
    resume: str | None = None  # the resume key its hello presented
    refresh_measured: float | None = None
    sync: ClockSync = field(default_factory=ClockSync)
    pings: dict[int, float] = field(default_factory=dict)
    last_ping: float = 0.0
    early_onsets: list[dict[str, Any]] = field(default_factory=list)
    connected_at: float = field(default_factory=clock)
    focused: bool = True  # visible and focused, as its last "focus" message said


class Roles:
    """The tabs that said hello, and the controller's lease.

    Parameters
    ----------
    grace : float
        Seconds a disconnected controller's lease lasts.
    """

    def __init__(self, grace: float):
        self.grace = float(grace)
        self.tabs: list[Client] = []
        self._key: str | None = None      # resume key of the current or last controller
        self._left: float | None = None   # when that controller's socket closed

    @property
    def controller(self) -> Client | None:
        return next((c for c in self.tabs if c.role == "controller"), None)

    @property
    def key(self) -> str | None:
        """The current lease's resume key (for the controller's welcome only)."""
        return self._key

    def key_ok(self, resume: str | None) -> bool:
        """Whether ``resume`` is the lease's key (constant-time)."""
        if self._key is None or not isinstance(resume, str):
            return False
        return hmac.compare_digest(resume.encode("utf-8", "replace"), self._key.encode())

    def may_control(self, resume: str | None, now: float | None = None) -> bool:
        """Whether a new tab presenting ``resume`` becomes the controller."""
        if self.controller is not None:
            return False  # never a second controller
        if self._key is None:
            return True  # nobody has controlled yet
        if self.key_ok(resume):
            return True  # the controller's own tab, reconnecting
        return self.lease_over(now)

    def lease_over(self, now: float | None = None) -> bool:
        now = clock() if now is None else now
        return self._left is not None and now - self._left > self.grace

    def admit(self, client: Client) -> None:
        """Add ``client`` as a viewer."""
        client.role = "viewer"
        if client not in self.tabs:
            self.tabs.append(client)

    def crown(self, client: Client) -> str:
        """Make ``client`` the controller (the only one); returns its new resume key."""
        if self.controller not in (None, client):
            raise AssertionError("a controller is connected: nobody else is crowned")
        self.admit(client)
        client.role = "controller"
        self._key, self._left = new_token(), None
        return self._key

    def leave(self, client: Client, now: float | None = None) -> Client | None:
        """``client``'s socket closed; returns a tab to crown now (its key holder), if any."""
        if client in self.tabs:
            self.tabs.remove(client)
        was_controller = client.role == "controller"
        client.role = None
        if not was_controller:
            return None
        self._left = clock() if now is None else now
        return next((c for c in self.tabs if self.key_ok(c.resume)), None)

    def successor(self, now: float | None = None) -> Client | None:
        """After the grace, with no controller: the oldest viewer (to crown)."""
        if self.controller is not None or not self.tabs or not self.lease_over(now):
            return None
        return min(self.tabs, key=lambda c: c.connected_at)
