"""Streaming captions from a growing scene graph: objects, their relations and the room type (paper, 6.3.2).

``describe(graph)`` is a one-shot caption; ``Captioner`` is the streaming one: fed the global
graph of every step, it returns only the sentences that say something new. Both render the
same statements with the same grammar, so a streaming caption of a complete exploration and
the one-shot caption of the same graph agree (docs/captioning.md has the rules and examples).

Grammar (``caption_metrics`` parses exactly these sentence forms):

- room:        "It looks like a kitchen." / "It looks more like a bedroom than a living room."
- objects:     "The room has a bed, two chairs and a desk." / "The bedroom also has another chair."
               With a floor plan (a house's rooms): "The kitchen has a fridge." per room, no guess.
- relations:   "A laptop and two books are on the desk." / "The lamp is next to one of the beds." /
               "A kettle and a toaster are on the countertops." (several landmarks of one class)
- correction:  "The chair is actually an armchair." (a node's label was REPLACEd by fusion)

Every object is introduced exactly once by an indefinite phrase ("a", "another", "two",
"two more"), either in an object sentence or as the new subject of a relation sentence; later
mentions are definite ("the desk", "one of the desks"). Node ids are the identity of objects
over steps: a node whose label changed after it was mentioned gets one correction sentence and
keeps everything said about it (nothing is restated).
"""
from __future__ import annotations

import re
from collections import Counter, defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from essg_graph.errors import EssgGraphError
from essg_graph.labels import CATEGORY_OF, CLASS_INDEX, PREDICATE_INDEX
from essg_graph.rooms import Room, room_index_at, room_names
from essg_graph.scene_graph import SceneGraph


class CaptionError(EssgGraphError, ValueError):
    """A graph cannot be captioned (a label or predicate outside the project's sets)."""


# words ---------------------------------------------------------------------------------------------
# Class names whose CamelCase split does not read as English; everything else is split and lowercased.
_NAMES: dict[str, str] = {
    'ArmChair': 'armchair', 'BasketBall': 'basketball', 'CounterTop': 'countertop',
    'Desktop': 'desktop computer', 'TableTopDecor': 'tabletop decoration', 'RoomDecor': 'room decoration',
    'Bread': 'loaf of bread', 'Lettuce': 'head of lettuce', 'ToiletPaper': 'roll of toilet paper',
    'AluminumFoil': 'roll of aluminum foil', 'Boots': 'pair of boots', 'Blinds': 'set of blinds',
    'Curtains': 'pair of curtains', 'SoapBar': 'bar of soap', 'ShowerGlass': 'shower glass panel',
}
_IRREGULAR_PLURALS = {'knife': 'knives', 'shelf': 'shelves', 'loaf': 'loaves', 'leaf': 'leaves',
                      'potato': 'potatoes', 'tomato': 'tomatoes'}
NUMBER_WORDS = ('zero', 'one', 'two', 'three', 'four', 'five', 'six', 'seven', 'eight', 'nine', 'ten',
                 'eleven', 'twelve', 'thirteen', 'fourteen', 'fifteen', 'sixteen', 'seventeen',
                 'eighteen', 'nineteen', 'twenty')
_CAMEL = re.compile(r'[A-Z]+(?![a-z])|[A-Z][a-z]+|[a-z]+|\d+')
_VOWEL_LETTER_NAMES = set('AEFHILMNORSX')  # acronym letters whose name starts with a vowel sound


def humanize(label: str) -> str:
    """The English noun phrase of a class: 'DiningTable' -> 'dining table', 'TVStand' -> 'TV stand'."""
    if label in _NAMES:
        return _NAMES[label]
    words = _CAMEL.findall(label)
    if not words:
        raise CaptionError(f'cannot make words of the label {label!r}')
    # acronyms (two or more capitals: 'TV', 'CD') keep their case
    return ' '.join(w if len(w) > 1 and w.isupper() else w.lower() for w in words)


def plural(noun: str) -> str:
    """The plural of a noun phrase: its head word is inflected ('loaf of bread' -> 'loaves of bread')."""
    head, sep, rest = noun.partition(' of ')
    *modifiers, last = head.split(' ')
    if last in _IRREGULAR_PLURALS:
        last = _IRREGULAR_PLURALS[last]
    elif last.isupper():
        last += 's'  # CDs, TVs
    elif last.endswith(('s', 'x', 'z', 'ch', 'sh')):
        last += 'es'
    elif last.endswith('y') and last[-2:-1] not in ('a', 'e', 'i', 'o', 'u'):
        last = last[:-1] + 'ies'
    else:
        last += 's'
    return ' '.join([*modifiers, last]) + sep + rest


def article(noun: str) -> str:
    """'a' or 'an' for a noun phrase, by the sound of its first word ('an apple', 'a CD', 'an HDMI')."""
    first = noun.split(' ', 1)[0]
    if first.isupper() and len(first) > 1:
        return 'an' if first[0] in _VOWEL_LETTER_NAMES else 'a'
    if first.lower().startswith(('uni', 'use', 'eu', 'one')):
        return 'a'
    return 'an' if first[:1].lower() in 'aeiou' else 'a'


def count_words(n: int) -> str:
    """A count as English: 1 -> 'one', 12 -> 'twelve'; beyond twenty the digits ('21')."""
    if n < 0:
        raise CaptionError(f'cannot say a negative count {n}')
    return NUMBER_WORDS[n] if n < len(NUMBER_WORDS) else str(n)


def counted(noun: str, n: int, *, more: bool = False) -> str:
    """An indefinite counted phrase: 'a chair', 'two chairs'; with ``more``: 'another chair', 'two more chairs'."""
    if n < 1:
        raise CaptionError(f'cannot introduce {n} of {noun!r}')
    if n == 1:
        return ('another ' if more else article(noun) + ' ') + noun
    return f'{count_words(n)} {"more " if more else ""}{plural(noun)}'


def join_list(items: list[str]) -> str:
    """'a', 'a and b', 'a, b and c'."""
    return items[0] if len(items) == 1 else ', '.join(items[:-1]) + ' and ' + items[-1]


def sentence(text: str) -> str:
    """Capitalise the first letter (only: 'TV stand' keeps its case) and end with a full stop."""
    return text[:1].upper() + text[1:] + '.'


# rooms ---------------------------------------------------------------------------------------------
# Evidence for each iTHOR room type: classes that occur (almost) only there, weighted by how
# telling they are (3: a fixture or furniture that names the room; 2: exclusive objects; 1: common
# there but also seen elsewhere). Chosen from the class frequencies of the 120 iTHOR floorplans;
# bench/caption_bench.py measures the accuracy on partial and full label sets.
ROOM_EVIDENCE: dict[str, dict[str, int]] = {
    'kitchen': {
        'Fridge': 3, 'StoveBurner': 3, 'StoveKnob': 3, 'CoffeeMachine': 3, 'Toaster': 3, 'Microwave': 3,
        'Pan': 2, 'Pot': 2, 'Kettle': 2, 'Apple': 2, 'Bread': 2, 'ButterKnife': 2, 'Egg': 2, 'Fork': 2,
        'Knife': 2, 'Lettuce': 2, 'Potato': 2, 'Tomato': 2, 'Spatula': 2, 'Spoon': 2, 'SaltShaker': 2,
        'PepperShaker': 2, 'Cup': 2, 'Ladle': 2, 'WineBottle': 2, 'Bottle': 1, 'Plate': 1, 'Bowl': 1,
        'Mug': 1, 'Stool': 1, 'DishSponge': 1,
    },
    'bathroom': {
        'Toilet': 3, 'ToiletPaperHanger': 3, 'Bathtub': 3, 'BathtubBasin': 3, 'ShowerCurtain': 3,
        'ShowerDoor': 3, 'ShowerGlass': 3, 'ShowerHead': 3, 'ToiletPaper': 2, 'HandTowel': 2,
        'HandTowelHolder': 2, 'Towel': 2, 'TowelHolder': 2, 'SoapBar': 2, 'Plunger': 2, 'ScrubBrush': 2,
        'SprayBottle': 1, 'Candle': 1, 'Cloth': 1,
    },
    'bedroom': {
        'Bed': 3, 'AlarmClock': 2, 'CD': 2, 'BaseballBat': 2, 'BasketBall': 2, 'TeddyBear': 2,
        'TennisRacket': 2, 'LaundryHamper': 2, 'Dumbbell': 2, 'Poster': 2, 'Desk': 1, 'DeskLamp': 1,
        'Pen': 1, 'Pencil': 1, 'Blinds': 1, 'Dresser': 1,
    },
    'living room': {
        'Sofa': 3, 'FloorLamp': 3, 'TVStand': 3, 'CoffeeTable': 3, 'Television': 2, 'RemoteControl': 2,
        'ArmChair': 2, 'Newspaper': 2, 'WateringCan': 2, 'Ottoman': 2, 'Statue': 1, 'Box': 1,
        'Painting': 1, 'Watch': 1, 'HousePlant': 1,
    },
}
ROOM_MIN_EVIDENCE = 3  # at least one telling object (or two exclusive ones)
ROOM_MIN_MARGIN = 2    # ... and clearly more than for any other room
ROOM_TOLERANCE = 0.3   # metres: with a floor plan, an object this close to a room's floor is in it (windows)


def room_scores(labels: Iterable[str]) -> dict[str, int]:
    """The evidence of each room type: the sum of the weights of the distinct classes present."""
    present = set(labels)
    return {room: sum(w for c, w in table.items() if c in present) for room, table in ROOM_EVIDENCE.items()}


def infer_room_type(labels: Iterable[str]) -> str | None:
    """'kitchen', 'bathroom', 'bedroom' or 'living room' when the classes present say so clearly, else None."""
    ranked = sorted(room_scores(labels).items(), key=lambda kv: (-kv[1], kv[0]))
    (best, top), (_, second) = ranked[0], ranked[1]
    return best if top >= ROOM_MIN_EVIDENCE and top - second >= ROOM_MIN_MARGIN else None


# statements ----------------------------------------------------------------------------------------
# Each predicate becomes one canonical reading (predicate, swapped): "B supports A" is said as
# "A is on B", so a pair is never described twice in both directions.
CANONICAL: dict[str, tuple[str, bool]] = {
    'on': ('on', False), 'supports': ('on', True), 'in': ('in', False), 'contains': ('in', True),
    'hanging_on': ('hanging_on', False), 'attached_to': ('attached_to', False),
    'part_of': ('part_of', False), 'has_part': ('part_of', True),
    'above': ('above', False), 'below': ('above', True),
    'next_to': ('next_to', False), 'close_by': ('close_by', False),
    'higher_than': ('higher_than', False), 'lower_than': ('higher_than', True),
    'bigger_than': ('bigger_than', False), 'smaller_than': ('bigger_than', True),
}
assert set(CANONICAL) == set(PREDICATE_INDEX)
# canonical predicate -> (verb phrase after 'is'/'are')
VERB_PHRASES: dict[str, str] = {
    'on': 'on', 'in': 'in', 'hanging_on': 'hanging on', 'attached_to': 'attached to', 'part_of': 'part of',
    'above': 'above', 'next_to': 'next to', 'close_by': 'near', 'higher_than': 'higher than',
    'bigger_than': 'bigger than',
}
SYMMETRIC = frozenset({'next_to', 'close_by'})
# which relation of a pair is said when the graph has several: placement first, comparisons last
CATEGORY_PRIORITY: tuple[str, ...] = ('support', 'containment', 'attachment', 'vertical', 'proximity',
                                      'height', 'size')
PLACING = frozenset({'support', 'containment', 'attachment'})  # categories that say where an object is
LOCATING = frozenset({'above', 'next_to', 'close_by'})         # at most one per object, only if not placed
COMPARISONS = frozenset({'height', 'size'})
_LOCATING_ORDER = {'next_to': 0, 'above': 1, 'close_by': 2}
# Parts of the room's structure: they are described (counted, things on or in them) but are not
# located by proximity ("a drawer is next to the cabinet" tells nothing).
FIXTURES = frozenset({
    'Cabinet', 'Drawer', 'CounterTop', 'StoveBurner', 'StoveKnob', 'Shelf', 'Window', 'LightSwitch',
    'Faucet', 'SinkBasin', 'BathtubBasin', 'ShowerGlass', 'ShowerDoor', 'ShowerHead', 'ShowerCurtain',
    'Blinds', 'Curtains', 'TowelHolder', 'HandTowelHolder', 'ToiletPaperHanger',
})
# Things on walls are located only by what is under them ("a painting is above the sofa").
WALL_OBJECTS = frozenset({'Painting', 'Poster', 'Mirror'})
# A landmark (what an object is located by) is furniture-sized and not a fixture: "next to the
# desk" says where a thing is, "next to the pen" or "above one of the drawers" does not.
LANDMARK_MIN_VOLUME = 0.1  # m^3, about a 46 cm cube: chairs and bigger
MAX_GROUPS_PER_SENTENCE = 6  # noun phrases listed in one sentence before a new one starts


@dataclass(frozen=True)
class Statement:
    """One relation as it is said: ``subject`` ``predicate`` (canonical) ``object`` (node ids)."""

    subject: int
    predicate: str
    object: int
    score: float = 1.0

    @property
    def category(self) -> str:
        """The category of the predicate (one of ``labels.PREDICATE_CATEGORIES``)."""
        return CATEGORY_OF[self.predicate]

    @property
    def key(self) -> tuple:
        """What identifies the statement over steps (unordered for symmetric predicates)."""
        if self.predicate in SYMMETRIC:
            return (self.predicate, min(self.subject, self.object), max(self.subject, self.object))
        return (self.predicate, self.subject, self.object)


def validate_graph(graph: SceneGraph) -> None:
    """Raise CaptionError naming the first label or predicate outside the project's sets."""
    for node_id in sorted(graph.nodes):
        if graph.nodes[node_id].label not in CLASS_INDEX:
            raise CaptionError(f'node {node_id} has the unknown label {graph.nodes[node_id].label!r}')
    for (s, o), rel in sorted(graph.edges.items()):
        if rel.predicate not in PREDICATE_INDEX:
            raise CaptionError(f'edge {s}->{o} has the unknown predicate {rel.predicate!r}')
        if s not in graph.nodes or o not in graph.nodes:
            raise CaptionError(f'edge {s}->{o} names a node that is not in the graph')


def _volume(graph: SceneGraph, node_id: int) -> float:
    return graph.nodes[node_id].box.volume


def _is_landmark(graph: SceneGraph, node_id: int) -> bool:
    return graph.nodes[node_id].label not in FIXTURES and _volume(graph, node_id) >= LANDMARK_MIN_VOLUME


def _canonical(graph: SceneGraph, subject: int, obj: int, predicate: str, score: float) -> Statement:
    canonical, swapped = CANONICAL[predicate]
    if swapped:
        subject, obj = obj, subject
    if canonical in SYMMETRIC and (_volume(graph, subject), subject) > (_volume(graph, obj), obj):
        subject, obj = obj, subject  # "the smaller is next to the bigger": the bigger is the landmark
    return Statement(subject, canonical, obj, score)


def _rank(statement: Statement) -> tuple:
    return (CATEGORY_PRIORITY.index(statement.category), -statement.score, statement.subject, statement.object)


def select_statements(graph: SceneGraph, *, comparisons: bool = False) -> list[Statement]:
    """The salient relations of a graph, at most one per pair of nodes, in a deterministic order.

    Placing relations (support, containment, attachment) are all kept. An object that is not
    placed, and not a fixture, gets at most one locating relation (next to > above > near) to a
    bigger landmark of another class (not a fixture, at least LANDMARK_MIN_VOLUME); a wall
    object (painting, poster, mirror) only 'above'. Size and height comparisons are left out
    unless ``comparisons``.
    """
    best: dict[tuple[int, int], Statement] = {}
    for (s, o), rel in sorted(graph.edges.items()):
        statement = _canonical(graph, s, o, rel.predicate, rel.score)
        if statement.category in COMPARISONS and not comparisons:
            continue
        pair = (min(s, o), max(s, o))
        if pair not in best or _rank(statement) < _rank(best[pair]):
            best[pair] = statement
    chosen = sorted(best.values(), key=_rank)
    placed = {st.subject for st in chosen if st.category in PLACING}
    located: dict[int, Statement] = {}
    for st in chosen:
        if st.predicate not in LOCATING or st.subject in placed:
            continue
        label = graph.nodes[st.subject].label
        if label in FIXTURES or label == graph.nodes[st.object].label or \
                (label in WALL_OBJECTS and st.predicate != 'above') or \
                not _is_landmark(graph, st.object) or _volume(graph, st.object) < _volume(graph, st.subject):
            continue
        rank = (_LOCATING_ORDER[st.predicate], -st.score, -_volume(graph, st.object), st.object)
        current = located.get(st.subject)
        if current is None or rank < (_LOCATING_ORDER[current.predicate], -current.score,
                                       -_volume(graph, current.object), current.object):
            located[st.subject] = st
    keep = [st for st in chosen if st.predicate not in LOCATING or located.get(st.subject) is st]
    return sorted(keep, key=_rank)


# the captioner -------------------------------------------------------------------------------------
def _class_salience(graph: SceneGraph, labels: Iterable[str]) -> dict[str, tuple]:
    """Sort key of classes: the biggest object of the class first (furniture before small things)."""
    biggest: dict[str, float] = defaultdict(float)
    for node in graph.nodes.values():
        biggest[node.label] = max(biggest[node.label], node.box.volume)
    return {label: (-biggest[label], label) for label in labels}


class Captioner:
    """A caption that grows with the global graph: ``update(graph)`` returns the new sentences only.

    State is what was said: the label each mentioned node was introduced (or corrected) as, the
    statements said, the room type said. Node ids are the identity of objects over steps.
    """

    def __init__(self, *, comparisons: bool = False, max_relation_sentences: int | None = None,
                 rooms: Sequence[Room] = ()):
        """``comparisons``: also say size/height comparisons; ``max_relation_sentences``: cap per
        update (statements left out stay pending and are said in a later update); ``rooms``: the floor
        plan (a house's rooms): objects are then introduced per room ("The kitchen has a fridge."),
        each in the room that holds its box's centre, and no room type is guessed."""
        self.comparisons = comparisons
        self.max_relation_sentences = max_relation_sentences
        self.set_rooms(rooms)
        self.reset()

    def set_rooms(self, rooms: Sequence[Room]) -> None:
        """Use this floor plan from the next update on (empty: one room, its type guessed from the objects)."""
        self.rooms = list(rooms)
        self.room_names = room_names(self.rooms)

    def reset(self) -> None:
        """Forget everything said (a new episode)."""
        self.sentences: list[str] = []
        self.mentioned: dict[int, str] = {}       # node id -> label it is known by in the caption
        self.class_mentions: Counter[str] = Counter()  # class -> objects known by that class
        self.said: set[tuple] = set()              # Statement.key of everything said
        self.located: set[int] = set()             # nodes that got their one locating statement
        self.said_places: set[tuple[str, str]] = set()  # (predicate, landmark class) said ('also')
        self.room: str | None = None               # the room type said last
        self.introduced_any = False                # an object sentence was said ('also has')
        self.introduced_in: set[str] = set()       # the rooms of a floor plan that got an object sentence

    @property
    def caption(self) -> str:
        """Everything said so far, one paragraph."""
        return ' '.join(self.sentences)

    # the step ------------------------------------------------------------------------------------
    def update(self, graph: SceneGraph) -> list[str]:
        """Caption what ``graph`` adds to what was already said; return the new sentences."""
        validate_graph(graph)
        salience = _class_salience(graph, {n.label for n in graph.nodes.values()})
        new: list[str] = self._corrections(graph)
        new += self._room(graph)
        statements = self._pending_statements(graph)
        relation_groups = self._relation_groups(graph, statements, salience)
        if self.max_relation_sentences is not None:
            relation_groups = relation_groups[:self.max_relation_sentences]
        speaking = [st for group in relation_groups for st in group[2]]
        objects = {st.object for st in speaking}
        leaf_subjects = {st.subject for st in speaking} - objects
        fresh = [i for i in sorted(graph.nodes) if i not in self.mentioned and i not in leaf_subjects]
        new += self._introductions(graph, fresh, salience)
        for predicate, landmark, group in relation_groups:
            new += self._relation_sentences(graph, predicate, landmark, group, salience)
        self.sentences += new
        return new

    def _corrections(self, graph: SceneGraph) -> list[str]:
        out = []
        for node_id in sorted(graph.nodes):
            old, label = self.mentioned.get(node_id), graph.nodes[node_id].label
            if old is None or old == label:
                continue
            out.append(sentence(f'{self._definite(old, 1)} is actually {counted(humanize(label), 1)}'))
            self.class_mentions[old] -= 1
            self.class_mentions[label] += 1
            self.mentioned[node_id] = label
        return out

    def _room(self, graph: SceneGraph) -> list[str]:
        if self.rooms:   # a floor plan says which room is which
            return []
        room = infer_room_type(graph.labels())
        if room is None or room == self.room:
            return []
        text = f'it looks like {article(room)} {room}' if self.room is None else \
            f'it looks more like {article(room)} {room} than {article(self.room)} {self.room}'
        self.room = room
        return [sentence(text)]

    def _pending_statements(self, graph: SceneGraph) -> list[Statement]:
        out = []
        for st in select_statements(graph, comparisons=self.comparisons):
            if st.key in self.said or (st.predicate in LOCATING and st.subject in self.located):
                continue
            out.append(st)
        return out

    def _relation_groups(self, graph: SceneGraph, statements: list[Statement], salience) -> list[tuple]:
        """(predicate, landmark class, statements) per sentence group, biggest landmarks first.

        Statements about several landmarks of one class share a sentence ("... are on the
        countertops"): naming which of three countertops is which would say nothing to a reader.
        """
        groups: dict[tuple[str, str], list[Statement]] = defaultdict(list)
        for st in statements:
            groups[(st.predicate, graph.nodes[st.object].label)].append(st)

        def order(key):
            predicate, label = key
            return (salience[label], CATEGORY_PRIORITY.index(CATEGORY_OF[predicate]), PREDICATE_INDEX[predicate])
        return [(p, c, groups[(p, c)]) for p, c in sorted(groups, key=order)]

    def _introductions(self, graph: SceneGraph, node_ids: list[int], salience) -> list[str]:
        if not node_ids:
            return []
        if self.rooms:
            return self._introductions_per_room(graph, node_ids, salience)
        phrases = self._introduce(graph, node_ids, salience)
        out = []
        for start in range(0, len(phrases), MAX_GROUPS_PER_SENTENCE):
            also = ' also' if self.introduced_any else ''
            place = f'the {self.room}' if self.room else 'the room'
            out.append(sentence(f'{place}{also} has {join_list(phrases[start:start + MAX_GROUPS_PER_SENTENCE])}'))
            self.introduced_any = True
        return out

    def _introductions_per_room(self, graph: SceneGraph, node_ids: list[int], salience) -> list[str]:
        """"The kitchen has ...", "The bedroom also has ...": new objects by the room that holds them."""
        by_room: dict[str, list[int]] = defaultdict(list)
        for i in node_ids:
            centre = graph.nodes[i].box.center
            index = room_index_at(self.rooms, centre[0], centre[1], tolerance=ROOM_TOLERANCE)
            by_room['house' if index is None else self.room_names[index]].append(i)
        order = {name: k for k, name in enumerate(self.room_names)}
        out = []
        for place in sorted(by_room, key=lambda name: order.get(name, len(order))):
            phrases = self._introduce(graph, by_room[place], salience)
            for start in range(0, len(phrases), MAX_GROUPS_PER_SENTENCE):
                also = ' also' if place in self.introduced_in else ''
                things = join_list(phrases[start:start + MAX_GROUPS_PER_SENTENCE])
                out.append(sentence(f'the {place}{also} has {things}'))
                self.introduced_in.add(place)
                self.introduced_any = True
        return out

    def _introduce(self, graph: SceneGraph, node_ids: list[int], salience) -> list[str]:
        """Counted indefinite phrases of new nodes, one per class; registers them as mentioned."""
        by_class: dict[str, list[int]] = defaultdict(list)
        for i in node_ids:
            by_class[graph.nodes[i].label].append(i)
        phrases = []
        for label in sorted(by_class, key=lambda c: salience[c]):
            ids = by_class[label]
            phrases.append(counted(humanize(label), len(ids), more=self.class_mentions[label] > 0))
            for i in ids:
                self.mentioned[i] = label
            self.class_mentions[label] += len(ids)
        return phrases

    def _definite(self, label: str, k: int, total: int | None = None) -> str:
        """A definite reference to ``k`` objects of a class: 'the desk', 'one of the desks', 'the two desks'."""
        total = self.class_mentions[label] if total is None else total
        noun = humanize(label)
        if total <= 1:
            return f'the {noun}'
        if k == total:
            return f'the {count_words(k)} {plural(noun)}'
        return f'{"one" if k == 1 else count_words(k)} of the {plural(noun)}'

    def _relation_sentences(self, graph: SceneGraph, predicate: str, landmark: str, group: list[Statement],
                            salience) -> list[str]:
        objects_of: dict[int, set[int]] = defaultdict(set)
        for st in group:
            objects_of[st.subject].add(st.object)
        # definite phrases first (objects already mentioned), then the new ones; one phrase per class
        known: dict[str, list[int]] = defaultdict(list)
        fresh: dict[str, list[int]] = defaultdict(list)
        for i in sorted(objects_of):
            (known[self.mentioned[i]] if i in self.mentioned else fresh[graph.nodes[i].label]).append(i)
        parts = [(c, known[c], False) for c in sorted(known)]
        parts += [(c, fresh[c], True) for c in sorted(fresh, key=lambda c: salience[c])]
        out = []
        for start in range(0, len(parts), MAX_GROUPS_PER_SENTENCE):
            chunk = parts[start:start + MAX_GROUPS_PER_SENTENCE]
            # every landmark is mentioned by now: update() introduces the new ones first
            landmarks = sorted({o for _, ids, _ in chunk for i in ids for o in objects_of[i]})
            where = self._definite(landmark, 1) if len(landmarks) == 1 else f'the {plural(humanize(landmark))}'
            phrases = []
            for label, ids, new in chunk:
                if not new:
                    phrases.append(self._definite(label, len(ids)))
                    continue
                phrases.append(counted(humanize(label), len(ids), more=self.class_mentions[label] > 0))
                for i in ids:
                    self.mentioned[i] = label
                self.class_mentions[label] += len(ids)
            verb = 'are' if sum(len(ids) for _, ids, _ in chunk) > 1 else 'is'
            also = ' also' if (predicate, landmark) in self.said_places else ''
            out.append(sentence(f'{join_list(phrases)} {verb}{also} {VERB_PHRASES[predicate]} {where}'))
            self.said_places.add((predicate, landmark))
        for st in group:
            self.said.add(st.key)
            if st.predicate in LOCATING:
                self.located.add(st.subject)
        return out


def describe(graph: SceneGraph, *, comparisons: bool = False) -> list[str]:
    """A one-shot caption of a graph: the sentences a fresh Captioner says for it."""
    return Captioner(comparisons=comparisons).update(graph)


def caption_text(sentences: Iterable[str]) -> str:
    """Sentences as one paragraph."""
    return ' '.join(sentences)


def caption_episode(graphs: Iterable[SceneGraph], **options) -> tuple[list[list[str]], str]:
    """Stream the global graphs of one episode (in step order) through a Captioner.

    Returns the new sentences of each graph and the final caption: what the captioner node
    publishes, computed offline (e.g. from the graphs of a recorded bag).
    """
    captioner = Captioner(**options)
    deltas = [captioner.update(graph) for graph in graphs]
    return deltas, captioner.caption


__all__ = ['CaptionError', 'Captioner', 'Statement', 'describe', 'humanize', 'plural', 'article', 'count_words',
           'counted', 'infer_room_type', 'room_scores', 'select_statements', 'validate_graph', 'caption_text',
           'caption_episode']
