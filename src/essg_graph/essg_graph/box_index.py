"""A uniform-grid index over axis-aligned boxes: which stored boxes may overlap a query box.

Fusion aligns every local object with the global nodes whose boxes its points fall in. The
index keeps that from being a scan of every node for every point: the boxes are bucketed
into square cells of the horizontal plane (indoor scenes are flat; z is checked exactly),
a query visits only the cells its box covers and then tests those few candidates exactly.
Inserting, moving or removing a box costs the cells it covers.
"""
from __future__ import annotations

import math

import numpy as np

from essg_graph.errors import EssgGraphError


class BoxIndexError(EssgGraphError, ValueError):
    """A box given to the index is malformed (not finite, min above max)."""


# a box covering more cells than this is kept on a short list checked by every query
_MAX_CELLS_PER_BOX = 4096
# query_many tests every (query, stored box) pair at once up to this many pairs, else walks the cells
_BRUTE_FORCE_PAIRS = 60_000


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
        # the same boxes as rows of arrays, for query_many: row of each key, key of each row, corners
        self._row: dict[int, int] = {}
        self._keys = np.zeros(16, np.int64)
        self._lo = np.zeros((16, 3))
        self._hi = np.zeros((16, 3))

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
        self._row.clear()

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
                row = self._row[key]
                self._lo[row], self._hi[row] = lo, hi
                return
            self.remove(key)
        self._boxes[key] = (lo, hi)
        row = self._add_row(key)
        self._lo[row], self._hi[row] = lo, hi
        self._bucket(key, span)

    def _bucket(self, key: int, span: tuple[int, int, int, int]) -> None:
        """Put a stored box into the cells of its span (or on the oversize list)."""
        x0, x1, y0, y1 = span
        if (x1 - x0 + 1) * (y1 - y0 + 1) > _MAX_CELLS_PER_BOX:
            self._oversize.add(key)
            self._span[key] = None
            return
        self._span[key] = span
        for ix in range(x0, x1 + 1):
            for iy in range(y0, y1 + 1):
                self._cells.setdefault((ix, iy), set()).add(key)

    def insert_many(self, keys: list[int], lo: np.ndarray, hi: np.ndarray) -> None:
        """``insert`` of K distinct keys at once, (K, 3) float corners: the checks, the cell spans and the rows of
        the arrays in a few numpy calls; only a box that changes cells touches the cell sets."""
        if not keys:
            return
        if not (np.isfinite(lo).all() and np.isfinite(hi).all() and (lo <= hi).all()):
            bad = next(i for i in range(len(keys)) if not (np.isfinite(lo[i]).all() and np.isfinite(hi[i]).all()
                                                            and (lo[i] <= hi[i]).all()))
            raise BoxIndexError(f'box {keys[bad]}: invalid corners {tuple(lo[bad])} .. {tuple(hi[bad])}')
        cells = np.floor(np.stack([lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1]], axis=1) / self.cell).astype(np.int64)
        spans, los, his = cells.tolist(), lo.tolist(), hi.tolist()
        boxes, span_of = self._boxes, self._span
        for i, key in enumerate(keys):
            span = tuple(spans[i])
            if key in boxes:
                if span_of[key] == span:   # same cells: only the box changes
                    boxes[key] = (tuple(los[i]), tuple(his[i]))
                    continue
                self.remove(key)
            boxes[key] = (tuple(los[i]), tuple(his[i]))
            self._add_row(key)
            self._bucket(key, span)
        rows = [self._row[key] for key in keys]   # the rows after every move of this call
        self._lo[rows], self._hi[rows] = lo, hi

    def remove(self, key: int) -> None:
        """Forget ``key`` (no error when it is not stored)."""
        if key not in self._boxes:
            return
        del self._boxes[key]
        self._remove_row(key)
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

    def _add_row(self, key: int) -> int:
        """A row of the arrays for a new key (its corners are set by the caller); the row."""
        row = len(self._row)
        if row == len(self._keys):   # grow the arrays by doubling
            self._keys = np.concatenate([self._keys, np.zeros(row, np.int64)])
            self._lo, self._hi = (np.concatenate([a, np.zeros((row, 3))]) for a in (self._lo, self._hi))
        self._row[key] = row
        self._keys[row] = key
        return row

    def _remove_row(self, key: int) -> None:
        """Drop the key's row; the last row moves into its place."""
        row, last = self._row.pop(key), len(self._row)
        if row != last:
            moved = int(self._keys[last])
            self._row[moved] = row
            self._keys[row], self._lo[row], self._hi[row] = moved, self._lo[last], self._hi[last]

    def query_many(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``query`` for K boxes at once, (K, 3) corners: the pairs (q, key) of query q and a stored box it
        overlaps (or touches), ordered by q, then key; also each pair's stored (min, max) corners, (P, 3) each.

        A few queries of a few hundred boxes are tested all at once (a handful of numpy calls instead of
        K Python queries); larger ones walk the cells query by query. Both give the same pairs.
        """
        n = len(self._row)
        if len(lo) * n <= _BRUTE_FORCE_PAIRS:
            stored_lo, stored_hi = self._lo[:n], self._hi[:n]
            hit = (stored_lo[None, :, 0] <= hi[:, None, 0]) & (stored_hi[None, :, 0] >= lo[:, None, 0])
            for axis in (1, 2):
                hit &= stored_lo[None, :, axis] <= hi[:, None, axis]
                hit &= stored_hi[None, :, axis] >= lo[:, None, axis]
            query, rows = np.nonzero(hit)
            keys = self._keys[rows]
            order = np.lexsort((keys, query))
            query, rows, keys = query[order], rows[order], keys[order]
        else:
            found = [self.query(a, b) for a, b in zip(lo.tolist(), hi.tolist())]
            query = np.repeat(np.arange(len(found), dtype=np.intp), [len(f) for f in found])
            keys = np.fromiter((k for f in found for k in f), np.int64, len(query))
            rows = np.fromiter(map(self._row.__getitem__, keys.tolist()), np.intp, len(keys))
        return query, keys, self._lo[rows], self._hi[rows]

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
