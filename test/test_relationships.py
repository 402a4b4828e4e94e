"""The relationship rules on hand-checked cases of real floorplans and on synthetic boxes."""
import pytest

from essg_graph.labels import PREDICATES
from essg_graph.relationships import (
    CLOSE_BY_GAP,
    INVERSE,
    MAX_DISTANCE,
    NEXT_TO_GAP,
    RelObject,
    ground_truth_relations,
    relate,
)
from essg_graph.scene_graph import Box3D
from essg_sim_bridge.ground_truth import ground_truth_graph
from essg_sim_bridge.scenes import load_scene


def predicate(scene_name: str, subject_id: str, object_id: str) -> str | None:
    scene = load_scene(scene_name)
    graph = ground_truth_graph(scene)
    rel = graph.edges.get((scene.object(subject_id).index, scene.object(object_id).index))
    return rel.predicate if rel else None


@pytest.mark.parametrize('scene, subject, obj, expected', [
    ('FloorPlan1', 'Apple|-00.47|+01.15|+00.48', 'CounterTop|-00.08|+01.15|00.00', 'on'),
    ('FloorPlan1', 'CounterTop|-00.08|+01.15|00.00', 'Apple|-00.47|+01.15|+00.48', 'supports'),
    ('FloorPlan1', 'Egg|-02.04|+00.81|+01.24', 'Fridge|-02.10|+00.00|+01.07', 'in'),
    ('FloorPlan1', 'Fridge|-02.10|+00.00|+01.07', 'Egg|-02.04|+00.81|+01.24', 'contains'),
    ('FloorPlan1', 'Knife|-01.70|+00.79|-00.22', 'Drawer|-01.56|+00.84|-00.20', 'in'),
    ('FloorPlan1', 'Sink|-01.90|+00.97|-01.50|SinkBasin', 'Sink|-01.90|+00.97|-01.50', 'part_of'),
    ('FloorPlan1', 'Sink|-01.90|+00.97|-01.50', 'Sink|-01.90|+00.97|-01.50|SinkBasin', 'has_part'),
    ('FloorPlan1', 'DishSponge|-01.94|+00.75|-01.71', 'Sink|-01.90|+00.97|-01.50|SinkBasin', 'in'),
    ('FloorPlan1', 'Faucet|-02.15|+00.91|-01.50', 'Sink|-01.90|+00.97|-01.50', 'attached_to'),
    ('FloorPlan1', 'Shelf|+01.75|+00.17|-02.56', 'ShelvingUnit|+01.75|+00.01|-02.56', 'part_of'),
    ('FloorPlan401', 'Towel|-01.30|+01.06|-00.18', 'TowelHolder|-01.30|+01.05|-00.29', 'hanging_on'),
    ('FloorPlan401', 'HandTowel|-03.42|+01.34|+02.10', 'HandTowelHolder|-03.46|+01.46|+02.10', 'hanging_on'),
    ('FloorPlan401', 'SoapBar|-00.69|+00.62|+01.99', 'Bathtub|-00.21|+00.36|+00.92', 'in'),
    ('FloorPlan401', 'Bathtub|-00.21|+00.36|+00.92|BathtubBasin', 'Bathtub|-00.21|+00.36|+00.92', 'part_of'),
])
def test_hand_checked_relations(scene, subject, obj, expected):
    assert predicate(scene, subject, obj) == expected


def test_spurious_physics_parents_are_dropped():
    # AI2-THOR lists the chairs pushed under FloorPlan201's table as the table's parent receptacles
    scene = load_scene('FloorPlan201')
    table = scene.object('DiningTable|-02.27|-00.02|+01.42')
    assert 'Chair|-01.86|+00.02|+01.04' in table.parent_receptacles
    assert predicate('FloorPlan201', table.object_id, 'Chair|-01.86|+00.02|+01.04') == 'next_to'


def test_inverse_predicates_and_one_edge_per_pair():
    for name in ('FloorPlan1', 'FloorPlan220', 'FloorPlan305', 'FloorPlan427'):
        graph = ground_truth_graph(load_scene(name))
        assert graph.edges and all(r.predicate in PREDICATES for r in graph.relations())
        for (a, b), rel in graph.edges.items():
            if rel.predicate not in INVERSE:
                continue  # attached_to, hanging_on have no inverse
            back = graph.edges.get((b, a))
            if back is not None and back.predicate in ('attached_to', 'hanging_on'):
                continue  # no inverse predicate: the other direction says where it is (below, next_to)
            assert back is not None and back.predicate == INVERSE[rel.predicate], (name, a, b, rel.predicate)
        for (a, b) in graph.edges:
            gap = graph.nodes[a].box.gap(graph.nodes[b].box)
            assert gap <= MAX_DISTANCE + 1e-9


def box(i, label, center, size, parents=None, object_id=None):
    return RelObject(i, label, Box3D(center, size), object_id or f'{label}|{i}', parents)


def test_geometric_rules_on_synthetic_boxes():
    table = box(1, 'DiningTable', (0, 0, 0.375), (1.0, 0.8, 0.75))
    cup = box(2, 'Cup', (0.2, 0.1, 0.8), (0.08, 0.08, 0.1))
    bowl = box(3, 'Bowl', (-0.2, 0.1, 0.79), (0.2, 0.2, 0.08))
    apple = box(4, 'Apple', (-0.2, 0.1, 0.8), (0.07, 0.07, 0.07))
    lamp = box(5, 'Painting', (0.0, 0.0, 1.7), (0.5, 0.05, 0.4))
    chair = box(6, 'Chair', (0.0, 0.4 + 0.1 + 0.2, 0.45), (0.4, 0.4, 0.9))
    stool = box(7, 'Stool', (0.0, 0.4 + 0.45 + 0.15, 0.35), (0.3, 0.3, 0.7))
    shelf = box(8, 'Vase', (0.9, 0.0, 1.5), (0.1, 0.1, 0.2))
    far = box(9, 'Sofa', (4.0, 0.0, 0.4), (2.0, 0.9, 0.8))
    geo = dict(receptacle_info=False)
    assert relate(cup, table, **geo) == 'on' and relate(table, cup, **geo) == 'supports'
    assert relate(apple, bowl, **geo) == 'in' and relate(bowl, apple, **geo) == 'contains'
    assert relate(lamp, table, **geo) == 'above' and relate(table, lamp, **geo) == 'below'
    assert relate(chair, table, **geo) == 'next_to' == relate(table, chair, **geo)   # 0.1 m apart
    assert relate(stool, table, **geo) == 'close_by'                                 # 0.5 m apart
    assert relate(shelf, table, **geo) == 'higher_than' and relate(table, shelf, **geo) == 'lower_than'  # 0.74 m
    assert relate(far, table, **geo) is None                                         # 2.5 m apart
    assert relate(table, table, **geo) is None
    assert NEXT_TO_GAP < 0.4 < CLOSE_BY_GAP + 0.01 < MAX_DISTANCE


def test_size_part_of_attachment_and_parents():
    bed = box(1, 'Bed', (0, 0, 0.5), (2.0, 1.5, 1.0))
    box_small = box(2, 'Box', (0, 1.5, 0.9), (0.3, 0.3, 0.3))  # 0.6 m away, overlapping in height
    assert relate(box_small, bed, receptacle_info=False) == 'smaller_than'
    rug = box(3, 'Dumbbell', (0, 1.5, 0.05), (0.3, 0.1, 0.1))  # 0.7 m from the bed, no height relation
    assert relate(bed, rug, receptacle_info=False) == 'bigger_than'
    assert relate(rug, bed, receptacle_info=False) == 'smaller_than'
    dresser = box(4, 'Dresser', (5, 0, 0.5), (0.5, 1.2, 1.0))
    drawer = box(5, 'Drawer', (5.1, 0, 0.3), (0.3, 1.0, 0.2))
    assert relate(drawer, dresser, receptacle_info=False) == 'part_of'
    sink = box(6, 'Sink', (8, 0, 0.85), (0.5, 0.6, 0.2))
    faucet = box(7, 'Faucet', (7.7, 0, 1.0), (0.1, 0.1, 0.2))
    assert relate(faucet, sink, receptacle_info=False) == 'attached_to'
    assert relate(sink, faucet, receptacle_info=False) not in ('supports', 'contains')  # the reverse of a mount
    # a listed parent holds; an implausible one (centre far outside) does not
    book = box(8, 'Book', (0.5, 0.3, 1.02), (0.2, 0.15, 0.04), parents=('Bed|1',))
    assert relate(book, bed) == 'on'
    odd = box(9, 'Book', (0.5, 1.6, 0.9), (0.2, 0.15, 0.04), parents=('Bed|1',))
    assert relate(odd, bed) != 'on'
    unknown = box(10, 'Book', (0.5, 0.3, 1.02), (0.2, 0.15, 0.04), parents=None)
    assert relate(unknown, bed) == 'on'  # geometric fallback


def test_ground_truth_relations_matches_relate_on_every_pair():
    objs = [box(1, 'DiningTable', (0, 0, 0.375), (1.0, 0.8, 0.75)), box(2, 'Cup', (0.2, 0.1, 0.8), (0.08, 0.08, 0.1)),
            box(3, 'Chair', (0, 0.8, 0.45), (0.4, 0.4, 0.9)), box(4, 'Sofa', (9, 0, 0.4), (2, 1, 0.8))]
    rels = ground_truth_relations(objs, receptacle_info=False)
    expected = {(a.id, b.id): relate(a, b, receptacle_info=False) for a in objs for b in objs if a is not b}
    assert {(r.subject, r.object): r.predicate for r in rels} == {k: v for k, v in expected.items() if v}
    assert ground_truth_relations(objs[:1]) == []
