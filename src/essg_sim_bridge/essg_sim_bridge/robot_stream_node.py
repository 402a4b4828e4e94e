"""The robot_stream node: a simulated robot on standard topics (essg_sim_bridge.robot_stream), to try
the robot set-up (`essg launch robot`) without a robot and to test rgbd_sync end to end.

Out (sensor-data QoS): color_topic (Image rgb8), depth_topic (Image 16UC1 mm), camera_info_topic
(CameraInfo), pose_topic (nav_msgs/Odometry, base_link in odom_frame), and, only when
``instances_topic`` is set, the ground-truth instances (essg_interfaces/DetectionArray; a
simulation/test aid: a robot has no ground truth). Stamps are capture times: the start time
plus ``i / rate`` plus each stream's jitter; the messages of a frame go out at its nominal
time, in a seeded order. Frames listed in ``drop_<stream>`` are not sent for that stream.
Services: ~/start (std_srvs/Trigger; with ``wait_for_start`` the run begins on it, else at
once), ~/status (Trigger; JSON of what was sent). With ``manifest`` set, the JSON of the run
(published and dropped frames per stream, stamps, the mount, objects seen) is written there
when the run ends. ``loop`` repeats the path (stamps keep increasing).
"""
from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time
from essg_graph.conversions import array_to_image
from essg_graph.node_runner import run_node
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, RegionOfInterest
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from essg_interfaces.msg import Detection, DetectionArray
from essg_sim_bridge.robot_stream import (
    STREAMS,
    RobotFrame,
    RobotStream,
    StreamConfig,
    StreamError,
)
from essg_sim_bridge.scenes import SceneError
from essg_sim_bridge.sim_bridge_node import camera_info

PARAMS = {  # name: (default, description)
    'scene': ('FloorPlan26', 'iTHOR scene'),
    'frames': (45, 'frames of one pass of the path'),
    'rate': (15.0, 'Hz: camera rate'),
    'turn_deg': (360.0, 'deg the robot turns in place over one pass'),
    'start_yaw': (0.0, 'rad: heading of the first frame'),
    'width': (300, 'px'), 'height': (300, 'px'), 'fov_deg': (90.0, 'deg, vertical'),
    'camera_height': (1.5, 'm: camera above base_link'), 'pitch_deg': (15.0, 'deg, positive looks down'),
    'jitter': (0.008, 's: each stamp is nominal + uniform(-jitter, jitter), per stream'),
    'seed': (0, 'seed of jitter and publication order'),
    'color_topic': ('camera/color/image_raw', ''), 'depth_topic': ('camera/depth/image_raw', ''),
    'camera_info_topic': ('camera/color/camera_info', ''), 'pose_topic': ('odom', ''),
    'instances_topic': ('', 'ground-truth DetectionArray (simulation/test aid); empty: not published'),
    'odom_frame': ('odom', 'frame of the odometry'), 'base_frame': ('base_link', 'its child frame'),
    'camera_frame': ('camera_color_optical_frame', 'frame_id of images and camera info'),
    'wait_for_start': (True, 'begin on the ~/start service (else once every topic has a subscriber, at most 5 s)'),
    'loop': (False, 'repeat the path forever'),
    'manifest': ('', 'write the JSON of the run here when it ends; empty: none'),
}
DROPS = [f'drop_{s}' for s in STREAMS]


class RobotStreamNode(Node):
    def __init__(self):
        super().__init__('robot_stream')
        for name, (default, text) in PARAMS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        for name in DROPS:
            self.declare_parameter(name, Parameter.Type.INTEGER_ARRAY,
                                   ParameterDescriptor(description='frame indices of this stream not sent'))
        p = {name: self.get_parameter(name).value for name in PARAMS}
        drops = {name[5:]: self._int_list(name) for name in DROPS}
        self.p = p
        config = StreamConfig(scene=p['scene'], frames=int(p['frames']), rate=float(p['rate']),
                              turn_deg=float(p['turn_deg']), start_yaw=float(p['start_yaw']), width=int(p['width']),
                              height=int(p['height']), fov_deg=float(p['fov_deg']),
                              camera_height=float(p['camera_height']), pitch_deg=float(p['pitch_deg']),
                              jitter=float(p['jitter']), seed=int(p['seed']),
                              drops={s: v for s, v in drops.items() if v})
        started = time.perf_counter()
        self.stream = RobotStream(config)
        for i in range(config.frames):   # render everything first: publishing must keep the camera's rate
            self.stream.frame(i)
        self.get_logger().info(f'{config.frames} frames of {config.scene} rendered in '
                               f'{time.perf_counter() - started:.1f} s; robot at {self.stream.position}')
        qos = qos_profile_sensor_data
        self.pubs = {'color': self.create_publisher(Image, p['color_topic'], qos),
                     'depth': self.create_publisher(Image, p['depth_topic'], qos),
                     'info': self.create_publisher(CameraInfo, p['camera_info_topic'], qos),
                     'pose': self.create_publisher(Odometry, p['pose_topic'], qos)}
        if p['instances_topic']:
            self.pubs['instances'] = self.create_publisher(DetectionArray, p['instances_topic'], qos)
        self.sent = {s: 0 for s in self.pubs}
        self.stamps: list[dict[str, float]] = []
        self._run: threading.Thread | None = None
        self._stop = threading.Event()
        self.create_service(Trigger, '~/start', self.on_start)
        self.create_service(Trigger, '~/status', self.on_status)
        if not p['wait_for_start']:   # begin once every topic has a subscriber (at most 5 s): nothing is lost to discovery
            self._waiting_since = time.monotonic()
            self._wait_timer = self.create_timer(0.1, self._begin_when_subscribed)

    def _begin_when_subscribed(self) -> None:
        if self._run is not None:
            return
        if all(p.get_subscription_count() for p in self.pubs.values()) or time.monotonic() - self._waiting_since > 5:
            self._wait_timer.cancel()
            self._begin()

    def _int_list(self, name: str) -> tuple[int, ...]:
        try:   # an integer-array parameter without a default stays uninitialised until it is set
            return tuple(int(v) for v in self.get_parameter(name).value)
        except ParameterUninitializedException:
            return ()

    # running -----------------------------------------------------------------------------------------
    def on_start(self, request, response):
        response.success = self._run is None
        response.message = json.dumps(self.stream.summary()) if response.success else 'already running'
        if response.success:
            self._begin()
        return response

    def on_status(self, request, response):
        response.success = True
        response.message = json.dumps({'sent': self.sent, 'running': bool(self._run and self._run.is_alive())})
        return response

    def _begin(self) -> None:
        self._run = threading.Thread(target=self._play, daemon=True)
        self._run.start()

    def _play(self) -> None:
        c = self.stream.config
        t0 = time.monotonic()
        start_ns = self.get_clock().now().nanoseconds
        passes = 0
        while not self._stop.is_set():
            for i in range(c.frames):
                k = passes * c.frames + i
                delay = t0 + k / c.rate - time.monotonic()
                if delay > 0 and self._stop.wait(delay):
                    return
                self._publish(self.stream.frame(i), start_ns + int(round(passes * c.frames / c.rate * 1e9)))
            passes += 1
            if not self.p['loop']:
                break
        self._finish()

    def _publish(self, f: RobotFrame, base_ns: int) -> None:
        stamps = {s: base_ns + int(round(f.offsets[s] * 1e9)) for s in STREAMS}
        self.stamps.append({s: stamps[s] * 1e-9 for s in STREAMS if f.sent[s]})
        for stream in f.order:
            if stream in self.pubs and f.sent[stream]:
                self.pubs[stream].publish(self._message(stream, f, _time(stamps[stream])))
                self.sent[stream] += 1

    def _message(self, stream: str, f: RobotFrame, stamp: Time):
        p = self.p
        cam = Header(stamp=stamp, frame_id=p['camera_frame'])
        if stream == 'color':
            return array_to_image(f.rgb, 'rgb8', cam)
        if stream == 'depth':
            return array_to_image(f.depth_mm, '16UC1', cam)
        if stream == 'info':
            return camera_info(self.stream.K, f.rgb.shape[1], f.rgb.shape[0], cam)
        if stream == 'pose':
            msg = Odometry(header=Header(stamp=stamp, frame_id=p['odom_frame']), child_frame_id=p['base_frame'])
            x, y, yaw = f.base
            msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = x, y, f.floor_z
            msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = np.sin(yaw / 2), np.cos(yaw / 2)
            return msg
        return instances_message(f, cam)

    def _finish(self) -> None:
        summary = self.stream.summary()
        summary['sent'] = self.sent
        self.get_logger().info(f'run done: sent {self.sent}')
        if self.p['manifest']:
            seen = self.stream.visible(min_pixels=1)
            summary['stamps'] = self.stamps
            summary['objects_seen'] = {str(k): {'label': self.stream.scene.objects[k - 1].label, 'frames': n}
                                       for k, n in sorted(seen.items())}
            path = Path(self.p['manifest'])
            tmp = path.with_suffix('.tmp')
            tmp.write_text(json.dumps(summary, indent=1))
            tmp.replace(path)   # readers never see half a file

    def stop(self) -> None:
        self._stop.set()
        if self._run is not None:
            self._run.join(timeout=2.0)


def instances_message(f: RobotFrame, header: Header) -> DetectionArray:
    """The ground-truth instances of a frame as a DetectionArray (mask + label per instance)."""
    out = DetectionArray(header=header, detector='ground_truth', mask=array_to_image(f.instances, '16UC1', header))
    counts = np.bincount(f.instances.ravel().astype(np.int64))
    for k in sorted(f.labels):
        ys, xs = np.nonzero(f.instances == k)
        box = RegionOfInterest(x_offset=int(xs.min()), y_offset=int(ys.min()), width=int(xs.max() - xs.min() + 1),
                               height=int(ys.max() - ys.min() + 1))
        out.detections.append(Detection(instance_id=k, label=f.labels[k], score=1.0, box=box,
                                        pixel_count=int(counts[k])))
    return out


def _time(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def main(args=None) -> int:
    return run_node(RobotStreamNode, 'robot_stream', config_errors=(StreamError, SceneError), on_exit=lambda node: node.stop(), args=args)


if __name__ == '__main__':
    sys.exit(main())
