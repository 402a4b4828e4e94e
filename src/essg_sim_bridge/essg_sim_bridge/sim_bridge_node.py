"""The sim_bridge node: the simulator on the ROS graph, stepped in lock-step by NavAction.

Wiring and protocol as docs/topics.md says. After ``essg/reset_episode`` it publishes the
latched ground truth (``essg/ground_truth``), ``essg/episode`` (RUNNING, step 0) and frame 0
(``essg/frame`` plus the standard camera topics, ``/clock`` and ``odom``). Each NavAction of the
current (episode, step) moves the agent and publishes the next frame; actions of another
step, malformed actions and actions outside an episode are logged and dropped. The stop
action ends the episode (STOPPED, no frame); the ``max_steps``-th action ends it after its
frame (MAX_STEPS). Without an action for ``resend_timeout`` seconds the current frame is sent
again. Sim time advances by ``step_period`` with every new frame, across episodes (monotonic).
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from essg_graph.conversions import (
    ConversionError,
    array_to_image,
    graph_to_msg,
    optical_rotation,
    quaternion_from_matrix,
)
from essg_graph.node_runner import run_node
from geometry_msgs.msg import Pose, PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from essg_interfaces.msg import EpisodeStatus, NavAction, RGBDFrame, SceneGraph
from essg_interfaces.srv import ResetEpisode
from essg_sim_bridge.actions import STOP, ActionError, action_index
from essg_sim_bridge.navigation import NavigationError
from essg_sim_bridge.render import RenderError
from essg_sim_bridge.scenes import SceneError
from essg_sim_bridge.simulator import (
    Observation,
    SimConfig,
    SimulatorError,
    make_backend,
)

FRAME_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
ACTION_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)

PARAMETERS = {  # name: (default, description)
    'backend': ('embedded', 'simulator backend: embedded (default) or ai2thor (needs the ai2thor package)'),
    'scene': ('FloorPlan26', 'scene of auto_reset and of reset requests that leave the scene empty'),
    'random_start': (True, 'auto_reset: start at a random reachable viewpoint drawn with seed'),
    'seed': (0, 'auto_reset: seed of the random start'),
    'start_x': (0.0, 'auto_reset without random_start: start x in map (m), snapped to the grid'),
    'start_y': (0.0, 'auto_reset without random_start: start y in map (m), snapped to the grid'),
    'start_yaw': (0.0, 'auto_reset without random_start: start heading (rad), snapped to 90 degrees'),
    'width': (300, 'image width (px)'),
    'height': (300, 'image height (px)'),
    'fov_deg': (90.0, 'vertical field of view (deg), AI2-THOR convention'),
    'camera_height': (1.5, 'camera height above the floor (m)'),
    'camera_pitch_deg': (0.0, 'camera pitch (deg), positive looks down'),
    'agent_radius': (0.2, 'agent radius for collisions (m)'),
    'max_steps': (40, 'actions per episode; the last one ends it with MAX_STEPS'),
    'resend_timeout': (2.0, 'resend the current frame after this many seconds without an action; 0 disables'),
    'step_period': (0.1, 'sim time per step (s): the /clock advances by this with every frame'),
    'auto_reset': (False, 'start an episode once a subscriber to essg/frame is matched'),
    'publish_clock': (True, 'publish /clock (sim time = frames x step_period)'),
    'frame_id': ('map', 'world frame of poses and the frame header'),
    'camera_frame': ('camera_optical', 'optical frame id of the images and camera info'),
    'base_frame': ('base_link', 'child frame of the odometry'),
    'render_threads': (0, 'ray-casting threads (0: all cores)'),
}


class BridgeError(Exception):
    """A parameter or request the bridge cannot use."""


@dataclass
class _Episode:
    episode: int
    step: int
    scene: str
    running: bool
    frame: RGBDFrame | None = None
    last_sent: float = 0.0


class SimBridge(Node):
    """Publishes the simulator's frames and ground truth; steps the agent on NavAction."""

    def __init__(self, **kwargs):
        super().__init__('sim_bridge', **kwargs)
        for name, (default, text) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        p = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.params = p
        self._validate(p)
        self.sim = make_backend(p['backend'], SimConfig(
            width=int(p['width']), height=int(p['height']), fov_deg=float(p['fov_deg']),
            camera_height=float(p['camera_height']), camera_pitch_deg=float(p['camera_pitch_deg']),
            agent_radius=float(p['agent_radius']), render_threads=int(p['render_threads'])))
        self.ep: _Episode | None = None
        self._ticks = 0          # frames published since start: sim time = ticks x step_period
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

        self.pub_frame = self.create_publisher(RGBDFrame, 'essg/frame', FRAME_QOS)
        self.pub_rgb = self.create_publisher(Image, 'camera/color/image_raw', qos_profile_sensor_data)
        self.pub_depth = self.create_publisher(Image, 'camera/depth/image_raw', qos_profile_sensor_data)
        self.pub_info = self.create_publisher(CameraInfo, 'camera/color/camera_info', qos_profile_sensor_data)
        self.pub_pose = self.create_publisher(PoseStamped, 'camera/pose', qos_profile_sensor_data)
        self.pub_odom = self.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        self.pub_clock = self.create_publisher(ClockMsg, '/clock', 10) if p['publish_clock'] else None
        self.pub_status = self.create_publisher(EpisodeStatus, 'essg/episode', LATCHED_QOS)
        self.pub_truth = self.create_publisher(SceneGraph, 'essg/ground_truth', LATCHED_QOS)
        self.create_subscription(NavAction, 'essg/action', self.on_action, ACTION_QOS)
        self.create_service(ResetEpisode, 'essg/reset_episode', self.on_reset)
        self._tf = self._tf_broadcaster()
        period = min(0.25, p['resend_timeout'] / 4) if p['resend_timeout'] > 0 else 0.25
        self.create_timer(period, self._tick, clock=self._steady)
        self._auto_pending = bool(p['auto_reset'])
        self._preload_timer = self.create_timer(0.01, self._preload, clock=self._steady)
        self.get_logger().info(f'sim_bridge ready: backend {p["backend"]}, {p["width"]}x{p["height"]}, '
                               f'fov {p["fov_deg"]} deg, max_steps {p["max_steps"]}')

    # set-up --------------------------------------------------------------------------------------------
    @staticmethod
    def _validate(p: dict) -> None:
        problems = []
        for key in ('width', 'height', 'max_steps'):
            if not isinstance(p[key], int) or p[key] < 1:
                problems.append(f'{key} must be a positive integer, got {p[key]!r}')
        for key in ('fov_deg', 'camera_height', 'camera_pitch_deg', 'agent_radius', 'resend_timeout',
                    'step_period', 'start_x', 'start_y', 'start_yaw'):
            if not isinstance(p[key], (int, float)) or not math.isfinite(p[key]):
                problems.append(f'{key} must be a finite number, got {p[key]!r}')
        if not problems and (p['step_period'] <= 0 or p['resend_timeout'] < 0 or p['agent_radius'] <= 0):
            problems.append(f'step_period and agent_radius must be > 0 and resend_timeout >= 0, got '
                            f'{p["step_period"]}, {p["agent_radius"]}, {p["resend_timeout"]}')
        if problems:
            raise BridgeError('; '.join(problems))

    def _tf_broadcaster(self):
        try:  # only on a full ROS install: tf2_ros is not on PyPI
            from tf2_ros import TransformBroadcaster
        except ImportError:
            return None
        return TransformBroadcaster(self)

    def _preload(self) -> None:
        """Load the default scene once the node is up, so the first reset does not pay for it."""
        self._preload_timer.cancel()
        try:
            self.sim.load(self.params['scene'])
        except (SceneError, SimulatorError, LookupError) as exc:
            self.get_logger().error(f'parameter scene: {exc}')

    # time --------------------------------------------------------------------------------------------------
    def _stamp(self) -> Time:
        ns = int(round(self._ticks * self.params['step_period'] * 1e9))
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def _advance_clock(self) -> Time:
        self._ticks += 1
        stamp = self._stamp()
        if self.pub_clock is not None:
            self.pub_clock.publish(ClockMsg(clock=stamp))
        return stamp

    # reset ---------------------------------------------------------------------------------------------------
    def on_reset(self, request: ResetEpisode.Request, response: ResetEpisode.Response):
        scene = request.scene or (self.ep.scene if self.ep else self.params['scene'])
        try:
            obs = self._start(scene, bool(request.random_start), int(request.seed),
                              (request.start_x, request.start_y, request.start_yaw))
        except (BridgeError, SceneError, NavigationError, SimulatorError, RenderError, LookupError,
                ValueError) as exc:
            self.get_logger().error(f'reset_episode failed: {exc}')
            self._publish_status(EpisodeStatus.FAILED, message=str(exc), scene=scene)
            response.success, response.message = False, str(exc)
            return response
        x, y, yaw = self.sim.viewpoint_pose(obs.viewpoint)
        response.success, response.message = True, f'episode {obs.episode} in {scene} at {tuple(obs.viewpoint)}'
        response.episode, response.start_x, response.start_y, response.start_yaw = obs.episode, x, y, yaw
        return response

    def _start(self, scene: str, random_start: bool, seed: int, pose) -> Observation:
        if self.ep is not None:
            self.ep.running = False
        self.sim.load(scene)
        start = None
        if not random_start:
            if not all(math.isfinite(v) for v in pose):
                raise BridgeError(f'start pose {tuple(pose)} is not finite')
            start = self.sim.nearest_viewpoint(*pose)
        obs = self.sim.reset(scene, start=start, seed=seed)
        self.ep = _Episode(episode=obs.episode, step=0, scene=scene, running=True)
        stamp = self._advance_clock()
        truth = self.sim.ground_truth()
        truth.episode = obs.episode
        self.pub_truth.publish(graph_to_msg(truth, header=Header(stamp=stamp, frame_id=self.params['frame_id'])))
        self._publish_status(EpisodeStatus.RUNNING, message=f'started at {tuple(obs.viewpoint)}')
        self._publish_frame(obs, stamp)
        self.get_logger().info(f'episode {obs.episode}: {scene}, start {tuple(obs.viewpoint)}, '
                               f'{len(truth.nodes)} objects, {len(truth.edges)} relations')
        return obs

    # actions ---------------------------------------------------------------------------------------------------
    def on_action(self, msg: NavAction) -> None:
        ep = self.ep
        if ep is None or not ep.running:
            self.get_logger().warning(f'action for episode {msg.episode} step {msg.step} dropped: no episode '
                                      'is running')
            return
        if msg.episode != ep.episode or msg.step != ep.step:
            self.get_logger().warning(f'action for episode {msg.episode} step {msg.step} dropped: the current '
                                      f'frame is episode {ep.episode} step {ep.step}')
            return
        try:
            index = action_index(int(msg.move), int(msg.rotate))
        except ActionError as exc:
            self.get_logger().error(f'malformed action dropped: {exc}')
            return
        if bool(msg.stop) != (index == STOP):
            self.get_logger().error(f'malformed action dropped: stop={msg.stop} but move={msg.move}, '
                                    f'rotate={msg.rotate} (stop is exactly stay + no rotation)')
            return
        obs = self.sim.step(index)
        if index == STOP:
            ep.running = False
            self._publish_status(EpisodeStatus.STOPPED, message=f'stopped at {tuple(obs.viewpoint)}')
            self.get_logger().info(f'episode {ep.episode}: stopped after {ep.step} steps')
            return
        ep.step = obs.step
        stamp = self._advance_clock()
        if ep.step >= self.params['max_steps']:
            ep.running = False
            self._publish_status(EpisodeStatus.MAX_STEPS, blocked=obs.blocked, message='step budget spent')
            self.get_logger().info(f'episode {ep.episode}: {ep.step} steps, the budget is spent')
        else:
            self._publish_status(EpisodeStatus.RUNNING, blocked=obs.blocked,
                                 message='blocked: the agent did not move' if obs.blocked else '')
        self._publish_frame(obs, stamp)

    def _tick(self) -> None:
        if self._auto_pending and self.pub_frame.get_subscription_count() > 0:
            self._auto_pending = False
            p = self.params
            try:
                self._start(p['scene'], bool(p['random_start']), int(p['seed']),
                            (p['start_x'], p['start_y'], p['start_yaw']))
            except (BridgeError, SceneError, NavigationError, SimulatorError, RenderError, LookupError,
                    ValueError) as exc:
                self.get_logger().error(f'auto_reset failed: {exc}')
                self._publish_status(EpisodeStatus.FAILED, message=str(exc), scene=p['scene'])
            return
        ep, timeout = self.ep, self.params['resend_timeout']
        if ep is None or not ep.running or ep.frame is None or timeout <= 0:
            return
        now = time.monotonic()
        if now - ep.last_sent >= timeout:
            self.get_logger().info(f'no action for episode {ep.episode} step {ep.step} in {timeout:.1f} s: '
                                   'sending the frame again')
            self.pub_frame.publish(ep.frame)
            ep.last_sent = now

    # messages ---------------------------------------------------------------------------------------------------
    def _publish_status(self, state: int, *, blocked: bool = False, message: str = '', scene: str | None = None):
        ep = self.ep
        msg = EpisodeStatus(header=Header(stamp=self._stamp(), frame_id=self.params['frame_id']),
                            episode=ep.episode if ep else 0, step=ep.step if ep else 0,
                            scene=scene if scene is not None else (ep.scene if ep else ''), state=state,
                            last_move_blocked=bool(blocked), message=message)
        self.pub_status.publish(msg)

    def _publish_frame(self, obs: Observation, stamp: Time) -> None:
        p = self.params
        cam_header = Header(stamp=stamp, frame_id=p['camera_frame'])
        info = camera_info(obs.K, obs.rgb.shape[1], obs.rgb.shape[0], cam_header)
        pose = camera_pose(obs.camera_position, obs.camera_yaw, obs.camera_pitch)
        ids = sorted(obs.instance_labels)
        try:
            frame = RGBDFrame(
                header=Header(stamp=stamp, frame_id=p['frame_id']), episode=obs.episode, step=obs.step,
                scene=obs.scene, rgb=array_to_image(obs.rgb, 'rgb8', cam_header),
                depth=array_to_image(obs.depth, '32FC1', cam_header), camera_info=info, camera_pose=pose,
                instances=array_to_image(obs.instances, '16UC1', cam_header), instance_ids=ids,
                instance_labels=[obs.instance_labels[i] for i in ids],
                instance_object_ids=[obs.instance_object_ids[i] for i in ids])
        except ConversionError as exc:  # cannot happen with our own arrays; never crash on it
            self.get_logger().error(f'frame not published: {exc}')
            return
        self.pub_frame.publish(frame)
        if self.ep is not None:
            self.ep.frame, self.ep.last_sent = frame, time.monotonic()
        self.pub_rgb.publish(frame.rgb)
        self.pub_depth.publish(frame.depth)
        self.pub_info.publish(info)
        self.pub_pose.publish(PoseStamped(header=Header(stamp=stamp, frame_id=p['frame_id']), pose=pose))
        self.pub_odom.publish(odometry(obs, Header(stamp=stamp, frame_id=p['frame_id']), p['base_frame'],
                                       self.sim.scene.floor_z))
        if self._tf is not None:
            self._tf.sendTransform(transforms(obs, stamp, p, self.sim.scene.floor_z))


# conversions (module level: unit-testable without a node) ---------------------------------------------------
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


def transforms(obs: Observation, stamp: Time, p: dict, floor_z: float) -> list:
    from geometry_msgs.msg import TransformStamped
    base = TransformStamped()
    base.header = Header(stamp=stamp, frame_id=p['frame_id'])
    base.child_frame_id = p['base_frame']
    base.transform.translation.x, base.transform.translation.y = obs.camera_position[0], obs.camera_position[1]
    base.transform.translation.z = float(floor_z)
    base.transform.rotation.z, base.transform.rotation.w = math.sin(obs.camera_yaw / 2), math.cos(obs.camera_yaw / 2)
    cam = TransformStamped()
    cam.header = Header(stamp=stamp, frame_id=p['base_frame'])
    cam.child_frame_id = p['camera_frame']
    cam.transform.translation.z = obs.camera_position[2] - float(floor_z)
    q = quaternion_from_matrix(optical_rotation(0.0, obs.camera_pitch))
    cam.transform.rotation.x, cam.transform.rotation.y, cam.transform.rotation.z, cam.transform.rotation.w = q
    return [base, cam]


def main(args=None) -> int:
    return run_node(SimBridge, 'sim_bridge: invalid parameters', config_errors=(BridgeError,), on_exit=lambda node: node.sim.close(), args=args)


if __name__ == '__main__':
    sys.exit(main())
