"""Captions of hand-made scene graphs: words, grouping and counting, relation phrasing, streaming, room type."""
import pytest

from essg_graph.captioning import (
    Captioner,
    CaptionError,
    article,
    caption_episode,
    count_words,
    counted,
    describe,
    humanize,
    infer_room_type,
    plural,
    select_statements,
)
from essg_graph.labels import OBJECT_CLASSES
from essg_graph.scene_graph import Box3D, ObjectNode, Relation, SceneGraph

# sizes (m) that make furniture bigger than what stands on it
SIZES = {'Desk': (1.2, 0.6, 0.8), 'Bed': (2.0, 1.6, 0.6), 'Chair': (0.5, 0.5, 0.9), 'ArmChair': (0.8, 0.8, 0.9),
         'Sofa': (2.0, 0.9, 0.8), 'DiningTable': (1.6, 0.9, 0.75), 'FloorLamp': (0.3, 0.3, 1.6),
         'Shelf': (1.0, 0.3, 0.05), 'Fridge': (0.8, 0.7, 1.8), 'CounterTop': (2.0, 0.6, 0.9),
         'Drawer': (0.5, 0.5, 0.2), 'Cabinet': (0.6, 0.6, 0.8), 'Painting': (0.8, 0.05, 0.6)}


def node(i, label, x=0.0):
    size = SIZES.get(label, (0.2, 0.15, 0.1))
    return ObjectNode(i, label, Box3D((x, 0.0, size[2] / 2), size))


def graph(nodes, edges=(), step=0, episode=0):
    g = SceneGraph(episode=episode, step=step)
    for n in nodes:
        g.add_node(n)
    for s, o, p in edges:
        g.add_edge(Relation(s, o, p))
    return g


def study(step_nodes=None):
    """A desk with a laptop and two books on it, two chairs at it, a bed with a lamp beside it."""
    nodes = [node(1, 'Desk'), node(2, 'Laptop'), node(3, 'Book'), node(4, 'Book'), node(5, 'Chair', 1),
             node(6, 'Chair', 2), node(7, 'Bed', 4), node(8, 'FloorLamp', 5)]
    edges = [(2, 1, 'on'), (1, 3, 'supports'), (4, 1, 'on'), (5, 1, 'next_to'), (1, 6, 'next_to'),
             (8, 7, 'next_to'), (7, 8, 'bigger_than'), (8, 1, 'higher_than')]
    keep = {n.id for n in nodes} if step_nodes is None else set(step_nodes)
    return graph([n for n in nodes if n.id in keep], [e for e in edges if e[0] in keep and e[1] in keep])


# words -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize('label, words', [
    ('DiningTable', 'dining table'), ('TVStand', 'TV stand'), ('CD', 'CD'), ('ArmChair', 'armchair'),
    ('CounterTop', 'countertop'), ('Bread', 'loaf of bread'), ('AlarmClock', 'alarm clock'), ('Mug', 'mug'),
    ('ToiletPaperHanger', 'toilet paper hanger')])
def test_humanize_reads_class_names_as_english(label, words):
    assert humanize(label) == words


@pytest.mark.parametrize('noun, many', [
    ('chair', 'chairs'), ('box', 'boxes'), ('watch', 'watches'), ('knife', 'knives'), ('butter knife', 'butter knives'),
    ('shelf', 'shelves'), ('potato', 'potatoes'), ('CD', 'CDs'), ('TV stand', 'TV stands'),
    ('loaf of bread', 'loaves of bread'), ('pair of boots', 'pairs of boots'), ('toy', 'toys'),
    ('lorry', 'lorries'), ('glass', 'glasses'), ('safe', 'safes')])
def test_plural_inflects_the_head_word(noun, many):
    assert plural(noun) == many


def test_articles_and_counts():
    assert [article(w) for w in ('apple', 'chair', 'armchair', 'CD', 'egg', 'unit', 'HDMI cable')] == \
        ['an', 'a', 'an', 'a', 'an', 'a', 'an']
    assert count_words(2) == 'two' and count_words(12) == 'twelve' and count_words(25) == '25'
    assert counted('chair', 1) == 'a chair' and counted('apple', 1) == 'an apple'
    assert counted('chair', 3) == 'three chairs' and counted('chair', 1, more=True) == 'another chair'
    assert counted('knife', 2, more=True) == 'two more knives'
    with pytest.raises(CaptionError):
        counted('chair', 0)


def test_every_class_reads_uniquely():
    """No two classes render alike (singular or plural): captions can be read back unambiguously."""
    phrases = {}
    for label in OBJECT_CLASSES:
        for phrase in (humanize(label).lower(), plural(humanize(label)).lower()):
            assert phrases.setdefault(phrase, label) == label, (phrase, label, phrases[phrase])


# one-shot captions -----------------------------------------------------------------------------------
def test_describe_groups_counts_and_phrases_relations():
    sentences = describe(study())
    assert sentences == [
        'The room has a bed and a desk.',
        'A floor lamp is next to the bed.',
        'Two books and a laptop are on the desk.',
        'Two chairs are next to the desk.',
    ]


def test_inverse_duplicates_are_said_once_and_comparisons_left_out():
    g = graph([node(1, 'Desk'), node(2, 'Laptop')], [(2, 1, 'on'), (1, 2, 'supports'), (1, 2, 'bigger_than')])
    text = ' '.join(describe(g))
    assert text == 'The room has a desk. A laptop is on the desk.'
    assert 'supports' not in text and 'bigger' not in text
    with_comparisons = graph([node(1, 'Desk'), node(2, 'Bed', 3)], [(2, 1, 'bigger_than')])
    assert describe(with_comparisons, comparisons=True) == ['It looks like a bedroom.', 'The bedroom has a desk.',
                                                           'A bed is bigger than the desk.']
    assert describe(with_comparisons) == ['It looks like a bedroom.', 'The bedroom has a bed and a desk.']


def test_relation_phrasing_of_each_canonical_predicate():
    big = node(1, 'DiningTable')
    cases = {'on': 'is on', 'supports': None, 'in': 'is in', 'contains': None, 'hanging_on': 'is hanging on',
             'attached_to': 'is attached to', 'part_of': 'is part of', 'above': 'is above', 'close_by': 'is near'}
    for predicate, verb in cases.items():
        s, o = (2, 1) if verb else (1, 2)
        text = ' '.join(describe(graph([big, node(2, 'Mug')], [(s, o, predicate)])))
        expected = {'supports': 'is on', 'contains': 'is in'}.get(predicate, verb)
        assert f'A mug {expected} the dining table.' in text, (predicate, text)
    below = ' '.join(describe(graph([big, node(2, 'Painting')], [(1, 2, 'below')])))
    assert 'A painting is above the dining table.' in below


def test_placed_objects_are_not_also_located_and_fixtures_not_at_all():
    g = graph([node(1, 'DiningTable'), node(2, 'Mug'), node(3, 'Chair', 2), node(4, 'Drawer', 3),
               node(5, 'Cabinet', 4)],
              [(2, 1, 'on'), (1, 2, 'next_to'), (2, 3, 'close_by'), (4, 5, 'next_to'), (1, 3, 'close_by'),
               (3, 1, 'above')])
    said = [(st.subject, st.predicate, st.object) for st in select_statements(g)]
    assert (2, 'on', 1) in said and not any(s == 2 and p != 'on' for s, p, _ in said)
    assert not any(s == 4 for s, _, _ in said)           # a drawer is not "next to the cabinet"
    assert [p for s, p, _ in said if s == 3] == ['above']  # one statement per pair: above beats near


def test_multiple_instances_get_definite_and_partitive_references():
    g = graph([node(1, 'Desk'), node(2, 'Desk', 3), node(3, 'Laptop'), node(4, 'Mug', 3)],
              [(3, 1, 'on'), (4, 2, 'on')])
    sentences = describe(g)
    assert sentences[0] == 'The room has two desks.'
    assert sentences[1:] == ['A laptop and a mug are on the desks.']  # several desks: one sentence
    one_desk = graph([node(1, 'Desk'), node(2, 'Desk', 3), node(3, 'Laptop'), node(4, 'Mug', 3)],
                     [(3, 1, 'on'), (4, 1, 'on')])
    assert describe(one_desk)[1:] == ['A laptop and a mug are on one of the desks.']
    c = Captioner()
    c.update(graph([node(1, 'Desk')]))
    assert c.update(graph([node(1, 'Desk'), node(3, 'Laptop')], [(3, 1, 'on')])) == ['A laptop is on the desk.']


def test_long_lists_are_split_into_sentences():
    table = node(1, 'CounterTop')
    items = ['Apple', 'Bowl', 'Cup', 'Egg', 'Fork', 'Kettle', 'Knife', 'Mug']
    g = graph([table] + [node(i + 2, c) for i, c in enumerate(items)], [(i + 2, 1, 'on') for i in range(len(items))])
    sentences = describe(g)
    assert len(sentences) == 4 and sentences[2].endswith('are on the countertop.')
    assert sentences[3] == 'A knife and a mug are also on the countertop.'


def test_empty_graph_says_nothing():
    assert describe(SceneGraph()) == []
    c = Captioner()
    assert c.update(SceneGraph()) == [] and c.caption == ''


def test_unknown_label_or_predicate_is_refused_before_anything_is_said():
    c = Captioner()
    with pytest.raises(CaptionError, match='Unicorn'):
        c.update(graph([node(1, 'Desk'), ObjectNode(2, 'Unicorn', Box3D((0, 0, 0), (1, 1, 1)))]))
    with pytest.raises(CaptionError, match='levitates'):
        c.update(graph([node(1, 'Desk'), node(2, 'Mug')], [(2, 1, 'levitates')]))
    assert c.caption == '' and c.mentioned == {}


# streaming -------------------------------------------------------------------------------------------
def test_updates_never_repeat_and_add_up_to_the_one_shot_content():
    c = Captioner()
    first = c.update(study([1, 2, 5]))
    assert first == ['The room has a desk.', 'A laptop is on the desk.', 'A chair is next to the desk.']
    assert c.update(study([1, 2, 5])) == []          # the same graph again: nothing new
    second = c.update(study())
    assert second == ['The room also has a bed.', 'A floor lamp is next to the bed.', 'Two books are also on the desk.',
                      'Another chair is also next to the desk.']
    assert c.update(study()) == []
    assert c.caption == ' '.join(first + second)
    assert len(set(c.sentences)) == len(c.sentences)


def test_objects_seen_before_their_relation_are_referred_to_definitely():
    c = Captioner()
    assert c.update(graph([node(1, 'Desk'), node(2, 'Laptop')])) == ['The room has a desk and a laptop.']
    assert c.update(graph([node(1, 'Desk'), node(2, 'Laptop')], [(2, 1, 'on')])) == ['The laptop is on the desk.']


def test_label_replace_is_corrected_once_and_nothing_restated():
    c = Captioner()
    c.update(study([1, 5]))
    assert c.caption == 'The room has a desk. A chair is next to the desk.'
    relabelled = study([1, 5])
    relabelled.nodes[5].label = 'ArmChair'
    assert c.update(relabelled) == ['The chair is actually an armchair.']
    assert c.update(relabelled) == []
    # with two chairs mentioned, the correction names one of them
    c = Captioner()
    c.update(study([1, 5, 6]))
    g = study([1, 5, 6])
    g.nodes[6].label = 'ArmChair'
    assert c.update(g) == ['One of the chairs is actually an armchair.']
    g.nodes[5].label = 'Stool'
    assert c.update(g) == ['The chair is actually a stool.']


def test_removed_nodes_are_not_mentioned_again_and_new_ones_are_more():
    c = Captioner()
    c.update(graph([node(1, 'Chair'), node(2, 'Chair', 1)]))
    assert c.update(graph([node(1, 'Chair')])) == []
    assert c.update(graph([node(1, 'Chair'), node(3, 'Chair', 2), node(4, 'Chair', 3)])) == \
        ['The room also has two more chairs.']


def test_reset_starts_a_new_caption():
    c = Captioner()
    c.update(study())
    c.reset()
    assert c.caption == '' and c.update(study([1])) == ['The room has a desk.']


def test_relation_cap_defers_the_rest_to_later_updates():
    c = Captioner(max_relation_sentences=1)
    assert c.update(study()) == ['The room has a bed, a desk, two chairs, two books and a laptop.',
                                 'A floor lamp is next to the bed.']
    assert c.update(study()) == ['The two books and the laptop are on the desk.']
    assert c.update(study()) == ['The two chairs are next to the desk.']
    assert c.update(study()) == []


def test_captions_are_deterministic_whatever_the_insertion_order():
    forward = study()
    backward = SceneGraph()
    for i in sorted(forward.nodes, reverse=True):
        backward.add_node(forward.nodes[i])
    for key in sorted(forward.edges, reverse=True):
        backward.add_edge(forward.edges[key])
    assert describe(forward) == describe(backward) == describe(study())
    deltas, caption = caption_episode([study([1, 2]), study([1, 2, 7, 8]), study()])
    assert caption == caption_episode([study([1, 2]), study([1, 2, 7, 8]), study()])[1]
    assert [len(d) for d in deltas] == [2, 2, 2]


# rooms -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize('labels, room', [
    (['Fridge', 'CounterTop', 'Cabinet'], 'kitchen'),
    (['Toilet', 'Sink', 'Mirror'], 'bathroom'),
    (['Bed', 'Pillow', 'Desk'], 'bedroom'),
    (['Sofa', 'Television', 'Pillow'], 'living room'),
    (['Chair', 'Window', 'Drawer'], None),              # nothing telling
    (['Bed', 'Sofa'], None),                            # a tie is no answer
    ([], None),
])
def test_infer_room_type(labels, room):
    assert infer_room_type(labels) == room


def test_room_is_said_first_and_corrected_when_evidence_changes():
    c = Captioner()
    living = graph([node(1, 'Sofa'), node(2, 'Pillow', 3)], [(2, 1, 'on')])
    assert c.update(living) == ['It looks like a living room.', 'The living room has a sofa.',
                                'A pillow is on the sofa.']
    bedroom = graph([node(1, 'Sofa'), node(2, 'Pillow', 3), node(3, 'Bed', 5), node(4, 'AlarmClock', 6),
                     node(5, 'Dresser', 7), node(6, 'CD', 8)], [(2, 1, 'on')])
    out = c.update(bedroom)
    assert out[0] == 'It looks more like a bedroom than a living room.'
    assert out[1].startswith('The bedroom also has')


def test_locating_needs_a_landmark_of_another_class():
    g = graph([node(1, 'Chair'), node(2, 'Chair', 1), node(3, 'Laptop', 3), node(4, 'CellPhone', 3),
               node(5, 'Sofa', 5), node(6, 'Painting', 5)],
              [(1, 2, 'next_to'), (4, 3, 'next_to'), (1, 5, 'close_by'), (6, 5, 'next_to')])
    said = {(st.subject, st.predicate, st.object) for st in select_statements(g)}
    assert said == {(1, 'close_by', 5)}  # not chair-chair, not next to a laptop, a painting only 'above'
    assert describe(g)[-1] == 'Another chair is near the sofa.'


def test_rooms_of_a_floor_plan():
    import numpy as np

    from essg_graph.rooms import Room, room_index_at, room_names
    square = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], float)
    rooms = [Room('a', 'bedroom', square), Room('b', 'bedroom', square + [4, 0]), Room('c', 'kitchen', square + [0, 4])]
    assert room_names(rooms) == ['first bedroom', 'second bedroom', 'kitchen']
    assert room_index_at(rooms, 5.0, 1.0) == 1 and room_index_at(rooms, 1.0, 5.0) == 2
    assert room_index_at(rooms, -0.2, 1.0) is None and room_index_at(rooms, -0.2, 1.0, tolerance=0.3) == 0
    captioner = Captioner(rooms=rooms)
    g = graph([node(1, 'Bed', 1.0), node(2, 'Bed', 5.0), node(3, 'Pillow', 1.0)], [(3, 1, 'on')])
    assert ' '.join(captioner.update(g)) == \
        'The first bedroom has a bed. The second bedroom has another bed. A pillow is on one of the beds.'
    g.add_node(node(4, 'Chair', 1.5))
    assert captioner.update(g) == ['The first bedroom also has a chair.']
