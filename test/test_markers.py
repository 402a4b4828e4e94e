"""RViz / Foxglove markers of the global graph: full arrays, per-step updates from the fusion's operations."""
import numpy as np
from visualization_msgs.msg import Marker

from essg_graph.fusion import GlobalGraphFusion, Op
from essg_graph.markers import MarkerBuilder, apply_markers, edge_marker
from essg_graph.scene_graph import Box3D, LocalSceneGraph, ObjectNode, Relation, SceneGraph

COUNTER_1 = ('CounterTop', (0, 0, 0), (0.5, 0.6, 0.9))
COUNTER_2 = ('CounterTop', (2.5, 0, 0), (3.0, 0.6, 0.9))
KETTLE = ('Kettle', (2.6, 0.1, 0.9), (2.8, 0.3, 1.1))
WHOLE_COUNTER = ('CounterTop', (0, 0, 0), (3.0, 0.6, 0.9), 1500)


def lssg(objects, edges=(), step=0):
    """A local graph of (label, lo, hi[, points]) objects (ids from 1; 400 points unless given)."""
    graph, points = SceneGraph(scene='Test', episode=1, step=step), {}
    for i, (label, lo, hi, *n) in enumerate(objects, 1):
        points[i] = np.random.default_rng(100 * step + i).uniform(lo, hi, size=(n[0] if n else 400, 3))
        graph.add_node(ObjectNode(i, label, Box3D.from_points(points[i])))
    for s, o, predicate in edges:
        graph.add_edge(Relation(s, o, predicate, 0.9))
    return LocalSceneGraph(graph, points, (step, 0, 0))


def shown(screen: dict) -> dict:
    return {k: (m.type, list(m.points), m.text, m.position[2]) for k, m in screen.items()}


def test_updates_carry_what_changed_and_a_delete_for_what_fusion_removed():
    fusion, builder = GlobalGraphFusion(), MarkerBuilder()
    fusion.fuse(lssg([COUNTER_1], step=0), step=0)
    first = builder.full(fusion.graph)
    assert first.markers[0].action == Marker.DELETEALL and first.to_msg().markers[0].action == Marker.DELETEALL
    assert [(m.ns, m.id) for m in first.markers[1:]] == [('boxes', 1), ('labels', 1)]
    screen = apply_markers({}, first)

    s1 = fusion.fuse(lssg([COUNTER_2, KETTLE], [(2, 1, 'on')], step=1), step=1)
    assert [(o.op, o.node_id) for o in s1.node_ops] == [(Op.ADD, 2), (Op.ADD, 3)]
    up1 = builder.update(fusion.graph, [o.node_id for o in s1.node_ops], [o.key for o in s1.edge_ops])
    kettle_on_counter = edge_marker((3, 2))[1]
    assert kettle_on_counter == 3 << 16 | 2
    assert [(m.ns, m.id, m.action) for m in up1.markers] == [
        ('boxes', 2, Marker.ADD), ('labels', 2, Marker.ADD), ('boxes', 3, Marker.ADD), ('labels', 3, Marker.ADD),
        ('edges', kettle_on_counter, Marker.ADD), ('predicates', kettle_on_counter, Marker.ADD)]   # nothing of node 1
    apply_markers(screen, up1)

    # the whole counter: node 1 grows and absorbs node 2 (REMOVE), the kettle's edge moves to node 1
    s2 = fusion.fuse(lssg([WHOLE_COUNTER], step=2), step=2)
    assert (Op.REMOVE, 2) in [(o.op, o.node_id) for o in s2.node_ops]
    up2 = builder.update(fusion.graph, [o.node_id for o in s2.node_ops], [o.key for o in s2.edge_ops])
    deleted = {(m.ns, m.id) for m in up2.markers if m.action == Marker.DELETE}
    assert deleted == {('boxes', 2), ('labels', 2), ('edges', kettle_on_counter), ('predicates', kettle_on_counter)}
    added = {(m.ns, m.id) for m in up2.markers if m.action == Marker.ADD}
    assert added == {('boxes', 1), ('labels', 1), ('edges', 3 << 16 | 1), ('predicates', 3 << 16 | 1)}
    assert all(m.action != Marker.DELETEALL for m in up1.markers + up2.markers)
    apply_markers(screen, up2)
    # the updates leave on screen exactly what a full array of the graph shows
    assert shown(screen) == shown(apply_markers({}, MarkerBuilder().full(fusion.graph)))
    assert not builder.update(fusion.graph, [1, 3], [(3, 1)]).markers   # nothing changed since: nothing to send


def test_an_unchanged_node_keeps_its_markers_and_a_moved_one_redraws_its_edges():
    g = SceneGraph()
    for i in (1, 2, 3):
        g.add_node(ObjectNode(i, 'Chair', Box3D((i, 0, 0.5), (0.5, 0.5, 1.0))))
    g.add_edge(Relation(1, 2, 'next_to'))
    g.add_edge(Relation(2, 3, 'next_to'))
    builder = MarkerBuilder()
    full = builder.full(g)
    again = builder.full(g)
    assert all(a is b for a, b in zip(full.markers[1:], again.markers[1:]))
    g.nodes[2].box = Box3D((2, 1, 0.5), (0.5, 0.5, 1.0))     # node 2 moved (an UPDATE): no edge operation
    moved = builder.update(g, [2])
    assert {(m.ns, m.id) for m in moved.markers} == {
        ('boxes', 2), ('labels', 2), ('edges', 1 << 16 | 2), ('predicates', 1 << 16 | 2),
        ('edges', 2 << 16 | 3), ('predicates', 2 << 16 | 3)}
    assert not builder.update(g, [1, 3]).markers
    del g.nodes[3], g.edges[(2, 3)]
    gone = builder.update(g, [3], [(2, 3)])
    assert sorted((m.ns, m.id, m.action) for m in gone.markers) == sorted([
        ('boxes', 3, Marker.DELETE), ('labels', 3, Marker.DELETE),
        ('edges', 2 << 16 | 3, Marker.DELETE), ('predicates', 2 << 16 | 3, Marker.DELETE)])


def test_edge_marker_ids_are_derived_from_the_key_and_never_collide():
    keys = [(s, o) for s in (1, 2, 32767, 32768, 70000) for o in (1, 2, 65535, 65536, 200000) if s != o]
    ids = {edge_marker(k) for k in keys}
    assert len(ids) == len(keys)
    assert edge_marker((5, 7)) == ('', 5 << 16 | 7)
    assert all(0 <= i < 2 ** 31 for _, i in ids)   # Marker.id is an int32
    assert edge_marker((32768, 1)) == ('/1.0', 1)


def test_the_cdr_bytes_are_the_message_rclpy_would_send():
    """The node publishes ``to_cdr()``: a subscriber must read the MarkerArray ``to_msg()`` describes."""
    from builtin_interfaces.msg import Time
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import MarkerArray

    fusion, builder = GlobalGraphFusion(), MarkerBuilder(frame_id='map_ü')   # multi-byte, 7 bytes with its NUL
    fusion.fuse(lssg([COUNTER_1, COUNTER_2, KETTLE], [(3, 2, 'on'), (1, 2, 'next_to')], step=0), step=0)
    fusion.fuse(lssg([WHOLE_COUNTER], step=1), step=1)
    g = fusion.graph
    batches = [builder.full(g, stamp=Time(sec=12, nanosec=345))]
    g.nodes[1].label = 'CounterTop_x'          # odd string lengths move the alignment of what follows
    batches += [builder.update(g, [1, 3], [(3, 1)]), MarkerBuilder(edge_labels=False).full(g)]
    del g.nodes[3], g.edges[(3, 1)]
    batches.append(builder.update(g, [3], [(3, 1)], stamp=Time(sec=1, nanosec=2)))   # DELETEs
    assert [len(b) for b in batches] == [7, 2, 6, 4]
    for batch in batches:
        data, reference = batch.to_cdr(), serialize_message(batch.to_msg())
        assert len(data) == len(reference)     # same layout; padding bytes are not compared (rclpy leaves them)
        assert deserialize_message(data, MarkerArray) == deserialize_message(reference, MarkerArray)
    text = deserialize_message(batches[0].to_cdr(), MarkerArray).markers[2]
    assert (text.header.frame_id, text.header.stamp.sec, text.header.stamp.nanosec) == ('map_ü', 12, 345)
    assert text.text.startswith('CounterTop #1')
    assert deserialize_message(batches[1].to_cdr(), MarkerArray).markers[1].text.startswith('CounterTop_x #1')
