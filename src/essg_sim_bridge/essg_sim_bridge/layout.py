"""Where an object's material is, where its metadata box only bounds it: L-shaped counters, corner panes.

AI2-THOR gives one axis-aligned box per CounterTop; for a counter running along two or three
walls that box also covers the open floor in the corner (and sometimes an island). The
counter's real footprint is rebuilt from what it rests on: the base cabinets, drawers, sinks
and burners under or in it. Each supporter's footprint is stretched to the nearest side of the
counter box (the back, where the wall is), the union is closed over gaps narrower than twice
``CLOSING`` (between two cabinets of one run) and grown by ``OVERHANG``. Counters narrower than
``MIN_TRIM`` in either direction (a straight run or an island cannot be L-shaped), counters
without supporters, and counters whose rebuilt footprint fills nearly all of the box keep the box.
The one L-shaped corner desk of the iTHOR set (FloorPlan316's) is rebuilt the same way, from
the drawers and shelves in it and the things on it.

Wall things (windows, paintings) and shower enclosures get the same treatment when their box is
deep both ways: such a box bounds two panes meeting at a corner. Their real pieces are two thin
strips on two sides of the box: the sides nearest the walls for wall things, the sides facing the
room for shower glass, doors and curtains.

The carcass under a counter is not an object either: ``counter_bodies`` adds it.
The stove under the burners is not an AI2-THOR object (it is part of the room's mesh), and in 97
of the 123 iTHOR burners no counter is under them either: ``stove_bodies`` adds a block from
the floor to the burners under each group of burners that no counter carries. It is
structure (instance 0), like the walls.

The pieces are used both for rendering (the slab, with holes where sinks are) and for
navigation (the obstacle footprint), so the agent walks where the picture shows floor.
"""
from __future__ import annotations

import math

import numpy as np

from essg_sim_bridge.scenes import OrientedBox, Scene, SceneObject

CELL = 0.05               # metres: raster of the counter footprint
CLOSING = 0.35            # metres: gaps narrower than twice this are closed
OVERHANG = 0.05           # metres: the slab overhangs its supporters
MIN_TRIM = 1.2           # metres: only boxes at least this deep both ways may be L- or U-shaped
KEEP_FULL = 0.85          # keep the whole box when the rebuilt footprint covers this fraction
SUPPORTER_LABELS = frozenset({'Cabinet', 'Drawer', 'Sink', 'SinkBasin', 'StoveBurner', 'StoveKnob', 'Dresser'})
HOLE_LABELS = frozenset({'Sink'})
BODY_INSET = 0.06         # metres: the carcass under a counter stays this far behind its edges


def _window_counts(mask: np.ndarray, r: int) -> np.ndarray:
    """Per cell, the True cells of ``mask`` in the (2r+1) x (2r+1) square around it (outside the array: False),
    as two 1-D running sums (the square is separable)."""
    counts = mask.astype(np.int32)
    for axis in (0, 1):
        padded = np.pad(counts, [(r + 1, r) if a == axis else (0, 0) for a in (0, 1)])
        csum = np.cumsum(padded, axis=axis)
        n = counts.shape[axis]
        counts = np.take(csum, np.arange(2 * r + 1, n + 2 * r + 1), axis=axis) - np.take(csum, np.arange(n), axis=axis)
    return counts


def square_dilation(mask: np.ndarray, r: int) -> np.ndarray:
    """``scipy.ndimage.binary_dilation`` of a 2-D bool mask by a (2r+1)-square, border False, in numpy (scipy's
    import alone is ~0.3 s of a node's start-up)."""
    return _window_counts(mask, r) > 0


def square_erosion(mask: np.ndarray, r: int) -> np.ndarray:
    """``scipy.ndimage.binary_erosion`` of a 2-D bool mask by a (2r+1)-square, border False, in numpy."""
    return _window_counts(mask, r) == (2 * r + 1) ** 2


def _rect_mask(xs: np.ndarray, ys: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Cells (centres xs x ys) inside the convex polygon ``poly`` (4, 2, counter-clockwise)."""
    px, py = np.meshgrid(xs, ys, indexing='ij')
    inside = np.ones(px.shape, bool)
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        inside &= (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0]) >= -1e-9
    return inside


def _supporters(scene: Scene, counter: SceneObject) -> list[SceneObject]:
    """What shows where the material is: under a counter its base cabinets, drawers, sinks and
    burners; for a desk also the drawers and shelves built into it and the things standing on it."""
    lo, hi = counter.box.min, counter.box.max
    out = []
    for obj in scene.objects:
        if obj is counter:
            continue
        below = obj.label in SUPPORTER_LABELS and obj.box.max[2] <= hi[2] + 0.1 and obj.box.min[2] < lo[2] + 0.05
        on_desk = counter.label == 'Desk' and (counter.object_id in obj.parent_receptacles
                                               or obj.label in ('Drawer', 'Shelf', 'Cabinet'))
        if not (below or on_desk):
            continue
        olo, ohi = obj.box.min, obj.box.max
        overlap = np.prod(np.clip(np.minimum(hi[:2], ohi[:2]) - np.maximum(lo[:2], olo[:2]), 0, None))
        if overlap >= 0.3 * max(np.prod(obj.box.size[:2]), 1e-6):
            out.append(obj)
    return out


def _stretch_to_back(lo: np.ndarray, hi: np.ndarray, olo: np.ndarray, ohi: np.ndarray):
    """The supporter's box (olo, ohi) stretched to the nearest side of the counter box (lo, hi)."""
    gaps = [olo[0] - lo[0], hi[0] - ohi[0], olo[1] - lo[1], hi[1] - ohi[1]]
    side = int(np.argmin(gaps))
    olo, ohi = olo.copy(), ohi.copy()
    if side == 0:
        olo[0] = lo[0]
    elif side == 1:
        ohi[0] = hi[0]
    elif side == 2:
        olo[1] = lo[1]
    else:
        ohi[1] = hi[1]
    return olo, ohi


def _mask_to_rects(mask: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover a boolean raster with rectangles (i0, i1, j0, j1), exclusive ends: runs merged across rows."""
    rects, open_runs = [], {}
    for i in range(mask.shape[0] + 1):
        runs = set()
        if i < mask.shape[0]:
            row = np.concatenate([[False], mask[i], [False]])
            edges = np.flatnonzero(row[1:] != row[:-1])
            runs = {(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])}
        for run in list(open_runs):
            if run not in runs:
                rects.append((open_runs.pop(run), i, run[0], run[1]))
        for run in runs:
            open_runs.setdefault(run, i)
    return rects


def _counter_mask(scene: Scene, counter: SceneObject, holes: bool):
    """(mask, lo, cell sizes) of the counter's footprint raster (cached on the scene)."""
    key = ('counter_mask', counter.index, holes)
    if key in scene.cache:
        return scene.cache[key]

    lo, hi = counter.box.min, counter.box.max
    nx, ny = max(1, int(math.ceil((hi[0] - lo[0]) / CELL))), max(1, int(math.ceil((hi[1] - lo[1]) / CELL)))
    xs = lo[0] + (np.arange(nx) + 0.5) * (hi[0] - lo[0]) / nx
    ys = lo[1] + (np.arange(ny) + 0.5) * (hi[1] - lo[1]) / ny
    supporters = _supporters(scene, counter) if min(counter.box.size[:2]) >= MIN_TRIM else []
    mask = np.ones((nx, ny), bool)
    if supporters:
        seed = np.zeros((nx, ny), bool)
        for obj in supporters:
            olo, ohi = _stretch_to_back(lo, hi, obj.box.min, obj.box.max)
            seed |= (xs[:, None] >= olo[0] - OVERHANG) & (xs[:, None] <= ohi[0] + OVERHANG) & \
                    (ys[None, :] >= olo[1] - OVERHANG) & (ys[None, :] <= ohi[1] + OVERHANG)
        r = int(round(CLOSING / CELL))
        padded = np.pad(seed, r + 1)
        closed = square_erosion(square_dilation(padded, r), r)[r + 1:-r - 1, r + 1:-r - 1]   # a closing
        if closed.mean() < KEEP_FULL:
            mask = closed
    if holes:
        for obj in scene.objects:
            if obj.label in HOLE_LABELS and obj.box.max[2] <= hi[2] + 0.05 and obj.box.max[2] >= lo[2] - 0.1:
                mask &= ~_rect_mask(xs, ys, obj.oriented.footprint())
    out = (mask, lo, ((hi[0] - lo[0]) / nx, (hi[1] - lo[1]) / ny))
    scene.cache[key] = out
    return out


def _mask_boxes(mask: np.ndarray, lo, cell, z0: float, z1: float) -> list[OrientedBox]:
    dx, dy = cell
    out = []
    for i0, i1, j0, j1 in _mask_to_rects(mask):
        blo = (lo[0] + i0 * dx, lo[1] + j0 * dy)
        bhi = (lo[0] + i1 * dx, lo[1] + j1 * dy)
        out.append(OrientedBox(((blo[0] + bhi[0]) / 2, (blo[1] + bhi[1]) / 2, (z0 + z1) / 2),
                               (bhi[0] - blo[0], bhi[1] - blo[1], z1 - z0), np.eye(3)))
    return out


def counter_pieces(scene: Scene, counter: SceneObject, *, holes: bool = False) -> list[OrientedBox]:
    """Axis-aligned boxes covering the counter's real footprint (with sink holes when ``holes``)."""
    mask, lo, cell = _counter_mask(scene, counter, holes)
    return _mask_boxes(mask, lo, cell, float(counter.box.min[2]), float(counter.box.max[2]))


def counter_bodies(scene: Scene) -> list[OrientedBox]:
    """The carcass under every counter, ``BODY_INSET`` behind its edges, from the floor to the slab.

    AI2-THOR's base cabinets and drawers are objects, but the carcass around them (and the
    dishwasher or oven between them, and an island's base) is the room's mesh: without it a
    counter floats. The carcass stays behind the cabinet fronts and leaves the sinks' holes open.
    """
    out = []
    for counter in scene.objects:
        bottom = float(counter.box.min[2])
        if counter.label != 'CounterTop' or bottom - scene.floor_z < 0.3:
            continue
        mask, lo, cell = _counter_mask(scene, counter, True)
        r = max(1, int(round(BODY_INSET / CELL)))
        inner = square_erosion(np.pad(mask, 1), r)[1:-1, 1:-1]
        out += _mask_boxes(inner, lo, cell, scene.floor_z, bottom - 0.002)
    return out


WALL_THINGS = frozenset({'Window', 'Painting', 'Mirror', 'Poster', 'Blinds', 'Curtains'})
ENCLOSURES = frozenset({'ShowerGlass', 'ShowerDoor', 'ShowerCurtain'})
CORNER_DEPTH = 0.45      # metres: a wall thing deeper than this both ways is two panes at a corner
PANE = {'Window': 0.12, 'Painting': 0.05, 'Mirror': 0.04, 'Poster': 0.02, 'Blinds': 0.04, 'Curtains': 0.12,
        'ShowerGlass': 0.03, 'ShowerDoor': 0.05, 'ShowerCurtain': 0.08}


def corner_pieces(scene: Scene, obj: SceneObject) -> list[OrientedBox]:
    """Two thin strips for an L-shaped wall thing or enclosure; the box itself otherwise."""
    if obj.label not in WALL_THINGS | ENCLOSURES or min(obj.box.size[:2]) <= CORNER_DEPTH:
        return [obj.oriented]
    lo, hi = obj.box.min, obj.box.max
    xmin, ymin, xmax, ymax = scene.local_extent(obj.box.center[0], obj.box.center[1])
    toward_walls = obj.label in WALL_THINGS
    # per axis, the side nearest to its wall (wall things) or farthest from it (enclosures)
    near_x_low = (lo[0] - xmin) <= (xmax - hi[0])
    near_y_low = (lo[1] - ymin) <= (ymax - hi[1])
    x_low = near_x_low if toward_walls else not near_x_low
    y_low = near_y_low if toward_walls else not near_y_low
    t = PANE[obj.label]
    z, h = obj.box.center[2], obj.box.size[2]
    x0 = lo[0] if x_low else hi[0] - t
    y0 = lo[1] if y_low else hi[1] - t
    return [OrientedBox((x0 + t / 2, (lo[1] + hi[1]) / 2, z), (t, hi[1] - lo[1], h), np.eye(3)),
            OrientedBox(((lo[0] + hi[0]) / 2, y0 + t / 2, z), (hi[0] - lo[0], t, h), np.eye(3))]


TRIMMED = frozenset({'CounterTop', 'Desk'})


def footprint_boxes(scene: Scene, obj: SceneObject) -> list[OrientedBox]:
    """The boxes whose footprints are the object's obstacle on the floor."""
    if obj.label in TRIMMED:
        return counter_pieces(scene, obj)
    return corner_pieces(scene, obj)


STOVE_GROUP = 0.5        # metres: burners this close form one stove
STOVE_KNOBS = 0.35       # metres: knobs this close to a stove's burners belong to its front
STOVE_MARGIN = 0.04      # metres: the body is this much larger than its burners and knobs


def _over_counter(scene: Scene, obj: SceneObject) -> bool:
    c = np.asarray(obj.box.center[:2])
    for counter in scene.objects:
        if counter.label != 'CounterTop':
            continue
        for piece in counter_pieces(scene, counter):
            corners = piece.corners()
            if np.all(c >= corners.min(axis=0)[:2] - 0.02) and np.all(c <= corners.max(axis=0)[:2] + 0.02):
                return True
    return False


def stove_bodies(scene: Scene) -> list[OrientedBox]:
    """Blocks under the groups of burners that no counter carries (cached on the scene)."""
    if 'stove_bodies' in scene.cache:
        return scene.cache['stove_bodies']
    burners = [o for o in scene.objects if o.label == 'StoveBurner' and not _over_counter(scene, o)]
    groups: list[list[SceneObject]] = []
    for b in burners:  # single linkage: join every group within STOVE_GROUP
        near = [g for g in groups if any(b.box.gap(o.box) <= STOVE_GROUP for o in g)]
        merged = [b] + [o for g in near for o in g]
        groups = [g for g in groups if g not in near] + [merged]
    out = []
    for group in groups:
        lo = np.min([o.box.min for o in group], axis=0)
        hi = np.max([o.box.max for o in group], axis=0)
        for knob in scene.objects:
            if knob.label == 'StoveKnob':
                d = np.maximum(0, np.maximum(lo[:2] - knob.box.max[:2], knob.box.min[:2] - hi[:2]))
                if np.hypot(*d) <= STOVE_KNOBS:
                    lo[:2], hi[:2] = np.minimum(lo[:2], knob.box.min[:2]), np.maximum(hi[:2], knob.box.max[:2])
        top = float(min(o.box.min[2] for o in group))
        if top - scene.floor_z < 0.3:
            continue
        lo2, hi2 = lo[:2] - STOVE_MARGIN, hi[:2] + STOVE_MARGIN
        out.append(OrientedBox(((lo2[0] + hi2[0]) / 2, (lo2[1] + hi2[1]) / 2, (scene.floor_z + top) / 2),
                               (hi2[0] - lo2[0], hi2[1] - lo2[1], top - scene.floor_z), np.eye(3)))
    scene.cache['stove_bodies'] = out
    return out
