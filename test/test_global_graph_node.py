"""The global_graph node in a real process: LSSGs in, GSSG + updates + markers out, services, bad input."""
import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from essg_bringup.testing import wait_until
from essg_graph.conversions import graph_to_msg
from essg_graph.markers import apply_markers, edge_marker
from essg_graph.scene_graph import Box3D, LocalSceneGraph, ObjectNode, Relation, SceneGraph
from essg_interfaces.msg import NodeOperation, SceneGraphUpdate
from essg_interfaces.msg import SceneGraph as SceneGraphMsg
from essg_interfaces.srv import GetGraph, SaveGraph

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
ALL = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
PARAMS = REPO / 'ros2_ws' / 'params' / 'global_graph.yaml'

SOFA = ('Sofa', (0, 0, 0), (2.0, 0.9, 0.8))
PILLOW = ('Pillow', (0.2, 0.2, 0.5), (0.6, 0.6, 0.7))


def local_graph(objects, edges=(), *, episode=1, step=0, seed=None, position=(1.0, -1.0, 1.5), yaw=0.0):
    """A LocalSceneGraph of (label, lo, hi) objects (ids from 1), 300 points each."""
    rng = np.random.default_rng(step if seed is None else seed)
    graph = SceneGraph(scene='TestRoom', episode=episode, step=step)
    points = {}
    for i, (label, lo, hi) in enumerate(objects, 1):
        points[i] = rng.uniform(lo, hi, size=(300, 3))
        graph.add_node(ObjectNode(i, label, Box3D.from_points(points[i]), score=1.0))   # sure: confirmed at once
    for s, o, p in edges:
        graph.add_edge(Relation(s, o, p, 0.8))
    return LocalSceneGraph(graph, points, viewpoint=(0, 0, 0), camera_position=position, camera_yaw=yaw)


def lssg_msg(objects, edges=(), *, episode=1, step=0, position=(1.0, -1.0, 1.5), yaw=0.0, frame='map'):
    local = local_graph(objects, edges, episode=episode, step=step, position=position, yaw=yaw)
    return graph_to_msg(local.graph, header=Header(frame_id=frame), local=local)


def subscribe_matched(probe, topic, msg_type, qos=ALL):
    """Collect ``topic`` into a list, once the node's publisher has matched the subscription."""
    received = probe.subscribe(topic, msg_type, qos)
    wait_until(lambda: any(s.topic_name == topic and s.get_publisher_count() > 0 for s in probe.node.subscriptions),
               20, f'the publisher of {topic} to match')
    return received


@pytest.fixture
def graph_node(nodes, probe, tmp_path):
    proc = nodes.start('essg_graph', 'global_graph', param_files=[str(PARAMS)],
                       params={'output_dir': str(tmp_path)})
    probe.wait_for_node('global_graph')
    return proc


def test_fuses_publishes_and_skips_repeats(graph_node, probe):
    graphs = subscribe_matched(probe, '/essg/global_graph', SceneGraphMsg)
    updates = subscribe_matched(probe, '/essg/graph_update', SceneGraphUpdate)
    pub = probe.publisher('/essg/local_graph', SceneGraphMsg)
    pub.publish(lssg_msg([SOFA, PILLOW], [(2, 1, 'on')], step=0))
    first = wait_until(lambda: next((u for u in updates if u.step == 0), None), 20, 'the update of step 0')
    assert [o.op for o in first.node_operations] == [NodeOperation.ADD] * 2
    assert [(o.relation.subject_id, o.relation.object_id, o.relation.predicate) for o in first.edge_operations] \
        == [(2, 1, 'on')]
    # a second view of the sofa from elsewhere, the same step again, then step 2
    pub.publish(lssg_msg([('Sofa', (0.5, 0, 0), (2.0, 0.9, 0.8))], step=1, position=(3.0, 2.0, 1.5), yaw=math.pi))
    pub.publish(lssg_msg([('Sofa', (0.5, 0, 0), (2.0, 0.9, 0.8))], step=1, position=(3.0, 2.0, 1.5), yaw=math.pi))
    pub.publish(lssg_msg([PILLOW], step=2))
    wait_until(lambda: any(g.step == 2 for g in graphs), 20, 'the global graph of step 2')
    assert [u.step for u in updates] == [0, 1, 2]  # the repeat of step 1 was not fused again
    assert [g.step for g in graphs].count(1) == 2  # ... but its graph was re-published
    step1 = next(u for u in updates if u.step == 1)
    assert [(o.op, o.node.id) for o in step1.node_operations] == [(NodeOperation.UPDATE, 1)]
    final = graphs[-1]
    assert final.episode == 1 and final.header.frame_id == 'map' and final.points.width == 0
    sofa = next(n for n in final.nodes if n.label == 'Sofa')
    assert sofa.num_viewpoints == 2 and list(sofa.observed_steps) == [0, 1]
    assert final.camera_pose.position.x == pytest.approx(1.0)  # the latest frame's pose

    # late joiners get the latched graph and markers
    latched = probe.wait_for_message('/essg/global_graph', SceneGraphMsg, qos=LATCHED)
    assert latched.step == 2 and len(latched.nodes) == 2
    # (the latched array may be the last update; the full one, DELETEALL first, follows when we join)
    markers = probe.wait_for_message('/essg/graph_markers', MarkerArray, qos=LATCHED,
                                     predicate=lambda m: m.markers and m.markers[0].action == Marker.DELETEALL)
    by_ns = {}
    for m in markers.markers[1:]:
        by_ns.setdefault(m.ns, []).append(m)
    assert markers.markers[0].action == 3  # DELETEALL first
    assert len(by_ns['boxes']) == 2 and len(by_ns['boxes'][0].points) == 24
    assert sorted(m.text.split()[0] for m in by_ns['labels']) == ['Pillow', 'Sofa']
    assert len(by_ns['edges']) == 1 and by_ns['predicates'][0].text == 'on'


def _on_screen(arrays) -> dict:
    """What RViz shows after the arrays, in order: (type, points, text) by (ns, id), stamps left out."""
    screen = {}
    for array in arrays:
        apply_markers(screen, array)
    return {k: (m.type, [(p.x, p.y, p.z) for p in m.points], m.text) for k, m in screen.items()}


def test_markers_are_sent_incrementally_and_a_late_joiner_gets_the_whole_graph(graph_node, probe):
    early = subscribe_matched(probe, '/essg/graph_markers', MarkerArray)
    updates = subscribe_matched(probe, '/essg/graph_update', SceneGraphUpdate)
    pub = probe.publisher('/essg/local_graph', SceneGraphMsg)
    counter, other_end = ('CounterTop', (0, 0, 0), (0.5, 0.6, 0.9)), ('CounterTop', (2.5, 0, 0), (3.0, 0.6, 0.9))
    kettle = ('Kettle', (2.6, 0.1, 0.9), (2.8, 0.3, 1.1))
    pub.publish(lssg_msg([counter], step=0))
    # (a new episode's first graph goes out as a full array)
    wait_until(lambda: any(len(a.markers) == 3 for a in early), 20, 'the markers of step 0')
    pub.publish(lssg_msg([other_end, kettle], [(2, 1, 'on')], step=1))
    step1 = wait_until(lambda: next((a for a in early if any(m.ns == 'boxes' and m.id == 2 for m in a.markers)),
                                    None), 20, 'the markers of step 1')
    assert step1.markers[0].action != Marker.DELETEALL
    assert {(m.ns, m.id) for m in step1.markers} == {('boxes', 2), ('labels', 2), ('boxes', 3), ('labels', 3),
                                                    ('edges', 3 << 16 | 2), ('predicates', 3 << 16 | 2)}
    # the whole counter: node 1 absorbs node 2, whose markers are deleted by their ids
    pub.publish(lssg_msg([('CounterTop', (0, 0, 0), (3.0, 0.6, 0.9))], step=2))
    update = wait_until(lambda: next((u for u in updates if u.step == 2), None), 20, 'the update of step 2')
    assert (NodeOperation.REMOVE, 2) in [(o.op, o.node.id) for o in update.node_operations]
    step2 = wait_until(lambda: next((a for a in early if any(m.action == Marker.DELETE for m in a.markers)), None),
                       20, 'the markers of step 2')
    assert {(m.ns, m.id) for m in step2.markers if m.action == Marker.DELETE} == {
        ('boxes', 2), ('labels', 2), ('edges', 3 << 16 | 2), ('predicates', 3 << 16 | 2)}
    expected = {('boxes', 1), ('labels', 1), ('boxes', 3), ('labels', 3), ('edges', 3 << 16 | 1),
                ('predicates', 3 << 16 | 1)}
    assert set(_on_screen(early)) == expected
    # a late joiner (transient local, as RViz with Durability 'Transient Local') ends up with the same picture
    late = probe.subscribe('/essg/graph_markers', MarkerArray, LATCHED)
    wait_until(lambda: any(a.markers and a.markers[0].action == Marker.DELETEALL for a in late), 20,
               'the full array for the late joiner')
    assert _on_screen(late) == _on_screen(early) and set(_on_screen(late)) == expected
    assert edge_marker((3, 1)) == ('', 3 << 16 | 1)


def test_services_and_new_episode(graph_node, probe, tmp_path):
    pub = probe.publisher('/essg/local_graph', SceneGraphMsg)
    pub.publish(lssg_msg([SOFA, PILLOW], [(2, 1, 'on')], step=0))
    probe.wait_for_message('/essg/global_graph', SceneGraphMsg, qos=LATCHED, predicate=lambda m: len(m.nodes) == 2)

    whole = probe.call('/essg/get_graph', GetGraph, GetGraph.Request())
    assert whole.success and len(whole.graph.nodes) == 2 and len(whole.graph.edges) == 1
    sofa = probe.call('/essg/get_graph', GetGraph, GetGraph.Request(label='Sofa'))
    assert sofa.success and [n.label for n in sofa.graph.nodes] == ['Sofa'] and not sofa.graph.edges
    absent = probe.call('/essg/get_graph', GetGraph, GetGraph.Request(label='Apple'))
    assert absent.success and not absent.graph.nodes and 'Apple' in absent.message
    unknown = probe.call('/essg/get_graph', GetGraph, GetGraph.Request(label='Unicorn'))
    assert not unknown.success and 'Unicorn' in unknown.message

    saved = probe.call('/essg/save_graph', SaveGraph, SaveGraph.Request())
    assert saved.success and saved.path.startswith(str(tmp_path)) and saved.path.endswith('.json')
    import networkx as nx
    g = nx.node_link_graph(json.loads(Path(saved.path).read_text()), edges='links')
    assert sorted(d['label'] for _, d in g.nodes(data=True)) == ['Pillow', 'Sofa']
    assert [d['predicate'] for *_, d in g.edges(data=True)] == ['on']
    png = probe.call('/essg/save_graph', SaveGraph, SaveGraph.Request(path='pic/g.png', format='png'))
    assert png.success and Path(png.path).read_bytes()[:4] == b'\x89PNG'
    bad = probe.call('/essg/save_graph', SaveGraph, SaveGraph.Request(format='svg'))
    assert not bad.success and 'svg' in bad.message
    # confined to output_dir: no absolute path, no '..', no overwrite unless asked, the suffix must match the format
    for path, fmt, why in (('/proc/essg/g.json', 'json', 'relative'), ('../escape.json', 'json', 'relative'),
                           ('x.png', 'json', 'does not end in .json'), ('pic/g.png', 'png', 'exists already')):
        refused = probe.call('/essg/save_graph', SaveGraph, SaveGraph.Request(path=path, format=fmt))
        assert not refused.success and why in refused.message, (path, refused.message)
    assert not (tmp_path.parent / 'escape.json').exists()
    again = probe.call('/essg/save_graph', SaveGraph, SaveGraph.Request(path='pic/g.png', format='png', overwrite=True))
    assert again.success and again.path == png.path

    # a new episode number starts a new graph; ids start at 1 again
    pub.publish(lssg_msg([('Bed', (5, 5, 0), (7, 6.6, 0.6))], episode=2, step=0))
    fresh = probe.wait_for_message('/essg/global_graph', SceneGraphMsg, qos=LATCHED,
                                   predicate=lambda m: m.episode == 2)
    assert [(n.id, n.label) for n in fresh.nodes] == [(1, 'Bed')]
    # a late local graph of episode 1 is stale: dropped, the graph of episode 2 stays
    pub.publish(lssg_msg([SOFA], episode=1, step=3))
    wait_until(lambda: 'episode 1, step 3) is stale' in graph_node.output(), 20, 'the stale message to be dropped')
    assert [n.label for n in probe.call('/essg/get_graph', GetGraph, GetGraph.Request()).graph.nodes] == ['Bed']

    reset = probe.call('/essg/reset_graph', Trigger, Trigger.Request())
    assert reset.success
    probe.wait_for_message('/essg/global_graph', SceneGraphMsg, qos=LATCHED, predicate=lambda m: not m.nodes)
    # after a reset the same (episode, step) is fused again
    pub.publish(lssg_msg([('Bed', (5, 5, 0), (7, 6.6, 0.6))], episode=2, step=0))
    probe.wait_for_message('/essg/global_graph', SceneGraphMsg, qos=LATCHED, predicate=lambda m: len(m.nodes) == 1)


def test_bad_messages_are_logged_and_dropped(graph_node, probe):
    updates = subscribe_matched(probe, '/essg/graph_update', SceneGraphUpdate)
    graphs = subscribe_matched(probe, '/essg/global_graph', SceneGraphMsg)
    pub = probe.publisher('/essg/local_graph', SceneGraphMsg)
    pub.publish(lssg_msg([SOFA], step=0))
    wait_until(lambda: updates, 20, 'the first update')

    nan_points = lssg_msg([SOFA], step=10)
    cloud = bytearray(nan_points.points.data)
    cloud[0:4] = np.float32(np.nan).tobytes()
    nan_points.points.data = bytes(cloud)
    stray = lssg_msg([SOFA], step=11)
    stray.nodes[0].id = 42  # its points still name node 1
    nan_box = lssg_msg([SOFA], step=12)
    nan_box.nodes[0].center.x = float('nan')
    unicorn = lssg_msg([('Unicorn', (0, 0, 0), (1, 1, 1))], step=13)
    foreign = lssg_msg([SOFA], step=14, frame='odom')
    mismatch = lssg_msg([SOFA], step=15)
    mismatch.nodes[0].class_labels = ['Sofa', 'Chair']
    cases = [(nan_points, 'NaN', 'ERROR'), (stray, 'not in the graph: [1]', 'ERROR'),
             (nan_box, 'invalid box', 'ERROR'), (foreign, "frame 'odom'", 'ERROR'),
             (mismatch, '2 class labels', 'ERROR'),
             (unicorn, "left out: unknown label 'Unicorn'", 'WARN')]   # that node only (issue 18, item 7)
    # one at a time: the subscription keeps the last 5 messages, as docs/topics.md says
    for msg, needle, level in cases:
        pub.publish(msg)
        wait_until(lambda msg=msg, needle=needle, level=level: any(
            f'step {msg.step})' in line and needle in line and level in line
            for line in graph_node.output().splitlines()), 20, f'a {level} about step {msg.step} mentioning {needle!r}')
        # every step is answered (lock-step goes on): the unchanged graph, under that step's number
        got = wait_until(lambda msg=msg: next((g for g in graphs if g.step == msg.step), None), 20,
                         f'the global graph of step {msg.step}')
        assert [n.label for n in got.nodes] == ['Sofa'] and got.episode == 1
    pub.publish(b'\x00\x01\x00\x00' + b'\xff' * 8)   # bytes that are not even a header: logged, nothing to answer
    wait_until(lambda: any('local graph dropped: 12 bytes are not a SceneGraph message' in line and 'ERROR' in line
                           for line in graph_node.output().splitlines()), 20, 'an ERROR about the unreadable bytes')
    pub.publish(lssg_msg([SOFA], step=1))
    wait_until(lambda: any(u.step == 1 for u in updates), 20, 'the update of the good step 1')
    assert [u.step for u in updates] == [0, 13, 1]   # the rejected ones were not fused; 13 without its Unicorn
    assert graph_node.alive()


def test_fusion_parameters_are_ros_parameters(nodes, probe):
    ok = nodes.start('essg_graph', 'global_graph', name='gg_paper', param_files=[str(PARAMS)],
                     params={'fusion.alignment': 'paper', 'fusion.alignment_threshold': 0.7})
    probe.wait_for_node('gg_paper')
    wait_until(lambda: 'alignment paper, threshold 0.7' in ok.output(), 20, 'the node to log its parameters')
    bad = nodes.start('essg_graph', 'global_graph', name='gg_bad', param_files=[str(PARAMS)],
                      params={'fusion.alignment_threshold': 2.0})
    wait_until(lambda: bad.poll() is not None, 30, 'the misconfigured node to exit')
    assert bad.poll() == 2 and 'alignment_threshold=2.0' in bad.output()
    verified = nodes.start('essg_graph', 'global_graph', name='gg_verified', param_files=[str(PARAMS)],
                           params={'fusion.node_verifier': 'segments'})    # the shipped file, from share/
    probe.wait_for_node('gg_verified')
    wait_until(lambda: 'node verifier segments at 0.3' in verified.output(), 20, 'the node to name its verifier')
    missing = nodes.start('essg_graph', 'global_graph', name='gg_no_verifier', param_files=[str(PARAMS)],
                          params={'fusion.node_verifier': 'no_such_detector'})
    wait_until(lambda: missing.poll() is not None, 30, 'the node without its verifier file to exit')
    assert missing.poll() == 2 and "node_verifier='no_such_detector'" in missing.output()


def test_publish_period_fuses_every_step_and_publishes_the_graph_less_often(nodes, probe):
    """Free-running (robots): every local graph is fused and its update sent at once; the full graph
    and markers go out at most every publish_period, the last state always within it."""
    nodes.start('essg_graph', 'global_graph', param_files=[str(PARAMS)], params={'publish_period': 1.0})
    probe.wait_for_node('global_graph')
    graphs = subscribe_matched(probe, '/essg/global_graph', SceneGraphMsg)
    updates = subscribe_matched(probe, '/essg/graph_update', SceneGraphUpdate)
    pub = probe.publisher('/essg/local_graph', SceneGraphMsg)

    def first_fused():  # the node's reader may match our writer a little after our writer matched it
        pub.publish(lssg_msg([SOFA, PILLOW], step=0))   # a repeat of a fused step is not fused again
        return wait_until(lambda: updates, 0.5, 'step 0') if not updates else updates
    wait_until(lambda: _quietly(first_fused), 20, 'the first step fused')
    for step in range(1, 6):
        pub.publish(lssg_msg([SOFA, PILLOW], step=step))
    wait_until(lambda: len(updates) == 6, 20, 'every step fused')
    last = wait_until(lambda: next((g for g in graphs if g.step == 5), None), 10, 'the graph of the last step')
    assert [u.step for u in updates] == list(range(6))
    assert len(graphs) < 6 and graphs[-1] is last and len(last.nodes) == 2


def _quietly(condition):
    try:
        return condition()
    except AssertionError:
        return None
