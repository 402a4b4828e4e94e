"""Frontier-based exploration (Yamauchi 1997), the paper's baseline [33], on the 27-action space.

An occupancy grid is built from the obstacle scans of the frames (free along each bearing up
to its obstacle, occupied at the obstacle). Agent cells (the 0.25 m navigation grid) are
traversable when every occupancy cell within the agent radius is known free; frontier cells
are traversable cells next to unknown space. The agent plans a breadth-first path to the
closest frontier over traversable cells, moves along it facing where it goes, turns towards
the unknown once there, and stops when no frontier is reachable.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from essg_policy.scan import ScanParams, bin_bearings
from essg_sim_bridge.navigation import heading_of_yaw

UNKNOWN, FREE, OCCUPIED = 0, 1, 2
# agent-frame (forward, left) offsets of the 9 moves, NavAction order
MOVE_OFFSETS = ((0, 0), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))


def action_index(move: int, rotate: int) -> int:
    """The action index of ``move`` (0..8, NavAction order) and ``rotate`` (-1, 0, +1)."""
    return move * 3 + (rotate + 1)


@dataclass(frozen=True)
class FrontierParams:
    """Grid sizes and radii of the frontier explorer (metres)."""

    cell: float = 0.25              # the agent's grid (m)
    resolution: float = 0.125       # occupancy grid (m)
    size: float = 24.0              # occupancy grid side (m), centred on the start
    agent_radius: float = 0.2       # m
    frontier_radius: float = 0.5    # unknown space within this of a cell makes it a frontier (m)
    # where the agent may stand: 'no_obstacle' (its centre seen free and no obstacle seen within
    # agent_radius) or 'all_free' (every cell within agent_radius seen free: the first version, which
    # stopped early where the scan's rays leave unseen cells between them, e.g. FloorPlan229 seed 3)
    traversable: str = 'no_obstacle'
    # the target: the nearest agent cell with at least min_gain frontier occupancy cells (unknown, touching seen
    # free space) within gain_radius (the nearest frontier when none has; 0: the nearest frontier). A gain skips
    # the unseen gaps and corners left in an explored room for the open unknown beyond a door (the wall-bounded
    # unknown behind a seen wall is no frontier, so it does not count).
    min_gain: int = 0
    gain_radius: float = 1.0        # m

    def __post_init__(self):
        if self.traversable not in ('no_obstacle', 'all_free'):
            raise ValueError(f"traversable must be 'no_obstacle' or 'all_free', got {self.traversable!r}")
        if self.min_gain < 0 or self.gain_radius <= 0:
            raise ValueError(f'min_gain must be >= 0 and gain_radius > 0, got {self.min_gain}, {self.gain_radius}')

    def same_grid(self, other: FrontierParams) -> bool:
        """Whether ``other`` draws the same occupancy grid (it may plan otherwise)."""
        fields = ('cell', 'resolution', 'size', 'agent_radius')
        return all(getattr(self, f) == getattr(other, f) for f in fields)


class OccupancyGrid:
    """An occupancy grid of obstacle scans (unknown / free / occupied, ``resolution`` cells, centred on the
    episode's start) and its frontier cells: what the frontier explorer plans on and the learned policy's
    egocentric map (essg_policy.egomap) shows."""

    def __init__(self, params: FrontierParams = FrontierParams(), scan: ScanParams | None = None):
        self.p, self.scan_params = params, scan or ScanParams()
        self.reset()

    def reset(self, origin: tuple[float, float] = (0.0, 0.0)) -> None:
        """Forget everything: an unknown occupancy grid centred on ``origin`` (x, y in metres)."""
        n = int(round(self.p.size / self.p.resolution))
        self.grid = np.zeros((n, n), np.uint8)
        self.origin = np.asarray(origin, float) - self.p.size / 2
        self._frontier = np.zeros_like(self.grid, bool)
        self._bearings: np.ndarray | None = None

    def _cells(self, xy: np.ndarray) -> np.ndarray:
        return np.floor((xy - self.origin) / self.p.resolution).astype(int)

    def integrate(self, position, yaw: float, scan: np.ndarray, K: np.ndarray, width: int) -> None:
        """Mark the occupancy cells along each bearing of ``scan`` free up to its range (at most
        ``max_range``), and the obstacle's cell occupied when the range is below ``max_range``.

        All bearings at once. The grid is the one marking bearing after bearing gives: a cell occupied before
        stays occupied (no ray frees it), an obstacle's cell is occupied whichever bearing passed it free, and
        every other cell a ray crossed is free.
        """
        if self._bearings is None or len(self._bearings) != len(scan):
            self._bearings = bin_bearings(K, width, len(scan))
        start = np.asarray(position[:2], float)
        n = self.grid.shape[0]
        angles = (yaw + self._bearings).tolist()
        directions = np.array([[math.cos(a), math.sin(a)] for a in angles]).reshape(-1, 2)   # math: as before
        ranges = np.asarray(scan, np.float64)
        half_cell, max_range = self.p.resolution / 2, self.scan_params.max_range
        # np.arange(0, reach, half_cell) of each bearing: i * half_cell for i < ceil(reach / half_cell)
        counts = [max(0, math.ceil(min(r, max_range) / half_cell)) for r in ranges.tolist()]
        ray = np.repeat(np.arange(len(counts)), counts)
        steps = (np.arange(len(ray)) - np.repeat(np.cumsum(counts) - counts, counts)) * half_cell
        cells = self._cells(start + steps[:, None] * directions[ray])
        cells = cells[(cells >= 0).all(axis=1) & (cells < n).all(axis=1)]
        free = self.grid[cells[:, 0], cells[:, 1]] != OCCUPIED
        self.grid[cells[free, 0], cells[free, 1]] = FREE
        hit = np.isfinite(ranges) & (ranges < max_range)
        if hit.any():
            cells = self._cells(start + ranges[hit][:, None] * directions[hit])
            cells = cells[(cells >= 0).all(axis=1) & (cells < n).all(axis=1)]
            self.grid[cells[:, 0], cells[:, 1]] = OCCUPIED

    def cell_of(self, position) -> np.ndarray:
        """The (2,) grid cell of ``position`` (x, y in metres; may lie outside the grid)."""
        return self._cells(np.asarray(position[:2], float))

    def footprint(self, position) -> tuple[slice, slice]:
        """The grid cells under the agent at ``position`` (within ``agent_radius``), clipped to the grid."""
        n = self.grid.shape[0]
        lo = np.clip(self._cells(np.asarray(position[:2]) - self.p.agent_radius), 0, n - 1)
        hi = np.clip(self._cells(np.asarray(position[:2]) + self.p.agent_radius), 0, n - 1)
        return slice(lo[0], hi[0] + 1), slice(lo[1], hi[1] + 1)

    def _mark_footprint(self, position) -> None:
        """The agent stands here: the cells under it are free."""
        window = self.grid[self.footprint(position)]
        window[window == UNKNOWN] = FREE

    def _update_frontier_cells(self) -> None:
        """Occupancy cells that are unknown and touch a known-free cell: the true frontier.

        Unknown space enclosed by obstacles (inside furniture, behind walls) never touches
        free space, so it never attracts the agent.
        """
        free = self.grid == FREE
        touch = np.zeros_like(free)
        touch[1:, :] |= free[:-1, :]
        touch[:-1, :] |= free[1:, :]
        touch[:, 1:] |= free[:, :-1]
        touch[:, :-1] |= free[:, 1:]
        self._frontier = (self.grid == UNKNOWN) & touch

    @property
    def frontier(self) -> np.ndarray:
        """(n, n) bool: the frontier cells of the last ``observe``."""
        return self._frontier

    def observe(self, position, yaw: float, scan: np.ndarray | None, K: np.ndarray | None, width: int) -> None:
        """One step's update: the agent's footprint free, the scan integrated (none: the footprint only), the
        frontier recomputed."""
        self._mark_footprint(position)
        if scan is not None and K is not None:
            self.integrate(position, yaw, scan, K, width)
        self._update_frontier_cells()


class FrontierExplorer(OccupancyGrid):
    """Stateful: feed it each step's pose and scan, get an action index."""

    name = 'frontier'

    def reset(self, origin: tuple[float, float] = (0.0, 0.0)) -> None:
        """Forget everything: an unknown occupancy grid centred on ``origin`` (x, y in metres)."""
        super().reset(origin)
        self.blocked: set[tuple[int, int]] = set()
        self.explored: set[tuple[int, int]] = set()   # frontier targets already reached and looked at
        self.last: tuple[tuple[int, int], int] | None = None  # (cell, move) of the previous action
        self.turns = 0

    # planning ---------------------------------------------------------------------------------
    def _agent_cell(self, position) -> tuple[int, int]:
        return int(round(position[0] / self.p.cell)), int(round(position[1] / self.p.cell))

    def _window(self, cell: tuple[int, int], radius: float) -> np.ndarray:
        centre = np.array(cell, float) * self.p.cell
        lo, hi = self._cells(centre - radius), self._cells(centre + radius)
        n = self.grid.shape[0]
        lo, hi = np.clip(lo, 0, n - 1), np.clip(hi, 0, n - 1)
        return self.grid[lo[0]:hi[0] + 1, lo[1]:hi[1] + 1]

    def traversable(self, cell: tuple[int, int]) -> bool:
        """Whether the agent can stand on agent grid ``cell``: not seen blocked, and (params.traversable)
        its centre seen free with no obstacle seen within the agent radius, or every cell there seen free.

        A move onto a cell that turns out blocked is remembered (``blocked``), so the lenient rule
        costs at most a step per wrong guess.
        """
        if cell in self.blocked:
            return False
        window = self._window(cell, self.p.agent_radius)
        if self.p.traversable == 'all_free':
            return bool((window == FREE).all())
        centre = self._cells(np.array(cell, float) * self.p.cell)
        n = self.grid.shape[0]
        if not ((centre >= 0).all() and (centre < n).all()) or self.grid[centre[0], centre[1]] != FREE:
            return False
        return not bool((window == OCCUPIED).any())

    def is_frontier(self, cell: tuple[int, int]) -> bool:
        """Whether agent grid ``cell`` has unknown space within ``frontier_radius`` and was not explored yet."""
        if cell in self.explored:
            return False
        centre = np.array(cell, float) * self.p.cell
        n = self.grid.shape[0]
        lo = np.clip(self._cells(centre - self.p.frontier_radius), 0, n - 1)
        hi = np.clip(self._cells(centre + self.p.frontier_radius), 0, n - 1)
        return bool(self._frontier[lo[0]:hi[0] + 1, lo[1]:hi[1] + 1].any())

    def plan(self, start: tuple[int, int], max_cells: int = 4000, *, min_gain: int | None = None,
             fallback: bool = True) -> list[tuple[int, int]] | None:
        """Cells from ``start`` to the target frontier cell other than ``start`` (the closest one, or the closest
        with ``min_gain`` (default ``params.min_gain``) frontier occupancy cells around it when one is reachable,
        else the closest unless not ``fallback``); None: no frontier."""
        min_gain = self.p.min_gain if min_gain is None else min_gain
        parent = {start: start}
        queue = deque([start])
        gain = self._gain_counter() if min_gain else None
        nearest = None
        while queue and len(parent) < max_cells:
            cell = queue.popleft()
            if cell != start and self.is_frontier(cell):
                if gain is None or gain(cell) >= min_gain:
                    return _path_to(cell, parent)
                if fallback and nearest is None:
                    nearest = cell
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    nxt = (cell[0] + dx, cell[1] + dy)
                    if nxt not in parent and (dx or dy) and self.traversable(nxt):
                        parent[nxt] = cell
                        queue.append(nxt)
        return None if nearest is None else _path_to(nearest, parent)

    def _gain_counter(self):
        """A function of an agent cell: the frontier occupancy cells within ``gain_radius`` of it (a summed-area
        table of this step's frontier, so each cell costs four lookups)."""
        table = np.zeros((self.grid.shape[0] + 1, self.grid.shape[1] + 1), np.int32)
        table[1:, 1:] = self._frontier.cumsum(0).cumsum(1)
        n, radius = self.grid.shape[0], self.p.gain_radius

        def frontier_around(cell: tuple[int, int]) -> int:
            centre = np.array(cell, float) * self.p.cell
            lo = np.clip(self._cells(centre - radius), 0, n - 1)
            hi = np.clip(self._cells(centre + radius), 0, n - 1) + 1
            return int(table[hi[0], hi[1]] - table[lo[0], hi[1]] - table[hi[0], lo[1]] + table[lo[0], lo[1]])
        return frontier_around

    def frontier_left(self, position, min_gain: int) -> bool:
        """Whether a frontier with ``min_gain`` frontier cells around it is reachable from ``position`` on the
        grid as it is (no scan integrated)."""
        return self.plan(self._agent_cell(position), min_gain=min_gain, fallback=False) is not None

    # acting -----------------------------------------------------------------------------------
    def act(self, position, yaw: float, scan: np.ndarray, K: np.ndarray, width: int, *,
            observed: bool = False) -> int:
        """The next action for the pose and scan of this step (the stop when no frontier is reachable);
        ``observed``: the grid has this step's scan already (``observe`` was called for it)."""
        cell = self._agent_cell(position)
        heading = heading_of_yaw(yaw)
        if self.last is not None and self.last[0] == cell and self.last[1] != 0:
            forward, left = MOVE_OFFSETS[self.last[1]]
            self.blocked.add(_offset_cell(cell, yaw, forward, left))   # the move was blocked
        if not observed:
            self.observe(position, yaw, scan, K, width)
        self.turns = self.turns + 1 if self.last is not None and self.last[0] == cell else 0
        rotate = self._turn_to_unknown(cell, heading)
        if rotate and self.turns < 3:      # first look around where we stand
            move = 0
        else:
            self.explored.add(cell)        # looked around here: never a target again
            path = self.plan(cell)
            if path is None:
                return action_index(0, 0)  # nothing left to explore: stop
            move = _move_towards(cell, path[1], heading)
            rotate = _rotation_towards(heading, path[1][0] - cell[0], path[1][1] - cell[1])
        self.last = (cell, move)
        return action_index(move, rotate)

    def _turn_to_unknown(self, cell: tuple[int, int], heading: int, min_unknown: int = 12) -> int:
        """+1 / -1 to face the side with the most unknown space nearby; 0 when the view ahead is best."""
        scores = {}
        for rotate in (0, 1, -1, 2):
            h = (heading + rotate) % 4
            dx, dy = ((1, 0), (0, 1), (-1, 0), (0, -1))[h]
            ahead = (cell[0] + 3 * dx, cell[1] + 3 * dy)
            scores[rotate] = int((self._window(ahead, 0.75) == UNKNOWN).sum())
        best = max(scores, key=lambda r: (scores[r], -abs(r)))
        if best == 0 or scores[best] < min_unknown:
            return 0
        return 1 if best == 2 else best


def _path_to(cell: tuple[int, int], parent: dict) -> list[tuple[int, int]]:
    """The breadth-first search's path from its start to ``cell``, start first."""
    path = [cell]
    while parent[path[-1]] != path[-1]:
        path.append(parent[path[-1]])
    return path[::-1]


def _offset_cell(cell, yaw: float, forward: int, left: int) -> tuple[int, int]:
    heading = heading_of_yaw(yaw)
    fx, fy = ((1, 0), (0, 1), (-1, 0), (0, -1))[heading]
    return cell[0] + forward * fx - left * fy, cell[1] + forward * fy + left * fx


def _move_towards(cell, target, heading: int) -> int:
    dx, dy = target[0] - cell[0], target[1] - cell[1]
    fx, fy = ((1, 0), (0, 1), (-1, 0), (0, -1))[heading]
    forward, left = dx * fx + dy * fy, -dx * fy + dy * fx
    return MOVE_OFFSETS.index((int(np.sign(forward)), int(np.sign(left))))


def _rotation_towards(heading: int, dx: int, dy: int) -> int:
    """Turn by at most 90 degrees towards the travel direction (so the camera sees the way)."""
    want = int(round(math.atan2(dy, dx) / (math.pi / 2))) % 4
    diff = (want - heading) % 4
    return {0: 0, 1: 1, 2: 1, 3: -1}[diff]
