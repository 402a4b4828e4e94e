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


def transform(parent: str, child: str, stamp: Time, translation, rotation: np.ndarray) -> TransformStamped:
    """A TransformStamped placing ``child`` in ``parent``: translation (x, y, z), rotation a 3 x 3 matrix."""
    t = TransformStamped()
    t.header = Header(stamp=stamp, frame_id=parent)
    t.child_frame_id = child
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = (float(v) for v in translation)
    q = quaternion_from_matrix(rotation)
    t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w = q
    return t


def base_transform(obs: Observation, stamp: Time, frame_id: str, base_frame: str, floor_z: float) -> TransformStamped:
    """map -> base_link: the agent on the floor under the camera, x forward (dynamic, /tf)."""
    c, s = math.cos(obs.camera_yaw), math.sin(obs.camera_yaw)
    yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return transform(frame_id, base_frame, stamp, (obs.camera_position[0], obs.camera_position[1], floor_z), yaw)


# the optical frame (z forward, x right, y down) in the body-convention camera_link (x forward, y left, z up)
OPTICAL_IN_CAMERA_LINK = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def mount_transforms(stamp: Time, base_frame: str, camera_link: str, optical_frame: str, height: float,
                     pitch: float) -> list[TransformStamped]:
    """The camera mount (static, /tf_static): base_link -> camera_link (``height`` up, pitched down by ``pitch``
    radians, REP 103: positive pitch about y looks down) -> the optical frame."""
    c, s = math.cos(pitch), math.sin(pitch)
    tilt = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return [transform(base_frame, camera_link, stamp, (0.0, 0.0, height), tilt),
            transform(camera_link, optical_frame, stamp, (0.0, 0.0, 0.0), OPTICAL_IN_CAMERA_LINK)]
