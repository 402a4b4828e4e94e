"""A uniform-grid index over axis-aligned boxes: which stored boxes may overlap a query box.

Fusion aligns every local object with the global nodes whose boxes its points fall in. The
index keeps that from being a scan of every node for every point: the boxes are bucketed
into square cells of the horizontal plane (indoor scenes are flat; z is checked exactly),
a query visits only the cells its box covers and then tests those few candidates exactly.
Inserting, moving or removing a box costs the cells it covers.
"""
from __future__ import annotations

import math

from essg_graph.errors import EssgGraphError


class BoxIndexError(EssgGraphError, ValueError):
    """A box given to the index is malformed (not finite, min above max)."""


# a box covering more cells than this is kept on a short list checked by every query
_MAX_CELLS_PER_BOX = 4096


class BoxIndex:
    """Boxes by integer key, bucketed into ``cell`` x ``cell`` metre cells of the x-y plane."""

    def __init__(self, cell: float = 1.0):
        if not (cell > 0 and math.isfinite(cell)):
            raise BoxIndexError(f'cell size must be a positive number, got {cell}')
        self.cell = float(cell)
        self._cells: dict[tuple[int, int], set[int]] = {}
        self._boxes: dict[int, tuple[tuple[float, ...], tuple[float, ...]]] = {}
        self._span: dict[int, tuple[int, int, int, int] | None] = {}
        self._oversize: set[int] = set()

    def __len__(self) -> int:
        return len(self._boxes)

    def __contains__(self, key: int) -> bool:
        return key in self._boxes

    def box(self, key: int) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The (min, max) corners stored for ``key``."""
        return self._boxes[key]

    def clear(self) -> None:
        """Remove every box."""
        self._cells.clear()
        self._boxes.clear()
        self._span.clear()
        self._oversize.clear()

    def _cell_span(self, lo, hi) -> tuple[int, int, int, int]:
        return (math.floor(lo[0] / self.cell), math.floor(hi[0] / self.cell),
                math.floor(lo[1] / self.cell), math.floor(hi[1] / self.cell))

    def insert(self, key: int, lo, hi) -> None:
        """Store (or move) the box ``lo``..``hi`` under ``key``."""
        lo, hi = tuple(map(float, lo)), tuple(map(float, hi))
        if len(lo) != 3 or len(hi) != 3 or not all(map(math.isfinite, lo + hi)) \
                or lo[0] > hi[0] or lo[1] > hi[1] or lo[2] > hi[2]:
            raise BoxIndexError(f'box {key}: invalid corners {lo} .. {hi}')
        span = self._cell_span(lo, hi)
        if key in self._boxes:
            if self._span[key] == span:  # same cells: only the box changes
                self._boxes[key] = (lo, hi)
                return
            self.remove(key)
        self._boxes[key] = (lo, hi)
        x0, x1, y0, y1 = span
        if (x1 - x0 + 1) * (y1 - y0 + 1) > _MAX_CELLS_PER_BOX:
            self._oversize.add(key)
            self._span[key] = None
            return
        self._span[key] = span
        for ix in range(x0, x1 + 1):
            for iy in range(y0, y1 + 1):
                self._cells.setdefault((ix, iy), set()).add(key)

    def remove(self, key: int) -> None:
        """Forget ``key`` (no error when it is not stored)."""
        if key not in self._boxes:
            return
        del self._boxes[key]
        span = self._span.pop(key)
        if span is None:
            self._oversize.discard(key)
            return
        x0, x1, y0, y1 = span
        for ix in range(x0, x1 + 1):
            for iy in range(y0, y1 + 1):
                bucket = self._cells.get((ix, iy))
                if bucket is not None:
                    bucket.discard(key)
                    if not bucket:
                        del self._cells[(ix, iy)]

    def query(self, lo, hi) -> list[int]:
        """Keys of the stored boxes that overlap (or touch) the box ``lo``..``hi``, ascending."""
        (a0, a1, a2), (b0, b1, b2) = map(float, lo), map(float, hi)
        cell = self.cell
        x0, x1, y0, y1 = math.floor(a0 / cell), math.floor(b0 / cell), math.floor(a1 / cell), math.floor(b1 / cell)
        found: set[int] = set(self._oversize)
        if (x1 - x0 + 1) * (y1 - y0 + 1) > len(self._cells):
            # a query larger than the occupied area: walking the occupied cells is cheaper
            for (ix, iy), bucket in self._cells.items():
                if x0 <= ix <= x1 and y0 <= iy <= y1:
                    found |= bucket
        else:
            for ix in range(x0, x1 + 1):
                for iy in range(y0, y1 + 1):
                    bucket = self._cells.get((ix, iy))
                    if bucket:
                        found |= bucket
        # exact test in plain Python: candidates are few, numpy's per-call cost would dominate
        boxes = self._boxes
        hits = []
        for key in found:
            (l0, l1, l2), (h0, h1, h2) = boxes[key]
            if l0 <= b0 and l1 <= b1 and l2 <= b2 and h0 >= a0 and h1 >= a1 and h2 >= a2:
                hits.append(key)
        hits.sort()
        return hits
