"""Navigation on a 0.25 m grid: reachable positions, 4 headings, and the transition of an action.

A grid cell ``(ix, iy)`` is the map position ``(ix * grid, iy * grid)`` (the same binning as
``essg_graph.scene_graph.viewpoint_key``). The agent is a disc of ``agent_radius``; an object
is an obstacle when its box reaches into the agent's height band (above ``step_height``, below
``agent_height``), and its obstacle shape is its oriented footprint. A cell is free when the
disc at its centre touches neither an obstacle nor a wall; a move between two cells is allowed
when the disc stays free along the whole straight segment (checked at ``SEGMENT_SAMPLES``
points), so diagonal moves never cut a corner. The reachable cells are the largest set of
free cells connected by allowed moves.
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from essg_graph.scene_graph import VIEWPOINT_GRID
from essg_sim_bridge.actions import NUM_ACTIONS, decode_action, world_offset
from essg_sim_bridge.errors import EssgSimBridgeError
from essg_sim_bridge.layout import footprint_boxes, stove_bodies
from essg_sim_bridge.scenes import Scene

SEGMENT_SAMPLES = 6           # points checked along a move (ends included)
WORLD_DIRECTIONS: tuple[tuple[int, int], ...] = tuple(
    (dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if (dx, dy) != (0, 0))
_DIR_INDEX = {d: i for i, d in enumerate(WORLD_DIRECTIONS)}


class NavigationError(EssgSimBridgeError, ValueError):
    """A viewpoint is not reachable, or no cell of the scene is."""


class Viewpoint(NamedTuple):
    """A grid cell and one of 4 headings (0 = +x, 1 = +y, 2 = -x, 3 = -y; yaw = heading * 90 deg).

    A plain tuple too, equal to ``essg_graph.scene_graph.ViewpointKey``.
    """

    ix: int
    iy: int
    heading: int


def viewpoint_pose(vp: Viewpoint, grid: float = VIEWPOINT_GRID) -> tuple[float, float, float]:
    """Map (x, y, yaw) of a viewpoint; yaw in (-pi, pi]."""
    yaw = (vp.heading % 4) * math.pi / 2
    return vp.ix * grid, vp.iy * grid, math.atan2(math.sin(yaw), math.cos(yaw))


def heading_of_yaw(yaw: float) -> int:
    """The nearest of the 4 headings to a yaw in radians."""
    return int(round(yaw / (math.pi / 2))) % 4


@dataclass(frozen=True)
class NavConfig:
    """Grid spacing and agent dimensions (metres) that decide which cells are reachable."""
    grid: float = VIEWPOINT_GRID
    agent_radius: float = 0.2     # metres: clearance kept to walls and obstacle footprints
    agent_height: float = 1.8     # metres: objects whose bottom is higher do not block
    step_height: float = 0.05     # metres: objects whose top is lower do not block (e.g. a cloth)


class NavGrid:
    """The reachable cells of a scene and the allowed moves between them."""

    def __init__(self, scene: Scene, config: NavConfig = NavConfig()):
        self.scene, self.config = scene, config
        self._obstacle_labels: list[str] = []
        self._obstacles = self._obstacle_frames()
        free = self._free_cells()
        self._moves = self._allowed_moves(free)
        self.cells = self._largest_component(free)
        if not self.cells:
            raise NavigationError(f'{scene.name}: no reachable cell (agent radius {config.agent_radius} m)')
        self._sorted = sorted(self.cells)

    # obstacles ------------------------------------------------------------------------------------
    def _obstacle_frames(self) -> np.ndarray:
        """(K, 6) rows of centre x, y, forward axis x, y, half-lengths (forward, left)."""
        lo_band = self.scene.floor_z + self.config.step_height
        hi_band = self.scene.floor_z + self.config.agent_height
        rows = []
        for obj in self.scene.objects:
            if obj.box.max[2] <= lo_band or obj.box.min[2] >= hi_band:
                continue
            for ob in footprint_boxes(self.scene, obj):
                fwd = ob.rotation[:2, 0]
                norm = np.linalg.norm(fwd)
                fwd = fwd / norm if norm > 1e-6 else np.array([1.0, 0.0])
                # a tilted box's footprint is wider than its size: use the projected half-extents
                corners = ob.corners()[:, :2] - np.asarray(ob.center[:2])
                local = corners @ np.stack([fwd, [-fwd[1], fwd[0]]], axis=1)
                half = np.abs(local).max(axis=0)
                rows.append([ob.center[0], ob.center[1], fwd[0], fwd[1], half[0], half[1]])
                self._obstacle_labels.append(obj.label)
        for ob in stove_bodies(self.scene):  # structure that is not an object
            rows.append([ob.center[0], ob.center[1], 1.0, 0.0, ob.size[0] / 2, ob.size[1] / 2])
            self._obstacle_labels.append('StoveBody')
        for lo, hi in self.scene.walls:    # a house's walls; their door holes reach the floor, so stay open
            if lo[2] >= hi_band or hi[2] <= lo_band:
                continue
            c, half = (lo[:2] + hi[:2]) / 2, (hi[:2] - lo[:2]) / 2
            rows.append([c[0], c[1], 1.0, 0.0, half[0], half[1]])
            self._obstacle_labels.append('wall')
        return np.array(rows, float).reshape(-1, 6)

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance (N,) from each map point (N, 2) to the nearest wall or obstacle footprint."""
        points = np.asarray(points, float).reshape(-1, 2)
        xmin, ymin, xmax, ymax = self.scene.extent
        walls = np.min(np.stack([points[:, 0] - xmin, xmax - points[:, 0],
                                 points[:, 1] - ymin, ymax - points[:, 1]]), axis=0)
        if not len(self._obstacles):
            return walls
        ob = self._obstacles
        rel = points[:, None, :] - ob[None, :, :2]                              # (N, K, 2)
        u = rel[..., 0] * ob[:, 2] + rel[..., 1] * ob[:, 3]                     # along forward
        v = -rel[..., 0] * ob[:, 3] + rel[..., 1] * ob[:, 2]                    # along left
        du = np.maximum(np.abs(u) - ob[:, 4], 0.0)
        dv = np.maximum(np.abs(v) - ob[:, 5], 0.0)
        return np.minimum(walls, np.hypot(du, dv).min(axis=1))

    def obstacle_at(self, x: float, y: float) -> str | None:
        """What occupies the map point (x, y): 'outside the room', an obstacle's label, or None (free floor)."""
        xmin, ymin, xmax, ymax = self.scene.extent
        if not (xmin <= x <= xmax and ymin <= y <= ymax):
            return 'outside the room'
        if self.scene.rooms and self.scene.room_index_at(x, y) is None:
            return 'outside the house'
        if not len(self._obstacles):
            return None
        ob = self._obstacles
        rel = np.array([x, y]) - ob[:, :2]
        u = rel[:, 0] * ob[:, 2] + rel[:, 1] * ob[:, 3]
        v = -rel[:, 0] * ob[:, 3] + rel[:, 1] * ob[:, 2]
        inside = np.flatnonzero((np.abs(u) <= ob[:, 4]) & (np.abs(v) <= ob[:, 5]))   # clearance 0, as clearance()
        return self._obstacle_labels[int(inside[0])] if len(inside) else None

    def is_free(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask (N,) of the map points (N, 2) with at least the agent radius of clearance."""
        return self.clearance(points) >= self.config.agent_radius

    # grid -----------------------------------------------------------------------------------------
    def _free_cells(self) -> set[tuple[int, int]]:
        g = self.config.grid
        xmin, ymin, xmax, ymax = self.scene.extent
        ix = np.arange(math.ceil(xmin / g), math.floor(xmax / g) + 1)
        iy = np.arange(math.ceil(ymin / g), math.floor(ymax / g) + 1)
        if not len(ix) or not len(iy):
            return set()
        gx, gy = np.meshgrid(ix, iy, indexing='ij')
        cells = np.stack([gx.ravel(), gy.ravel()], axis=1)
        free = self.is_free(cells * g)
        if self.scene.rooms:   # a house: only its rooms' floors (its outline need not be a rectangle)
            free &= np.any([room.contains(cells * g) for room in self.scene.rooms], axis=0)
        return {(int(a), int(b)) for a, b in cells[free]}

    def _allowed_moves(self, free: set[tuple[int, int]]) -> dict[tuple[int, int], int]:
        """cell -> bit mask over WORLD_DIRECTIONS of the moves that stay collision-free."""
        cells = sorted(free)
        if not cells:
            return {}
        g = self.config.grid
        src = np.array(cells, float)
        t = np.linspace(0.0, 1.0, SEGMENT_SAMPLES)[1:-1]
        masks = np.zeros(len(cells), np.int64)
        for bit, (dx, dy) in enumerate(WORLD_DIRECTIONS):
            target_free = np.array([(c[0] + dx, c[1] + dy) in free for c in cells])
            pts = (src[:, None, :] + t[None, :, None] * np.array([dx, dy], float)) * g
            along = self.is_free(pts.reshape(-1, 2)).reshape(len(cells), len(t)).all(axis=1)
            masks |= (target_free & along).astype(np.int64) << bit
        return {c: int(m) for c, m in zip(cells, masks)}

    def _largest_component(self, free: set[tuple[int, int]]) -> frozenset[tuple[int, int]]:
        seen: set[tuple[int, int]] = set()
        best: set[tuple[int, int]] = set()
        for start in sorted(free):
            if start in seen:
                continue
            comp, queue = {start}, deque([start])
            while queue:
                c = queue.popleft()
                for n in self._neighbour_cells(c):
                    if n not in comp:
                        comp.add(n)
                        queue.append(n)
            seen |= comp
            if len(comp) > len(best):
                best = comp
        return frozenset(best)

    def _neighbour_cells(self, cell: tuple[int, int]) -> Iterable[tuple[int, int]]:
        mask = self._moves.get(cell, 0)
        for bit, (dx, dy) in enumerate(WORLD_DIRECTIONS):
            if mask >> bit & 1:
                yield (cell[0] + dx, cell[1] + dy)

    # queries ----------------------------------------------------------------------------------------
    def is_reachable(self, vp: Viewpoint | tuple[int, int, int]) -> bool:
        """Whether the viewpoint's cell is reachable and its heading is one of 0..3."""
        return (vp[0], vp[1]) in self.cells and 0 <= vp[2] < 4

    def viewpoints(self) -> list[Viewpoint]:
        """Every reachable cell x 4 headings, sorted."""
        return [Viewpoint(ix, iy, h) for ix, iy in self._sorted for h in range(4)]

    def can_move(self, cell: tuple[int, int], offset: tuple[int, int]) -> bool:
        """Whether the agent can move from ``cell`` by the grid ``offset`` (staying always can)."""
        if offset == (0, 0):
            return True
        return bool(self._moves.get(cell, 0) >> _DIR_INDEX[offset] & 1)

    def transition(self, vp: Viewpoint, action: int) -> tuple[Viewpoint, bool]:
        """(next viewpoint, blocked): the move first (blocked: the agent stays), then the rotation."""
        if not self.is_reachable(vp):
            raise NavigationError(f'{self.scene.name}: viewpoint {tuple(vp)} is not reachable')
        move, rotate = decode_action(action)
        dx, dy = world_offset(move, vp[2])
        blocked = not self.can_move((vp[0], vp[1]), (dx, dy))
        ix, iy = (vp[0], vp[1]) if blocked else (vp[0] + dx, vp[1] + dy)
        return Viewpoint(ix, iy, (vp[2] + rotate) % 4), blocked

    def neighbours(self, vp: Viewpoint) -> dict[int, tuple[Viewpoint, bool]]:
        """Every action index -> (next viewpoint, blocked)."""
        return {a: self.transition(vp, a) for a in range(NUM_ACTIONS)}

    def nearest(self, x: float, y: float, yaw: float = 0.0) -> Viewpoint:
        """The reachable viewpoint nearest to a map pose (ties: the smaller cell)."""
        g = self.config.grid
        cells = np.array(self._sorted, float)
        d = np.hypot(cells[:, 0] * g - x, cells[:, 1] * g - y)
        ix, iy = self._sorted[int(np.argmin(d))]
        return Viewpoint(ix, iy, heading_of_yaw(yaw))

    def random_viewpoint(self, seed: int) -> Viewpoint:
        """A reachable viewpoint drawn uniformly with ``seed`` (same seed, same viewpoint)."""
        rng = np.random.default_rng(seed)
        ix, iy = self._sorted[int(rng.integers(len(self._sorted)))]
        return Viewpoint(ix, iy, int(rng.integers(4)))

    def distances_from(self, cell: tuple[int, int]) -> dict[tuple[int, int], int]:
        """Moves (breadth-first, 8-connected) from ``cell`` to every reachable cell."""
        dist = {cell: 0}
        queue = deque([cell])
        while queue:
            c = queue.popleft()
            for n in self._neighbour_cells(c):
                if n not in dist:
                    dist[n] = dist[c] + 1
                    queue.append(n)
        return dist
