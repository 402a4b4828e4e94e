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
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, RegionOfInterest
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from essg_common.components import Component
from essg_common.config import Config, param
from essg_common.errors import ConfigError, EssgError
from essg_common.files import atomic_write
from essg_common.node_runner import run_component
from essg_common.parameters import declare_params
from essg_common.qos import SENSOR
from essg_common.tf import TransformPublisher
from essg_graph.conversions import array_to_image
from essg_interfaces.msg import Detection, DetectionArray
from essg_sim_bridge.messages import camera_info, mount_transforms, transform
from essg_sim_bridge.robot_stream import STREAMS, RobotFrame, RobotStream, StreamConfig
from essg_sim_bridge.scenes import scene_split


@dataclass(frozen=True)
class RobotStreamParams(Config):
    """The robot_stream node's parameters (ros2_ws/params/robot/ and the robot launch file)."""

    scene: str = param('FloorPlan26', 'iTHOR scene')
    frames: int = param(45, 'frames of one pass of the path', low=1)
    rate: float = param(15.0, 'Hz: camera rate', low=0.0, low_exclusive=True)
    turn_deg: float = param(360.0, 'deg the robot turns in place over one pass')
    start_yaw: float = param(0.0, 'rad: heading of the first frame')
    width: int = param(300, 'px', low=1)
    height: int = param(300, 'px', low=1)
    fov_deg: float = param(90.0, 'deg, vertical (the renderer takes 1..170)', low=1.0, high=170.0)
    camera_height: float = param(1.5, 'm: camera above base_link', low=0.0, low_exclusive=True)
    pitch_deg: float = param(15.0, 'deg, positive looks down', low=-89.0, high=89.0)
    jitter: float = param(0.008, 's: each stamp is nominal + uniform(-jitter, jitter), per stream', low=0.0)
    seed: int = param(0, 'seed of jitter and publication order')
    color_topic: str = param('camera/color/image_raw', 'colour image topic')
    depth_topic: str = param('camera/depth/image_raw', 'depth image topic (16UC1 mm)')
    camera_info_topic: str = param('camera/color/camera_info', 'camera info topic')
    pose_topic: str = param('odom', 'odometry topic')
    instances_topic: str = param('', 'ground-truth DetectionArray (simulation/test aid); empty: not published')
    odom_frame: str = param('odom', 'frame of the odometry')
    base_frame: str = param('base_link', 'its child frame')
    camera_frame: str = param('camera_color_optical_frame', 'frame_id of images and camera info')
    camera_link_frame: str = param('camera_link', 'body-convention camera frame on /tf_static (base_link -> '
                                   'camera_link -> camera_frame)')
    wait_for_start: bool = param(True, 'begin on the ~/start service (else once every topic has a subscriber, '
                                 'at most 5 s)')
    loop: bool = param(False, 'repeat the path forever')
    manifest: str = param('', 'write the JSON of the run here when it ends; empty: none')
    drop_color: list = param([], 'frame indices of the colour stream not sent', item_type=int)
    drop_depth: list = param([], 'frame indices of the depth stream not sent', item_type=int)
    drop_info: list = param([], 'frame indices of the camera info stream not sent', item_type=int)
    drop_pose: list = param([], 'frame indices of the pose stream not sent', item_type=int)
    drop_instances: list = param([], 'frame indices of the instances stream not sent', item_type=int)

    def check(self) -> None:
        """An unknown ``scene`` is a bad parameter (named), not a later error."""
        try:
            scene_split(self.scene)
        except EssgError as exc:
            raise ConfigError(f'parameter scene={self.scene!r}: {exc}') from None

    def stream_config(self) -> StreamConfig:
        """The simulated camera path these parameters ask for."""
        drops = {s: tuple(int(v) for v in getattr(self, f'drop_{s}')) for s in STREAMS}
        return StreamConfig(scene=self.scene, frames=self.frames, rate=self.rate, turn_deg=self.turn_deg,
                            start_yaw=self.start_yaw, width=self.width, height=self.height, fov_deg=self.fov_deg,
                            camera_height=self.camera_height, pitch_deg=self.pitch_deg, jitter=self.jitter,
                            seed=self.seed, drops={s: v for s, v in drops.items() if v})


class RobotStreamNode(Node):
    """Publishes a simulated robot's camera, depth, camera info and odometry at camera rate."""

    def __init__(self, **node_kwargs):
        super().__init__('robot_stream', **node_kwargs)
        p = self.p = declare_params(self, RobotStreamParams)
        config = p.stream_config()
        started = time.perf_counter()
        self.stream = RobotStream(config)
        for i in range(config.frames):   # render everything first: publishing must keep the camera's rate
            self.stream.frame(i)
        self.get_logger().info(f'{config.frames} frames of {config.scene} rendered in '
                               f'{time.perf_counter() - started:.1f} s; robot at {self.stream.position}')
        self.pubs = {'color': self.create_publisher(Image, p.color_topic, SENSOR),
                     'depth': self.create_publisher(Image, p.depth_topic, SENSOR),
                     'info': self.create_publisher(CameraInfo, p.camera_info_topic, SENSOR),
                     'pose': self.create_publisher(Odometry, p.pose_topic, SENSOR)}
        if p.instances_topic:
            self.pubs['instances'] = self.create_publisher(DetectionArray, p.instances_topic, SENSOR)
        self.tf = TransformPublisher(self)   # the mount as a robot's URDF would give it, on /tf_static
        self.tf.send_static(mount_transforms(Time(), p.base_frame, p.camera_link_frame, p.camera_frame,
                                             p.camera_height, np.radians(p.pitch_deg)))
        self.sent = {s: 0 for s in self.pubs}
        self.stamps: list[dict[str, float]] = []
        self._run: threading.Thread | None = None
        self._stop = threading.Event()
        self.create_service(Trigger, '~/start', self.on_start)
        self.create_service(Trigger, '~/status', self.on_status)
        if not p.wait_for_start:   # begin once every topic has a subscriber (at most 5 s): nothing is lost to discovery
            self._waiting_since = time.monotonic()
            self._wait_timer = self.create_timer(0.1, self._begin_when_subscribed)

    def _begin_when_subscribed(self) -> None:
        if self._run is not None:
            return
        if all(p.get_subscription_count() for p in self.pubs.values()) or time.monotonic() - self._waiting_since > 5:
            self._wait_timer.cancel()
            self._begin()

    # running -----------------------------------------------------------------------------------------
    def on_start(self, request, response):
        """Serve ~/start (Trigger): start playing the stream (once: a second call fails); reply its summary."""
        response.success = self._run is None
        response.message = json.dumps(self.stream.summary()) if response.success else 'already running'
        if response.success:
            self._begin()
        return response

    def on_status(self, request, response):
        """Serve ~/status (Trigger): the messages sent per stream and whether the stream is playing, as JSON."""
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
            if not self.p.loop:
                break
        self._finish()

    def _publish(self, f: RobotFrame, base_ns: int) -> None:
        stamps = {s: base_ns + int(round(f.offsets[s] * 1e9)) for s in STREAMS}
        self.stamps.append({s: stamps[s] * 1e-9 for s in STREAMS if f.sent[s]})
        for stream in f.order:
            if stream in self.pubs and f.sent[stream]:
                self.pubs[stream].publish(self._message(stream, f, _time(stamps[stream])))
                self.sent[stream] += 1
                if stream == 'pose':   # the robot's odometry as TF too: odom -> base_link at the pose's stamp
                    x, y, yaw = f.base
                    c, s = np.cos(yaw), np.sin(yaw)
                    self.tf.send([transform(self.p.odom_frame, self.p.base_frame, _time(stamps[stream]),
                                            (x, y, f.floor_z), np.array([[c, -s, 0.0], [s, c, 0.0], [0, 0, 1.0]]))])

    def _message(self, stream: str, f: RobotFrame, stamp: Time):
        p = self.p
        cam = Header(stamp=stamp, frame_id=p.camera_frame)
        if stream == 'color':
            return array_to_image(f.rgb, 'rgb8', cam)
        if stream == 'depth':
            return array_to_image(f.depth_mm, '16UC1', cam)
        if stream == 'info':
            return camera_info(self.stream.K, f.rgb.shape[1], f.rgb.shape[0], cam)
        if stream == 'pose':
            msg = Odometry(header=Header(stamp=stamp, frame_id=p.odom_frame), child_frame_id=p.base_frame)
            x, y, yaw = f.base
            msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = x, y, f.floor_z
            msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = np.sin(yaw / 2), np.cos(yaw / 2)
            return msg
        return instances_message(f, cam)

    def _finish(self) -> None:
        summary = self.stream.summary()
        summary['sent'] = self.sent
        self.get_logger().info(f'run done: sent {self.sent}')
        if self.p.manifest:
            seen = self.stream.visible(min_pixels=1)
            summary['stamps'] = self.stamps
            summary['objects_seen'] = {str(k): {'label': self.stream.scene.objects[k - 1].label, 'frames': n}
                                       for k, n in sorted(seen.items())}
            atomic_write(Path(self.p.manifest), json.dumps(summary, indent=1))   # readers never see half a file

    def stop(self) -> None:
        """Stop playing and wait (up to 2 s) for the playing thread to end."""
        self._stop.set()
        if self._run is not None:
            self._run.join(timeout=2.0)


def instances_message(f: RobotFrame, header: Header) -> DetectionArray:
    """The ground-truth instances of a frame as a DetectionArray (mask + label per instance)."""
    out = DetectionArray(header=header, detector='ground_truth', mask=array_to_image(f.instances, '16UC1', header))
    for k in sorted(f.labels):
        x, y, width, height, pixels = f.boxes[k]
        out.detections.append(Detection(instance_id=k, label=f.labels[k], score=1.0, pixel_count=pixels,
                                        box=RegionOfInterest(x_offset=x, y_offset=y, width=width, height=height)))
    return out


def _time(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


COMPONENT = Component(RobotStreamNode, 'robot_stream', config_errors=(EssgError,), on_exit=lambda node: node.stop())


def main(args=None) -> int:
    """Run the robot stream node until shutdown; return the process exit status."""
    return run_component(COMPONENT, args)


if __name__ == '__main__':
    sys.exit(main())
