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
from dataclasses import dataclass, replace
from functools import partial

import numpy as np
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger

from essg_common.components import Component
from essg_common.config import Config, param
from essg_common.errors import EssgError
from essg_common.node_runner import run_component
from essg_common.parameters import declare_params
from essg_common.qos import FRAMES, LATCHED, keep_last
from essg_common.tf import TF_QOS, TF_STATIC_QOS, TransformBuffer, TransformError
from essg_common.throttle import ReasonThrottle
from essg_interfaces.msg import DetectionArray, RGBDFrame
from essg_perception.rgbd_sync import (
    ApproximateSync,
    CameraMount,
    Drop,
    FrameSettings,
    Match,
    SyncParams,
    TimeJump,
    assemble_frame,
    stamp_ns,
)
from tf2_msgs.msg import TFMessage

POSE_TYPES = {'pose': PoseStamped, 'odometry': Odometry, 'pose_cov': PoseWithCovarianceStamped}


@dataclass(frozen=True)
class RgbdSyncParams(Config):
    """The rgbd_sync node's parameters (ros2_ws/params/rgbd_sync.yaml, robot/rgbd_sync.yaml)."""

    color_topic: str = param('camera/color/image_raw', 'colour image (rgb8, bgr8, rgba8, bgra8)')
    depth_topic: str = param('camera/depth/image_raw', 'depth image registered to colour: 16UC1 mm or 32FC1 m')
    camera_info_topic: str = param('camera/color/camera_info', 'CameraInfo of the colour image')
    pose_topic: str = param('camera/pose', 'camera or robot pose at about camera rate (type: pose_type)')
    pose_type: str = param('pose', "'pose' (geometry_msgs/PoseStamped), 'odometry' (nav_msgs/Odometry) or "
                           "'pose_cov' (geometry_msgs/PoseWithCovarianceStamped)", choices=tuple(POSE_TYPES))
    instances_topic: str = param('', 'essg_interfaces/DetectionArray with instance masks + labels (RelCls in '
                                 'simulation/tests, or an external detector); empty: off')
    output_topic: str = param('essg/frame', 'the assembled RGBDFrames')
    camera_info_mode: str = param('sync', "'sync': camera info matched by stamp like the images; 'latest': the "
                                  'last one received is used (drivers that publish it once, latched)',
                                  choices=('sync', 'latest'))
    slop: float = param(0.025, 's: largest stamp difference between the colour image and each partner message',
                        low=0.0)
    queue_size: int = param(10, 'messages kept per stream while waiting for partners', low=1)
    max_delay: float = param(0.5, 's: a colour image waits at most this long (stamp time) for partners; also the '
                             'wall time without input after which waiting images are decided', low=0.0,
                             low_exclusive=True)
    frame_id: str = param('map', 'the map frame: pose messages must be in it; the frame header carries it')
    camera_translation: list = param([0.0, 0.0, 0.0], "m: camera frame origin in the pose's child frame (x, y, z)",
                                     length=3)
    camera_rpy: list = param([0.0, 0.0, 0.0], "rad: camera frame rotation in the pose's child frame (roll, pitch, "
                             'yaw; URDF convention)', length=3)
    camera_mount: str = param('auto', "where the camera's mount comes from: 'auto' (the transform from the pose's "
                              "child frame to the image's frame on /tf_static and /tf when there is one, else the "
                              "camera_translation / camera_rpy parameters), 'tf' (only TF: frames wait until it "
                              "is there) or 'parameters'", choices=('auto', 'tf', 'parameters'))
    base_frame: str = param('base_link', "the pose's child frame for TF when the pose message does not name one "
                            '(PoseStamped, PoseWithCovarianceStamped)')
    camera_convention: str = param('optical', "the camera frame placed by translation/rpy: 'optical' (z forward, "
                                   "x right, y down) or 'body' (ROS camera_link: x forward, y left, z up)",
                                   choices=('optical', 'body'))
    episode: int = param(0, 'RGBDFrame.episode of every frame', low=0)
    scene: str = param('', 'RGBDFrame.scene of every frame (empty on a robot)')
    input_reliability: str = param('best_effort', "QoS of the inputs: 'best_effort' (sensor data) or 'reliable'",
                                   choices=('best_effort', 'reliable'))
    input_depth: int = param(5, 'QoS history depth of the input subscriptions', low=1)
    jump_back: float = param(1.0, 's: a stamp this much older than the previous one on its topic (bag loop, '
                             'simulator reset) restarts the synchroniser and the TF buffer; 0: never', low=0.0)
    gap_factor: float = param(0.8, "a partner topic's next stamp is expected at least this times its shortest "
                              'recent gap after its last one, so a colour image need not wait a period for proof '
                              'that no closer partner comes; 0: always wait for a partner at or after its stamp',
                              low=0.0, high=1.0)
    stats_period: float = param(10.0, 's between status log lines; 0: none', low=0.0)


class RgbdSyncNode(Node):
    """Synchronises the colour, depth, camera info and pose topics into essg/frame (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('rgbd_sync', **kwargs)
        p = self.p = declare_params(self, RgbdSyncParams)
        self.settings, streams, reusable = self._configure(p)
        self.sync = ApproximateSync(streams, 'rgb', SyncParams(slop=p.slop, queue_size=p.queue_size,
                                                              max_delay=p.max_delay, jump_back=p.jump_back,
                                                              gap_factor=p.gap_factor),
                                  reusable=reusable)
        self.latest_info: CameraInfo | None = None
        self.frames_out = 0
        self.node_drops: Counter[str] = Counter()   # matched sets that became no frame
        self._throttle = ReasonThrottle(5.0)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_input = time.monotonic()

        self.pub = self.create_publisher(RGBDFrame, p.output_topic, FRAMES)
        qos = keep_last(p.input_depth, p.input_reliability)
        pose_type = POSE_TYPES[p.pose_type]
        inputs = [('rgb', Image, p.color_topic), ('depth', Image, p.depth_topic),
                  ('pose', pose_type, p.pose_topic)]
        if p.instances_topic:
            inputs.append(('instances', DetectionArray, p.instances_topic))
        self.subscriptions_by_stream = {}
        for stream, msg_type, topic in inputs:
            self.subscriptions_by_stream[stream] = self.create_subscription(
                msg_type, topic, partial(self.on_message, stream), qos)
        if 'info' in streams:
            self.subscriptions_by_stream['info'] = self.create_subscription(
                CameraInfo, p.camera_info_topic, partial(self.on_message, 'info'), qos)
        else:
            # latest mode: a best-effort subscription matches every publisher; a reliable transient-local
            # one also gets the sample a latched publisher sent before we started
            self.subscriptions_by_stream['info'] = self.create_subscription(
                CameraInfo, p.camera_info_topic, self.on_latest_info, qos)
            self.create_subscription(CameraInfo, p.camera_info_topic, self.on_latest_info, LATCHED,
                                     event_callbacks=SubscriptionEventCallbacks(incompatible_qos=lambda _: None))
            # (it cannot match a best-effort publisher: expected, so not reported as incompatible QoS)
        self.tf = TransformBuffer()
        self._mount_source = ''
        if p.camera_mount != 'parameters':
            self.create_subscription(TFMessage, '/tf_static', lambda m: self.tf.add(m, static=True), TF_STATIC_QOS)
            self.create_subscription(TFMessage, '/tf', lambda m: self.tf.add(m, static=False), TF_QOS)
        self.create_service(Trigger, '~/stats', self.on_stats)
        self.create_timer(min(0.1, p.max_delay / 2), self._flush_if_idle, clock=self._steady)
        if p.stats_period > 0:
            self.create_timer(p.stats_period, self._log_stats, clock=self._steady)
        names = ', '.join(self.resolve_topic_name(t) for _, _, t in inputs)
        self.get_logger().info(f'rgbd_sync: {names}, camera info {self.resolve_topic_name(p.camera_info_topic)} '
                               f'({p.camera_info_mode}) -> {self.resolve_topic_name(p.output_topic)}; slop '
                               f'{p.slop} s, camera {p.camera_convention} at {list(p.camera_translation)} '
                               f'rpy {list(p.camera_rpy)} in the pose frame')

    @staticmethod
    def _configure(p: RgbdSyncParams) -> tuple[FrameSettings, list[str], list[str]]:
        """Frame settings, the synchronised streams and those a frame may reuse; SyncError on a bad mount."""
        mount = CameraMount(translation=tuple(p.camera_translation), rpy=tuple(p.camera_rpy),
                            convention=p.camera_convention)
        settings = FrameSettings(frame_id=p.frame_id, mount=mount, episode=p.episode, scene=p.scene)
        streams = ['rgb', 'depth'] + (['info'] if p.camera_info_mode == 'sync' else []) + ['pose']
        if p.instances_topic:
            streams.append('instances')
        return settings, streams, [s for s in ('info', 'pose') if s in streams]

    # input -------------------------------------------------------------------------------------------
    def on_message(self, stream: str, msg) -> None:
        """Handle a message of ``stream``: add it to the synchroniser and publish the frames it completes."""
        self._last_input = time.monotonic()
        self._handle(self.sync.add(stream, stamp_ns(msg.header.stamp), msg))

    def on_latest_info(self, msg: CameraInfo) -> None:
        """Handle a CameraInfo message (latest mode): keep it for the next frames."""
        self.latest_info = msg

    def _flush_if_idle(self) -> None:
        if self.sync.pending and time.monotonic() - self._last_input > self.p.max_delay:
            self._handle(self.sync.flush())

    def _handle(self, outcomes: list[Match | Drop | TimeJump]) -> None:
        for outcome in outcomes:
            if isinstance(outcome, TimeJump):
                self._time_jumped(outcome)
                continue
            if isinstance(outcome, Drop):
                self._warn(outcome.reason, f'frame dropped: {outcome.detail}')
                continue
            if 'info' not in outcome.messages:
                if self.latest_info is None:
                    self.node_drops['no_camera_info'] += 1
                    self._warn('no_camera_info', 'frame dropped: no camera info received yet on '
                               f'{self.resolve_topic_name(self.p.camera_info_topic)}')
                    continue
                outcome.messages['info'] = self.latest_info
            settings = self._settings_for(outcome)
            if settings is None:
                self.node_drops['no_transform'] += 1
                continue
            try:
                frame = assemble_frame(outcome, settings, step=self.frames_out)
            except EssgError as exc:
                self.node_drops['invalid'] += 1
                self._warn('invalid', f'frame dropped (colour {outcome.stamp_ns * 1e-9:.3f} s): {exc}')
                continue
            self.pub.publish(frame)
            self.frames_out += 1

    def _settings_for(self, match: Match) -> FrameSettings | None:
        """The frame settings with the camera mount from TF when it is known (and chosen), else the parameters."""
        if self.p.camera_mount == 'parameters':
            return self._use('parameters', self.settings, 'from the parameters camera_translation / camera_rpy')
        pose_msg, image = match.messages['pose'], match.messages['rgb']
        child = getattr(pose_msg, 'child_frame_id', '') or self.p.base_frame
        try:
            pose, static = self.tf.lookup(child, image.header.frame_id)
        except TransformError as exc:
            if self.p.camera_mount == 'tf':
                self._warn('no_transform', f'frame dropped (camera_mount tf): {exc}')
                return None
            return self._use('parameters', self.settings, f'from the parameters (TF has none: {exc})')
        settings = replace(self.settings, mount=CameraMount.from_matrix(pose))
        kind = '/tf_static' if static else '/tf'
        return self._use(f'tf {child} {image.header.frame_id}', settings,
                         f'from {kind}: {image.header.frame_id} in {child} at {np.round(pose[:3, 3], 3).tolist()}')

    def _use(self, source: str, settings: FrameSettings, how: str) -> FrameSettings:
        if source != self._mount_source:   # say where the mount comes from, and when that changes
            self._mount_source = source
            self.get_logger().info(f'camera mount {how}')
        return settings

    def _time_jumped(self, jump: TimeJump) -> None:
        """Time went back (a bag loop, a simulator reset): start over, like tf2's buffer does."""
        self.tf.clear_dynamic()
        self.get_logger().warning(
            f'time jumped back by {(jump.from_ns - jump.to_ns) * 1e-9:.3f} s on {jump.stream} '
            f'({jump.from_ns * 1e-9:.3f} -> {jump.to_ns * 1e-9:.3f} s): synchroniser and /tf buffer restarted, '
            f'{jump.discarded} waiting frame(s) discarded')

    def _warn(self, reason: str, text: str) -> None:
        """The first of each reason is logged in full; then each reason at most every 5 s, with a count."""
        line = self._throttle(reason, text)
        if line is not None:
            self.get_logger().warning(line)

    # stats ---------------------------------------------------------------------------------------------
    def stats(self) -> dict:
        """The counts: frames out, dropped by reason, per stream, and the topics with their publishers."""
        s = self.sync.stats()
        s['frames_out'] = self.frames_out
        s['dropped'] = dict(sorted((Counter(s['dropped']) + self.node_drops).items()))
        try:   # which topics the node listens to, how many publishers it sees there (0: check the names)
            s['inputs'] = {stream: {'topic': sub.topic_name, 'publishers': sub.get_publisher_count()}
                           for stream, sub in self.subscriptions_by_stream.items()}
            s['output'] = {'topic': self.pub.topic_name, 'subscribers': self.pub.get_subscription_count()}
        except RCLError:   # shutting down: the context is gone, the counts above are what matters
            pass
        if self.p.camera_info_mode == 'latest':
            s['camera_info_received'] = self.latest_info is not None
        return s

    def on_stats(self, request, response):
        """Serve ~/stats (Trigger): the counts of ``stats`` as JSON."""
        response.success, response.message = True, json.dumps(self.stats())
        return response

    def _log_stats(self) -> None:
        s = self.stats()
        rgb = s['streams']['rgb']['received']
        if rgb:
            self.get_logger().info(f'{rgb} colour images: {s["frames_out"]} frames out, dropped {s["dropped"]}, '
                                   f'{s["pending"]} waiting')


COMPONENT = Component(RgbdSyncNode,
                      'rgbd_sync: invalid parameters',
                      config_errors=(EssgError,),
                      on_exit=lambda node: node.get_logger().info(f'final counts: {json.dumps(node.stats())}'))


def main(args=None) -> int:
    """Run the rgbd_sync node until shutdown; return the process exit status."""
    return run_component(COMPONENT, args)


if __name__ == '__main__':
    sys.exit(main())
