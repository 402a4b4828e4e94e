"""The perception node in a real process: frames in, local graphs (with points), detections out; bad frames dropped."""
from pathlib import Path

import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sim_messages import frame_msg

from essg_bringup.testing import wait_until
from essg_graph.conversions import array_to_image, msg_to_local_graph
from essg_interfaces.msg import DetectionArray, RGBDFrame, SceneGraph
from essg_sim_bridge.backend import SimConfig
from essg_sim_bridge.simulator import EmbeddedSimulator

PARAMS = str(Path(__file__).resolve().parents[1] / 'ros2_ws' / 'params' / 'perception.yaml')
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def test_perception_builds_local_graphs_and_survives_bad_frames(nodes, probe):
    sim = EmbeddedSimulator(SimConfig(width=160, height=160))
    obs = sim.reset('FloorPlan1', start=(2, 4, 2))
    proc = nodes.start('essg_perception', 'perception', param_files=[PARAMS],
                       params={'predictor': 'geometric', 'min_pixels': 20})
    graphs = probe.subscribe('/essg/local_graph', SceneGraph, RELIABLE, wait_for_publishers=1, timeout=60)
    detections = probe.subscribe('/essg/detections', DetectionArray, RELIABLE, wait_for_publishers=1)
    frames = probe.publisher('/essg/frame', RGBDFrame, RELIABLE)

    bad = frame_msg(obs, step=0)
    bad.depth = array_to_image(np.zeros((10, 10), np.float32), '32FC1')        # size mismatch
    frames.publish(bad)
    worse = frame_msg(obs, step=1)
    worse.rgb.encoding = 'yuv422'                                               # unsupported encoding
    frames.publish(worse)
    frames.publish(frame_msg(obs, step=2))
    graph = wait_until(lambda: next((g for g in list(graphs) if g.step == 2), None), 60, 'the local graph of step 2')
    assert not [g for g in graphs if g.step in (0, 1)]
    assert 'dropped frame (episode 1, step 0)' in proc.output() and 'does not match' in proc.output()

    local = msg_to_local_graph(graph)
    visible = {label for i, label in obs.instance_labels.items() if (obs.instances == i).sum() >= 20}
    assert local.graph.nodes and {n.label for n in local.graph.nodes.values()} <= visible
    for node_id, node in local.graph.nodes.items():
        pts = local.points[node_id]
        assert len(pts) >= 5 and node.box.contains(pts, margin=0.05).mean() > 0.9
    assert local.graph.edges, 'the geometric predictor relates the objects in view'
    assert local.viewpoint == (2, 4, 2)
    det = wait_until(lambda: next((d for d in list(detections) if d.step == 2), None), 30, 'detections of step 2')
    assert det.detector == 'relcls' and len(det.detections) >= len(local.graph.nodes)

    frames.publish(frame_msg(obs, step=2))  # a resent frame: the same graph again, no recompute
    wait_until(lambda: len([g for g in list(graphs) if g.step == 2]) == 2, 30, 'the repeated local graph')
    assert proc.alive()
