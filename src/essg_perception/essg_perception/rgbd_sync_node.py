"""The rgbd_sync node: a robot's standard camera and pose topics in, essg_interfaces/RGBDFrame out.

In (sensor-data QoS, best effort by default; names are parameters, relative names follow the namespace):
    color_topic        sensor_msgs/Image rgb8 | bgr8 | rgba8 | bgra8
    depth_topic        sensor_msgs/Image 16UC1 (mm) | 32FC1 (m), registered to the colour image
    camera_info_topic  sensor_msgs/CameraInfo of the colour image
    pose_topic         geometry_msgs/PoseStamped (pose_type 'pose') | nav_msgs/Odometry ('odometry') |
                       geometry_msgs/PoseWithCovarianceStamped ('pose_cov'); at (about) camera rate
    instances_topic    essg_interfaces/DetectionArray (optional, '' = off): ground-truth instances for
                       RelCls in simulation and tests, or an external detector's masks
Out: essg/frame (RGBDFrame, reliable, depth 5): one per colour image that found partners within
    ``slop``; step = a sequence number, episode and scene from parameters, depth 32FC1 metres
    (NaN = no return), camera_pose = the optical frame in ``frame_id`` (see CameraMount).
Service: ~/stats (std_srvs/Trigger): JSON of the counts (frames out, dropped by reason, per stream).

Synchronisation and conversions are essg_perception.rgbd_sync. A matched set that cannot be
a frame (wrong encoding, size mismatch, bad intrinsics, pose in another frame) is logged and
dropped as ``invalid``. When nothing has arrived for ``max_delay`` seconds (wall time), waiting
colour images are decided with what there is, so the counts are complete when a stream ends.
"""
from __future__ import annotations

import json
import sys
import time
from collections import Counter
from functools import partial

from essg_graph.conversions import ConversionError
from essg_graph.node_runner import run_node
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger

from essg_interfaces.msg import DetectionArray, RGBDFrame
from essg_perception.rgbd_sync import (
    ApproximateSync,
    CameraMount,
    Drop,
    FrameSettings,
    Match,
    SyncError,
    SyncParams,
    assemble_frame,
    stamp_ns,
)

FRAME_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
POSE_TYPES = {'pose': PoseStamped, 'odometry': Odometry, 'pose_cov': PoseWithCovarianceStamped}
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

PARAMS = {  # name: (default, description)
    'color_topic': ('camera/color/image_raw', 'colour image (rgb8, bgr8, rgba8, bgra8)'),
    'depth_topic': ('camera/depth/image_raw', 'depth image registered to colour: 16UC1 mm or 32FC1 m'),
    'camera_info_topic': ('camera/color/camera_info', 'CameraInfo of the colour image'),
    'pose_topic': ('camera/pose', 'camera or robot pose at about camera rate (type: pose_type)'),
    'pose_type': ('pose', "'pose' (geometry_msgs/PoseStamped), 'odometry' (nav_msgs/Odometry) or 'pose_cov' "
                          "(geometry_msgs/PoseWithCovarianceStamped)"),
    'instances_topic': ('', 'essg_interfaces/DetectionArray with instance masks + labels (RelCls in '
                            'simulation/tests, or an external detector); empty: off'),
    'output_topic': ('essg/frame', 'the assembled RGBDFrames'),
    'camera_info_mode': ('sync', "'sync': camera info matched by stamp like the images; 'latest': the last "
                                 "one received is used (drivers that publish it once, latched)"),
    'slop': (0.025, 's: largest stamp difference between the colour image and each partner message'),
    'queue_size': (10, 'messages kept per stream while waiting for partners'),
    'max_delay': (0.5, 's: a colour image waits at most this long (stamp time) for partners; also the wall '
                       'time without input after which waiting images are decided'),
    'frame_id': ('map', 'the map frame: pose messages must be in it; the frame header carries it'),
    'camera_translation': ([0.0, 0.0, 0.0], 'm: camera frame origin in the pose\'s child frame (x, y, z)'),
    'camera_rpy': ([0.0, 0.0, 0.0], 'rad: camera frame rotation in the pose\'s child frame (roll, pitch, yaw; '
                                    'URDF convention)'),
    'camera_convention': ('optical', "the camera frame placed by translation/rpy: 'optical' (z forward, x right, "
                                     "y down) or 'body' (ROS camera_link: x forward, y left, z up)"),
    'episode': (0, 'RGBDFrame.episode of every frame'),
    'scene': ('', 'RGBDFrame.scene of every frame (empty on a robot)'),
    'input_reliability': ('best_effort', "QoS of the inputs: 'best_effort' (sensor data) or 'reliable'"),
    'input_depth': (5, 'QoS history depth of the input subscriptions'),
    'stats_period': (10.0, 's between status log lines; 0: none'),
}


class RgbdSyncNode(Node):
    def __init__(self, **kwargs):
        super().__init__('rgbd_sync', **kwargs)
        for name, (default, text) in PARAMS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        p = {name: self.get_parameter(name).value for name in PARAMS}
        self.p = p
        self.settings, streams, reusable, reliability = self._configure(p)
        self.sync = ApproximateSync(streams, 'rgb', SyncParams(slop=float(p['slop']), queue_size=int(p['queue_size']),
                                                              max_delay=float(p['max_delay'])), reusable=reusable)
        self.latest_info: CameraInfo | None = None
        self.frames_out = 0
        self.node_drops: Counter[str] = Counter()   # matched sets that became no frame
        self._reported: set[str] = set()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_input = time.monotonic()

        self.pub = self.create_publisher(RGBDFrame, p['output_topic'], FRAME_QOS)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(p['input_depth']), reliability=reliability)
        pose_type = POSE_TYPES[p['pose_type']]
        inputs = [('rgb', Image, p['color_topic']), ('depth', Image, p['depth_topic']),
                  ('pose', pose_type, p['pose_topic'])]
        if p['instances_topic']:
            inputs.append(('instances', DetectionArray, p['instances_topic']))
        self.subscriptions_by_stream = {}
        for stream, msg_type, topic in inputs:
            self.subscriptions_by_stream[stream] = self.create_subscription(
                msg_type, topic, partial(self.on_message, stream), qos)
        if 'info' in streams:
            self.subscriptions_by_stream['info'] = self.create_subscription(
                CameraInfo, p['camera_info_topic'], partial(self.on_message, 'info'), qos)
        else:
            # latest mode: a best-effort subscription matches every publisher; a reliable transient-local
            # one also gets the sample a latched publisher sent before we started
            self.subscriptions_by_stream['info'] = self.create_subscription(
                CameraInfo, p['camera_info_topic'], self.on_latest_info, qos)
            self.create_subscription(CameraInfo, p['camera_info_topic'], self.on_latest_info, LATCHED_QOS,
                                     event_callbacks=SubscriptionEventCallbacks(incompatible_qos=lambda _: None))
            # (it cannot match a best-effort publisher: expected, so not reported as incompatible QoS)
        self.create_service(Trigger, '~/stats', self.on_stats)
        self.create_timer(min(0.1, float(p['max_delay']) / 2), self._flush_if_idle, clock=self._steady)
        if float(p['stats_period']) > 0:
            self.create_timer(float(p['stats_period']), self._log_stats, clock=self._steady)
        names = ', '.join(self.resolve_topic_name(t) for _, _, t in inputs)
        self.get_logger().info(f'rgbd_sync: {names}, camera info {self.resolve_topic_name(p["camera_info_topic"])} '
                               f'({p["camera_info_mode"]}) -> {self.resolve_topic_name(p["output_topic"])}; slop '
                               f'{p["slop"]} s, camera {p["camera_convention"]} at {list(p["camera_translation"])} '
                               f'rpy {list(p["camera_rpy"])} in the pose frame')

    @staticmethod
    def _configure(p: dict):
        """Validated settings; SyncError names the offending parameter value."""
        if p['pose_type'] not in POSE_TYPES:
            raise SyncError(f"pose_type must be one of {sorted(POSE_TYPES)}, got {p['pose_type']!r}")
        if p['camera_info_mode'] not in ('sync', 'latest'):
            raise SyncError(f"camera_info_mode must be 'sync' or 'latest', got {p['camera_info_mode']!r}")
        if p['input_reliability'] not in ('best_effort', 'reliable'):
            raise SyncError(f"input_reliability must be 'best_effort' or 'reliable', got {p['input_reliability']!r}")
        if not isinstance(p['input_depth'], int) or p['input_depth'] < 1:
            raise SyncError(f'input_depth must be an integer >= 1, got {p["input_depth"]!r}')
        mount = CameraMount(translation=tuple(float(v) for v in p['camera_translation']),
                            rpy=tuple(float(v) for v in p['camera_rpy']), convention=p['camera_convention'])
        settings = FrameSettings(frame_id=p['frame_id'], mount=mount, episode=int(p['episode']), scene=p['scene'])
        streams = ['rgb', 'depth'] + (['info'] if p['camera_info_mode'] == 'sync' else []) + ['pose']
        if p['instances_topic']:
            streams.append('instances')
        reliability = ReliabilityPolicy.BEST_EFFORT if p['input_reliability'] == 'best_effort' \
            else ReliabilityPolicy.RELIABLE
        return settings, streams, [s for s in ('info', 'pose') if s in streams], reliability

    # input -------------------------------------------------------------------------------------------
    def on_message(self, stream: str, msg) -> None:
        self._last_input = time.monotonic()
        self._handle(self.sync.add(stream, stamp_ns(msg.header.stamp), msg))

    def on_latest_info(self, msg: CameraInfo) -> None:
        self.latest_info = msg

    def _flush_if_idle(self) -> None:
        if self.sync.pending and time.monotonic() - self._last_input > float(self.p['max_delay']):
            self._handle(self.sync.flush())

    def _handle(self, outcomes: list[Match | Drop]) -> None:
        for outcome in outcomes:
            if isinstance(outcome, Drop):
                self._warn(outcome.reason, f'frame dropped: {outcome.detail}')
                continue
            if 'info' not in outcome.messages:
                if self.latest_info is None:
                    self.node_drops['no_camera_info'] += 1
                    self._warn('no_camera_info', 'frame dropped: no camera info received yet on '
                               f'{self.resolve_topic_name(self.p["camera_info_topic"])}')
                    continue
                outcome.messages['info'] = self.latest_info
            try:
                frame = assemble_frame(outcome, self.settings, step=self.frames_out)
            except (SyncError, ConversionError) as exc:
                self.node_drops['invalid'] += 1
                self._warn('invalid', f'frame dropped (colour {outcome.stamp_ns * 1e-9:.3f} s): {exc}')
                continue
            self.pub.publish(frame)
            self.frames_out += 1

    def _warn(self, reason: str, text: str) -> None:
        """The first of each reason is logged in full; then at most every 5 s."""
        if reason not in self._reported:
            self._reported.add(reason)
            self.get_logger().warning(text)
        else:
            self.get_logger().warning(text, throttle_duration_sec=5.0)

    # stats ---------------------------------------------------------------------------------------------
    def stats(self) -> dict:
        s = self.sync.stats()
        s['frames_out'] = self.frames_out
        s['dropped'] = dict(sorted((Counter(s['dropped']) + self.node_drops).items()))
        try:   # which topics the node listens to, how many publishers it sees there (0: check the names)
            s['inputs'] = {stream: {'topic': sub.topic_name, 'publishers': sub.get_publisher_count()}
                           for stream, sub in self.subscriptions_by_stream.items()}
            s['output'] = {'topic': self.pub.topic_name, 'subscribers': self.pub.get_subscription_count()}
        except RCLError:   # shutting down: the context is gone, the counts above are what matters
            pass
        if self.p['camera_info_mode'] == 'latest':
            s['camera_info_received'] = self.latest_info is not None
        return s

    def on_stats(self, request, response):
        response.success, response.message = True, json.dumps(self.stats())
        return response

    def _log_stats(self) -> None:
        s = self.stats()
        rgb = s['streams']['rgb']['received']
        if rgb:
            self.get_logger().info(f'{rgb} colour images: {s["frames_out"]} frames out, dropped {s["dropped"]}, '
                                   f'{s["pending"]} waiting')


def main(args=None) -> int:
    return run_node(RgbdSyncNode, 'rgbd_sync: invalid parameters', config_errors=(SyncError,), on_exit=lambda node: node.get_logger().info(f'final counts: {json.dumps(node.stats())}'), args=args)


if __name__ == '__main__':
    sys.exit(main())
