"""global_graph under bad local graphs (issue 18, item 7): a rejected LSSG does not stall the lock-step
loop, and an unknown label costs its node only.

- A real global_graph process, driven step by step as the lock-step protocol does (LSSG (e, t) in, wait
  for GSSG (e, t), then t + 1), gets an LSSG it must reject at step t (a non-finite point; a malformed
  message): it answers step t with the unchanged global graph, counts the drop on essg/graph_stats and
  logs the reason once; a resend of that step is answered again; the loop goes on with t + 1. The bad
  first LSSG of a new episode is answered with that episode's empty graph, not the old episode's.
- The fusion leaves a node of an unknown label out (``FusionStep.skipped``, with its edges) and fuses
  the rest.
"""
import numpy as np
import pytest
from conftest import REPO
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header
from test_global_graph_node import local_graph

from essg_bringup.testing import wait_until
from essg_graph.conversions import graph_to_msg
from essg_graph.fusion import FusionError, FusionParams, GlobalGraphFusion, Op
from essg_interfaces.msg import GraphStats, SceneGraphUpdate
from essg_interfaces.msg import SceneGraph as SceneGraphMsg

ALL = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
PARAMS = REPO / 'ros2_ws' / 'params' / 'global_graph.yaml'

SOFA = ('Sofa', (0, 0, 0), (2.0, 0.9, 0.8))
PILLOW = ('Pillow', (0.2, 0.2, 0.5), (0.6, 0.6, 0.7))
TABLE = ('DiningTable', (3, 0, 0), (4.2, 1.0, 0.75))


def lssg_msg(objects, edges=(), **kw):
    local = local_graph(objects, edges, **kw)
    return graph_to_msg(local.graph, header=Header(frame_id='map'), local=local)


def nan_point(msg):
    cloud = bytearray(msg.points.data)
    cloud[0:4] = np.float32(np.nan).tobytes()
    msg.points.data = bytes(cloud)
    return msg


def malformed(msg):
    msg.nodes[0].class_labels = ['Sofa', 'Chair']   # two labels, one score
    return msg


def test_a_rejected_local_graph_is_answered_under_its_step(nodes, probe):
    proc = nodes.start('essg_graph', 'global_graph', param_files=[str(PARAMS)])
    probe.wait_for_node('global_graph')
    graphs = probe.subscribe('/essg/global_graph', SceneGraphMsg, ALL)
    updates = probe.subscribe('/essg/graph_update', SceneGraphUpdate, ALL)
    stats = probe.subscribe('/essg/graph_stats', GraphStats, ALL)
    pub = probe.publisher('/essg/local_graph', SceneGraphMsg, ALL)
    for topic in ('/essg/global_graph', '/essg/graph_update', '/essg/graph_stats'):
        wait_until(lambda topic=topic: any(s.topic_name == topic and s.get_publisher_count() > 0
                                           for s in probe.node.subscriptions), 20, f'the publisher of {topic}')

    def answer(msg, timeout=20.0):
        """Send LSSG (e, t), resending as sim_bridge does on its resend timeout, until GSSG (e, t) comes."""
        def got():
            return next((g for g in list(graphs) if (g.episode, g.step) == (msg.episode, msg.step)), None)
        for _ in range(int(timeout)):
            pub.publish(msg)
            try:
                return wait_until(got, 1.0, f'the global graph of (episode {msg.episode}, step {msg.step})')
            except AssertionError:
                continue
        raise AssertionError(f'no global graph of (episode {msg.episode}, step {msg.step}): the loop stalls')

    first = answer(lssg_msg([SOFA, PILLOW], [(2, 1, 'on')], step=0))
    assert sorted(n.label for n in first.nodes) == ['Pillow', 'Sofa']
    wait_until(lambda: any(u.step == 0 for u in updates), 20, 'the update of step 0')

    # step 1: a non-finite point. Answered with the unchanged graph under step 1, counted, not fused
    bad = answer(nan_point(lssg_msg([SOFA, TABLE], step=1)))
    assert bad.episode == 1 and sorted(n.label for n in bad.nodes) == ['Pillow', 'Sofa']
    assert [(n.id, n.label) for n in bad.nodes] == [(n.id, n.label) for n in first.nodes] and len(bad.edges) == 1
    assert bad.camera_pose == first.camera_pose                 # the last good frame's pose
    s1 = wait_until(lambda: next((s for s in list(stats) if s.step == 1), None), 20, 'the stats of step 1')
    assert (s1.episode, s1.nodes, s1.local_graphs_fused, s1.local_graphs_dropped) == (1, 2, 1, 1)
    # the resend of the rejected step (perception answers a resent frame with the same graph): answered again
    n_before = sum(g.step == 1 for g in graphs)
    pub.publish(nan_point(lssg_msg([SOFA, TABLE], step=1)))
    wait_until(lambda: sum(g.step == 1 for g in list(graphs)) > n_before, 20, 'the answer to the resend')
    wait_until(lambda: any(s.step == 1 and s.local_graphs_dropped >= 2 for s in list(stats)), 20,
               'the second drop counted')
    out = proc.output()
    assert out.count('NaN or infinite coordinates') == 1, out[-3000:]   # logged once per reason (throttled)
    # step 2: a malformed message, another reason: logged too
    assert sorted(n.label for n in answer(malformed(lssg_msg([TABLE], step=2))).nodes) == ['Pillow', 'Sofa']
    wait_until(lambda: '2 class labels' in proc.output(), 20, 'the reason of step 2 logged')

    # the loop goes on: step 3 is fused into the graph of step 0 (nothing of the rejected steps in it)
    good = answer(lssg_msg([SOFA, TABLE], step=3))
    assert sorted(n.label for n in good.nodes) == ['DiningTable', 'Pillow', 'Sofa']
    assert [u.step for u in updates] == [0, 3]

    # a new episode whose first LSSG is rejected: its (empty) graph answers, not the old episode's
    fresh = answer(nan_point(lssg_msg([TABLE], episode=2, step=0)))
    assert (fresh.episode, fresh.step, len(fresh.nodes), len(fresh.edges)) == (2, 0, 0, 0)
    nxt = answer(lssg_msg([PILLOW], episode=2, step=1))
    assert [(n.id, n.label) for n in nxt.nodes] == [(1, 'Pillow')]   # a new graph: ids from 1
    assert [u.step for u in updates if u.episode == 2] == [1]
    last = wait_until(lambda: next((s for s in list(stats) if (s.episode, s.step) == (2, 1)), None), 20,
                      'the stats of episode 2, step 1')
    assert last.local_graphs_fused == 3 and last.local_graphs_dropped >= 4
    assert proc.alive()


def test_an_unknown_label_drops_only_its_node():
    fusion = GlobalGraphFusion()
    fusion.fuse(local_graph([SOFA]), step=0)
    objects = [SOFA, ('Unicorn', (5, 5, 0), (6, 6, 1)), PILLOW, TABLE]
    local = local_graph(objects, [(3, 1, 'on'), (2, 1, 'levitates'), (1, 2, 'near')], step=1)
    local.graph.nodes[4].class_scores = {'DiningTable': 0.7, 'Hippogriff': 0.3}   # unknown in its distribution
    local.points[2][0] = np.nan   # the dropped node's own points and edges are not looked at

    step = fusion.fuse(local, step=1)
    assert step.skipped == {2: "unknown label 'Unicorn'", 4: "unknown label 'Hippogriff'"}
    assert set(step.alignment) == {1, 3}
    assert sorted(n.label for n in fusion.graph.nodes.values()) == ['Pillow', 'Sofa']
    assert [(o.op, o.node.label) for o in step.node_ops] == [(Op.UPDATE, 'Sofa'), (Op.ADD, 'Pillow')]
    assert [(r.subject, r.object, r.predicate) for r in fusion.graph.edges.values()] == [(2, 1, 'on')]
    assert fusion.graph.step == 1 and 'skipped 2' in step.summary()

    # the other validations still reject the whole local graph, and change nothing
    before = fusion.graph.to_node_link()
    nan_score = local_graph([SOFA, PILLOW], step=2)
    nan_score.graph.nodes[2].class_scores = {'Pillow': float('nan')}
    with pytest.raises(FusionError, match='node 2: class score Pillow=nan'):
        fusion.fuse(nan_score, step=2)
    nan_points = local_graph([SOFA, PILLOW], step=2)
    nan_points.points[1][3] = np.inf
    with pytest.raises(FusionError, match='NaN or infinite'):
        fusion.fuse(nan_points, step=2)
    assert fusion.graph.to_node_link() == before

    # validate_labels=False: a custom label set goes through
    custom = GlobalGraphFusion(FusionParams(validate_labels=False))
    assert not custom.fuse(local_graph([('Unicorn', (5, 5, 0), (6, 6, 1))]), step=0).skipped
    assert [n.label for n in custom.graph.nodes.values()] == ['Unicorn']
