"""The policy node: frame, local and global graph of a step in; the next action (and goal) out.

Lock-step mode (simulation): the node acts once per (episode, step), when the RGBDFrame, the
LSSG and the GSSG of that step have all arrived, and publishes a NavAction of that step.
Free-running mode (robot): it acts on every new global graph with the latest frame and local
graph, and publishes the next viewpoint as a PoseStamped goal for a navigation stack, the
discrete action for robots that take them, and the stop decision (latched std_msgs/Bool).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from essg_graph.conversions import ConversionError, msg_to_graph
from essg_graph.node_runner import run_node
from essg_perception.frame import FrameError, frame_from_msg
from essg_sim_bridge.actions import decode_action, world_offset
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool

from essg_interfaces.msg import NavAction, RGBDFrame, SceneGraph
from essg_policy.models import START_ACTION
from essg_policy.policies import (
    DEFAULT_RULES,
    STOP,
    ActingRules,
    LearnedPolicy,
    Policy,
    PolicyError,
    PolicyObservation,
    move_was_blocked,
)
from essg_policy.scan import depth_to_scan

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
PARAMS = {
    'policy': ('ours', 'ours (the trained LSSG+GSSG model), random, frontier, a variant name, or a checkpoint path'),
    'models_dir': ('', 'directory of the trained checkpoints; empty: share/essg_policy/models'),
    'encoder': ('', 'visual encoder weights; empty: <models_dir>/encoder.pt'),
    'mode': ('lockstep', 'lockstep (simulation: one action per step) or free (robot: act on each new graph)'),
    'max_steps': (40, 'the episode budget: the action of this step is a stop'),
    'seed': (0, 'seed of the random policy (plus the episode number)'),
    'grid': (0.25, 'the move step (m), for the goal pose'),
    'sample': (False, 'sample the learned policy instead of taking its most likely action'),
    'min_steps': (DEFAULT_RULES.min_steps, 'learned policies: a stop before this step is not taken (0: plain argmax)'),
    'avoid_blocked': (DEFAULT_RULES.avoid_blocked,
                      'learned policies: after a move that did not move the camera, not the same action again'),
}


def default_models_dir() -> Path:
    from ament_index_python.packages import (
        PackageNotFoundError,
        get_package_share_directory,
    )
    try:
        return Path(get_package_share_directory('essg_policy')) / 'models'
    except PackageNotFoundError:
        return Path(__file__).resolve().parents[1] / 'models'


def load_named_policy(name: str, models: Path, sample: bool = False, rules: ActingRules = DEFAULT_RULES) -> Policy:
    from essg_policy.evaluation import make_policy
    policy = make_policy(name, models, rules)
    if isinstance(policy, LearnedPolicy):
        policy.sample = sample
    return policy


class PolicyNode(Node):
    def __init__(self):
        super().__init__('policy')
        from rcl_interfaces.msg import ParameterDescriptor
        for name, (default, text) in PARAMS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        p = {name: self.get_parameter(name).value for name in PARAMS}
        models = Path(p['models_dir']) if p['models_dir'] else default_models_dir()
        rules = ActingRules(int(p['min_steps']), bool(p['avoid_blocked']))
        self.policy = load_named_policy(p['policy'], models, p['sample'], rules)
        self.encoder = None
        if isinstance(self.policy, LearnedPolicy):
            from essg_policy.encoder import load_encoder
            self.encoder = load_encoder(Path(p['encoder']) if p['encoder'] else models / 'encoder.pt')
        self.mode, self.max_steps, self.seed, self.grid = p['mode'], int(p['max_steps']), int(p['seed']), float(p['grid'])
        if self.mode not in ('lockstep', 'free'):
            raise PolicyError(f'mode must be lockstep or free, got {self.mode!r}')
        self.action_pub = self.create_publisher(NavAction, 'essg/action', 5)
        self.goal_pub = self.create_publisher(PoseStamped, 'essg/goal', 1)
        self.stop_pub = self.create_publisher(Bool, 'essg/stop', LATCHED)
        self.create_subscription(RGBDFrame, 'essg/frame', self.on_frame, 5)
        self.create_subscription(SceneGraph, 'essg/local_graph', self.on_local, 10)
        self.create_subscription(SceneGraph, 'essg/global_graph', self.on_global, LATCHED)
        self.frames: dict[tuple[int, int], RGBDFrame] = {}
        self.locals: dict[tuple[int, int], SceneGraph] = {}
        self.globals: dict[tuple[int, int], SceneGraph] = {}
        self.episode: int | None = None
        self.acted: set[tuple[int, int]] = set()
        self.last_action = START_ACTION
        self.last_position: np.ndarray | None = None   # camera position when last_action was chosen
        self.get_logger().info(f'policy up: {self.policy.name} ({self.mode})')

    # inputs -------------------------------------------------------------------------------------
    def on_frame(self, msg: RGBDFrame) -> None:
        self._keep(self.frames, msg)

    def on_local(self, msg: SceneGraph) -> None:
        self._keep(self.locals, msg)

    def on_global(self, msg: SceneGraph) -> None:
        self._keep(self.globals, msg)

    def _keep(self, store: dict, msg) -> None:
        key = (int(msg.episode), int(msg.step))
        store[key] = msg
        for old in sorted(store)[:-8]:   # a few steps of history are enough
            del store[old]
        self._maybe_act(key)

    def _maybe_act(self, key) -> None:
        if self.mode == 'free':
            if key in self.globals and self.frames and self.locals:
                self._act(max(self.frames), max(self.locals), key)
            return
        if key in self.acted or not (key in self.frames and key in self.locals and key in self.globals):
            return
        self._act(key, key, key)

    # acting -------------------------------------------------------------------------------------
    def _act(self, frame_key, local_key, global_key) -> None:
        episode, step = global_key
        if episode != self.episode:
            self.episode, self.last_action, self.last_position = episode, START_ACTION, None
            self.policy.reset(self.seed + episode)
            self.acted = {k for k in self.acted if k[0] == episode}
            self.stop_pub.publish(Bool(data=False))
        self.acted.add(global_key)
        frame_msg = self.frames[frame_key]
        try:
            obs = self.observation(frame_msg, self.locals[local_key], self.globals[global_key], step)
            action = STOP if step >= self.max_steps else self.policy.act(obs)
        except (FrameError, ConversionError, PolicyError) as exc:
            self.get_logger().error(f'cannot act on step {step} of episode {episode}: {exc}')
            return
        move, rotate = decode_action(action)
        out = NavAction(episode=episode, step=step, move=move, rotate=rotate, stop=action == STOP,
                        policy=self.policy.name)
        out.header.stamp = self.get_clock().now().to_msg()
        out.header.frame_id = frame_msg.header.frame_id or 'map'
        self.action_pub.publish(out)
        self.goal_pub.publish(self.goal(out, obs))
        if action == STOP:
            self.stop_pub.publish(Bool(data=True))
        self.last_action, self.last_position = action, np.asarray(obs.position, float)

    def observation(self, frame_msg, local_msg, global_msg, step: int) -> PolicyObservation:
        frame = frame_from_msg(frame_msg)
        feature = None
        if self.encoder is not None:
            from essg_policy.encoder import encode, thumbnail_frame
            feature = encode(self.encoder, thumbnail_frame(frame.rgb))[0].astype(np.float32)
        scan = depth_to_scan(frame.depth, frame.K, frame.rotation, float(frame.position[2]))
        return PolicyObservation(step=step, position=tuple(frame.position), yaw=frame.yaw, feature=feature,
                                 local_graph=msg_to_graph(local_msg), global_graph=msg_to_graph(global_msg),
                                 scan=scan, K=frame.K, width=frame.depth.shape[1],
                                 last_action=self.last_action,
                                 blocked=move_was_blocked(self.last_action, self.last_position, frame.position,
                                                          self.grid))

    def goal(self, action: NavAction, obs: PolicyObservation) -> PoseStamped:
        """The base pose (on the floor, x forward, map frame) the action leads to: a planner's goal."""
        heading = int(round(obs.yaw / (math.pi / 2))) % 4
        dx, dy = world_offset(action.move, heading)
        yaw = obs.yaw + action.rotate * math.pi / 2
        goal = PoseStamped()
        goal.header = action.header
        goal.pose.position.x = obs.position[0] + dx * self.grid
        goal.pose.position.y = obs.position[1] + dy * self.grid
        goal.pose.orientation.z, goal.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        return goal


def main(args=None) -> int:
    return run_node(PolicyNode, 'policy', config_errors=(PolicyError, OSError), args=args)


if __name__ == '__main__':
    sys.exit(main())
