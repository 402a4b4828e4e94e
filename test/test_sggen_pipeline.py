"""SGGen end to end: the perception node with the learned detector in a real process, the three-node
pipeline on a short path with it, a bad detector configuration, and the SGGen nodes of a viewpoint cache."""
from pathlib import Path

import numpy as np
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image
from sim_messages import frame_msg

from essg_bringup.testing import drive_fixed_path, wait_until
from essg_graph.conversions import msg_to_graph, msg_to_local_graph
from essg_graph.labels import CLASS_INDEX
from essg_graph.metrics import evaluate
from essg_interfaces.msg import DetectionArray, NavAction, RGBDFrame, SceneGraph
from essg_perception.factory import make_detector
from essg_perception.local_graph import LocalGraphBuilder
from essg_perception.predicates import NoRelations
from essg_sim_bridge.backend import SimConfig
from essg_sim_bridge.simulator import EmbeddedSimulator

PARAMS = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'params'
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
SIZE = {'width': 160, 'height': 160}
FULL = {'width': 300, 'height': 300}    # the detector's training resolution (the sim_bridge default)
LEARNED = {'detector': 'learned', 'predictor': 'geometric', 'min_pixels': 20}


def test_perception_node_with_the_learned_detector_ignores_ground_truth(nodes, probe):
    obs = EmbeddedSimulator(SimConfig(**SIZE)).reset('FloorPlan1', start=(2, 4, 2))
    proc = nodes.start('essg_perception', 'perception', param_files=[str(PARAMS / 'perception.yaml')], params=LEARNED)
    graphs = probe.subscribe('/essg/local_graph', SceneGraph, RELIABLE, wait_for_publishers=1, timeout=60)
    detections = probe.subscribe('/essg/detections', DetectionArray, RELIABLE, wait_for_publishers=1)
    frames = probe.publisher('/essg/frame', RGBDFrame, RELIABLE)
    msg = frame_msg(obs, step=0)
    msg.instances, msg.instance_ids, msg.instance_labels, msg.instance_object_ids = Image(), [], [], []  # a robot frame
    frames.publish(msg)
    graph = wait_until(lambda: next((g for g in list(graphs) if g.step == 0), None), 60, 'the local graph')
    local = msg_to_local_graph(graph)
    assert 'detector=segments' in proc.output()      # 'learned' is the shipped SGGen detector: segments
    assert len(local.graph.nodes) >= 2
    assert {n.label for n in local.graph.nodes.values()} & set(obs.instance_labels.values())
    for node in local.graph.nodes.values():
        assert node.label in CLASS_INDEX and 0 < node.score <= 1 and node.label in node.class_scores
    det = wait_until(lambda: next((d for d in list(detections) if d.step == 0), None), 30, 'the detections')
    assert det.detector == 'segments' and len(det.detections) >= len(local.graph.nodes)
    assert (det.mask.width, det.mask.height) == (160, 160)
    assert proc.alive()


def test_a_detector_without_its_weights_stops_the_node_with_a_clear_error(nodes):
    proc = nodes.start('essg_perception', 'perception', param_files=[str(PARAMS / 'perception.yaml')],
                       params={'detector': 'torchvision', 'detector_weights': '/nonexistent/model.pth'})
    code = wait_until(lambda: proc.poll(), 60, 'the node to exit')
    assert code == 2 and "'/nonexistent/model.pth' not found" in proc.output()


ACTIONS = [2, 2, 1 * 3 + 1, 2, 1 * 3 + 0]
START = (-6, -6, 1)


def test_sggen_pipeline_builds_a_global_graph_from_learned_detections(nodes, probe):
    nodes.start('essg_sim_bridge', 'sim_bridge', param_files=[str(PARAMS / 'sim_bridge.yaml')],
                params={**FULL, 'resend_timeout': 3.0})   # a frame sent before a match is sent again
    nodes.start('essg_perception', 'perception', param_files=[str(PARAMS / 'perception.yaml')], params=LEARNED)
    nodes.start('essg_graph', 'global_graph', param_files=[str(PARAMS / 'global_graph.yaml')])
    graphs = probe.subscribe('/essg/global_graph', SceneGraph, LATCHED, wait_for_publishers=1, timeout=60)
    actions = probe.publisher('/essg/action', NavAction, RELIABLE)
    probe.wait_for_subscriber('/essg/local_graph')
    probe.wait_for_subscriber('/essg/frame')        # perception is up (it loads its network first)
    last = drive_fixed_path(probe, actions, graphs, 'FloorPlan1', START, ACTIONS)
    online = msg_to_graph(last)
    sim = EmbeddedSimulator(SimConfig(**FULL))
    sim.load('FloorPlan1')
    m = evaluate(online, sim.ground_truth())
    # six frames: only objects detected in several of them are confirmed (the existence belief), and
    # those are mostly right; unconfirmed candidates stay out of the published graph
    assert m.tp_node >= 2 and m.p_node >= 0.5, m


class FewViewpoints:
    """A simulator that shows only a handful of viewpoints (every action stays): a tiny cache."""

    def __init__(self, sim, n):
        self.sim, self.n = sim, n

    def viewpoints(self):
        return self.sim.viewpoints()[::97][:self.n]

    def transition(self, vp, action):
        return vp, True

    def __getattr__(self, name):
        return getattr(self.sim, name)


def test_sggen_nodes_of_a_viewpoint_cache_round_trip(tmp_path):
    from essg_perception.predicates import GeometricPredictor
    from essg_policy.cache import SceneCache, build_scene
    from essg_policy.detector_nodes import (
        detector_local_graph,
        fingerprints,
        read_detector_nodes,
        stored_fingerprint,
        write_detector_edges,
        write_detector_nodes,
    )
    sim = FewViewpoints(EmbeddedSimulator(SimConfig(**SIZE)), 4)
    relcls = LocalGraphBuilder(make_detector('relcls', min_pixels=20), NoRelations())
    build_scene(sim, 'FloorPlan1', tmp_path, relcls)
    cache = SceneCache.open(tmp_path, 'FloorPlan1')
    learned = LocalGraphBuilder(make_detector('learned', min_pixels=20), NoRelations())
    path = write_detector_nodes(cache, learned, sim=sim)
    assert path.name == 'nodes_sggen.npz'
    total = 0
    for v in range(cache.num_viewpoints):
        nodes, points, gt_ids = read_detector_nodes(cache, v)
        from essg_perception.frame import Frame
        direct = learned.build(Frame.from_observation(sim.render(cache.viewpoint(v)))).local.graph
        assert [n.label for n in nodes] == [n.label for n in direct.nodes.values()]
        for node, ref in zip(nodes, direct.nodes.values()):
            assert abs(node.score - ref.score) < 1e-5 and node.num_points == ref.num_points
            assert set(node.class_scores) == set(ref.class_scores)
            assert np.allclose(node.box.center, ref.box.center, atol=1e-4)
            assert 0 < len(points[node.id]) <= 300
        assert all(g == -1 or g in cache.ground_truth().nodes for g in gt_ids)
        total += len(nodes)
    assert total >= 4
    assert stored_fingerprint(path) == learned.detector.fingerprint != ''
    stamp = path.stat().st_mtime_ns
    write_detector_nodes(cache, learned, sim=sim)                 # the same detector: the file is kept
    assert path.stat().st_mtime_ns == stamp
    stricter = LocalGraphBuilder(make_detector('learned', min_pixels=20, score_threshold=0.99), NoRelations())
    write_detector_nodes(cache, stricter, sim=sim)                # another detector: recomputed, not reused
    assert stored_fingerprint(path) == stricter.detector.fingerprint != learned.detector.fingerprint
    assert sum(len(read_detector_nodes(cache, v)[0]) for v in range(cache.num_viewpoints)) < total
    write_detector_nodes(cache, learned, sim=sim)
    assert fingerprints(tmp_path, ['FloorPlan1', 'FloorPlan2']) == {learned.detector.fingerprint: ['FloorPlan1']}
    edges = write_detector_edges(cache, GeometricPredictor(), 'geometric')
    assert edges.name == 'edges_sggen_geometric.npz' and cache.edges('sggen_geometric') is not None
    local = detector_local_graph(cache, 0, 'geometric', step=3)
    assert [n.label for n in local.graph.nodes.values()] == [n.label for n in read_detector_nodes(cache, 0)[0]]
    assert all(n.observed_steps == [3] for n in local.graph.nodes.values()) and local.viewpoint == cache.viewpoint(0)
    from essg_policy.cache import write_edges
    from essg_policy.episode import CachedEpisode
    write_edges(cache, GeometricPredictor(), 'geometric')
    relcls_env = CachedEpisode(cache, predictor='geometric', max_steps=3)
    sggen_env = CachedEpisode(cache, predictor='geometric', max_steps=3, detector='sggen')
    relcls_env.reset(0)
    sggen_env.reset(0)
    assert [n.label for n in sggen_env.local.graph.nodes.values()] == [n.label for n in local.graph.nodes.values()]
    # one frame of a learned detector: candidates, not yet confirmed (RelCls detections confirm at once)
    assert sggen_env.fusion.candidates.nodes and relcls_env.fusion.graph.nodes
    for _ in range(2):                      # the same view again (every action stays): evidence adds up
        sggen_env.step(0)
    assert sggen_env.fusion.graph.nodes and sggen_env.metrics.p_node <= relcls_env.metrics.p_node
    # the node verifier's samples of that scene: published nodes, each marked right or wrong by the metric
    from essg_graph.node_verifier import FEATURES, LABEL_FEATURES
    from essg_policy.verifier_data import Samples, collect_samples
    out = tmp_path / 'samples'
    samples = collect_samples(tmp_path, tmp_path / 'models', ['FloorPlan1'], out, policies=['frontier'],
                              starts=1, every=1, traverse_points=2, predictor='geometric')
    assert (out / 'FloorPlan1.npz').is_file() and len(samples.labels) == len(samples.real) > 0
    assert samples.features.shape == (len(samples.labels), len(FEATURES) - LABEL_FEATURES)
    assert set(samples.scenes) == {'FloorPlan1'}
    assert set(samples.source.tolist()) == {0, 1}                      # a policy episode and Traverse
    stale = Samples(samples.features[:, :-1], samples.labels, samples.real, samples.source, samples.scenes)
    stale.save(out / 'FloorPlan1.npz')                                 # samples of an older verifier's features
    again = collect_samples(tmp_path, tmp_path / 'models', ['FloorPlan1'], out, policies=['frontier'],
                            starts=1, every=1, traverse_points=2, predictor='geometric')
    assert np.array_equal(again.features, samples.features)           # collected again, not mixed in
    env = CachedEpisode(cache, predictor='geometric', detector='sggen')
    env.fuse_viewpoints(range(cache.num_viewpoints))
    matched = env.gt.match_nodes(env.fusion.graph)
    last = samples.source == 1
    assert samples.real[last][-len(env.fusion.graph.nodes):].tolist() == [n in matched for n in sorted(
        env.fusion.graph.nodes)]                                       # Traverse's last moment: the whole graph
    again = collect_samples(tmp_path, tmp_path / 'models', ['FloorPlan1'], out, policies=['frontier'])
    assert np.array_equal(again.features, Samples.load(out / 'FloorPlan1.npz').features)   # kept, not redone
