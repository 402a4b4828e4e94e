"""sim_bridge, perception and global_graph as separate processes build the graph of a fixed action sequence,
and it equals the graph the same pure modules build offline (one implementation of each algorithm)."""
from collections import Counter
from pathlib import Path

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from essg_bringup.testing import drive_fixed_path
from essg_graph.conversions import msg_to_graph
from essg_graph.fusion import GlobalGraphFusion
from essg_graph.metrics import evaluate
from essg_interfaces.msg import EpisodeStatus, NavAction, SceneGraph
from essg_perception.detectors import RelClsDetector
from essg_perception.frame import Frame
from essg_perception.local_graph import LocalGraphBuilder
from essg_perception.predicates import GeometricPredictor
from essg_sim_bridge.backend import SimConfig
from essg_sim_bridge.simulator import EmbeddedSimulator

PARAMS = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'params'
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
SIZE = {'width': 160, 'height': 160}
ACTIONS = [2, 2, 1 * 3 + 1, 2, 1 * 3 + 0, 5 * 3 + 1]   # turn left twice, forward, turn, forward + turn right, back
START = (-6, -6, 1)


def offline_graph():
    sim = EmbeddedSimulator(SimConfig(**SIZE))
    builder = LocalGraphBuilder(RelClsDetector(20), GeometricPredictor())
    fusion = GlobalGraphFusion()
    obs = sim.reset('FloorPlan1', start=START)
    for step in range(len(ACTIONS) + 1):
        fusion.fuse(builder.build(Frame.from_observation(obs)).local, step)
        if step < len(ACTIONS):
            obs = sim.step(ACTIONS[step])
    return fusion.graph, sim.ground_truth()


def test_three_nodes_build_the_graph_of_a_fixed_path(nodes, probe):
    nodes.start('essg_sim_bridge', 'sim_bridge', param_files=[str(PARAMS / 'sim_bridge.yaml')],
                params={**SIZE, 'resend_timeout': 1.0})   # a frame lost to discovery is sent again
    nodes.start('essg_perception', 'perception', param_files=[str(PARAMS / 'perception.yaml')],
                params={'predictor': 'geometric', 'min_pixels': 20})
    nodes.start('essg_graph', 'global_graph', param_files=[str(PARAMS / 'global_graph.yaml')])
    graphs = probe.subscribe('/essg/global_graph', SceneGraph, LATCHED, wait_for_publishers=1, timeout=60)
    status = probe.subscribe('/essg/episode', EpisodeStatus, LATCHED, wait_for_publishers=1, timeout=60)
    actions = probe.publisher('/essg/action', NavAction, RELIABLE)
    probe.wait_for_subscriber('/essg/local_graph')
    last = drive_fixed_path(probe, actions, graphs, 'FloorPlan1', START, ACTIONS)
    online = msg_to_graph(last)
    offline, gt = offline_graph()
    assert Counter(online.labels()) == Counter(offline.labels())
    assert len(online.edges) == len(offline.edges)
    m = evaluate(online, gt)
    assert m.p_node > 0.9 and m.tp_node >= 10, m
    assert status[-1].step == len(ACTIONS) and not status[-1].last_move_blocked
