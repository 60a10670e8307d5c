"""Top-down pymunk home plant: a walking robot, collision avoidance, GPS and lights.

The plant reproduces the humanoid of the hierarchical SSVEP BCI seed (Chung et al.,
IJCAI 2011, Sec. 3-4): it always walks forward at a constant speed unless stopped, turns
left/right by a fixed angle with a smooth transition, avoids walls and furniture by
itself, and its position is logged by a simulated GPS at 0.5 Hz while the user drives it.
Two overhead lights can be switched (the multitasking commands of Study II).

Model (fixed physics step :math:`\\Delta t = 1/60` s, :math:`k` = step index):

.. math::

    \\theta_{k+1} = \\theta_k + \\mathrm{clip}(\\mathrm{wrap}(\\theta^*_k - \\theta_k),
                    -\\omega\\Delta t, \\omega\\Delta t), \\qquad
    v_k = s\\,(\\cos\\theta_{k+1}, \\sin\\theta_{k+1})

with turn rate :math:`\\omega`, speed :math:`s` and desired heading :math:`\\theta^*`
(``left``/``right`` add :math:`\\pm` ``turn_angle``, :meth:`HomePlant.steer` sets it).
While an obstacle is close, the avoidance behaviour overrides :math:`\\theta^*` and turns at
:math:`\\omega` to the side chosen when the obstacle appeared (hysteresis: the side is
kept until the path ahead is clear, and an episode starting within 1.5 s of the last one
keeps its side). When the manoeuvre ends the robot turns back to the commanded heading
(:math:`\\theta^*` is never changed by an avoidance manoeuvre, in manual and in steered
mode alike) as soon as that direction is clear (a swept disk along it); while it is
blocked the robot walks on along the obstacle. A guard removes the velocity component towards any
surface closer than 1 cm, so the robot slides along walls instead of pushing into them
(pymunk integrates positions before it solves contacts, so a velocity that keeps pushing
into a wall would sink in by several cm). The robot is a dynamic pymunk disc; walls are
static segments and furniture static convex polygons.

Sensing runs at 15 Hz (every 4th physics step): a swept disk of radius just under the
robot's along the heading (``segment_query_first``) plus two thin rays at +-35 degrees;
when an avoidance episode starts, two more rays at +-70 degrees are cast and the side with
more clearance (sum of its two rays) is chosen. Near surfaces pymunk steps the disc; on
open floor the plant takes the identical Euler step itself and skips queries that cannot
see anything (see ``fast_free_space``). Everything is single-threaded
and seeded, so the same seed and the same command sequence give the same trajectory bit
for bit, however :meth:`HomePlant.step` is chunked.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bcicore._validation import check_random_state

from ..vocabulary import NAVIGATION_VOCABULARY, room_named
from ._rooms import Room
from .base import check_duration as _positive
from .base import plant_error as _err

try:
    import pymunk
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        "bcicore_robot.plants.navigation needs pymunk>=7: pip install 'bcicore[robot]'"
    ) from exc

__all__ = ["Room", "HomePlant", "COMMANDS", "PHYSICS_DT", "home_plant"]

#: Fixed physics step (s).
PHYSICS_DT = 1.0 / 60.0
#: Physics steps per sensing update (15 Hz sensing).
SENSE_EVERY = 4
#: Commands :meth:`HomePlant.apply` understands.
COMMANDS = (
    "left", "right", "stop", "go",
    "light_left_on", "light_left_off", "light_right_on", "light_right_off",
)
#: Contact slop (m): pymunk's default is 0.1 "units" = 10 cm in metres, far too loose.
COLLISION_SLOP = 0.002
SOLVER_ITERATIONS = 10

_ROBOT, _STATIC = 1, 2
_CAT_STATIC = 0b1
_QUERY = pymunk.ShapeFilter(mask=_CAT_STATIC)  # queries see walls/furniture only
_RAY_ANGLES = (math.radians(35), math.radians(-35), math.radians(70), math.radians(-70))
_SIN_SIDE = math.sin(_RAY_ANGLES[0])
_SIDE_CLEAR, _SIDE_CLEAR_EXIT = 0.10, 0.15  # m: side clearance hysteresis
_VERTEX_CLEAR = 0.08  # m: a surface ahead this close starts avoidance (below _NEAR, so
#                      the skipped queries of fast_free_space never hide one)
_SIDE_BY_NEAREST = 0.25  # m: a surface ahead this close decides the avoidance side
_SLANT = math.sin(math.radians(20))  # commanded heading this far off head-on: slide along
_SIDE_MEMORY_STEPS = 90  # 1.5 s: a new episode this soon after the last keeps its side
_QUIET_MARGIN = 0.01   # m: safety margin of the "nothing in range" shortcut
_QUIET_RANGE = 1.5     # m: how far beyond sensor range the nearest surface is looked for
_GUARD_MARGIN = 0.01   # m kept between robot and any surface (at least 1.5 steps' travel)
_NEAR = 0.08           # m: guard armed when a surface is this close (checked at 15 Hz;
#                        grows with the speed above 0.7 m/s)


def _wrap(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    w = (a + math.pi) % (2.0 * math.pi) - math.pi
    return w - 2.0 * math.pi if w >= math.pi else w  # rounding can land on +pi


#: Longest time one ``step`` call may advance (s): 1 h is 216,000 physics steps.
MAX_STEP_S = 3600.0


class HomePlant:
    """A humanoid walking in a :class:`Room`, driven by BCI commands (``Plant`` protocol).

    Parameters
    ----------
    room : Room
        Geometry (walls, furniture, starts, goal, lights).
    start : str or (x, y, heading)
        A key of ``room.starts`` or an explicit pose (m, m, rad).
    speed : float
        Walking speed (m/s).
    turn_angle : float
        Heading change of one ``left``/``right`` command (rad).
    turn_rate : float
        Maximum angular speed of every turn, commanded or avoidance (rad/s).
    robot_radius : float
        Radius of the robot's footprint disc (m).
    gps_period : float
        Seconds between GPS samples (2 s = the seed's 0.5 Hz).
    heading_noise : float
        Random-walk drift of the desired heading, rad per sqrt(s) (a humanoid's gait does
        not walk perfectly straight). 0 = noiseless.
    random_state : int, numpy Generator or None
        Seed of the heading drift and GPS noise.
    avoidance : bool
        Enable the avoidance steering (the contact guard is always on).
    gps_noise : float
        Standard deviation (m) of Gaussian noise added to logged GPS positions.
    lookahead : float
        Range (m) of the avoidance rays and swept disk.
    guard : bool
        Remove velocity towards surfaces closer than 1 cm. Only for tests and
        demonstrations: without it pymunk lets a pushing robot sink centimetres deep.
    fast_free_space : bool
        Skip the pymunk step when no surface is within 8 cm (the motion is then the same
        explicit Euler step pymunk takes, bit for bit). False = step pymunk always.
    compass : bool
        ``left``/``right`` turn to the compass heading (a multiple of ``turn_angle``
        from +x) nearest to the current one +- ``turn_angle``: manual headings stay on
        the room's compass rose, also when the user takes over from a skill that
        steered to any angle (and floating-point turns never drift off it). False =
        turn by exactly ``turn_angle`` from wherever the robot faces.

    Raises
    ------
    PlantError
        For an unknown start name, a start inside a wall/obstacle or outside the room, or
        a non-positive parameter.
    """

    #: What menu commands and grid labels mean to it (bcicore.protocols.CommandedPlant).
    vocabulary = NAVIGATION_VOCABULARY

    def __init__(
        self,
        room: Room,
        start: str | tuple[float, float, float] = "S1",
        speed: float = 0.25,
        turn_angle: float = np.pi / 4,
        turn_rate: float = np.pi / 2,
        robot_radius: float = 0.15,
        gps_period: float = 2.0,
        heading_noise: float = 0.0,
        random_state: int | np.random.Generator | None = None,
        *,
        avoidance: bool = True,
        gps_noise: float = 0.0,
        lookahead: float = 0.6,
        guard: bool = True,
        fast_free_space: bool = True,
        compass: bool = True,
    ):
        if not isinstance(room, Room):
            raise _err("room", "a bcicore_robot.plants.navigation.Room", type(room).__name__)
        self.room = room
        self._quiet = self._far = 0
        self.speed = _positive(speed, "speed")
        self.turn_angle = _positive(turn_angle, "turn_angle")
        self.turn_rate = _positive(turn_rate, "turn_rate")
        self.robot_radius = _positive(robot_radius, "robot_radius")
        self.gps_period = _positive(gps_period, "gps_period")
        self.heading_noise = _positive(heading_noise, "heading_noise", allow_zero=True)
        self.gps_noise = _positive(gps_noise, "gps_noise", allow_zero=True)
        self.lookahead = _positive(lookahead, "lookahead")
        for flag, value in (("avoidance", avoidance), ("guard", guard),
                            ("fast_free_space", fast_free_space), ("compass", compass)):
            if not isinstance(value, bool | np.bool_):  # validation
                raise _err(flag, "True or False", value)
        self.avoidance = bool(avoidance)
        self.guard = bool(guard)
        self.fast_free_space = bool(fast_free_space)
        self.compass = bool(compass)
        self.random_state = check_random_state(random_state)
        self._max_pen: float = 0.0
        self._collisions: int = 0
        self._rng = np.random.default_rng(random_state)
        self._start = self._resolve_start(start)
        self.reset()

    # ------------------------------------------------------------------ setup
    def _resolve_start(self, start: Any) -> tuple[float, float, float]:
        if isinstance(start, str):
            if start not in self.room.starts:
                raise _err("start", f"one of {sorted(self.room.starts)} or (x, y, heading)",
                           start)
            pose = self.room.starts[start]
        else:
            try:
                arr = np.asarray(start, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise _err("start", "a start name or (x, y, heading)", start) from None
            if arr.size != 3 or not np.all(np.isfinite(arr)):
                raise _err("start", "a start name or 3 finite numbers (x, y, heading)", start)
            pose = (float(arr[0]), float(arr[1]), float(arr[2]))
        x, y, h = pose
        if not self.room.contains_free(x, y, self.robot_radius):
            what = self.room.obstacle_at(x, y, self.robot_radius)
            raise _err("start", f"a pose where the robot (radius {self.robot_radius} m) is "
                       f"free in room {self.room.name!r}", f"({x}, {y}) overlapping {what}")
        return (x, y, _wrap(h))

    def _build_space(self, x: float, y: float) -> None:
        space = pymunk.Space(threaded=False)
        space.solver_mode = pymunk.SolverMode.BASELINE  # explicit: the default may change
        space.iterations = SOLVER_ITERATIONS
        space.collision_slop = COLLISION_SLOP
        space.gravity = (0.0, 0.0)
        body = pymunk.Body(1.0, float("inf"))  # infinite moment: heading is ours
        body.position = (x, y)
        disc = pymunk.Circle(body, self.robot_radius)
        disc.collision_type = _ROBOT
        disc.friction = 0.0
        disc.filter = pymunk.ShapeFilter(categories=0b10)
        shapes: list[pymunk.Shape] = []
        r = self.room.wall_radius
        for a, b in self.room.walls:
            shapes.append(pymunk.Segment(space.static_body, a, b, r))
        for poly in self.room.obstacles:
            shapes.append(pymunk.Poly(space.static_body, [tuple(v) for v in poly]))
        for s in shapes:
            s.collision_type = _STATIC
            s.friction = 0.0
            s.filter = pymunk.ShapeFilter(categories=_CAT_STATIC)
        space.add(body, disc, *shapes)
        space.on_collision(_ROBOT, _STATIC, begin=self._on_begin, pre_solve=self._on_contact)
        self._space, self._body = space, body

    def _on_begin(self, arbiter: Any, space: Any, data: Any) -> None:
        self._collisions += 1

    def _on_contact(self, arbiter: Any, space: Any, data: Any) -> None:
        for pt in arbiter.contact_point_set.points:
            if -pt.distance > self._max_pen:
                self._max_pen = -pt.distance

    def reset(self, start: str | tuple[float, float, float] | None = None,
              random_state: int | np.random.Generator | None = None) -> None:
        """Put the robot back at a start (default: the last one), walking, log cleared.

        The noise generator continues its stream unless ``random_state`` is given.
        """
        if start is not None:
            self._start = self._resolve_start(start)
        if random_state is not None:
            self._rng = np.random.default_rng(random_state)
        x, y, h = self._start
        self._build_space(x, y)
        self._x, self._y = x, y
        self._synced = True
        self._v = (0.0, 0.0)
        self._vh = math.nan  # heading of the cached walking velocity _vxy
        self._vxy = (0.0, 0.0)
        self._heading = h
        self._target = h
        self._steering = False
        self._walking = True
        self._avoiding = False
        self._holding = False  # after avoidance: the commanded heading is still blocked
        self._ahead_gap = math.inf  # gap (m) to the nearest surface if it lies ahead
        self._side = 0.0
        self._avoid_end_step = -(10**9)
        self._near = True  # check the guard on the first sensing update
        self._quiet = 0  # sense events to skip: nothing can be within range
        self._far = 0  # sense events at which no surface can be within guard range
        self._n = 0
        self._n_engine = 0  # steps taken by pymunk (the rest took the free-space shortcut)
        self._t_req = 0.0
        self._collisions = 0
        self._max_pen = 0.0
        self._noise: np.ndarray = np.empty(0)
        self._noise_i = 0
        self._gps: list[tuple[float, float, float, float]] = []
        self._next_gps = 0.0
        self._lights = {name: False for name in self.room.lights}
        self._light_log: list[tuple[float, str, bool]] = []
        self._log_gps()

    def place(self, x: float, y: float, heading: float) -> None:
        """Stand the robot at a pose it reached (a cancelled move cut where it was):
        unlike :meth:`reset`, time, GPS log, lights and counters go on."""
        pose = (x, y, heading)
        if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                   for v in pose) \
                or not self.room.contains_free(x, y, self.robot_radius):
            raise _err("pose", f"finite (x, y, heading) where the robot is free in room "
                       f"{self.room.name!r}", pose)
        self._x, self._y, self._heading = float(x), float(y), _wrap(float(heading))
        self._target, self._synced, self._walking = self._heading, False, False
        self._steering = self._avoiding = self._holding = False
        self._vh, self._near, self._quiet, self._far = math.nan, True, 0, 0

    # ------------------------------------------------------------------ commands
    def apply(self, command: str) -> None:
        """Carry out one BCI command.

        ``left``/``right`` turn the desired heading by ``turn_angle`` (the turn itself is
        smooth at ``turn_rate``; they do not change walking/stopped); ``stop`` halts the
        walk; ``go`` resumes it; ``light_<name>_on/off`` switch an overhead light.

        Raises
        ------
        PlantError
            For an unknown command or a light this room does not have.
        """
        if not isinstance(command, str):  # validation: an array or a number is no command
            raise _err("command", f"one of {list(COMMANDS)}", command)
        if command == "left" or command == "right":
            base = self._target if not self._steering else self._heading
            target = base + (self.turn_angle if command == "left" else -self.turn_angle)
            if self.compass:
                target = self.turn_angle * round(target / self.turn_angle)
            self._target = _wrap(target)
            self._steering = False
        elif command == "stop":
            self._walking = False
        elif command == "go":
            self._walking = True
        elif isinstance(command, str) and command.startswith("light_") and command in COMMANDS:
            _, name, state = command.split("_")
            if name not in self._lights:
                raise _err("command", f"a light of room {self.room.name!r} "
                           f"({sorted(self._lights) or 'it has none'})", command)
            on = state == "on"
            if self._lights[name] != on:
                self._light_log.append((self.time, name, on))
            self._lights[name] = on
        else:
            raise _err("command", f"one of {list(COMMANDS)}", command)

    def steer(self, heading: float) -> None:
        """Autonomous mode: set the desired heading (rad); the robot turns smoothly to it.

        Does not change walking: after a ``stop``, call ``apply("go")`` to walk again.
        """
        try:
            h = float(heading)
        except (TypeError, ValueError):
            raise _err("heading", "a finite angle (rad)", heading) from None
        if not math.isfinite(h):
            raise _err("heading", "a finite angle (rad)", heading)
        self._target = _wrap(h)
        self._steering = True

    # ------------------------------------------------------------------ simulation
    def step(self, dt: float) -> None:
        """Advance ``dt`` seconds in fixed 1/60 s physics steps.

        Requested time accumulates, so many small calls add up exactly (the plant runs
        ``round(total_requested * 60)`` steps in all).
        """
        d = _positive(dt, "dt", allow_zero=True)
        if d > MAX_STEP_S:  # one call must not run the physics for days
            raise _err("dt", f"a duration of at most {MAX_STEP_S:g} s per call", dt)
        self._t_req += d
        n_target = int(round(self._t_req / PHYSICS_DT))
        for _ in range(n_target - self._n):
            self._physics_step()

    def _draw_noise(self) -> float:
        if self._noise_i >= len(self._noise):
            # blocks of draws keep the stream independent of how step() is chunked
            self._noise = self._rng.standard_normal(1024)
            self._noise_i = 0
        v = float(self._noise[self._noise_i])
        self._noise_i += 1
        return v

    def _sense(self) -> None:
        if self._quiet > 0:
            # known in advance to see nothing within range: the queries below would all
            # return None, so their outcome is the same as the "nothing seen" branch
            self._quiet -= 1
            self._far -= 1
            self._near = False
            self._holding = False  # nothing within range: the commanded way is clear
            if self._avoiding:
                self._end_avoidance()
            return
        x, y = self._x, self._y
        h = self._heading
        space = self._space
        if not self.avoidance or not self._walking:
            self._avoiding = self._holding = False
        else:
            L = self.lookahead
            r_q = 0.95 * self.robot_radius
            hit = space.segment_query_first((x, y), (x + L * math.cos(h), y + L * math.sin(h)),
                                            r_q, _QUERY)
            d_front = L if hit is None else hit.alpha * L
            rays = [self._ray(x, y, h + a, L) for a in _RAY_ANGLES[:2]]
            # side rays measure from the centre: a wall parallel to the walk at clearance
            # c shows at (c + r) / sin(35 deg); trigger below 10 cm, clear above 15 cm
            side = min(rays[0], rays[1]) * _SIN_SIDE - self.robot_radius
            side_close = side < (_SIDE_CLEAR if not self._avoiding else _SIDE_CLEAR_EXIT)
            # a corner or vertex can slip between the thin rays and the swept disk: the
            # nearest-surface query of the last update sees it
            side_close = side_close or self._ahead_gap < _VERTEX_CLEAR
            close = d_front < 0.75 * L or side_close
            if not self._avoiding and close:
                self._avoiding = True
                if self._n - self._avoid_end_step > _SIDE_MEMORY_STEPS:
                    # the wide rays are only needed to choose the side, once per episode
                    self._side = self._choose_side(x, y, h, rays)
                # else: an episode right after the last one keeps its side (no dithering
                # between sides in corners or when the steered heading points at a wall)
            elif self._avoiding and d_front >= L and not side_close:
                self._end_avoidance()
                self._holding = True  # checked just below
            if self._holding and not self._avoiding:
                # turn back to the commanded heading only once that way is clear: until
                # then keep walking along the wall (no zig-zag back into it)
                t = self._target
                self._holding = space.segment_query_first(
                    (x, y), (x + L * math.cos(t), y + L * math.sin(t)), r_q, _QUERY
                ) is not None
        if self._far > 0:
            # the nearest surface was far enough at an earlier update that the guard
            # cannot be needed yet (same outcome as the query below)
            self._far -= 1
            self._near = False
            self._ahead_gap = math.inf
            return
        reach = self.lookahead + self.robot_radius + _QUIET_MARGIN
        nearest = space.point_query_nearest((x, y), reach + _QUIET_RANGE, _QUERY)
        d = reach + _QUIET_RANGE if nearest is None else nearest.distance
        self._ahead_gap = math.inf
        if nearest is not None:
            px, py = nearest.point
            if (px - x) * math.cos(h) + (py - y) * math.sin(h) > 0.0:
                self._ahead_gap = d - self.robot_radius
        near = self.robot_radius + self._near_range
        self._near = d <= near
        if self.fast_free_space:
            # every step moves at most speed * dt, so the next sense events that cannot
            # possibly see a surface within sensor range (quiet) or within guard range
            # (far) skip those queries
            per_update = 1.01 * self.speed * SENSE_EVERY * PHYSICS_DT
            if d > reach:
                self._quiet = int((d - reach) / per_update)
            if d > near + _QUIET_MARGIN:
                self._far = int((d - near - _QUIET_MARGIN) / per_update)

    def _choose_side(self, x: float, y: float, h: float, rays: list[float]) -> float:
        """+1 (turn left) or -1 (right) at the start of an avoidance episode.

        The obstacle ahead is the nearest surface in front of the robot. When the
        commanded heading meets it at a slant, the robot turns to walk along it in the
        commanded direction (so it slides along a wall the way the user meant, not back
        the other way); head-on, it turns away from the nearest point (a corner, a
        table's edge); with nothing in front within range, the side with more clearance
        along the rays wins.
        """
        L = self.lookahead
        near = self._space.point_query_nearest((x, y), self.robot_radius + L, _QUERY)
        ch, sh = math.cos(h), math.sin(h)
        if near is not None:
            px, py = near.point
            dx, dy = px - x, py - y
            dist = math.hypot(dx, dy)
            if dist > 1e-9 and dx * ch + dy * sh > 0.0:
                tx, ty = -dy / dist, dx / dist  # a tangent of the surface there
                along = tx * math.cos(self._target) + ty * math.sin(self._target)
                if abs(along) > _SLANT:
                    if along < 0.0:
                        tx, ty = -tx, -ty
                    return 1.0 if ch * ty - sh * tx > 0.0 else -1.0
                if dist - self.robot_radius < _SIDE_BY_NEAREST:
                    return -1.0 if ch * dy - sh * dx > 0.0 else 1.0
        left = rays[0] + self._ray(x, y, h + _RAY_ANGLES[2], L)
        right = rays[1] + self._ray(x, y, h + _RAY_ANGLES[3], L)
        return 1.0 if left >= right else -1.0

    def _end_avoidance(self) -> None:
        # the desired heading is left alone: once the way is clear the robot turns back
        # to the heading the user (or the skill) commanded, so a manoeuvre never changes
        # where the user steered it (a swung heading kept as the new target made users
        # chase their own robot round in loops)
        self._avoiding = False
        self._avoid_end_step = self._n

    def _ray(self, x: float, y: float, angle: float, length: float) -> float:
        """Distance (m) to the first surface along a thin ray (``length`` if none)."""
        hit = self._space.segment_query_first(
            (x, y), (x + length * math.cos(angle), y + length * math.sin(angle)), 0.0, _QUERY)
        return length if hit is None else hit.alpha * length

    def _guard(self, vx: float, vy: float) -> tuple[float, float]:
        x, y = self._x, self._y
        hits = self._space.point_query((x, y), self.robot_radius + self._guard_margin, _QUERY)
        for _ in range(2):  # two passes settle corners (two constraints)
            for q in hits:
                gx, gy = q.gradient
                vn = vx * gx + vy * gy
                if vn < 0.0:
                    vx -= vn * gx
                    vy -= vn * gy
        return vx, vy

    def _physics_step(self) -> None:
        dt = PHYSICS_DT
        if self._n % SENSE_EVERY == 0:
            self._sense()
            if self.heading_noise > 0.0:
                # drift as a random walk sampled at the 15 Hz control rate
                self._target = _wrap(self._target + self.heading_noise
                                     * math.sqrt(SENSE_EVERY * dt) * self._draw_noise())
        max_turn = self.turn_rate * dt
        if self._avoiding:
            self._heading = _wrap(self._heading + self._side * max_turn)
        elif self._heading != self._target and not self._holding:
            err = _wrap(self._target - self._heading)
            if -max_turn <= err <= max_turn:
                self._heading = self._target  # exactly on target: no further turning work
            else:
                self._heading = _wrap(self._heading + (max_turn if err > 0 else -max_turn))
        if self._walking:
            if self._heading != self._vh:
                self._vh = self._heading
                self._vxy = (self.speed * math.cos(self._vh), self.speed * math.sin(self._vh))
            vx, vy = self._vxy
            if self._near and self.guard:
                vx, vy = self._guard(vx, vy)
        else:
            vx = vy = 0.0
        if self._near or not self.fast_free_space:
            self._pymunk_step(vx, vy)
        else:
            # Nothing within 8 cm (checked at 15 Hz, the robot moves < 2 cm in between):
            # no contact is possible, and pymunk's step would be exactly this explicit
            # Euler update (no gravity, no damping, zero bias velocity). Skipping the
            # engine here triples the plant's speed; tests check it is bit-identical.
            self._synced = False
            self._x += vx * dt
            self._y += vy * dt
        self._n += 1
        if self._n * dt >= self._next_gps - 1e-9:
            self._log_gps()

    def _pymunk_step(self, vx: float, vy: float) -> None:
        body = self._body
        if not self._synced:
            body.position = (self._x, self._y)
            self._synced = True
            self._v = (math.nan, math.nan)
        if self._near or vx != self._v[0] or vy != self._v[1]:
            # setting the velocity costs more than a physics step of this tiny space:
            # only when it changed (no damping and, far from surfaces, no contact: pymunk
            # keeps it exactly); near a surface a contact may alter it, so always set
            body.velocity = (vx, vy)
            self._v = (math.nan, math.nan) if self._near else (vx, vy)
        self._space.step(PHYSICS_DT)
        self._n_engine += 1
        self._x, self._y = body.position

    def _log_gps(self) -> None:
        x, y = self._x, self._y
        if self.gps_noise > 0.0:
            x += self.gps_noise * self._draw_noise()
            y += self.gps_noise * self._draw_noise()
        self._gps.append((self._n * PHYSICS_DT, float(x), float(y), self._heading))
        self._next_gps += self.gps_period

    @property
    def speed(self) -> float:
        """Walking speed (m/s); may be changed between steps."""
        return self._speed

    @speed.setter
    def speed(self, value: float) -> None:
        self._speed = _positive(value, "speed")
        self._quiet = self._far = 0  # the skip counts assumed the old speed
        # the guard must catch the robot within one step, and be armed (at 15 Hz) before
        # the robot can reach guard range: both distances grow with the speed
        step = self._speed * PHYSICS_DT
        self._guard_margin = max(_GUARD_MARGIN, 1.5 * step)
        self._near_range = max(_NEAR, self._guard_margin + 1.5 * SENSE_EVERY * step)
        self._vh = math.nan  # recompute the cached walking velocity

    # ------------------------------------------------------------------ observation
    @property
    def position(self) -> np.ndarray:
        """Robot centre (m), shape (2,)."""
        return np.array([self._x, self._y], dtype=float)

    @property
    def heading(self) -> float:
        """Heading (rad, in [-pi, pi), 0 = +x, counter-clockwise positive)."""
        return self._heading

    @property
    def desired_heading(self) -> float:
        """Heading the robot turns to when no obstacle is close (rad)."""
        return self._target

    @property
    def time(self) -> float:
        """Simulated time since the last reset (s): physics steps x 1/60."""
        return self._n * PHYSICS_DT

    @property
    def n_steps(self) -> int:
        """Physics steps since the last reset."""
        return self._n

    @property
    def n_engine_steps(self) -> int:
        """Of :attr:`n_steps`, those pymunk computed (the rest: open floor, no contact)."""
        return self._n_engine

    @property
    def walking(self) -> bool:
        """False after ``stop`` until ``go``."""
        return self._walking

    @property
    def avoiding(self) -> bool:
        """True while the avoidance behaviour overrides the desired heading."""
        return self._avoiding

    @property
    def autonomous(self) -> bool:
        """True after :meth:`steer` until the next ``left``/``right``."""
        return self._steering

    @property
    def gps_log(self) -> np.ndarray:
        """GPS samples, shape (n, 4): rows [t (s), x (m), y (m), heading (rad)]."""
        return np.array(self._gps, dtype=float).reshape(-1, 4)

    @property
    def at_goal(self) -> bool:
        """True when the robot centre is inside the goal disc."""
        gx, gy, gr = self.room.goal
        x, y = self._x, self._y
        return (x - gx) ** 2 + (y - gy) ** 2 <= gr * gr

    @property
    def collisions(self) -> int:
        """Contact begin events between the robot and walls/furniture."""
        return self._collisions

    @property
    def max_penetration(self) -> float:
        """Deepest contact penetration seen since reset (m); 0 without contacts."""
        return self._max_pen

    @property
    def lights_state(self) -> dict[str, bool]:
        """On/off state of each overhead light."""
        return dict(self._lights)

    @property
    def light_log(self) -> list[tuple[float, str, bool]]:
        """Each light change as (time s, light name, on)."""
        return list(self._light_log)

    def __repr__(self) -> str:
        x, y = self.position
        return (f"HomePlant(room={self.room.name!r}, t={self.time:.2f} s, x={x:.2f}, "
                f"y={y:.2f}, heading={self.heading:.2f}, walking={self.walking})")


def home_plant(room: str | Room = "study1", **params: Any) -> HomePlant:
    """Plugin ``plant:home``: a :class:`HomePlant` in ``room`` (a Room or the name of a
    built-in room, :data:`bcicore_robot.vocabulary.ROOMS`)."""
    return HomePlant(room_named(room), **params)
