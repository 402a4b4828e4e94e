"""A robot-like stream through rgbd_sync, perception and global_graph, each a real process, free-running.

robot_stream (essg_sim_bridge) plays 45 frames of FloorPlan26 at 15 Hz on standard topics only
(Image rgb8, Image 16UC1 mm, CameraInfo, Odometry), stamps jittered by up to 8 ms per stream,
3 depth images, 2 poses and 1 instance message lost; the ground-truth instances go out as the
RelCls test aid (a DetectionArray). Nobody answers with actions: perception and the global graph
take the frames as they come. Checked: rgbd_sync drops exactly the injected frames, each with its
reason; perception answers frames of the stream (it may skip some when it is slower than the
camera); the global graph fuses every local graph that perception produced; its nodes are the
objects the robot saw (node precision and recall against the scene's ground truth).
"""
import json
import math

from std_srvs.srv import Trigger

from essg_bringup.testing import wait_until
from essg_graph.conversions import msg_to_graph
from essg_graph.metrics import evaluate
from essg_interfaces.msg import SceneGraph, SceneGraphUpdate
from essg_interfaces.srv import GetGraph
from essg_sim_bridge.ground_truth import ground_truth_graph
from essg_sim_bridge.scenes import load_scene

FRAMES, DROPS = 45, {'depth': [5, 17, 29], 'pose': [11, 23], 'instances': [35]}
STREAM = {'scene': 'FloorPlan26', 'frames': FRAMES, 'rate': 15.0, 'jitter': 0.008, 'seed': 3, 'pitch_deg': 15.0,
          'camera_height': 1.5, 'instances_topic': 'camera/instances', **{f'drop_{s}': v for s, v in DROPS.items()}}
MOUNT = {'camera_translation': [0.0, 0.0, 1.5], 'camera_rpy': [0.0, math.radians(15.0), 0.0],
         'camera_convention': 'body'}
SYNC = {'pose_type': 'odometry', 'pose_topic': 'odom', 'frame_id': 'odom', 'instances_topic': 'camera/instances',
        'slop': 0.025, 'max_delay': 0.5, 'stats_period': 0.0, **MOUNT}
PERCEPTION = {'detector': 'relcls', 'predictor': 'geometric', 'frame_reliability': 'best_effort',
              'publish_cloud': False}


def call_json(probe, service):
    retry_after = 5.0 if service.endswith('/stats') else None  # stats are idempotent; /start is not
    return json.loads(probe.call(service, Trigger, Trigger.Request(), timeout=60, retry_after=retry_after).message)


def subscribed(probe, topic, node):
    return any(i.node_name == node for i in probe.node.get_subscriptions_info_by_topic(topic))


def test_robot_stream_is_fused_free_running(nodes, probe, tmp_path):
    manifest = tmp_path / 'run.json'
    nodes.start('essg_sim_bridge', 'robot_stream', params={**STREAM, 'manifest': str(manifest)})
    nodes.start('essg_perception', 'rgbd_sync', params=SYNC)
    nodes.start('essg_perception', 'perception', params=PERCEPTION)
    # as ros2_ws/params/robot/global_graph.yaml: the full graph and markers twice a second, every step fused
    nodes.start('essg_graph', 'global_graph', params={'frame_id': 'odom', 'publish_period': 0.5, 'queue_depth': 30})
    local = probe.subscribe('/essg/local_graph', SceneGraph, wait_for_publishers=1, timeout=60)
    updates = probe.subscribe('/essg/graph_update', SceneGraphUpdate, wait_for_publishers=1, timeout=60)
    # everything wired before the first frame: rgbd_sync sees every input, perception and global_graph listen
    wait_until(lambda: all(i['publishers'] for i in call_json(probe, '/rgbd_sync/stats')['inputs'].values()),
               60, 'rgbd_sync to match the robot topics')
    wait_until(lambda: subscribed(probe, '/essg/frame', 'perception') and
               subscribed(probe, '/essg/local_graph', 'global_graph'), 60, 'perception and global_graph subscribed')
    wait_until(lambda: call_json(probe, '/rgbd_sync/stats')['output']['subscribers'] >= 1, 30, 'essg/frame matched')

    plan = call_json(probe, '/robot_stream/start')
    wait_until(manifest.exists, 60, 'the robot stream to end')
    run = json.loads(manifest.read_text())
    sync = wait_until(lambda: (lambda s: s if s['pending'] == 0 else None)(call_json(probe, '/rgbd_sync/stats')),
                      20, 'rgbd_sync to decide every colour image')
    frames_out = sync['frames_out']
    # every frame perception took up is fused; the last frame is never skipped (nothing newer replaces it)
    wait_until(lambda: any(u.step == frames_out - 1 for u in updates), 120, 'the last frame fused')
    wait_until(lambda: len(updates) >= len(local), 30, 'every local graph fused')
    graph = msg_to_graph(probe.call('/essg/get_graph', GetGraph, GetGraph.Request()).graph)

    truth = ground_truth_graph(load_scene(STREAM['scene']))
    seen = {int(k) for k, v in run['objects_seen'].items() if v['frames'] >= 3}
    all_nodes = evaluate(graph, truth)
    seen_nodes = evaluate(graph, truth.subgraph(seen))
    received = {s: c['received'] for s, c in sync['streams'].items()}
    print(f'\nrobot stream: {FRAMES} frames at 15 Hz, jitter 8 ms; published {run["sent"]}')
    print(f'rgbd_sync: colour in {received["rgb"]}, received {received}, frames out {frames_out}, '
          f'dropped {sync["dropped"]}')
    print(f'perception: {len(local)} local graphs (steps {sorted(m.step for m in local)})')
    print(f'global_graph: {len(updates)} fusion steps, {len(graph.nodes)} nodes, {len(graph.edges)} edges; '
          f'node P {all_nodes.p_node:.2f} (all {len(truth.nodes)} objects), '
          f'R {seen_nodes.r_node:.2f} of the {len(seen)} objects seen in >= 3 frames')

    # what was injected is what rgbd_sync counted, reason by reason
    assert plan['dropped'] == {'color': [], 'depth': DROPS['depth'], 'info': [], 'pose': DROPS['pose'],
                               'instances': DROPS['instances']}
    assert received == {'rgb': run['sent']['color'], 'depth': run['sent']['depth'], 'info': run['sent']['info'],
                        'pose': run['sent']['pose'], 'instances': run['sent']['instances']}, 'transport lost messages'
    assert sync['dropped'] == {'no_depth': 3, 'no_pose': 2, 'no_instances': 1}
    assert frames_out == sync['matched'] == FRAMES - 6
    # free-running: perception answered frames of this stream only, the graph fused each answer once
    steps = [m.step for m in local]
    assert len(set(steps)) == len(steps) and set(steps) <= set(range(frames_out)) and frames_out - 1 in steps
    assert sorted(u.step for u in updates) == sorted(steps)
    # the graph holds the objects the robot saw, in the right places
    assert all_nodes.p_node >= 0.9, all_nodes
    assert seen_nodes.r_node >= 0.8, seen_nodes
