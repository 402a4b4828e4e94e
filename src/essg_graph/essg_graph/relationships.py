"""The relationship rules: which of the 16 predicates holds for an ordered pair of objects.

Pure functions on axis-aligned boxes and labels, shared by the simulator's ground truth and
perception's geometric predictor (which applies the same rules to observed boxes). Every
threshold is a module constant, documented in docs/relationships.md with the reasons.

At most one predicate per ordered pair. The categories are tried in this priority order, the
first that holds wins (each category checks the pair in both directions, so ``relate(a, b)``
and ``relate(b, a)`` are inverse predicates wherever the category has an inverse):

1. attachment: ``part_of`` / ``has_part``, then ``hanging_on``, then ``attached_to``
2. containment: ``in`` / ``contains``
3. support: ``on`` / ``supports``
4. vertical: ``above`` / ``below``
5. proximity: ``next_to``, then ``close_by`` (symmetric)
6. height: ``higher_than`` / ``lower_than``
7. size: ``bigger_than`` / ``smaller_than``

Pairs whose boxes are more than ``MAX_DISTANCE`` apart get no edge.

With ``receptacle_info=True`` support and containment come from AI2-THOR's
``parentReceptacles`` (checked against the geometry, which drops the physics engine's
spurious parents such as a table "resting on" the chairs pushed under it); objects whose
parents are unknown (``None``) fall back to the geometric rules, which are all that
``receptacle_info=False`` uses.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from essg_graph.scene_graph import Box3D, Relation

# distances in metres, ratios in [0, 1]
MAX_DISTANCE = 1.0          # no edge between boxes farther apart than this
CONTACT = 0.05              # support: the subject's bottom within this of the object's top
SUPPORT_OVERLAP = 0.5       # support: share of the subject's footprint over the object's
PARENT_MARGIN = 0.10        # receptacle parents: the subject's centre within the parent's footprint grown by this
CONTAIN_MARGIN = 0.02       # containment: the container's box grown by this
INSIDE = 0.7                # geometric containment: share of the subject's volume inside the container
PARENT_INSIDE = 0.5         # a parent that is a container holds the subject "in" it from this share on
PART_INSIDE = 0.6           # part_of: share of the part's volume inside the whole (grown by CONTAIN_MARGIN)
HANG_GAP = 0.05             # hanging_on: textile within this of its holder
ATTACH_GAP = 0.03           # attached_to: fixture within this of what it is mounted on
ABOVE_OVERLAP = 0.3         # vertical: footprint overlap over the smaller footprint
NEXT_TO_GAP = 0.2           # next_to: boxes at most this far apart ...
NEXT_TO_VERTICAL = 0.3      # ... and overlapping in height by this share of the lower one's height
CLOSE_BY_GAP = 0.5          # close_by: boxes at most this far apart
SIZE_RATIO = 2.0            # bigger_than: volume at least this many times the other's

CONTAINERS = frozenset({
    'Bathtub', 'BathtubBasin', 'Bowl', 'Box', 'Cabinet', 'CoffeeMachine', 'Cup', 'Drawer', 'Fridge',
    'GarbageCan', 'LaundryHamper', 'Microwave', 'Mug', 'Pan', 'Pot', 'Safe', 'Sink', 'SinkBasin', 'Toaster',
    'Vase',
})
PART_OF: dict[str, frozenset[str]] = {  # part label -> labels of the wholes it can be part of
    'SinkBasin': frozenset({'Sink', 'Bathtub'}),
    'BathtubBasin': frozenset({'Bathtub'}),
    'Drawer': frozenset({'Dresser', 'Desk', 'SideTable', 'TVStand', 'CoffeeTable', 'DiningTable', 'Cabinet'}),
    'Shelf': frozenset({'ShelvingUnit', 'TVStand', 'Desk', 'SideTable', 'CoffeeTable', 'Dresser', 'Cabinet',
                        'DiningTable'}),
}
HANGING = frozenset({'Towel', 'HandTowel', 'ToiletPaper', 'Cloth'})
HOLDERS = frozenset({'TowelHolder', 'HandTowelHolder', 'ToiletPaperHanger'})
FIXTURES = frozenset({'Faucet', 'ShowerHead', 'StoveKnob', 'LightSwitch', 'TowelHolder', 'HandTowelHolder',
                      'ToiletPaperHanger', 'Blinds', 'ShowerCurtain', 'ShowerDoor', 'ShowerGlass'})
# things on walls: nothing is attached to them (a faucet touching the window behind the sink), except these
WALL_ITEMS = frozenset({'Window', 'Painting', 'Poster', 'Mirror', 'Curtains', 'LightSwitch'})
ATTACHED_TO_WALL_ITEMS = frozenset({('Blinds', 'Window')})
# built into the room: never resting on or in something by geometry alone (a drawer is not "on" the one below)
BUILT_IN = FIXTURES | frozenset({'Cabinet', 'Drawer', 'Shelf', 'CounterTop', 'Window', 'Curtains', 'Painting',
                                 'Poster', 'Mirror', 'SinkBasin', 'BathtubBasin'})

INVERSE = {'part_of': 'has_part', 'has_part': 'part_of', 'in': 'contains', 'contains': 'in',
           'on': 'supports', 'supports': 'on', 'above': 'below', 'below': 'above',
           'next_to': 'next_to', 'close_by': 'close_by', 'higher_than': 'lower_than',
           'lower_than': 'higher_than', 'bigger_than': 'smaller_than', 'smaller_than': 'bigger_than'}
PRIORITY = ('attachment', 'containment', 'support', 'vertical', 'proximity', 'height', 'size')


@dataclass(frozen=True)
class RelObject:
    """What the rules need of an object: id, label, axis-aligned box (map), AI2-THOR ids.

    ``parent_receptacles``: the objectIds it rests in or on; ``None`` when unknown (perception).
    """

    id: int
    label: str
    box: Box3D
    object_id: str = ''
    parent_receptacles: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        # plain floats: the rules run on every pair of a scene, numpy per call would dominate
        (cx, cy, cz), (sx, sy, sz) = self.box.center, self.box.size
        object.__setattr__(self, '_lo', (cx - sx / 2, cy - sy / 2, cz - sz / 2))
        object.__setattr__(self, '_hi', (cx + sx / 2, cy + sy / 2, cz + sz / 2))
        object.__setattr__(self, '_size', (sx, sy, sz))


# geometry (on plain floats) ----------------------------------------------------------------------------
def _gap(a: RelObject, b: RelObject) -> float:
    d = [max(0.0, a._lo[k] - b._hi[k], b._lo[k] - a._hi[k]) for k in range(3)]
    return math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])


def _footprint_overlap(a: RelObject, b: RelObject) -> float:
    wx = min(a._hi[0], b._hi[0]) - max(a._lo[0], b._lo[0])
    wy = min(a._hi[1], b._hi[1]) - max(a._lo[1], b._lo[1])
    return wx * wy if wx > 0 and wy > 0 else 0.0


def _area(a: RelObject) -> float:
    return a._size[0] * a._size[1]


def _volume(a: RelObject) -> float:
    return a._size[0] * a._size[1] * a._size[2]


def _inside_ratio(a: RelObject, b: RelObject, margin: float) -> float:
    """Share of a's volume inside b grown by ``margin`` (per axis, so a flat box counts by its footprint)."""
    ratio = 1.0
    for k in range(3):
        ext = min(a._hi[k], b._hi[k] + margin) - max(a._lo[k], b._lo[k] - margin)
        if ext < 0:
            return 0.0
        ratio *= min(ext, max(a._size[k], 1e-4)) / max(a._size[k], 1e-4)
    return ratio


def _vertical_overlap(a: RelObject, b: RelObject) -> float:
    """Height overlap over the smaller height."""
    over = min(a._hi[2], b._hi[2]) - max(a._lo[2], b._lo[2])
    return max(0.0, over) / max(min(a._size[2], b._size[2]), 1e-4)


# the categories, each "does subject s stand in this relation to o?" -----------------------------------
def _part_of(s: RelObject, o: RelObject, receptacle_info: bool) -> bool:
    if receptacle_info and s.object_id and o.object_id and s.object_id.startswith(o.object_id + '|'):
        return True
    return o.label in PART_OF.get(s.label, ()) and _inside_ratio(s, o, CONTAIN_MARGIN) >= PART_INSIDE


def _hanging_on(s: RelObject, o: RelObject, receptacle_info: bool) -> bool:
    if s.label not in HANGING or o.label not in HOLDERS:
        return False
    if receptacle_info and s.parent_receptacles is not None and o.object_id in s.parent_receptacles:
        return True
    return _gap(s, o) <= HANG_GAP


def _attached_to(s: RelObject, o: RelObject, receptacle_info: bool) -> bool:
    if s.label not in FIXTURES:
        return False
    if receptacle_info and s.parent_receptacles is not None and o.object_id in s.parent_receptacles \
            and _gap(s, o) <= PARENT_MARGIN:
        return True  # a fixture's listed parent is what it is mounted on (a faucet "on" the tub)
    if _volume(o) <= _volume(s) or _gap(s, o) > ATTACH_GAP:
        return False
    if o.label in WALL_ITEMS:
        return (s.label, o.label) in ATTACHED_TO_WALL_ITEMS
    return o.label not in FIXTURES and o.label not in HANGING


def _parent_plausible(s: RelObject, o: RelObject) -> bool:
    """A listed parent receptacle that the geometry agrees with (centre over it, bottom within its height)."""
    cx, cy = (s._lo[0] + s._hi[0]) / 2, (s._lo[1] + s._hi[1]) / 2
    over = o._lo[0] - PARENT_MARGIN <= cx <= o._hi[0] + PARENT_MARGIN and \
        o._lo[1] - PARENT_MARGIN <= cy <= o._hi[1] + PARENT_MARGIN
    return over and o._lo[2] - CONTACT <= s._lo[2] <= o._hi[2] + PARENT_MARGIN and _area(s) <= 1.5 * _area(o) + 1e-6


def _rests(s: RelObject, o: RelObject, receptacle_info: bool) -> str | None:
    """'in' or 'on' when s rests in or on o, else None."""
    if receptacle_info and s.parent_receptacles is not None:
        if o.object_id not in s.parent_receptacles or not _parent_plausible(s, o):
            return None
        if o.parent_receptacles and s.object_id in o.parent_receptacles and _volume(s) >= _volume(o):
            return None  # each lists the other (a physics artefact): only the smaller rests on the larger
        inside = o.label in CONTAINERS and _inside_ratio(s, o, CONTAIN_MARGIN) >= PARENT_INSIDE
        return 'in' if inside else 'on'
    if s.label in BUILT_IN:
        return None
    if o.label in CONTAINERS and _volume(o) > _volume(s) \
            and _inside_ratio(s, o, CONTAIN_MARGIN) >= INSIDE:
        return 'in'
    if abs(s._lo[2] - o._hi[2]) <= CONTACT and _area(s) > 0 \
            and _footprint_overlap(s, o) >= SUPPORT_OVERLAP * _area(s) \
            and _area(s) <= 1.5 * _area(o) + 1e-6:
        return 'on'
    return None


def _above(s: RelObject, o: RelObject) -> bool:
    smaller = max(min(_area(s), _area(o)), 1e-6)
    return (s._lo[2] >= o._hi[2] - CONTACT and s._lo[2] + s._hi[2] > o._lo[2] + o._hi[2]
            and _footprint_overlap(s, o) >= ABOVE_OVERLAP * smaller)


def relate(subject: RelObject, object: RelObject, *, receptacle_info: bool = True) -> str | None:
    """The predicate of ``subject -> object`` or None (no edge); see the module docstring."""
    s, o = subject, object
    if s.id == o.id:
        return None
    gap = _gap(s, o)
    if gap > MAX_DISTANCE:
        return None
    # attachment
    if _part_of(s, o, receptacle_info):
        return 'part_of'
    if _part_of(o, s, receptacle_info):
        return 'has_part'
    if _hanging_on(s, o, receptacle_info):
        return 'hanging_on'
    if _attached_to(s, o, receptacle_info):
        return 'attached_to'
    # containment, then support (one decision per direction: a parent holds in or on); the other
    # end of a hanging or attached pair is not also its support (no "sink supports faucet")
    if not (_hanging_on(o, s, receptacle_info) or _attached_to(o, s, receptacle_info)):
        fwd, inv = _rests(s, o, receptacle_info), _rests(o, s, receptacle_info)
        for wanted in ('in', 'on'):
            if fwd == wanted:
                return wanted
            if inv == wanted:
                return INVERSE[wanted]
    # vertical
    if _above(s, o):
        return 'above'
    if _above(o, s):
        return 'below'
    # proximity
    if gap <= NEXT_TO_GAP and _vertical_overlap(s, o) >= NEXT_TO_VERTICAL:
        return 'next_to'
    if gap <= CLOSE_BY_GAP:
        return 'close_by'
    # height
    if s._lo[2] > o._hi[2]:
        return 'higher_than'
    if s._hi[2] < o._lo[2]:
        return 'lower_than'
    # size
    if _volume(s) >= SIZE_RATIO * _volume(o):
        return 'bigger_than'
    if _volume(o) >= SIZE_RATIO * _volume(s):
        return 'smaller_than'
    return None


def _gaps(objects: Sequence[RelObject]) -> np.ndarray:
    lo = np.array([o.box.min for o in objects])
    hi = np.array([o.box.max for o in objects])
    d = np.maximum(0.0, np.maximum(lo[:, None, :] - hi[None, :, :], lo[None, :, :] - hi[:, None, :]))
    return np.linalg.norm(d, axis=2)


def ground_truth_relations(objects: Iterable[RelObject], *, receptacle_info: bool = True) -> list[Relation]:
    """Every edge among ``objects`` (score 1), in (subject, object) order of the input."""
    objects = list(objects)
    if len(objects) < 2:
        return []
    near = _gaps(objects) <= MAX_DISTANCE
    out = []
    for i, j in zip(*np.nonzero(near)):
        if i == j:
            continue
        predicate = relate(objects[i], objects[j], receptacle_info=receptacle_info)
        if predicate is not None:
            out.append(Relation(objects[i].id, objects[j].id, predicate, 1.0))
    return out
