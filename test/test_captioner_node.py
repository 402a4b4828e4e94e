"""The captioner node in a real process: graphs and updates from the probe, deltas and caption checked."""
import time

from conftest import REPO
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from test_captioning import graph, node

from essg_bringup.testing import wait_until
from essg_graph.conversions import graph_to_msg, node_to_msg
from essg_interfaces.msg import EdgeOperation, NodeOperation, SceneGraphUpdate
from essg_interfaces.msg import Relation as RelationMsg
from essg_interfaces.msg import SceneGraph as SceneGraphMsg

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
PARAMS = str(REPO / 'ros2_ws' / 'params' / 'captioner.yaml')


def collect(probe, topic, qos):
    """The text of every String on ``topic``, once the captioner's publisher is matched."""
    return probe.subscribe(topic, String, qos, callback=lambda m: m.data, wait_for_publishers=1)


def graph_msg(g, episode, step):
    g.episode, g.step = episode, step
    return graph_to_msg(g)


def update_msg(episode, step, nodes=(), edges=()):
    msg = SceneGraphUpdate(episode=episode, step=step)
    msg.node_operations = [NodeOperation(op=op, node=node_to_msg(n), previous_label=prev) for op, n, prev in nodes]
    msg.edge_operations = [EdgeOperation(op=op, relation=RelationMsg(subject_id=s, object_id=o, predicate=p, score=1.0))
                           for op, s, o, p in edges]
    return msg


def desk_scene(*extra_nodes, edges=()):
    return graph([node(1, 'Desk'), node(2, 'Laptop'), *extra_nodes], [(2, 1, 'on'), *edges])


def handshake(graphs, *received):
    """Warm-up graphs of episode 99, one more chair a step, until a delta comes back; then forget them.

    Our subscription sees the captioner's publisher before the captioner's writer has matched it: a
    delta published in between is lost (reliable, volatile). A new episode resets the caption.
    """
    deltas = received[0]
    for k in range(60):
        graphs.publish(graph_msg(graph([node(i + 1, 'Chair') for i in range(k + 1)]), 99, k))
        deadline = time.monotonic() + 0.5
        while not deltas and time.monotonic() < deadline:
            time.sleep(0.02)
        if deltas:
            break
    assert deltas, 'no caption delta of the warm-up episode'
    time.sleep(1.0)                 # the deltas of warm-up steps still on their way
    for r in received:
        r.clear()


def test_captioner_streams_new_sentences_and_the_caption(nodes, probe):
    proc = nodes.start('essg_graph', 'captioner', param_files=[PARAMS])
    graphs = probe.publisher('/essg/global_graph', SceneGraphMsg, LATCHED)
    updates = probe.publisher('/essg/graph_update', SceneGraphUpdate, RELIABLE)
    deltas = collect(probe, '/essg/caption_delta', RELIABLE)
    captions = collect(probe, '/essg/caption', LATCHED)
    handshake(graphs, deltas, captions)

    def delta(n):
        wait_until(lambda: len(deltas) >= n, 30, f'caption delta #{n}')
        return deltas[n - 1]

    graphs.publish(graph_msg(desk_scene(), 1, 0))
    assert delta(1) == 'The room has a desk. A laptop is on the desk.'
    wait_until(lambda: captions and captions[-1] == deltas[0], 30, 'the caption of step 0')

    graphs.publish(graph_msg(desk_scene(), 1, 0))                 # repeated step: nothing new
    updates.publish(update_msg(1, 1, nodes=[(NodeOperation.ADD, node(5, 'Chair', 1), '')],
                               edges=[(EdgeOperation.ADD, 5, 1, 'next_to')]))  # step 1 from the update alone
    assert delta(2) == 'A chair is next to the desk.'
    step1 = desk_scene(node(5, 'Chair', 1), edges=[(5, 1, 'next_to')])
    graphs.publish(graph_msg(step1, 1, 1))                        # its full graph: already said

    nan = graph_msg(desk_scene(node(8, 'Mug')), 1, 2)
    nan.nodes[-1].center.x = float('nan')
    graphs.publish(nan)                                           # NaN box: dropped
    wait_until(lambda: 'node 8: invalid box' in proc.output(), 30, 'the NaN box logged')
    bad = desk_scene(node(9, 'Unicorn'))
    graphs.publish(graph_msg(bad, 1, 2))                          # unknown label: dropped
    updates.publish(update_msg(1, 2, edges=[(EdgeOperation.ADD, 5, 77, 'on')]))  # unknown node: dropped
    step2 = desk_scene(node(5, 'ArmChair', 1), node(7, 'Bed', 4), edges=[(5, 1, 'next_to')])
    updates.publish(update_msg(1, 2, nodes=[(NodeOperation.REPLACE, step2.nodes[5], 'Chair'),
                                            (NodeOperation.ADD, step2.nodes[7], '')]))
    assert delta(3) == 'The chair is actually an armchair. It looks like a bedroom. The bedroom also has a bed.'
    wait_until(lambda: captions[-1] == ' '.join(deltas), 30, 'the full caption after step 2')
    graphs.publish(graph_msg(step2, 1, 2))

    graphs.publish(graph_msg(graph([node(1, 'Sofa')]), 2, 0))    # a new episode: a new caption
    assert delta(4) == 'It looks like a living room. The living room has a sofa.'
    wait_until(lambda: captions[-1] == deltas[3], 30, 'the caption of episode 2')
    assert len(deltas) == 4, deltas
    late = probe.wait_for_message('/essg/caption', String, qos=LATCHED)   # latched for late joiners
    assert late.data == deltas[3]

    nodes.assert_alive()
    log = proc.output()
    assert "unknown label 'Unicorn'" in log and 'names a node that is not in the graph' in log, log[-3000:]


def test_parameters_empty_deltas_and_relation_cap(nodes, probe):
    nodes.start('essg_graph', 'captioner', param_files=[PARAMS],
                params={'publish_empty_deltas': True, 'max_relation_sentences': 1})
    graphs = probe.publisher('/essg/global_graph', SceneGraphMsg, LATCHED)
    deltas = collect(probe, '/essg/caption_delta', RELIABLE)
    handshake(graphs, deltas)
    two = desk_scene(node(5, 'Chair', 1), edges=[(5, 1, 'next_to')])
    # one relation sentence per step: the chair waits for step 1; step 2 adds nothing: an empty delta
    for step, expected in enumerate(['The room has a desk and a chair. A laptop is on the desk.',
                                     'The chair is next to the desk.', '']):
        graphs.publish(graph_msg(two, 0, step))
        wait_until(lambda n=step + 1: len(deltas) >= n, 30, f'the delta of step {step}')
        assert deltas[step] == expected
    # steps 3 and 4 skipped (their messages late or lost): still one delta per step, in order
    graphs.publish(graph_msg(two, 0, 5))
    wait_until(lambda: len(deltas) >= 6, 30, 'the deltas of steps 3-5')
    assert deltas[3:] == ['', '', '']


def test_a_floor_plan_puts_objects_in_their_rooms(nodes, probe):
    import numpy as np

    from essg_graph.conversions import rooms_to_msg
    from essg_graph.rooms import Room
    from essg_interfaces.msg import RoomArray
    nodes.start('essg_graph', 'captioner', param_files=[PARAMS])
    graphs = probe.publisher('/essg/global_graph', SceneGraphMsg, LATCHED)
    plans = probe.publisher('/essg/rooms', RoomArray, LATCHED)
    deltas = collect(probe, '/essg/caption_delta', RELIABLE)
    handshake(graphs, deltas)
    square = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], float)
    plan = rooms_to_msg([Room('room|1', 'kitchen', square), Room('room|2', 'bedroom', square + [4, 0])], 'House_test_1')
    bad = rooms_to_msg([Room('room|9', 'kitchen', square[:2])], 'House_test_2')   # 2 points: dropped, logged
    plans.publish(bad)
    plans.publish(plan)
    house = graph([node(1, 'Fridge', 1.0), node(2, 'Bed', 5.0)])
    house.scene = 'House_test_1'
    time.sleep(1.0)   # the latched plan reaches the captioner first
    graphs.publish(graph_msg(house, 1, 0))
    wait_until(lambda: deltas, 30, 'the caption of the house')
    assert deltas[0] == 'The kitchen has a fridge. The bedroom has a bed.'
    other = graph([node(1, 'Fridge', 1.0)])                     # another scene: its plan is not this one
    other.scene = 'FloorPlan1'
    graphs.publish(graph_msg(other, 2, 0))
    wait_until(lambda: len(deltas) >= 2, 30, 'the caption of the room')
    assert deltas[1] == 'It looks like a kitchen. The kitchen has a fridge.'
    # a new episode's first step from an update alone (no scene name): the latest plan applies
    updates = probe.publisher('/essg/graph_update', SceneGraphUpdate, RELIABLE)
    updates.publish(update_msg(3, 0, nodes=[(NodeOperation.ADD, node(1, 'Bed', 5.0), '')]))
    wait_until(lambda: len(deltas) >= 3, 30, 'the caption of the update')
    assert deltas[2] == 'The bedroom has a bed.'
