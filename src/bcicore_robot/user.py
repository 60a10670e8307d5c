"""The simulated user of the closed loop: a route planned on the room and a user model.

:class:`RoutePlanner` is what the user knows about the room: the shortest free route to
the goal (any-angle, for the path-length metric) and the best way to get there with the
commands the menu offers: the robot walks straight and turns by one ``turn_angle`` step
per ``Left``/``Right`` selection, so the planner searches the lattice of (cell, heading
step) states, where walking costs its length and a turn costs ``turn_cost`` metres (a
selection is worth that much walking).

:class:`SimulatedUser` looks at the screen and the robot every session step and says
which option it attends, or None while it watches the robot. A command lands one
selection time after the user starts attending it, so the user judges turns and the Stop
at the pose the robot will have then (latency anticipated), and keeps attending an option
until it is selected or the screen changes (a real user keeps looking at the stimulus).
"""

from __future__ import annotations

import inspect
import json
import math
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from bcicore._validation import check_positive
from bcicore.errors import ValidationError
from bcicore.interface.menu import HierarchicalMenu

from .plants._rooms import Room

__all__ = ["RoutePlanner", "planner_for", "SimulatedUser"]

#: Lattice headings: step k is k * 45 degrees (the default turn angle of the plant).
_N_HEADINGS = 8
_STEPS = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _grid_graph(free: np.ndarray, resolution: float) -> tuple[Any, np.ndarray]:
    """8-connected undirected graph of the free cells; returns (csr graph, cell index)."""
    nx, ny = free.shape
    idx = -np.ones((nx, ny), dtype=np.int64)
    idx[free] = np.arange(int(free.sum()))
    rows, cols, w = [], [], []
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
        a = free[max(0, -dx):nx - max(0, dx), max(0, -dy):ny - max(0, dy)]
        b = free[max(0, dx):nx - max(0, -dx) or None, max(0, dy):ny - max(0, -dy) or None]
        ia = idx[max(0, -dx):nx - max(0, dx), max(0, -dy):ny - max(0, dy)]
        ib = idx[max(0, dx):nx - max(0, -dx) or None, max(0, dy):ny - max(0, -dy) or None]
        both = a & b
        rows.append(ia[both])
        cols.append(ib[both])
        w.append(np.full(int(both.sum()), math.hypot(dx, dy) * resolution))
    r, c, ww = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
    n = int(free.sum())
    graph = coo_matrix((np.r_[ww, ww], (np.r_[r, c], np.r_[c, r])), shape=(n, n)).tocsr()
    return graph, idx


class RoutePlanner:
    """What the simulated user knows about the room: routes to the goal.

    Two fields on a grid of ``resolution`` metres, both computed once (Dijkstra):

    - :meth:`distance`: the shortest free path to the goal centre (8-connected cells with
      more than ``clearance`` metres to walls and furniture), the reference of the
      path-length ratio.
    - :meth:`lattice_cost`: the cost to the goal of the robot at a cell walking on
      heading step ``k`` (``k * turn_angle``) when every turn step costs ``turn_cost``
      metres: the route a user can drive with the menu's Left/Right commands. Cells keep
      ``lattice_clearance`` to every surface (the robot walks there without triggering
      its avoidance), diagonal moves do not cut corners, and the route ends anywhere
      within ``goal_margin`` metres of the goal centre.

    Parameters
    ----------
    room : Room
    resolution : float
        Cell size (m).
    clearance : float
        Clearance (m) of the shortest-path cells.
    lattice_clearance : float
        Clearance (m) of the lattice cells (robot radius 0.15 m + 0.15 m, the avoidance's
        side trigger).
    turn_cost : float
        Metres of walking one turn is worth (a selection; the simulated user values it
        at walking speed x selection time, the walk a selection's time is worth).
    min_run : float
        Metres the robot walks straight after a turn before the next command can land
        (speed x selection time: 1 m at 0.25 m/s and 4 s).
    slide_cost : float
        Extra cost per metre (m/m) the robot slides along an obstacle that blocks a
        diagonal heading (avoidance manoeuvres are slower and less certain than walking).
    blocked_cost : float
        Extra cost (m) of a run in which the robot stands pressed against an obstacle.
    goal_margin : float or None
        The lattice route ends within this distance (m) of the goal centre, so that the
        Stop lands inside the goal disc; None = 0.7 x the goal radius.
    lookahead, sight_clearance : float
        Pure pursuit along the shortest path (:meth:`heading`, Coulter 1992).
    """

    def __init__(self, room: Room, resolution: float = 0.05, clearance: float = 0.3,
                 lattice_clearance: float = 0.3, turn_cost: float = 1.0,
                 min_run: float = 1.0, slide_cost: float = 1.0, blocked_cost: float = 3.0,
                 goal_margin: float | None = None,
                 lookahead: float = 0.8,
                 sight_clearance: float = 0.2):
        if not isinstance(room, Room):
            raise ValidationError("room", "a bcicore_robot Room", type(room).__name__)
        self.room = room
        self.resolution = check_positive(resolution, "resolution")
        self.clearance = float(clearance)
        self.lattice_clearance = float(lattice_clearance)
        self.turn_cost = float(turn_cost)
        self.min_run = float(min_run)
        self.slide_cost = float(slide_cost)
        self.blocked_cost = float(blocked_cost)
        self.goal_margin = 0.7 * room.goal[2] if goal_margin is None else float(goal_margin)
        self.lookahead = float(lookahead)
        self.sight_clearance = float(sight_clearance)
        nx = int(math.ceil(room.width / resolution))
        ny = int(math.ceil(room.height / resolution))
        xs = (np.arange(nx) + 0.5) * resolution
        ys = (np.arange(ny) + 0.5) * resolution
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        clear = room.clearance(pts).reshape(nx, ny)
        self.shape = (nx, ny)
        self.free = clear > self.clearance
        graph, idx = _grid_graph(self.free, resolution)
        goal_cell = self._nearest_free(self.free, room.goal[0], room.goal[1])
        field_ = np.full((nx, ny), np.inf)
        field_[self.free] = dijkstra(graph, indices=idx[goal_cell])
        self.distance_field = field_
        # nearest free cell of every cell (a robot close to a wall maps onto the grid)
        _, self._nearest = ndimage.distance_transform_edt(~self.free, return_indices=True)
        self.lattice_free = clear > self.lattice_clearance
        goal_d = np.hypot(gx - room.goal[0], gy - room.goal[1])
        self._build_lattice(self.lattice_free, goal_d <= self.goal_margin)
        _, self._lattice_nearest = ndimage.distance_transform_edt(
            ~self.lattice_free, return_indices=True)

    # ------------------------------------------------------------------ the lattice
    def _runs(self, free: np.ndarray, k: int, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Where ``n_steps`` steps on commanded heading step ``k`` take the robot.

        Each step moves one cell along ``k`` if free (no corner cutting); a diagonal
        heading blocked that way slides one cell along the free one of its two axis
        components (the plant walks along the obstacle until the commanded direction is
        clear); otherwise the robot stays (pressed against the obstacle). Returns the
        end cell of every cell ``(nx, ny, 2)`` and the extra cost (m) of the run:
        ``slide_cost`` per metre slid, ``blocked_cost`` once if it stood still.
        """
        nx, ny = free.shape
        dx, dy = _STEPS[k]
        ci, cj = np.nonzero(free)
        extra = np.zeros(ci.size)
        stuck = np.zeros(ci.size, dtype=bool)

        def ok(i: np.ndarray, j: np.ndarray, sx: int, sy: int) -> np.ndarray:
            a, b = i + sx, j + sy
            inside = (a >= 0) & (a < nx) & (b >= 0) & (b < ny)
            res = np.zeros(i.size, dtype=bool)
            res[inside] = free[a[inside], b[inside]]
            if sx and sy:  # no corner cutting
                res[inside] &= free[a[inside], j[inside]] & free[i[inside], b[inside]]
            return res

        for _ in range(n_steps):
            go = ok(ci, cj, dx, dy)
            ci, cj = ci + go * dx, cj + go * dy
            rest = ~go
            if dx and dy:
                for sx, sy in ((dx, 0), (0, dy)):
                    slide = rest & ok(ci, cj, sx, sy)
                    ci, cj = ci + slide * sx, cj + slide * sy
                    extra += slide * self.slide_cost * self.resolution
                    rest &= ~slide
            stuck |= rest
        extra += stuck * self.blocked_cost
        end = np.zeros((nx, ny, 2), dtype=np.int64)
        cost = np.full((nx, ny), np.inf)
        fi, fj = np.nonzero(free)
        end[fi, fj, 0], end[fi, fj, 1] = ci, cj
        cost[fi, fj] = extra
        return end, cost

    def _build_lattice(self, free: np.ndarray, goal: np.ndarray) -> None:
        """Cost to the goal of every (cell, heading step): :attr:`lattice`.

        Edges: walk one cell on (its length; sliding or standing against an obstacle
        as in :meth:`_runs`), or turn one step and walk the ``min_run`` the robot covers
        before the next command can land (``turn_cost`` + that length + the run's
        extra): turns closer together than one selection, or a Stop sooner than one
        selection after a turn, are not on the menu. Dijkstra from the goal states on
        the reversed graph.
        """
        nx, ny = free.shape
        node = np.arange(nx * ny).reshape(nx, ny)
        cells = node[free]
        fi, fj = np.nonzero(free)
        self._step_end, self._step_extra, self._run_end, self._run_extra = [], [], [], []
        src, dst, cost = [], [], []
        for k, (dx, dy) in enumerate(_STEPS):
            step = math.hypot(dx, dy) * self.resolution
            end1, extra1 = self._runs(free, k, 1)
            m = max(int(round(self.min_run / step)), 1)
            endm, extram = self._runs(free, k, m)
            self._step_end.append(end1)
            self._step_extra.append(extra1 + step)
            self._run_end.append(endm)
            self._run_extra.append(extram + m * step + self.turn_cost)
            moved = (end1[fi, fj, 0] != fi) | (end1[fi, fj, 1] != fj)
            src.append(cells[moved] * _N_HEADINGS + k)
            dst.append(node[end1[fi, fj, 0], end1[fi, fj, 1]][moved] * _N_HEADINGS + k)
            cost.append((extra1[fi, fj] + step)[moved])
        for k in range(_N_HEADINGS):
            for turn in (1, -1):
                k2 = (k + turn) % _N_HEADINGS
                endm = self._run_end[k2]
                src.append(cells * _N_HEADINGS + k)
                dst.append(node[endm[fi, fj, 0], endm[fi, fj, 1]] * _N_HEADINGS + k2)
                cost.append(self._run_extra[k2][fi, fj])
        s, d, c = np.concatenate(src), np.concatenate(dst), np.concatenate(cost)
        n = nx * ny * _N_HEADINGS
        reverse = coo_matrix((c, (d, s)), shape=(n, n)).tocsr()
        goal_cells = node[goal & free]
        if goal_cells.size == 0:
            raise ValidationError("room", "a goal reachable on the lattice (free cells "
                                  f"within {self.goal_margin} m of its centre)", self.room.name)
        starts = (goal_cells[:, None] * _N_HEADINGS + np.arange(_N_HEADINGS)).ravel()
        dist = dijkstra(reverse, indices=starts, min_only=True)
        self.lattice = np.asarray(dist).reshape(nx, ny, _N_HEADINGS)

    @staticmethod
    def _nearest_free(free: np.ndarray, x: float, y: float, res: float = 0.05
                      ) -> tuple[int, int]:
        nx, ny = free.shape
        i = min(max(int(x / res), 0), nx - 1)
        j = min(max(int(y / res), 0), ny - 1)
        if free[i, j]:
            return i, j
        ii, jj = np.nonzero(free)
        k = int(np.argmin((ii - i) ** 2 + (jj - j) ** 2))
        return int(ii[k]), int(jj[k])

    def _cell(self, x: float, y: float) -> tuple[int, int]:
        i = min(max(int(x / self.resolution), 0), self.shape[0] - 1)
        j = min(max(int(y / self.resolution), 0), self.shape[1] - 1)
        return i, j

    def _free_cell(self, x: float, y: float) -> tuple[int, int]:
        i, j = self._cell(x, y)
        return int(self._nearest[0][i, j]), int(self._nearest[1][i, j])

    def _lattice_cell(self, x: float, y: float) -> tuple[int, int]:
        i, j = self._cell(x, y)
        return int(self._lattice_nearest[0][i, j]), int(self._lattice_nearest[1][i, j])

    # ------------------------------------------------------------------ queries
    def distance(self, position: Any) -> float:
        """Shortest free path length (m) from ``position`` to the goal centre."""
        i, j = self._free_cell(position[0], position[1])
        return float(self.distance_field[i, j])

    @staticmethod
    def heading_step(heading: float, turn_angle: float = math.pi / 4) -> int:
        """The lattice step ``k`` nearest to ``heading`` (rad)."""
        return int(round(heading / turn_angle)) % _N_HEADINGS

    def lattice_cost(self, position: Any, heading: float) -> float:
        """Cost (m, turns at ``turn_cost``) to the goal walking on ``heading``'s step."""
        i, j = self._lattice_cell(position[0], position[1])
        return float(self.lattice[i, j, self.heading_step(heading)])

    def turn(self, position: Any, heading: float) -> int:
        """The best command at ``position`` walking on ``heading``: +1 left, -1 right, 0 on.

        Compares walking one cell on with turning here (and walking ``min_run`` on the
        new heading); walking on wins ties, so the user turns at the last cell where
        turning is no worse.
        """
        i, j = self._lattice_cell(position[0], position[1])
        k = self.heading_step(heading)
        on = self._edge_cost(i, j, k, 0)
        left = self._edge_cost(i, j, k, 1)
        right = self._edge_cost(i, j, k, -1)
        lowest = min(on, left, right)
        if not math.isfinite(lowest) or on <= lowest + 1e-9:
            return 0
        return 1 if left <= right else -1

    def _edge_cost(self, i: int, j: int, k: int, turn: int) -> float:
        """Cost to the goal of walking on (turn 0) or turning by ``turn`` at cell (i, j)."""
        if turn == 0:
            end, extra = self._step_end[k], self._step_extra[k]
            if end[i, j, 0] == i and end[i, j, 1] == j:
                return math.inf  # pressed against an obstacle: walking on gets nowhere
            k2 = k
        else:
            k2 = (k + turn) % _N_HEADINGS
            end, extra = self._run_end[k2], self._run_extra[k2]
        return float(extra[i, j]) + float(self.lattice[end[i, j, 0], end[i, j, 1], k2])

    def heading(self, position: Any) -> float:
        """Direction (rad) to the farthest visible path point within ``lookahead`` metres.

        "Visible": the straight segment to it keeps ``sight_clearance`` from walls and
        furniture, so the aim never cuts a corner through a wall.
        """
        i, j = self._free_cell(position[0], position[1])
        f = self.distance_field
        nx, ny = self.shape
        path = [(i, j)]
        for _ in range(int(self.lookahead / self.resolution)):
            best, bi, bj = f[i, j], i, j
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    a, b = i + di, j + dj
                    if 0 <= a < nx and 0 <= b < ny and f[a, b] < best:
                        best, bi, bj = f[a, b], a, b
            if (bi, bj) == (i, j):
                break
            i, j = bi, bj
            path.append((i, j))
        x0, y0 = float(position[0]), float(position[1])
        gx, gy, _ = self.room.goal
        tx, ty = gx, gy
        for k in range(len(path) - 1, 0, -1):
            px = (path[k][0] + 0.5) * self.resolution
            py = (path[k][1] + 0.5) * self.resolution
            s = np.linspace(0.0, 1.0, 8)[1:]
            seg = np.column_stack([x0 + s * (px - x0), y0 + s * (py - y0)])
            if k <= 2 or self.room.clearance(seg).min() > self.sight_clearance:
                tx, ty = px, py
                break
        if math.hypot(tx - x0, ty - y0) < 1e-9:
            tx, ty = gx, gy
        return math.atan2(ty - y0, tx - x0)


@lru_cache(maxsize=8)
def _cached_planner(room_json: str, params: tuple[tuple[str, Any], ...]) -> RoutePlanner:
    return RoutePlanner(Room.from_dict(json.loads(room_json)), **dict(params))


def planner_for(room: Room, **params: Any) -> RoutePlanner:
    """A :class:`RoutePlanner` of ``room``, shared by every session on an equal room.

    Keyed on the room's geometry (``Room.to_dict``) and the planner parameters, at most
    8 planners are kept (least recently used go first), so a long batch of sessions in
    one process builds each room's fields once and memory stays bounded.
    """
    defaults = {name: p.default for name, p in inspect.signature(RoutePlanner).parameters.items()
                if name != "room"}
    unknown = sorted(set(params) - set(defaults))
    if unknown:
        raise ValidationError("params", f"RoutePlanner parameters {sorted(defaults)}", unknown)
    key = json.dumps(room.to_dict(), sort_keys=True)
    return _cached_planner(key, tuple(sorted({**defaults, **params}.items())))


class SimulatedUser:
    """A user who knows the menu and the room and wants one thing per trial.

    Parameters
    ----------
    goal : {"low_level", "hierarchical"}
        Drive the robot to the goal through Train | New | Left/Right/Stop, or run the
        learned skill through Test | task and help (Guide) when it asks.
    task : str or None
        The skill to run (hierarchical) or improve (low-level with an existing task).
        A low-level user with None adopts the task the menu creates for it.
    save : bool
        Save the demonstration when the robot stopped in the goal region (else discard).
    lights : dict or None
        Light states the user wants while the robot drives itself (multitasking, e.g.
        ``{"left": True, "right": True}``).
    selection_time : float
        Seconds the user expects a selection to take before it has experience of its own
        (e.g. its calibration's median latency): it plans for the command landing that
        late.
    stop_margin : float
        The user starts a Stop when the robot will stand at least this far (m) inside the
        goal disc when the Stop lands.
    latencies : list or None
        The user's memory of its own steering latencies: seconds from starting to attend
        a command while it watched the walking robot to the command's selection. The
        user appends to it (pass one list to every trial of a user to carry experience
        across trials; None: a memory of this trial only). With at least
        ``min_experience`` of them, the user expects the median of the last ``memory``
        (rounded up to ``step``) instead of ``selection_time``: a user learns how long its
        BCI takes (Stop and turn timing depends on it).
    memory, min_experience : int
    step : float
        Resolution (s) of the expected selection time (the session's step).
    max_selection_time : float or None
        Longest selection time the user plans with (s; None: no bound). Beyond it a
        command lands more than a room's corner past where it was meant (speed x time:
        1 m at 4 s) and a Stop planned for it is due nowhere in the room, so the user
        plans as if commands landed this late and relies on re-planning (below) for
        those that land later: the bound on the wait of the anticipation. Default 4 s
        (the seed's selection time, at which the Study-I room is crossed in 7
        selections).
    replan : bool
        A steering command that has not landed one expected selection time after the
        user began attending it is re-planned from where the robot is: if the command
        the user would start now differs (a turn no longer due, the other turn, the
        Stop), the user attends that one (or watches) instead of waiting on a command
        that would land in the wrong place.

    Notes
    -----
    The user sees what a user sees: the screen, the robot's pose, the heading it
    commanded (:attr:`HomePlant.desired_heading`) and the room; it never reads the
    selector. A wrong selection is seen on the screen or in the robot's motion and
    corrected from there (Back, No, Continue, or the turn back).
    """

    def __init__(self, goal: str = "low_level", task: str | None = None, save: bool = True,
                 lights: Mapping[str, bool] | None = None, selection_time: float = 4.0,
                 stop_margin: float = 0.1, latencies: list | None = None, memory: int = 9,
                 min_experience: int = 3, step: float = 0.25,
                 max_selection_time: float | None = 4.0, replan: bool = True):
        if goal not in ("low_level", "hierarchical"):
            raise ValidationError("goal", "'low_level' or 'hierarchical'", goal)
        self.goal = goal
        self.task = task
        self.save = save
        self.lights = dict(lights or {})
        self.prior_selection_time = check_positive(selection_time, "selection_time")
        self.selection_time = self.prior_selection_time
        self.stop_margin = float(stop_margin)
        self.latencies = [] if latencies is None else latencies
        self.memory = int(memory)
        self.min_experience = int(min_experience)
        self.step = check_positive(step, "step")
        self.max_selection_time = (None if max_selection_time is None else check_positive(
            max_selection_time, "max_selection_time"))
        if not isinstance(replan, bool | np.bool_):
            raise ValidationError("replan", "True or False", replan)
        self.replan = bool(replan)
        self._expect()
        self._planner: RoutePlanner | None = None
        self._planner_key: tuple[int, float] | None = None
        self._planner_room: Room | None = None
        self.reset()

    def reset(self) -> None:
        """A new trial: nothing attended yet."""
        self._attending: tuple[tuple[Any, ...], str] | None = None

        self.last_label: str | None = None  # what the user last attended (for confirms)
        self._since: float | None = None  # when it began a command while watching
        self._begun: float | None = None  # when it began attending the current option
        self._watching = False

    def _expect(self) -> None:
        recent = self.latencies[-self.memory:] if self.memory > 0 else []
        if len(recent) >= max(self.min_experience, 1):
            t = float(np.median(recent))
            self.selection_time = max(self.step, math.ceil(t / self.step - 1e-9) * self.step)
        else:
            self.selection_time = self.prior_selection_time
        if self.max_selection_time is not None:
            self.selection_time = min(self.selection_time, self.max_selection_time)

    def selected(self, time: float | None = None) -> None:
        """The session delivered a selection (at plant ``time``): the user looks again at
        what to do next, and remembers how long a steering command took."""
        if time is not None and self._since is not None:
            self.latencies.append(float(time) - self._since)
            self._expect()
        self._attending = None
        self._since = None
        self._begun = None

    # ------------------------------------------------------------------ steering
    def _landing(self, plant: Any, T: float) -> np.ndarray:
        """Where the robot will be when a command started now lands (straight walk)."""
        pos = plant.position
        if not plant.walking:
            return pos
        h = plant.desired_heading
        ray = pos + np.linspace(0.0, plant.speed * T, 9)[:, None] * np.array(
            [math.cos(h), math.sin(h)])
        free = plant.room.clearance(ray) > plant.robot_radius + 0.05
        if free.all():
            return ray[-1]
        # the robot cannot walk through: it stops short (and walks along the obstacle)
        return ray[max(int(np.argmin(free)) - 1, 0)]

    def _stop_now(self, plant: Any, T: float) -> bool:
        """Start the Stop now: it lands with the robot deepest inside the goal disc."""
        gx, gy, gr = plant.room.goal
        pos = plant.position
        h = plant.desired_heading
        u = (math.cos(h), math.sin(h))
        along = (gx - pos[0]) * u[0] + (gy - pos[1]) * u[1]
        across = abs((gx - pos[0]) * u[1] - (gy - pos[1]) * u[0])
        inside = gr - self.stop_margin
        if across >= inside:
            return False
        travel = plant.speed * T
        # landing point inside the disc, and waiting longer would not land nearer the
        # centre (the closest approach is at most one step beyond the landing point)
        return along - travel <= plant.speed * 0.25 and (
            math.hypot(along - travel, across) <= inside)

    def planner(self, plant: Any) -> RoutePlanner:
        """The user's knowledge of the plant's room (commands land every T seconds)."""
        min_run = round(plant.speed * self.selection_time, 3)
        if self._planner is None or self._planner_key != (id(plant.room), min_run) or (
                self._planner_room is not plant.room):
            # a turn costs one selection: as long as walking speed x selection time
            self._planner = planner_for(plant.room, min_run=min_run, turn_cost=min_run)
            self._planner_key = (id(plant.room), min_run)
            self._planner_room = plant.room
        return self._planner

    def steer(self, plant: Any) -> str | None:
        """Left, Right, Stop or None (keep watching), for a command landing in T seconds."""
        T = self.selection_time
        planner = self.planner(plant)
        if not plant.walking:
            return "Stop" if plant.at_goal else None
        if self._stop_now(plant, T):
            return "Stop"
        turn = planner.turn(self._landing(plant, T), plant.desired_heading)
        return None if turn == 0 else ("Left" if turn > 0 else "Right")

    # ------------------------------------------------------------------ screens
    def _want(self, menu: HierarchicalMenu, plant: Any) -> str | None:
        """The label the user wants on the current screen, or None (watch the robot)."""
        opts = menu.options
        state = menu.state
        hier = self.goal == "hierarchical"
        if state == "top":
            return "Test" if hier else "Train"
        if state == "train":
            if hier:
                return "Back"
            existing = self.task is not None and self.task in menu.tasks
            return "Existing" if existing else "New"
        if state in ("train_tasks", "test_tasks"):
            wanted = (state == "test_tasks") == hier
            if wanted and self.task in opts:
                return str(self.task)
            return "More" if wanted and "More" in opts else "Back"
        # a misread New (or another task of the list) makes this demonstration train a
        # task the user does not want: leave and discard it, or the skill's data splits
        wrong_task = not hier and self.task is not None and menu.task != self.task
        if state == "navigate":
            if (hier and menu.mode != "guided") or wrong_task:
                return "Stop"  # got here by mistake: leave
            if not hier and self.task is None and menu.mode == "new":
                self.task = menu.task  # the task this user is demonstrating
            return self.steer(plant)
        if state == "save":
            wanted_demo = (not hier or menu.mode == "guided") and not wrong_task
            at_goal = plant.at_goal and not plant.walking
            # the robot offers to take over (it knows the way again): a saving user
            # hands control back rather than guiding it all the way
            handback = menu.mode == "guided" and menu.notice == "certain" and self.save
            if wanted_demo and not at_goal and not handback:
                return "Continue"
            return "Save" if wanted_demo and self.save else "Discard"
        if state == "confirm":
            return "Yes" if menu.pending == self.last_label else "No"
        if state == "auto":
            for side, want in self.lights.items():
                label = f"Light {side} {'on' if want else 'off'}"
                if label in opts:
                    return label
            return None
        if state == "uncertain":
            return "Guide"  # to the goal, or until the robot offers to take over again
        return None

    def attend(self, menu: HierarchicalMenu, plant: Any) -> int | None:
        """Index of the option the user attends on the current screen, or None (watch).

        Once the user attends an option it keeps attending it until a selection arrives
        (:meth:`selected`) or the screen changes; only a Stop that has become due
        pre-empts a turn in progress.
        """
        opts = menu.options
        key = (menu.state, menu.page, opts)
        if self._attending is not None and self._attending[0] == key:
            label = self._attending[1]
            if menu.state == "navigate" and label != "Stop" and plant.walking and (
                    self._stop_now(plant, self.selection_time)):
                label = "Stop"
                self._attending = (key, label)
                self._since = None  # not begun from watching: no latency to learn from
            elif self._overdue(menu, plant, label):
                now = self._want(menu, plant)
                if now != label:  # the turn would land in the wrong place: re-plan
                    return self._begin(menu, plant, key, now)
            self.last_label = label
            return opts.index(label)
        return self._begin(menu, plant, key, self._want(menu, plant))

    def _overdue(self, menu: HierarchicalMenu, plant: Any, label: str) -> bool:
        """A turn attended longer than the expected selection time while walking."""
        return (self.replan and menu.state == "navigate" and label in ("Left", "Right")
                and plant.walking and self._begun is not None
                and plant.time - self._begun >= self.selection_time - 1e-9)

    def _begin(self, menu: HierarchicalMenu, plant: Any, key: tuple, wanted: str | None
               ) -> int | None:
        """Start attending ``wanted`` (None: watch the robot)."""
        opts = menu.options
        self.last_label = wanted
        if wanted is None:
            self._attending = None
            self._watching = menu.state == "navigate" and plant.walking
            return None
        # a command begun while watching the walking robot: its latency is what the user
        # anticipates when it steers
        self._since = plant.time if self._watching else None
        self._begun = plant.time
        self._watching = False
        self._attending = (key, wanted)
        return opts.index(wanted)

