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

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from essg_common.cdr import PathWriter
from essg_common.components import Component
from essg_common.config import Config, param
from essg_common.errors import ConfigError, EssgError
from essg_common.node_runner import run_component
from essg_common.parameters import declare_params
from essg_common.qos import COMMANDS, FRAMES, LATCHED, SENSOR
from essg_common.tf import TransformPublisher
from essg_common.throttle import ReasonThrottle
from essg_graph.conversions import ConversionError, array_to_image, graph_to_msg, pose_values, rooms_to_msg
from essg_interfaces.msg import EpisodeStatus, NavAction, RGBDFrame, RoomArray, SceneGraph
from essg_interfaces.srv import ResetEpisode
from essg_sim_bridge.actions import MAX_STEPS, STOP, STOPPED, ActionError, EpisodeRules, action_index
from essg_sim_bridge.backend import Observation, SimConfig
from essg_sim_bridge.errors import EssgSimBridgeError
from essg_sim_bridge.factory import BACKENDS, make_backend
from essg_sim_bridge.messages import base_transform, camera_info, camera_pose, mount_transforms, odometry
from essg_sim_bridge.scenes import scene_split

SILENT_WARNING = 10.0   # s without an action before a warning when resend_timeout is 0 (no resends)


@dataclass(frozen=True)
class BridgeParams(Config):
    """The sim_bridge node's parameters (ros2_ws/params/sim_bridge.yaml)."""

    backend: str = param('embedded', 'simulator backend: embedded (default) or ai2thor (needs the ai2thor package)',
                         choices=BACKENDS)
    scene: str = param('FloorPlan26', 'scene of auto_reset and of reset requests that leave the scene empty')
    random_start: bool = param(True, 'auto_reset: start at a random reachable viewpoint drawn with seed')
    seed: int = param(0, 'auto_reset: seed of the random start')
    start_x: float = param(0.0, 'auto_reset without random_start: start x in map (m), snapped to the grid')
    start_y: float = param(0.0, 'auto_reset without random_start: start y in map (m), snapped to the grid')
    start_snap_distance: float = param(0.5, 'm: a requested start (reset_episode, auto_reset) snaps to the nearest '
                                       'reachable grid cell only within this distance; farther, inside furniture '
                                       'or outside the room, the reset fails', low=0.0)
    start_yaw: float = param(0.0, 'auto_reset without random_start: start heading (rad), snapped to 90 degrees')
    width: int = param(300, 'image width (px)', low=1)
    height: int = param(300, 'image height (px)', low=1)
    fov_deg: float = param(90.0, 'vertical field of view (deg), AI2-THOR convention', low=1.0, high=170.0)
    camera_height: float = param(1.5, 'camera height above the floor (m)', low=0.0, low_exclusive=True)
    camera_pitch_deg: float = param(0.0, 'camera pitch (deg), positive looks down', low=-89.0, high=89.0)
    agent_radius: float = param(0.2, 'agent radius for collisions (m)', low=0.0, low_exclusive=True)
    max_steps: int = param(40, 'actions per episode; the last one ends it with MAX_STEPS', low=1)
    resend_timeout: float = param(2.0, 'resend the current frame after this many seconds without an action; '
                                  '0 disables', low=0.0)
    first_resend_timeout: float = param(0.5, "an episode's first frame: its first resend comes after this many "
                                        's when shorter than resend_timeout (a node that has just started may not '
                                        'be matched yet and lose it); 0: as resend_timeout', low=0.0)
    step_period: float = param(0.1, 'sim time per step (s): the /clock advances by this with every frame',
                               low=0.0, low_exclusive=True)
    auto_reset: bool = param(False, 'start an episode once a subscriber to essg/frame is matched')
    publish_clock: bool = param(True, 'publish /clock (sim time = frames x step_period)')
    frame_id: str = param('map', 'world frame of poses and the frame header')
    camera_frame: str = param('camera_optical', 'optical frame id of the images and camera info')
    camera_link_frame: str = param('camera_link', 'body-convention camera frame (x forward, z up) on /tf_static, '
                                   'between base_frame and camera_frame')
    base_frame: str = param('base_link', 'child frame of the odometry (map -> base_frame on /tf)')
    render_threads: int = param(0, 'ray-casting threads (0: all cores)', low=0)

    def check(self) -> None:
        """The embedded backend knows its scenes: an unknown ``scene`` is a bad parameter, not a later error."""
        if self.backend == 'embedded':
            try:
                scene_split(self.scene)
            except EssgError as exc:
                raise ConfigError(f'parameter scene={self.scene!r}: {exc}') from None

    def sim_config(self) -> SimConfig:
        """The simulator settings these parameters ask for."""
        return SimConfig(width=self.width, height=self.height, fov_deg=self.fov_deg,
                         camera_height=self.camera_height, camera_pitch_deg=self.camera_pitch_deg,
                         agent_radius=self.agent_radius, render_threads=self.render_threads)


class BridgeError(EssgSimBridgeError):
    """A parameter or request the bridge cannot use."""


@dataclass
class _Episode:
    episode: int
    step: int
    scene: str
    running: bool
    frame: RGBDFrame | None = None
    last_sent: float = 0.0
    first_sent: float = 0.0      # when the current step's frame went out first (monotonic)


class SimBridge(Node):
    """Publishes the simulator's frames and ground truth; steps the agent on NavAction."""

    def __init__(self, **kwargs):
        super().__init__('sim_bridge', **kwargs)
        p = self.params = declare_params(self, BridgeParams)
        self.rules = EpisodeRules(p.max_steps)
        self.sim = make_backend(p.backend, p.sim_config())
        self.ep: _Episode | None = None
        self._ticks = 0          # frames published since start: sim time = ticks x step_period
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

        self.pub_frame = self.create_publisher(RGBDFrame, 'essg/frame', FRAMES)
        self.pub_rgb = self.create_publisher(Image, 'camera/color/image_raw', SENSOR)
        self.pub_depth = self.create_publisher(Image, 'camera/depth/image_raw', SENSOR)
        self.pub_info = self.create_publisher(CameraInfo, 'camera/color/camera_info', SENSOR)
        self.pub_pose = self.create_publisher(PoseStamped, 'camera/pose', SENSOR)
        self.pub_odom = self.create_publisher(Odometry, 'odom', SENSOR)
        self.pub_path = self.create_publisher(Path, 'essg/trajectory', LATCHED)   # the episode's camera poses
        self.path = PathWriter(p.frame_id)
        self.pub_clock = self.create_publisher(ClockMsg, '/clock', 10) if p.publish_clock else None
        self.pub_status = self.create_publisher(EpisodeStatus, 'essg/episode', LATCHED)
        self.pub_truth = self.create_publisher(SceneGraph, 'essg/ground_truth', LATCHED)
        self.pub_rooms = self.create_publisher(RoomArray, 'essg/rooms', LATCHED)   # a house's floor plan
        self._action_sub = self.create_subscription(NavAction, 'essg/action', self.on_action, COMMANDS)
        self.create_service(ResetEpisode, 'essg/reset_episode', self.on_reset)
        self._tf = TransformPublisher(self)
        self._tf.send_static(mount_transforms(Time(), p.base_frame, p.camera_link_frame, p.camera_frame,
                                              p.camera_height, math.radians(p.camera_pitch_deg)))
        period = min(0.25, p.resend_timeout / 4) if p.resend_timeout > 0 else 0.25
        if p.first_resend_timeout > 0:
            period = min(period, p.first_resend_timeout / 4)
        self.create_timer(period, self._tick, clock=self._steady)
        self._throttle = ReasonThrottle(10.0)
        self._auto_pending = p.auto_reset
        self._preload_timer = self.create_timer(0.01, self._preload, clock=self._steady)
        self.get_logger().info(f'sim_bridge ready: backend {p.backend}, {p.width}x{p.height}, '
                               f'fov {p.fov_deg} deg, max_steps {p.max_steps}')

    # set-up --------------------------------------------------------------------------------------------
    def _preload(self) -> None:
        """Load the default scene once the node is up, so the first reset does not pay for it."""
        self._preload_timer.cancel()
        try:
            self.sim.load(self.params.scene)
        except EssgError as exc:
            self.get_logger().error(f'parameter scene: {exc}')

    # time --------------------------------------------------------------------------------------------------
    def _stamp(self) -> Time:
        ns = int(round(self._ticks * self.params.step_period * 1e9))
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def _advance_clock(self) -> Time:
        self._ticks += 1
        stamp = self._stamp()
        if self.pub_clock is not None:
            self.pub_clock.publish(ClockMsg(clock=stamp))
        return stamp

    # reset ---------------------------------------------------------------------------------------------------
    def on_reset(self, request: ResetEpisode.Request, response: ResetEpisode.Response):
        """Serve essg/reset_episode: start an episode in the requested scene and publish its first frame.

        The request is checked in full first (scene, start pose): a request that fails leaves a running
        episode running, as it was (its status is not touched); without one, FAILED is published.
        """
        scene = request.scene or (self.ep.scene if self.ep else self.params.scene)
        try:
            obs = self._start(scene, bool(request.random_start), int(request.seed),
                              (request.start_x, request.start_y, request.start_yaw))
        except EssgError as exc:
            ep = self.ep
            if ep is not None and ep.running:
                self.get_logger().error(f'reset_episode failed: {exc}; episode {ep.episode} (step {ep.step}) '
                                        'goes on')
            else:
                self.get_logger().error(f'reset_episode failed: {exc}')
                self._publish_status(EpisodeStatus.FAILED, message=str(exc), scene=scene)
            response.success, response.message = False, str(exc)
            return response
        x, y, yaw = self.sim.viewpoint_pose(obs.viewpoint)
        response.success, response.message = True, f'episode {obs.episode} in {scene} at {tuple(obs.viewpoint)}'
        response.episode, response.start_x, response.start_y, response.start_yaw = obs.episode, x, y, yaw
        return response

    def _start(self, scene: str, random_start: bool, seed: int, pose) -> Observation:
        """Validate the request (the scene loads, the start is reachable), then end the old episode and start."""
        running = self.ep.scene if self.ep is not None and self.ep.running else None
        try:
            self.sim.load(scene)
            start = None
            if not random_start:
                if not all(math.isfinite(v) for v in pose):
                    raise BridgeError(f'start pose {tuple(pose)} is not finite')
                start = self.sim.snap_start(*pose, self.params.start_snap_distance)
            obs = self.sim.reset(scene, start=start, seed=seed)
        except EssgError:
            if running is not None and running != scene:
                self.sim.load(running)   # the running episode goes on in its own scene (its agent is untouched)
            raise
        if self.ep is not None:
            self.ep.running = False
        self.ep = _Episode(episode=obs.episode, step=0, scene=scene, running=True)
        stamp = self._advance_clock()
        truth = self.sim.ground_truth()
        truth.episode = obs.episode
        header = Header(stamp=stamp, frame_id=self.params.frame_id)
        self.pub_truth.publish(graph_to_msg(truth, header=header))
        self.pub_rooms.publish(rooms_to_msg(self.sim.scene.rooms, scene, self.sim.scene.floor_z, header))
        self._publish_status(EpisodeStatus.RUNNING, message=f'started at {tuple(obs.viewpoint)}')
        self._publish_frame(obs, stamp)
        self.get_logger().info(f'episode {obs.episode}: {scene}, start {tuple(obs.viewpoint)}, '
                               f'{len(truth.nodes)} objects, {len(truth.edges)} relations')
        return obs

    # actions ---------------------------------------------------------------------------------------------------
    def on_action(self, msg: NavAction) -> None:
        """Handle an essg/action message: step the running episode and publish the status and the next frame."""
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
        outcome = self.rules.outcome(index, obs.step if index != STOP else ep.step)
        if outcome == STOPPED:
            ep.running = False
            self._publish_status(EpisodeStatus.STOPPED, message=f'stopped at {tuple(obs.viewpoint)}')
            self.get_logger().info(f'episode {ep.episode}: stopped after {ep.step} steps')
            return
        ep.step = obs.step
        stamp = self._advance_clock()
        if outcome == MAX_STEPS:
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
                self._start(p.scene, p.random_start, p.seed, (p.start_x, p.start_y, p.start_yaw))
            except EssgError as exc:
                self.get_logger().error(f'auto_reset failed: {exc}')
                self._publish_status(EpisodeStatus.FAILED, message=str(exc), scene=p.scene)
            return
        ep, timeout = self.ep, self.params.resend_timeout
        if ep is None or not ep.running or ep.frame is None:
            return
        now = time.monotonic()
        if timeout <= 0:
            if now - ep.first_sent >= SILENT_WARNING:
                self._warn_silent(ep, now, 'resend_timeout is 0: not sending it again')
            return
        first = self.params.first_resend_timeout
        if ep.step == 0 and ep.last_sent == ep.first_sent and 0 < first < timeout and now - ep.last_sent >= first:
            self.get_logger().info(f'no action for the first frame of episode {ep.episode} after {first:.1f} s: '
                                   'sending it again (first_resend_timeout)')
        elif now - ep.last_sent >= timeout:
            self._warn_silent(ep, now, 'sending the frame again')
        else:
            return
        self.pub_frame.publish(ep.frame)
        ep.last_sent = now

    def _warn_silent(self, ep: _Episode, now: float, what: str) -> None:
        """WARN (at most every 10 s, with a count): no action has come for the current frame, and since when."""
        writers = self._action_sub.get_publisher_count()
        who = 'no publisher on it: is the policy running?' if not writers else f'{writers} publisher(s) on it'
        line = self._throttle('no_action', f'no action on essg/action for episode {ep.episode} step {ep.step} '
                              f'since its frame went out {now - ep.first_sent:.1f} s ago ({who}); {what}')
        if line is not None:
            self.get_logger().warning(line)

    # messages ---------------------------------------------------------------------------------------------------
    def _publish_status(self, state: int, *, blocked: bool = False, message: str = '', scene: str | None = None):
        ep = self.ep
        msg = EpisodeStatus(header=Header(stamp=self._stamp(), frame_id=self.params.frame_id),
                            episode=ep.episode if ep else 0, step=ep.step if ep else 0,
                            scene=scene if scene is not None else (ep.scene if ep else ''), state=state,
                            last_move_blocked=bool(blocked), message=message)
        self.pub_status.publish(msg)

    def _publish_frame(self, obs: Observation, stamp: Time) -> None:
        p = self.params
        cam_header = Header(stamp=stamp, frame_id=p.camera_frame)
        info = camera_info(obs.K, obs.rgb.shape[1], obs.rgb.shape[0], cam_header)
        pose = camera_pose(obs.camera_position, obs.camera_yaw, obs.camera_pitch)
        ids = sorted(obs.instance_labels)
        try:
            frame = RGBDFrame(
                header=Header(stamp=stamp, frame_id=p.frame_id), episode=obs.episode, step=obs.step,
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
            self.ep.first_sent = self.ep.last_sent
        self.pub_rgb.publish(frame.rgb)
        self.pub_depth.publish(frame.depth)
        self.pub_info.publish(info)
        stamped = PoseStamped(header=Header(stamp=stamp, frame_id=p.frame_id), pose=pose)
        self.pub_pose.publish(stamped)
        if obs.step == 0:
            self.path = PathWriter(p.frame_id)
        self.path.append(stamp, p.frame_id, pose_values(pose))
        self.pub_path.publish(self.path.to_cdr(stamp))
        self.pub_odom.publish(odometry(obs, Header(stamp=stamp, frame_id=p.frame_id), p.base_frame,
                                       self.sim.scene.floor_z))
        self._tf.send([base_transform(obs, stamp, p.frame_id, p.base_frame, self.sim.scene.floor_z)])


COMPONENT = Component(SimBridge,
                      'sim_bridge: invalid parameters',
                      config_errors=(EssgError,),
                      on_exit=lambda node: node.sim.close())


def main(args=None) -> int:
    """Run the sim_bridge node until shutdown; return the process exit status."""
    return run_component(COMPONENT, args)


if __name__ == '__main__':
    sys.exit(main())
