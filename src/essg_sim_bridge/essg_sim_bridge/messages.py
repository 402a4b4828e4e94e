"""ROS messages of the simulator's observations: camera info, camera pose, odometry, transforms.

Pure conversions (no node): the sim_bridge and the robot_stream publish what these build.
"""
from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, TransformStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import Header

from essg_graph.conversions import optical_rotation, quaternion_from_matrix
from essg_sim_bridge.backend import Observation


def camera_info(K: np.ndarray, width: int, height: int, header: Header) -> CameraInfo:
    """CameraInfo of a distortion-free pinhole camera."""
    fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    return CameraInfo(header=header, width=int(width), height=int(height), distortion_model='plumb_bob',
                      d=[0.0] * 5, k=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
                      r=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                      p=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0])


def camera_pose(position, yaw: float, pitch: float) -> Pose:
    """Pose of the optical frame (z forward, x right, y down) in map."""
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position)
    q = quaternion_from_matrix(optical_rotation(yaw, pitch))
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q
    return pose


def odometry(obs: Observation, header: Header, child: str, floor_z: float) -> Odometry:
    """base_link (on the floor under the camera, x forward) in map; the agent moves in discrete steps."""
    msg = Odometry(header=header, child_frame_id=child)
    msg.pose.pose.position.x, msg.pose.pose.position.y = obs.camera_position[0], obs.camera_position[1]
    msg.pose.pose.position.z = float(floor_z)
    msg.pose.pose.orientation.z = math.sin(obs.camera_yaw / 2)
    msg.pose.pose.orientation.w = math.cos(obs.camera_yaw / 2)
    return msg


def transforms(obs: Observation, stamp: Time, frame_id: str, base_frame: str, camera_frame: str,
               floor_z: float) -> list[TransformStamped]:
    """map -> base_link (on the floor under the camera) and base_link -> the optical frame."""
    base = TransformStamped()
    base.header = Header(stamp=stamp, frame_id=frame_id)
    base.child_frame_id = base_frame
    base.transform.translation.x, base.transform.translation.y = obs.camera_position[0], obs.camera_position[1]
    base.transform.translation.z = float(floor_z)
    base.transform.rotation.z, base.transform.rotation.w = math.sin(obs.camera_yaw / 2), math.cos(obs.camera_yaw / 2)
    cam = TransformStamped()
    cam.header = Header(stamp=stamp, frame_id=base_frame)
    cam.child_frame_id = camera_frame
    cam.transform.translation.z = obs.camera_position[2] - float(floor_z)
    q = quaternion_from_matrix(optical_rotation(0.0, obs.camera_pitch))
    cam.transform.rotation.x, cam.transform.rotation.y, cam.transform.rotation.z, cam.transform.rotation.w = q
    return [base, cam]
