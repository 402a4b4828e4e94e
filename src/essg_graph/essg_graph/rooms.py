"""Rooms of a floor plan: a type and a floor polygon, and which room a point is in.

The embedded simulator's houses (essg_sim_bridge.houses) have them; a robot's floor plan could too.
The captioner says which room each object is in when it knows the rooms.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

ORDINALS = ('first', 'second', 'third', 'fourth', 'fifth', 'sixth', 'seventh', 'eighth', 'ninth', 'tenth')


def polygon_contains(polygon: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Boolean mask (N,) of the points (N, 2) inside ``polygon`` (M, 2) (even-odd rule)."""
    pts = np.asarray(points, float).reshape(-1, 2)
    inside = np.zeros(len(pts), bool)
    for (x0, y0), (x1, y1) in zip(polygon, np.roll(polygon, -1, axis=0)):
        crosses = (y0 > pts[:, 1]) != (y1 > pts[:, 1])
        with np.errstate(divide='ignore', invalid='ignore'):
            x_cross = x0 + (pts[:, 1] - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (pts[:, 0] < x_cross)
    return inside


@dataclass
class Room:
    """A room: its id, type (kitchen, living_room, bedroom, bathroom) and floor polygon (N, 2) in map."""

    room_id: str
    room_type: str
    polygon: np.ndarray = field(repr=False)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask (N,) of the map points (N, 2) inside the floor polygon."""
        return polygon_contains(self.polygon, points)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the floor polygon."""
        lo, hi = self.polygon.min(axis=0), self.polygon.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def room_index_at(rooms: Sequence[Room], x: float, y: float, tolerance: float = 0.0) -> int | None:
    """The index of the room whose floor holds (x, y); None outside every room.

    ``tolerance`` (metres): a point outside every floor but this close to one counts in that room
    (a window's centre lies on its wall line).
    """
    for i, room in enumerate(rooms):
        if room.contains(np.array([[x, y]]))[0]:
            return i
    if tolerance > 0:
        for i, room in enumerate(rooms):
            if any(room.contains(np.array([[x + dx, y + dy]]))[0]
                   for dx, dy in ((tolerance, 0), (-tolerance, 0), (0, tolerance), (0, -tolerance))):
                return i
    return None


def room_names(rooms: Sequence[Room]) -> list[str]:
    """How a caption names each room: 'kitchen', or 'first bedroom' / 'second bedroom' when a type repeats."""
    kinds = [r.room_type.replace('_', ' ') for r in rooms]
    seen: dict[str, int] = {}
    names = []
    for kind in kinds:
        k = seen.get(kind, 0)
        seen[kind] = k + 1
        names.append(kind if kinds.count(kind) == 1 else f'{ORDINALS[min(k, len(ORDINALS) - 1)]} {kind}')
    return names
