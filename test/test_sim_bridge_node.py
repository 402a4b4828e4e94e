"""The sim_bridge node in a real process: reset, lock-step stepping, blocked moves, stop, bad input."""
import math
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image

from essg_bringup.testing import HarnessError, wait_until
from essg_graph.conversions import image_to_array, msg_to_graph, xyz_yaw_from_pose
from essg_interfaces.msg import EpisodeStatus, NavAction, RGBDFrame, SceneGraph
from essg_interfaces.srv import ResetEpisode
from essg_sim_bridge.actions import BACK, FORWARD, STOP, action_index, decode_action
from essg_sim_bridge.navigation import NavGrid
from essg_sim_bridge.scenes import load_scene

PARAMS = str(Path(__file__).resolve().parents[1] / 'ros2_ws' / 'params' / 'sim_bridge.yaml')
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
SMALL = {'width': 64, 'height': 48}


def start_bridge(nodes, probe, **params):
    nodes.start('essg_sim_bridge', 'sim_bridge', param_files=[PARAMS], params={**SMALL, **params})
    probe.wait_for_node('sim_bridge', timeout=60)


def reset(probe, **kw) -> ResetEpisode.Response:
    return probe.call('/essg/reset_episode', ResetEpisode, ResetEpisode.Request(**kw), timeout=60)


def action(ep, step, index) -> NavAction:
    move, rotate = decode_action(index)
    return NavAction(episode=ep, step=step, move=move, rotate=rotate, stop=index == STOP, policy='test')


def frame_with(frames, step, count=1, timeout=30.0):
    return wait_until(lambda: len([f for f in list(frames) if f.step == step]) >= count and
                      [f for f in list(frames) if f.step == step][-1], timeout, f'frame of step {step}')


def test_reset_then_lock_step_blocked_moves_and_stop(nodes, probe):
    start_bridge(nodes, probe, resend_timeout=0.0)
    frames = probe.subscribe('/essg/frame', RGBDFrame, RELIABLE)
    status = probe.subscribe('/essg/episode', EpisodeStatus, LATCHED)
    rgb = probe.subscribe('/camera/color/image_raw', Image, qos_profile_sensor_data)
    info = probe.subscribe('/camera/color/camera_info', CameraInfo, qos_profile_sensor_data)
    odom = probe.subscribe('/odom', Odometry, qos_profile_sensor_data)
    clock = probe.subscribe('/clock', Clock, 10)
    probe.subscribe('/camera/pose', PoseStamped, qos_profile_sensor_data)
    actions = probe.publisher('/essg/action', NavAction, 5)
    probe.wait_for_publisher('/essg/frame')

    # start facing +x at the reachable cell farthest along +x: forward is blocked there, back is free
    grid = NavGrid(load_scene('FloorPlan1'))
    edge = max(grid.cells)
    g = grid.config.grid
    res = reset(probe, scene='FloorPlan1', random_start=False, start_x=edge[0] * g, start_y=edge[1] * g,
                start_yaw=0.0)
    assert res.success, res.message
    assert (res.start_x, res.start_y, res.start_yaw) == pytest.approx((edge[0] * g, edge[1] * g, 0.0))
    f0 = frame_with(frames, 0)
    assert (f0.episode, f0.scene) == (res.episode, 'FloorPlan1')
    assert (f0.rgb.encoding, f0.depth.encoding, f0.instances.encoding) == ('rgb8', '32FC1', '16UC1')
    assert image_to_array(f0.rgb).shape == (48, 64, 3)
    depth = image_to_array(f0.depth, '32FC1')
    assert np.isfinite(depth).all() and depth.min() > 0
    inst = image_to_array(f0.instances, '16UC1')
    assert list(f0.instance_ids) == sorted(int(i) for i in np.unique(inst) if i)
    assert len(f0.instance_labels) == len(f0.instance_ids) == len(f0.instance_object_ids)
    assert f0.camera_info.k[0] == pytest.approx(24.0) and f0.camera_info.width == 64
    position, yaw = xyz_yaw_from_pose(f0.camera_pose)
    assert (position[0], position[1], yaw) == pytest.approx((res.start_x, res.start_y, 0.0), abs=1e-6)
    assert position[2] == pytest.approx(1.5)
    wait_until(lambda: rgb and info and odom and clock, 10, 'the standard camera topics, odometry and /clock')

    # the ground truth is latched: a subscriber that joins late still gets it
    truth = msg_to_graph(probe.wait_for_message('/essg/ground_truth', SceneGraph, qos=LATCHED))
    assert len(truth.nodes) == len(load_scene('FloorPlan1').objects) and len(truth.edges) > 100

    forward, back = action_index(FORWARD, 0), action_index(BACK, 0)
    assert grid.transition((*edge, 0), forward)[1] and not grid.transition((*edge, 0), back)[1]
    actions.publish(action(res.episode, 5, back))   # a stale step: logged and dropped
    actions.publish(action(res.episode, 0, forward))
    f1 = frame_with(frames, 1)
    assert xyz_yaw_from_pose(f1.camera_pose)[0][:2] == pytest.approx((res.start_x, res.start_y))  # blocked
    wait_until(lambda: any(s.step == 1 and s.last_move_blocked for s in status), 10, 'a blocked-move status')
    actions.publish(action(res.episode, 1, back))
    f2 = frame_with(frames, 2)
    assert xyz_yaw_from_pose(f2.camera_pose)[0][:2] == pytest.approx((res.start_x - g, res.start_y))
    wait_until(lambda: any(s.step == 2 for s in status), 10, 'the status of step 2')
    assert not [s for s in status if s.step == 2][-1].last_move_blocked
    assert [f.step for f in frames].count(1) == 1   # the stale action made no frame
    # the latched trajectory (written as CDR bytes): one pose per frame, the frames' camera poses
    path = probe.wait_for_message('/essg/trajectory', PathMsg, qos=LATCHED)
    assert path.header.frame_id == 'map' and [p.pose for p in path.poses] == [f0.camera_pose, f1.camera_pose,
                                                                           f2.camera_pose]

    actions.publish(action(res.episode, 2, STOP))
    wait_until(lambda: any(s.state == EpisodeStatus.STOPPED for s in status), 10, 'STOPPED')
    actions.publish(action(res.episode, 2, back))   # after the end: dropped
    with pytest.raises(HarnessError):
        frame_with(frames, 3, timeout=1.5)
    stamps = [c.clock.sec + c.clock.nanosec * 1e-9 for c in clock]
    assert stamps == sorted(stamps) and stamps[-1] == pytest.approx(0.3)  # 3 frames x 0.1 s
    nodes.assert_alive()


def test_max_steps_resend_and_bad_input(nodes, probe):
    start_bridge(nodes, probe, max_steps=2, resend_timeout=0.4)
    frames = probe.subscribe('/essg/frame', RGBDFrame, RELIABLE)
    status = probe.subscribe('/essg/episode', EpisodeStatus, LATCHED)
    actions = probe.publisher('/essg/action', NavAction, 5)

    bad = reset(probe, scene='FloorPlan999')
    assert not bad.success and 'FloorPlan999' in bad.message
    wait_until(lambda: any(s.state == EpisodeStatus.FAILED for s in status), 10, 'FAILED status')
    assert not reset(probe, scene='FloorPlan201', random_start=False, start_x=math.nan).success

    # off the grid on free floor (1.13, 2.6 is inside the dining table: refused since issue 18)
    res = reset(probe, scene='FloorPlan201', random_start=False, start_x=2.84, start_y=0.85, start_yaw=1.4)
    assert res.success, res.message
    assert (res.start_x, res.start_y) == pytest.approx((2.75, 0.75))   # snapped to the grid
    assert res.start_yaw == pytest.approx(math.pi / 2)
    frame_with(frames, 0, count=2)   # no action within resend_timeout: frame 0 again

    actions.publish(NavAction(episode=res.episode, step=0, move=12, rotate=0))          # no such move
    actions.publish(NavAction(episode=res.episode, step=0, move=1, rotate=0, stop=True))  # stop flag lies
    actions.publish(action(res.episode, 0, action_index(FORWARD, 0)))
    frame_with(frames, 1)
    actions.publish(action(res.episode, 1, action_index(FORWARD, 1)))
    last = frame_with(frames, 2)   # the last action's frame is still sent ...
    assert last.episode == res.episode
    wait_until(lambda: any(s.state == EpisodeStatus.MAX_STEPS and s.step == 2 for s in status), 10, 'MAX_STEPS')
    actions.publish(action(res.episode, 2, action_index(FORWARD, 0)))   # ... and nothing answers it
    with pytest.raises(HarnessError):
        frame_with(frames, 3, timeout=1.0)
    nodes.assert_alive()


def test_auto_reset_starts_once_a_frame_subscriber_matches(nodes, probe):
    frames = probe.subscribe('/essg/frame', RGBDFrame, RELIABLE)
    start_bridge(nodes, probe, auto_reset=True, scene='FloorPlan427', seed=3)
    f0 = frame_with(frames, 0, timeout=60)
    assert f0.scene == 'FloorPlan427' and f0.episode == 1


def test_tf_tree_places_the_camera_where_the_frames_say(nodes, probe):
    """map -> base_link on /tf per frame; base_link -> camera_link -> camera_optical latched on /tf_static."""
    from essg_common.tf import TF_QOS, TF_STATIC_QOS, TransformBuffer
    from essg_graph.conversions import matrix_from_quaternion
    from tf2_msgs.msg import TFMessage
    start_bridge(nodes, probe, camera_pitch_deg=10.0)
    frames = probe.subscribe('/essg/frame', RGBDFrame, RELIABLE)
    static = probe.subscribe('/tf_static', TFMessage, TF_STATIC_QOS, wait_for_publishers=1)
    dynamic = probe.subscribe('/tf', TFMessage, TF_QOS, wait_for_publishers=1)
    probe.wait_for_publisher('/essg/frame')
    reset(probe, scene='FloorPlan1', random_start=True, seed=2)
    frame = frame_with(frames, 0)
    wait_until(lambda: static and dynamic, 30, 'the transforms')
    assert {(t.header.frame_id, t.child_frame_id) for t in static[-1].transforms} == {
        ('base_link', 'camera_link'), ('camera_link', 'camera_optical')}
    buffer = TransformBuffer()
    buffer.add(static[-1], static=True)
    buffer.add(dynamic[-1], static=False)
    assert dynamic[-1].transforms[0].header.stamp == frame.header.stamp   # one time base: the frame's sim time
    pose, all_static = buffer.lookup('map', 'camera_optical')
    q, p = frame.camera_pose.orientation, frame.camera_pose.position
    assert not all_static and np.allclose(pose[:3, 3], [p.x, p.y, p.z], atol=1e-6)
    assert np.allclose(pose[:3, :3], matrix_from_quaternion((q.x, q.y, q.z, q.w)), atol=1e-6)


def test_the_first_frame_is_resent_sooner_once_then_every_resend_timeout(nodes, probe):
    # a node that has just started may not be matched yet and lose an episode's first frame: it comes again
    # after first_resend_timeout, once; any later silence waits the whole resend_timeout
    start_bridge(nodes, probe, resend_timeout=30.0, first_resend_timeout=0.4)
    frames = probe.subscribe('/essg/frame', RGBDFrame, RELIABLE)
    actions = probe.publisher('/essg/action', NavAction, 5)
    probe.wait_for_publisher('/essg/frame')
    res = reset(probe, scene='FloorPlan201', random_start=True, seed=1)
    assert res.success, res.message
    frame_with(frames, 0, count=2, timeout=5.0)
    actions.publish(action(res.episode, 0, action_index(FORWARD, 1)))
    frame_with(frames, 1)
    with pytest.raises(HarnessError):
        frame_with(frames, 1, count=2, timeout=1.5)
    assert len([f for f in list(frames) if f.step == 0]) == 2
    nodes.assert_alive()
