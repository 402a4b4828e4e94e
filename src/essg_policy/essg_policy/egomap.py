"""The learned policy's egocentric map (issue 15): where it has looked, where it has not, where the objects are.

Built per episode from what the policy already receives at each step: the obstacle scan of the
frame (essg_policy.scan) goes into the frontier explorer's occupancy grid (``OccupancyGrid``,
0.125 m cells), and the global graph's nodes give the object channel. Each step the map is cut
out around the agent, turned to its heading (rows: ahead, columns: to the left; the agent at the
centre) and averaged into ``SIZE`` x ``SIZE`` cells at each of two scales, near (0.5 m cells: 8 m
across) and far (1.5 m cells: 24 m across, the whole grid). Channels per scale:

  - occupied: the fraction of the cell's occupancy cells seen as an obstacle;
  - free: seen free;
  - frontier: unknown cells touching free space (what is left to look at);
  - visited: where the agent stood (its footprint, ``agent_radius``);
  - objects: global graph nodes with their box centre in the cell (count / 4, at most 1).

Values are fractions stored as uint8 (x 255), (2 x 5, SIZE, SIZE): 2.5 KB a step. The policy node,
the cached episodes, training and replay build it with this module from the same inputs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from essg_graph.scene_graph import SceneGraph
from essg_policy.frontier import FREE, OCCUPIED, FrontierParams, OccupancyGrid
from essg_sim_bridge.navigation import heading_of_yaw

CHANNELS = ('occupied', 'free', 'frontier', 'visited', 'objects')
SIZE = 16                   # map cells across, per scale
SCALES = (0.5, 1.5)         # metres per map cell: near, far
OBJECTS_FULL = 4.0          # nodes in one cell that make its object channel 1
MAP_SHAPE = (len(SCALES) * len(CHANNELS), SIZE, SIZE)


@dataclass(frozen=True)
class EgoMapParams:
    """The occupancy grid the map is drawn from (the frontier explorer's)."""

    grid: FrontierParams = FrontierParams()


class EgoMap:
    """Stateful per episode: ``update`` with each step's pose, scan and global graph, get the map."""

    def __init__(self, params: EgoMapParams = EgoMapParams(), occupancy: OccupancyGrid | None = None):
        """``occupancy``: the grid to draw from, when another part of the episode shares it (the frontier
        hand-over plans on the same grid); the map updates it every step and resets it at the first."""
        if occupancy is not None and not occupancy.p.same_grid(params.grid):
            raise ValueError(f'the shared occupancy grid has {occupancy.p}, the map needs {params.grid}')
        self.params = params
        self.occupancy = occupancy if occupancy is not None else OccupancyGrid(params.grid)
        self._started = False
        res = params.grid.resolution
        self._factors = [int(round(s / res)) for s in SCALES]
        if any(abs(f * res - s) > 1e-9 for f, s in zip(self._factors, SCALES)):
            raise ValueError(f'map scales {SCALES} must be multiples of the grid resolution {res}')

    def reset(self) -> None:
        """A new episode: the next update starts a fresh grid around its position."""
        self._started = False

    def update(self, position, yaw: float, scan: np.ndarray | None, K: np.ndarray | None, width: int,
               graph: SceneGraph) -> np.ndarray:
        """Integrate this step's scan (none: only the footprint) and return the map (MAP_SHAPE) uint8."""
        grid = self.occupancy
        if not self._started:
            grid.reset(origin=tuple(position[:2]))
            self.visited = np.zeros_like(grid.grid, bool)
            self._started = True
        grid.observe(position, yaw, scan, K, width)
        self.visited[grid.footprint(position)] = True         # symmetric about the agent
        return self.render(position, yaw, graph)

    def render(self, position, yaw: float, graph: SceneGraph) -> np.ndarray:
        """The map of the current grid around ``position``, turned to ``yaw`` (MAP_SHAPE) uint8."""
        grid = self.occupancy
        layers = np.stack([grid.grid == OCCUPIED, grid.grid == FREE, grid.frontier, self.visited])
        cell = grid.cell_of(position)
        heading = heading_of_yaw(yaw)
        centres = _node_centres(graph) - np.asarray(position[:2], float)
        out = np.empty(MAP_SHAPE, np.float32)
        for k, (factor, scale) in enumerate(zip(self._factors, SCALES)):
            window = _crop(layers, cell, SIZE * factor)
            pooled = window.reshape(len(layers), SIZE, factor, SIZE, factor).mean(axis=(2, 4))
            base = k * len(CHANNELS)
            out[base:base + len(layers)] = np.rot90(pooled, -heading, axes=(1, 2))
            out[base + len(layers)] = _object_counts(centres, yaw, heading, scale)
        return np.round(np.clip(out, 0.0, 1.0) * 255).astype(np.uint8)


def _node_centres(graph: SceneGraph) -> np.ndarray:
    if not graph.nodes:
        return np.zeros((0, 2))
    return np.array([n.box.center[:2] for n in graph.nodes.values()], float)


def _crop(layers: np.ndarray, cell: np.ndarray, width: int) -> np.ndarray:
    """(L, width, width) of ``layers`` from ``cell - width / 2`` on, zeros (unknown) outside the grid."""
    n = layers.shape[1]
    lo = cell - width // 2
    out = np.zeros((len(layers), width, width), np.float32)
    src_lo, src_hi = np.maximum(lo, 0), np.minimum(lo + width, n)
    if (src_hi > src_lo).all():
        dst = src_lo - lo
        out[:, dst[0]:dst[0] + src_hi[0] - src_lo[0], dst[1]:dst[1] + src_hi[1] - src_lo[1]] = \
            layers[:, src_lo[0]:src_hi[0], src_lo[1]:src_hi[1]]
    return out


def _object_counts(offsets: np.ndarray, yaw: float, heading: int, scale: float) -> np.ndarray:
    """(SIZE, SIZE) node counts / OBJECTS_FULL, rows ahead and columns to the left of the heading."""
    counts = np.zeros((SIZE, SIZE), np.float32)
    if len(offsets):
        angle = heading * math.pi / 2
        forward = offsets @ np.array([math.cos(angle), math.sin(angle)])
        left = offsets @ np.array([-math.sin(angle), math.cos(angle)])
        rows = np.floor(forward / scale).astype(int) + SIZE // 2
        cols = np.floor(left / scale).astype(int) + SIZE // 2
        ok = (rows >= 0) & (rows < SIZE) & (cols >= 0) & (cols < SIZE)
        np.add.at(counts, (rows[ok], cols[ok]), 1.0)
    return counts / OBJECTS_FULL
