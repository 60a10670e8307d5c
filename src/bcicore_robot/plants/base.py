"""The plant protocol of the navigation session: exactly what the closed loop uses.

:class:`bcicore.protocols.Plant` is the generic base (``time``, ``apply``, ``step``).
:class:`NavigationPlant` adds the members that :class:`bcicore_robot.session.Session`,
:class:`bcicore_robot.policies.SkillExecution` and the simulated user
(:class:`bcicore_robot.user.SimulatedUser`) read or call, and nothing else, so any robot
with these members (a different simulator, a real robot behind a tracker) can be driven
by the same session. :class:`bcicore_robot.plants.navigation.HomePlant` implements it.
"""

from __future__ import annotations

import math
import numbers
from typing import Any, Protocol, runtime_checkable

import numpy as np

from bcicore.errors import PlantError
from bcicore.protocols import Plant

from ._rooms import Room

__all__ = ["NavigationPlant", "check_duration", "plant_error"]


@runtime_checkable
class NavigationPlant(Plant, Protocol):
    """A mobile robot in a :class:`Room` that walks, turns, stops and can be steered.

    Commands (:meth:`apply`): ``"left"``, ``"right"`` (turn the commanded heading by
    :attr:`turn_angle`), ``"stop"``, ``"go"`` and ``"light_<name>_on/off"`` for the
    room's lights.
    """

    room: Room

    def reset(self, start: str | tuple[float, float, float] | None = None) -> None:
        """Put the robot at a start (a name of ``room.starts`` or a pose), stopped log."""
        ...

    def steer(self, heading: float) -> None:
        """Autonomous mode: set the commanded heading (rad); the robot turns to it."""
        ...

    @property
    def position(self) -> np.ndarray:
        """Robot centre (m), shape (2,)."""
        ...

    @property
    def heading(self) -> float:
        """Current heading (rad, 0 = +x, counter-clockwise positive)."""
        ...

    @property
    def desired_heading(self) -> float:
        """The commanded heading (rad): what the user or the skill asked for."""
        ...

    @property
    def walking(self) -> bool:
        """False after ``stop`` until ``go``."""
        ...

    @property
    def at_goal(self) -> bool:
        """The robot is inside the room's goal region."""
        ...

    @property
    def speed(self) -> float:
        """Walking speed (m/s)."""
        ...

    @property
    def turn_angle(self) -> float:
        """Heading change of one ``left``/``right`` command (rad)."""
        ...

    @property
    def robot_radius(self) -> float:
        """Radius of the robot's footprint (m)."""
        ...

    @property
    def gps_log(self) -> np.ndarray:
        """Position log ``(n, 4)``: rows ``[t (s), x (m), y (m), heading (rad)]``."""
        ...

    @property
    def gps_period(self) -> float:
        """Seconds between two GPS rows."""
        ...

    @property
    def collisions(self) -> int:
        """Contacts with walls or furniture since ``reset``."""
        ...

    @property
    def lights_state(self) -> dict[str, Any]:
        """On/off state of each light of the room."""
        ...


def plant_error(argument: str, expected: str, actual: Any) -> PlantError:
    """The plants' bad-input error: ``argument: expected ..., got ...``."""
    return PlantError(f"{argument}: expected {expected}, got {actual!r}")



def check_duration(value: Any, argument: str, allow_zero: bool = False) -> float:
    """``value`` as a positive (or, with ``allow_zero``, non-negative) finite float;
    PlantError naming ``argument`` otherwise (a string or bool is no duration)."""
    if isinstance(value, str | bytes | bool) or not isinstance(value, numbers.Real):
        raise plant_error(argument, "a finite number", value)  # "1" or True is no duration
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise plant_error(argument, "a finite number", value) from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise plant_error(argument, "a non-negative finite number" if allow_zero
                   else "a positive finite number", value)
    return v
