"""The rgbd_sync node in a real process: standard topics in, RGBDFrames out, every drop counted by reason."""
import json
import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from essg_bringup.testing import wait_until
from essg_graph.conversions import array_to_image, matrix_from_quaternion, optical_rotation
from essg_interfaces.msg import RGBDFrame

W, H = 64, 48
PARAMS = {'pose_type': 'odometry', 'pose_topic': 'odom', 'frame_id': 'odom', 'slop': 0.02, 'max_delay': 0.3,
          'camera_translation': [0.0, 0.0, 1.2], 'camera_rpy': [0.0, 0.2, 0.0], 'camera_convention': 'body',
          'stats_period': 0.0}


def stats(probe):
    return json.loads(probe.call('/rgbd_sync/stats', Trigger, Trigger.Request(), retry_after=5.0).message)


def wait_for_inputs(probe, count=1):
    """Until the node's subscriptions see our publishers: a best-effort sample sent before the
    reader side has matched the writer is lost."""
    wait_until(lambda: all(i['publishers'] >= count for i in stats(probe)['inputs'].values()), 20,
               'rgbd_sync to match every input publisher')


def header(i, frame):
    h = Header(frame_id=frame)
    h.stamp.sec, h.stamp.nanosec = 100 + i // 15, (i % 15) * 66_000_000
    return h


def test_standard_topics_become_frames_and_drops_are_counted(nodes, probe):
    node = nodes.start('essg_perception', 'rgbd_sync', params=PARAMS)
    pubs = {name: probe.publisher(topic, kind, qos_profile_sensor_data) for name, topic, kind in
            [('rgb', '/camera/color/image_raw', Image), ('depth', '/camera/depth/image_raw', Image),
             ('info', '/camera/color/camera_info', CameraInfo), ('pose', '/odom', Odometry)]}
    frames = probe.subscribe('/essg/frame', RGBDFrame, wait_for_publishers=1)
    wait_for_inputs(probe)
    n, skip = 12, {('depth', 3), ('pose', 6)}
    for i in range(n):
        cam = header(i, 'camera_color_optical_frame')
        depth_mm = np.full((H, W), 1000 + i, np.uint16)
        depth_mm[0, 0] = 0
        depth = array_to_image(depth_mm, '16UC1', cam) if i != 8 else array_to_image(depth_mm[:, :, None].astype(
            np.uint8), 'mono8', cam)   # a depth image in an encoding nobody can use: the frame is 'invalid'
        odom = Odometry(header=header(i, 'odom'), child_frame_id='base_link')
        odom.pose.pose.position.x = 0.1 * i
        odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(0.05 * i), math.cos(0.05 * i)
        msgs = {'rgb': array_to_image(np.full((H, W, 3), i, np.uint8), 'rgb8', cam), 'depth': depth,
                'info': CameraInfo(header=cam, width=W, height=H, k=[50.0, 0, 31.5, 0, 50.0, 23.5, 0, 0, 1]),
                'pose': odom}
        for name in ('pose', 'depth', 'info', 'rgb'):   # arrival order differs from the stamp order
            if (name, i) not in skip:
                pubs[name].publish(msgs[name])
        wait_until(lambda i=i: stats(probe)['streams']['rgb']['received'] == i + 1, 10, f'colour image {i} received')
    # the idle flush (max_delay of wall time without input) decides the last colour image
    s = wait_until(lambda: (lambda s: s if s['pending'] == 0 else None)(stats(probe)), 10, 'nothing pending')
    assert s['dropped'] == {'invalid': 1, 'no_depth': 1, 'no_pose': 1}, s
    assert s['frames_out'] == n - 3 == len(wait_until(lambda: len(frames) >= n - 3 and frames, 10, 'frames'))
    assert [f.step for f in frames] == list(range(n - 3))
    sources = [i for i in range(n) if i not in (3, 6, 8)]
    for f, i in zip(frames, sources):
        assert (f.episode, f.scene, f.header.frame_id) == (0, '', 'odom')
        assert f.rgb.encoding == 'rgb8' and bytes(f.rgb.data)[0] == i
        depth = np.frombuffer(bytes(f.depth.data), np.float32).reshape(H, W)
        assert (f.depth.encoding == '32FC1' and math.isnan(depth[0, 0])
                and depth[1, 1] == pytest.approx((1000 + i) / 1e3))
        q = f.camera_pose.orientation
        rot = matrix_from_quaternion((q.x, q.y, q.z, q.w))
        assert np.allclose(rot, optical_rotation(0.1 * i, 0.2), atol=1e-6)   # yaw 2 * 0.05 i, pitch 0.2
        assert (f.camera_pose.position.x, f.camera_pose.position.z) == pytest.approx((0.1 * i, 1.2))
        assert f.camera_info.header.frame_id == 'camera_color_optical_frame'
    assert node.alive()
    assert 'no depth within 0.02 s' in node.output() and 'mono8' in node.output()


def test_a_pose_in_another_frame_is_refused_with_a_clear_message(nodes, probe):
    node = nodes.start('essg_perception', 'rgbd_sync', params={**PARAMS, 'pose_type': 'pose', 'pose_topic': 'pose',
                                                               'camera_info_mode': 'latest'})
    info = probe.publisher('/camera/color/camera_info', CameraInfo, qos_profile_sensor_data)
    rgb = probe.publisher('/camera/color/image_raw', Image, qos_profile_sensor_data)
    depth = probe.publisher('/camera/depth/image_raw', Image, qos_profile_sensor_data)
    pose = probe.publisher('/pose', PoseStamped, qos_profile_sensor_data)
    wait_for_inputs(probe)
    cam = header(0, 'cam')
    info.publish(CameraInfo(header=cam, width=W, height=H, k=[50.0, 0, 31.5, 0, 50.0, 23.5, 0, 0, 1]))
    wait_until(lambda: stats(probe)['camera_info_received'], 10, 'the camera info taken (latest mode)')
    pose_msg = PoseStamped(header=header(0, 'map'))
    pose_msg.pose.orientation.w = 1.0
    pose.publish(pose_msg)
    depth.publish(array_to_image(np.ones((H, W), np.float32), '32FC1', cam))
    rgb.publish(array_to_image(np.zeros((H, W, 3), np.uint8), 'rgb8', cam))
    s = wait_until(lambda: (lambda s: s if s['dropped'] else None)(stats(probe)), 10, 'the frame decided')
    assert s['dropped'] == {'invalid': 1} and s['frames_out'] == 0, s
    wait_until(lambda: "pose is in frame 'map', not 'odom'" in node.output(), 10, 'the reason logged')


def test_invalid_parameters_exit_with_a_message(nodes):
    node = nodes.start('essg_perception', 'rgbd_sync', params={'pose_type': 'tf'})
    wait_until(lambda: node.poll() is not None, 30, 'rgbd_sync to exit')
    assert node.poll() == 2 and "pose_type='tf' must be one of" in node.output()


def test_a_bag_played_again_keeps_producing_frames_after_time_jumps_back(nodes, probe):
    node = nodes.start('essg_perception', 'rgbd_sync', params=PARAMS)
    pubs = {name: probe.publisher(topic, kind, qos_profile_sensor_data) for name, topic, kind in
            [('rgb', '/camera/color/image_raw', Image), ('depth', '/camera/depth/image_raw', Image),
             ('info', '/camera/color/camera_info', CameraInfo), ('pose', '/odom', Odometry)]}
    wait_for_inputs(probe)
    received = 0
    for i in [*range(30), *range(30)]:     # 2 s of stamps, then the same 2 s again (ros2 bag play --loop)
        cam = header(i, 'camera_color_optical_frame')
        odom = Odometry(header=header(i, 'odom'), child_frame_id='base_link')
        odom.pose.pose.orientation.w = 1.0
        pubs['pose'].publish(odom)
        pubs['depth'].publish(array_to_image(np.ones((H, W), np.float32), '32FC1', cam))
        pubs['info'].publish(CameraInfo(header=cam, width=W, height=H, k=[50.0, 0, 31.5, 0, 50.0, 23.5, 0, 0, 1]))
        pubs['rgb'].publish(array_to_image(np.zeros((H, W, 3), np.uint8), 'rgb8', cam))
        received += 1
        wait_until(lambda n=received: stats(probe)['streams']['rgb']['received'] == n, 10, f'colour image {i}')
    s = wait_until(lambda: (lambda s: s if s['pending'] == 0 else None)(stats(probe)), 10, 'nothing pending')
    assert s['time_jumps'] == 1 and 'late' not in s['dropped'], s
    assert s['frames_out'] >= 58, s      # at most the frame waiting at the jump is lost
    wait_until(lambda: 'time jumped back by 1.9' in node.output(), 10, 'the jump logged')
    assert node.alive()
