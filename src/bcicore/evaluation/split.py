"""The one cross-validation split of the offline protocols: leave one session out."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from ..errors import ValidationError

__all__ = ["leave_one_session_out"]

R = TypeVar("R")


def leave_one_session_out(sessions: Sequence[Any],
                          evaluate: Callable[[list[Any], Any], R]) -> list[R]:
    """``evaluate(train, test)`` for every session held out, trained on the others.

    Within subject: ``train`` is the list of the other sessions, in recorded order.

    Parameters
    ----------
    sessions : sequence
        At least two sessions of one subject.
    evaluate : callable
        ``evaluate(train_sessions, test_session) -> result``.

    Returns
    -------
    list
        One result per held-out session, in the order of ``sessions``.
    """
    sessions = list(sessions)
    if len(sessions) < 2:
        raise ValidationError("sessions", "at least two sessions for leave-one-out",
                              len(sessions))
    return [evaluate([s for j, s in enumerate(sessions) if j != k], test)
            for k, test in enumerate(sessions)]
