"""In-process publish/subscribe of timestamped events between the BCI and the application.

The seed's P300 system links the BCI and the robot through an event buffer in which the
robot controller "does not stack" events: while it is busy carrying out one command, new
ones are dropped rather than queued, so a burst of (possibly wrong) selections can never
leave the robot acting on stale commands minutes later. That is the default policy here,
per subscriber; a bounded queue is the alternative for subscribers that must see every
event (a logger, a recorder), and a synchronous policy runs the handler in the
publisher's thread for deterministic simulations.

Each asynchronous subscriber has its own worker thread, so a slow handler never blocks
the publisher (the detector loop) or the other subscribers. A handler's exception is
logged on the ``bcicore.events`` logger and counted; the bus keeps running.
"""

from __future__ import annotations

import fnmatch
import itertools
import logging
import threading
import time as _time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .errors import ValidationError

__all__ = ["Event", "Subscription", "EventBus", "POLICIES"]

logger = logging.getLogger("bcicore.events")

#: Delivery policies of a subscription.
POLICIES = ("drop", "queue", "sync")


@dataclass(frozen=True)
class Event:
    """One published event.

    Attributes
    ----------
    topic : str
        E.g. ``"bci.selection"``, ``"menu.command"``, ``"skill.uncertain"``.
    payload : object
        Whatever the publisher attached (a :class:`bcicore.interface.menu.Command`, a Decision...).
    time : float
        Time stamp in seconds on the bus clock (``time.monotonic`` by default) unless the
        publisher gave one (e.g. the stream time of the EEG sample that caused it).
    seq : int
        Publication order on this bus, from 0.
    """

    topic: str
    payload: Any = field(default=None, compare=False)
    time: float = 0.0
    seq: int = 0


class Subscription:
    """A handler attached to a topic pattern, with its delivery policy and counters.

    Created by :meth:`EventBus.subscribe`; not instantiated directly.

    Attributes
    ----------
    delivered : int
        Events whose handler returned (normally or with an exception).
    dropped : int
        Events not delivered: arrived while the handler was busy (``"drop"``), or while
        the queue was full (``"queue"``), or were still queued when the bus closed.
    errors : int
        Handler calls that raised.
    last_error : BaseException or None
        The most recent exception a handler raised.
    """

    def __init__(self, bus: EventBus, pattern: str, handler: Callable[[Event], Any],
                 policy: str, maxsize: int, name: str):
        self.pattern = pattern
        self.handler = handler
        self.policy = policy
        self.maxsize = maxsize
        self.name = name
        self.delivered = 0
        self.dropped = 0
        self.errors = 0
        self.last_error: BaseException | None = None
        self._bus = bus
        self._cond = threading.Condition()
        self._queue: deque[Event] = deque()
        self._busy = False
        self._closed = False
        self._sync_lock = threading.Lock()
        self._thread: threading.Thread | None = None
        if policy != "sync":
            self._thread = threading.Thread(
                target=self._run, name=f"bcicore-events-{name}", daemon=True
            )
            self._thread.start()

    def matches(self, topic: str) -> bool:
        """Whether events of ``topic`` go to this subscription (shell-style pattern)."""
        return fnmatch.fnmatchcase(topic, self.pattern)

    @property
    def busy(self) -> bool:
        """True while the handler runs or an event waits for it."""
        with self._cond:
            return self._busy or bool(self._queue)

    # -- delivery
    def _offer(self, event: Event) -> bool:
        if self.policy == "sync":
            return self._deliver_sync(event)
        with self._cond:
            if self._closed:
                self.dropped += 1
                return False
            if self.policy == "drop":
                if self._busy or self._queue:  # no stacking: the busy handler misses it
                    self.dropped += 1
                    return False
            elif len(self._queue) >= self.maxsize:
                self.dropped += 1
                return False
            self._queue.append(event)
            self._cond.notify_all()
            return True

    def _deliver_sync(self, event: Event) -> bool:
        # Another thread is inside the handler: that is "busy", so no stacking either.
        if not self._sync_lock.acquire(blocking=False):
            with self._cond:
                self.dropped += 1
            return False
        try:
            self._call(event)
        finally:
            self._sync_lock.release()
        return True

    def _call(self, event: Event) -> None:
        try:
            self.handler(event)
        except Exception as exc:  # a broken handler must not kill the bus
            with self._cond:
                self.errors += 1
                self.last_error = exc
            logger.exception(
                "handler %s of subscription %r failed on event %r (seq %d)",
                getattr(self.handler, "__qualname__", self.handler), self.name,
                event.topic, event.seq,
            )
        finally:
            with self._cond:
                self.delivered += 1

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._closed:
                    self._cond.wait()
                if not self._queue:  # closed and drained
                    return
                event = self._queue.popleft()
                self._busy = True
            try:
                self._call(event)
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()

    # -- control
    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until no event is being handled or waiting; False on timeout."""
        if self.policy == "sync":
            return True
        deadline = None if timeout is None else _time.monotonic() + timeout
        with self._cond:
            while self._busy or self._queue:
                remaining = None if deadline is None else deadline - _time.monotonic()
                if remaining is not None and remaining <= 0:
                    return False
                self._cond.wait(remaining)
        return True

    def _close(self, timeout: float | None) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        with self._cond:
            self.dropped += len(self._queue)
            self._queue.clear()

    def cancel(self) -> None:
        """Unsubscribe: no new events; the event being handled finishes."""
        self._bus.unsubscribe(self)

    def __repr__(self) -> str:
        return (
            f"Subscription({self.name!r}, pattern={self.pattern!r}, policy={self.policy!r}, "
            f"delivered={self.delivered}, dropped={self.dropped}, errors={self.errors})"
        )


class EventBus:
    """Thread-safe in-process publish/subscribe with per-subscriber delivery policies.

    Parameters
    ----------
    clock : callable
        Returns the current time in seconds; stamps events published without a time.

    Examples
    --------
    >>> bus = EventBus()
    >>> seen = []
    >>> sub = bus.subscribe("robot.*", seen.append, policy="queue", maxsize=8)
    >>> _ = bus.publish("robot.command", "turn_left")
    >>> bus.join(timeout=1.0)
    True
    >>> [e.payload for e in seen]
    ['turn_left']
    >>> bus.close()
    """

    def __init__(self, clock: Callable[[], float] = _time.monotonic):
        if not callable(clock):
            raise ValidationError("clock", "a callable returning seconds", clock)
        self.clock = clock
        self._lock = threading.Lock()
        self._subs: tuple[Subscription, ...] = ()
        self._seq = itertools.count()
        self._closed = False
        self.published = 0

    def subscribe(
        self,
        topic: str,
        handler: Callable[[Event], Any],
        policy: str = "drop",
        maxsize: int = 64,
        name: str | None = None,
    ) -> Subscription:
        """Call ``handler(event)`` for every event whose topic matches ``topic``.

        Parameters
        ----------
        topic : str
            Topic or shell-style pattern (``"*"``, ``"robot.*"``).
        handler : callable
            Receives the :class:`Event`. Runs in the subscription's own thread (policies
            ``"drop"``, ``"queue"``) or in the publisher's thread (``"sync"``).
        policy : {"drop", "queue", "sync"}
            ``"drop"``: the seed's no-stacking rule; while the handler is busy, new events
            are dropped and counted. ``"queue"``: up to ``maxsize`` events wait; when it is
            full new events are dropped and counted. ``"sync"``: called immediately by
            ``publish``; a publish from another thread while the handler runs is dropped.
        maxsize : int
            Queue bound of the ``"queue"`` policy (>= 1).
        name : str, optional
            For logs and ``repr``; by default the handler's name.
        """
        if not isinstance(topic, str) or not topic:
            raise ValidationError("topic", "a non-empty string or pattern", topic)
        if not callable(handler):
            raise ValidationError("handler", "a callable taking an Event", handler)
        if policy not in POLICIES:
            raise ValidationError("policy", f"one of {POLICIES}", policy)
        if isinstance(maxsize, bool) or not isinstance(maxsize, int) or maxsize < 1:
            raise ValidationError("maxsize", "an integer >= 1", maxsize)
        label = name or str(getattr(handler, "__qualname__", type(handler).__name__))
        with self._lock:
            self._check_open()
            sub = Subscription(self, topic, handler, policy, maxsize, label)
            self._subs = self._subs + (sub,)
        return sub

    def unsubscribe(self, subscription: Subscription, timeout: float | None = 1.0) -> None:
        """Detach ``subscription``; its worker finishes the event in hand and stops."""
        with self._lock:
            if subscription not in self._subs:
                raise ValidationError("subscription", "a subscription of this bus",
                                      subscription)
            self._subs = tuple(s for s in self._subs if s is not subscription)
        subscription._close(timeout)

    @property
    def subscriptions(self) -> tuple[Subscription, ...]:
        return self._subs

    def publish(self, topic: str, payload: Any = None, time: float | None = None) -> Event:
        """Publish an event; returns it. Never blocks on asynchronous handlers."""
        if not isinstance(topic, str) or not topic:
            raise ValidationError("topic", "a non-empty string", topic)
        if time is not None and not isinstance(time, int | float):
            raise ValidationError("time", "seconds as a number or None", time)
        with self._lock:
            self._check_open()
            event = Event(topic, payload, float(self.clock() if time is None else time),
                          next(self._seq))
            self.published += 1
            subs = self._subs
        for sub in subs:
            if sub.matches(topic):
                sub._offer(event)
        return event

    def join(self, timeout: float | None = None) -> bool:
        """Wait until every subscription is idle; False if ``timeout`` passed first."""
        deadline = None if timeout is None else _time.monotonic() + timeout
        for sub in self._subs:
            remaining = None if deadline is None else max(0.0, deadline - _time.monotonic())
            if not sub.wait_idle(remaining):
                return False
        return True

    def close(self, timeout: float | None = 1.0) -> None:
        """Deliver what is queued (up to ``timeout`` per subscriber), then stop workers."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            subs, self._subs = self._subs, ()
        for sub in subs:
            sub.wait_idle(timeout)
            sub._close(timeout)

    @property
    def closed(self) -> bool:
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise ValidationError("bus", "an open EventBus", "a closed one")

    def __enter__(self) -> EventBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"EventBus(subscriptions={len(self._subs)}, published={self.published})"
