"""The event bus, kept at this path for its users; it lives in :mod:`bcicore.events`, below
the runtime (the online runner publishes its decisions on it)."""

from ..events import POLICIES, Event, EventBus, Subscription

__all__ = ["Event", "Subscription", "EventBus", "POLICIES"]
