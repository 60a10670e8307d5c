"""The NAO arm as the live page draws it: a stick figure at the world's time.

The live P300 session (:class:`~bcicore_robot.live_grid.LiveGrid`) plays a learned gesture
as the joint trajectory its GMR reproduction was solved to
(:class:`~bcicore_robot.gestures.GestureReproduction`, Calinon 2016's GMR mean tracked by
damped least-squares IK on the pinocchio arm). :class:`ArmDrawing` follows what the arm
does on the world's clock — the gesture being played, the posture it ended in, the move
back to :data:`~bcicore_robot.gestures.REST_POSTURE` of ``CPOSE`` — and gives the page
the arm's joints by forward kinematics (:meth:`ArmModel.joint_positions`: torso,
shoulder, elbow, wrist, hand) in two views of the torso frame (x forward, y left, z up):

* ``front`` ``[[y, z], ...]``: seen from in front of the robot;
* ``side`` ``[[x, z], ...]``: seen from its right;

and the hand's path over the whole gesture in both views (``path_front``, ``path_side``),
so that the page shows where the hand goes as well as where it is.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np

from bcicore.errors import ValidationError

from .gestures import REST_POSTURE
from .plants.arm import ArmModel

__all__ = ["ArmDrawing"]


def _views(points: np.ndarray) -> tuple[list[list[float]], list[list[float]]]:
    """(front, side) views of points ``(n, 3)``, rounded to 0.1 mm for the page."""
    front = [[round(float(p[1]), 4), round(float(p[2]), 4)] for p in points]
    side = [[round(float(p[0]), 4), round(float(p[2]), 4)] for p in points]
    return front, side


class ArmDrawing:
    """What the arm does at each moment of the world's time, for the page.

    Parameters
    ----------
    arm : ArmModel
        The arm the gestures were solved for (a copy is kept, so no other user of the
        model shares its kinematics data; one lock orders a motion's start, which may
        come from another thread, with the page server's reads).
    max_path : int
        Points of the hand's path sent to the page (the gesture's samples thinned).
    """

    def __init__(self, arm: ArmModel, max_path: int = 40):
        if not isinstance(arm, ArmModel):
            raise ValidationError("arm", "a bcicore_robot ArmModel", type(arm).__name__)
        if isinstance(max_path, bool) or not isinstance(max_path, int) or max_path < 2:
            raise ValidationError("max_path", "an integer >= 2", max_path)
        self.arm = arm.copy()
        self.max_path = max_path
        self._q0 = np.array(REST_POSTURE, dtype=float)  # the posture a motion starts from
        self._times: np.ndarray | None = None  # the motion under way: its times (s) ...
        self._q: np.ndarray | None = None       # ... and joint trajectory (n, nq)
        self._start = 0.0
        self._gesture: str | None = None
        self._path: tuple[list[list[float]], list[list[float]]] = ([], [])
        self._lock = threading.RLock()

    def play(self, reproduction: Any, start: float) -> None:
        """A gesture starts at world time ``start``: its reproduction's joint trajectory."""
        with self._lock:
            self._play(reproduction, start)

    def _play(self, reproduction: Any, start: float) -> None:
        times = np.asarray(getattr(reproduction, "times", None), dtype=float)
        q = np.asarray(getattr(reproduction, "joints", None), dtype=float)
        if times.ndim != 1 or q.ndim != 2 or q.shape != (times.size, self.arm.nq) \
                or times.size < 2 or not (np.isfinite(times).all() and np.isfinite(q).all()):
            raise ValidationError("reproduction", f"a gesture reproduction with times (n,) "
                                  f"and joints (n, {self.arm.nq})",
                                  (times.shape, q.shape))
        self._times, self._q, self._start = times - times[0], q, float(start)
        self._gesture = str(getattr(reproduction, "gesture", "gesture"))
        hand = np.array([self.arm.joint_positions(qk)[-1] for qk in q[
            np.unique(np.linspace(0, q.shape[0] - 1, self.max_path).round().astype(int))]])
        self._path = _views(hand)

    def to_rest(self, start: float, duration: float) -> None:
        """``CPOSE``: from the posture at ``start`` to the rest posture in ``duration`` s."""
        with self._lock:
            self._to_rest(start, duration)

    def _to_rest(self, start: float, duration: float) -> None:
        q_now = self.configuration(start)
        d = max(float(duration), 1e-3)
        self._times = np.array([0.0, d])
        self._q = np.array([q_now, np.asarray(REST_POSTURE, dtype=float)])
        self._start, self._gesture, self._path = float(start), None, ([], [])

    def stop(self, t: float) -> None:
        """A safety stop at world time ``t``: the arm holds the posture it has then."""
        with self._lock:
            q_now = self.configuration(t)
            self._times, self._q = np.array([0.0, 1e-3]), np.array([q_now, q_now])
            self._start, self._gesture, self._path = float(t), None, ([], [])

    def configuration(self, t: float) -> np.ndarray:
        """The arm's joints at world time ``t`` (the motion's last posture after its end)."""
        with self._lock:
            times, q, start = self._times, self._q, self._start
        if times is None or q is None:
            return self._q0.copy()
        s = float(t) - start
        if s <= 0:
            return q[0].copy()
        if s >= times[-1]:
            return q[-1].copy()
        return np.array([np.interp(s, times, q[:, j]) for j in range(q.shape[1])])

    def progress(self, t: float) -> float | None:
        """Fraction of the gesture played at ``t``; None when no gesture is under way."""
        with self._lock:
            gesture, times, start = self._gesture, self._times, self._start
        if gesture is None or times is None:
            return None
        s = (float(t) - start) / max(float(times[-1]), 1e-9)
        return None if s >= 1.0 or not math.isfinite(s) else max(0.0, s)

    def state(self, t: float) -> dict[str, Any]:
        """The page's ``arm`` field at world time ``t``."""
        with self._lock:
            return self._state(t)

    def _state(self, t: float) -> dict[str, Any]:
        front, side = _views(self.arm.joint_positions(self.configuration(t)))
        playing = self.progress(t)
        return {"gesture": self._gesture if playing is not None else None,
                "progress": None if playing is None else round(playing, 3),
                "last": self._gesture, "front": front, "side": side,
                "path_front": self._path[0], "path_side": self._path[1]}
