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
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Bool

from essg_common.components import Component
from essg_common.compute import limit_compute_threads
from essg_common.config import Config, param
from essg_common.errors import ConfigError, EssgError
from essg_common.node_runner import run_component
from essg_common.parameters import declare_params
from essg_common.qos import COMMANDS, FRAMES, LATCHED, UPDATES
from essg_common.share import package_root, share_dir
from essg_common.throttle import ReasonThrottle
from essg_graph.conversions import graph_from_cdr, graph_key_from_cdr
from essg_graph.scene_graph import SceneGraph as GraphData
from essg_interfaces.msg import EpisodeStatus, NavAction, RGBDFrame, SceneGraph
from essg_perception.frame import frame_from_msg
from essg_policy.inference import load_inference_encoder
from essg_policy.observation import START_ACTION, PolicyObservation, frame_observation, thumbnail
from essg_policy.policies import DEFAULT_RULES, STOP, ActingRules, LearnedPolicy, Policy, make_policy
from essg_sim_bridge.actions import EpisodeRules, decode_action, world_offset


@dataclass(frozen=True)
class PolicyParams(Config):
    """The policy node's parameters (ros2_ws/params/policy.yaml, robot/policy.yaml)."""

    policy: str = param('ours', 'ours (the trained LSSG+GSSG model), random, frontier (frontier:N: targets with N '
                        'frontier cells around; frontier:0 the nearest frontier), a variant name, or a checkpoint '
                        'path')
    models_dir: str = param('', 'directory of the trained checkpoints; empty: share/essg_policy/models')
    encoder: str = param('', 'visual encoder weights; empty: <models_dir>/encoder.pt')
    mode: str = param('lockstep', 'lockstep (simulation: one action per step) or free (robot: act on each new '
                      'graph)', choices=('lockstep', 'free'))
    max_steps: int = param(40, 'the episode budget: the action of this step is a stop', low=1)
    seed: int = param(0, 'seed of the random policy (plus the episode number)')
    grid: float = param(0.25, 'the move step (m), for the goal pose', low=0.0, low_exclusive=True)
    sample: bool = param(False, 'sample the learned policy instead of taking its most likely action')
    min_steps: int = param(DEFAULT_RULES.min_steps, 'learned policies: a stop before this step is not taken '
                           '(0: plain argmax)', low=0)
    avoid_blocked: bool = param(DEFAULT_RULES.avoid_blocked, 'learned policies: after a move the simulator '
                                'reports as blocked (essg/episode), not the same action again')
    frontier_handover: int = param(DEFAULT_RULES.handover, 'learned policies: after this many steps without progress '
                                   '(no new node, little newly seen space) the frontier explorer drives until the '
                                   'graph gains a node (0: never; docs/policy.md, "Frontier hand-over")', low=0)
    frontier_handover_gain: int = param(DEFAULT_RULES.handover_gain, "the hand-over's target: the nearest frontier "
                                        'with this many frontier occupancy cells within 1 m (0: the nearest '
                                        'frontier)', low=0)
    frontier_handover_drive: int = param(DEFAULT_RULES.handover_drive, 'the hand-over hands back after this many '
                                         'steps at most', low=1)
    frontier_hold_stop: int = param(DEFAULT_RULES.hold_stop, 'with the hand-over: a stop is not taken while a '
                                    'frontier with this many frontier cells within 1 m is reachable; the explorer '
                                    'drives (0: a stop is always taken)', low=0)
    input_timeout: float = param(5.0, "s: warn (at most every 10 s per kind) when a step's inputs stay incomplete "
                                 'this long, naming the missing topics, or when no frame follows an action; '
                                 '0: never', low=0.0)
    compute_threads: int = param(1, 'torch, OpenCV and BLAS threads of this node (0: their default, one per core); 1: '
                                 'the nodes share the cores, and a second thread spin-waits for more CPU than it '
                                 'saves (essg_common.compute)', low=0)


@dataclass(frozen=True)
class RawGraph:
    """A SceneGraph message as its serialised bytes, with the (episode, step) read from them."""

    episode: int
    step: int
    data: bytes


def default_models_dir() -> Path:
    """share/essg_policy/models (or the source tree's models/)."""
    return share_dir('essg_policy', package_root(__file__)) / 'models'


def load_named_policy(name: str, models: Path, sample: bool = False, rules: ActingRules = DEFAULT_RULES) -> Policy:
    """A policy by name (essg_policy.policies.make_policy); a learned one acts greedily unless ``sample``."""
    policy = make_policy(name, models, rules)
    if isinstance(policy, LearnedPolicy):
        policy.sample = sample
    return policy


class PolicyNode(Node):
    """Frame, local and global graph of a step in; the next action, goal and stop decision out."""

    def __init__(self, **node_kwargs):
        super().__init__('policy', **node_kwargs)
        p = self.params = declare_params(self, PolicyParams)
        limit_compute_threads(p.compute_threads)
        models = Path(p.models_dir) if p.models_dir else default_models_dir()
        # a checkpoint is a user's file: whatever is wrong with it (torch's unpickler raises any of several
        # types on garbage) is a bad parameter, named, with exit code 2, not a traceback
        try:
            rules = ActingRules(p.min_steps, p.avoid_blocked, handover=p.frontier_handover,
                                handover_gain=p.frontier_handover_gain, hold_stop=p.frontier_hold_stop,
                                handover_drive=p.frontier_handover_drive)
            self.policy = load_named_policy(p.policy, models, p.sample, rules)
        except Exception as exc:   # see above
            raise ConfigError(f'parameter policy={p.policy!r} (models_dir={str(models)!r}): cannot load it: '
                              f'{exc}') from None
        self.encoder = None
        if isinstance(self.policy, LearnedPolicy):
            encoder = Path(p.encoder) if p.encoder else models / 'encoder.pt'
            try:
                self.encoder = load_inference_encoder(encoder, threads=p.compute_threads)
            except Exception as exc:   # see above
                raise ConfigError(f'parameter encoder={p.encoder!r}: cannot load {encoder}: {exc}') from None
        self.rules = EpisodeRules(p.max_steps)
        self.mode, self.seed, self.grid = p.mode, p.seed, p.grid
        self.action_pub = self.create_publisher(NavAction, 'essg/action', COMMANDS)
        self.goal_pub = self.create_publisher(PoseStamped, 'essg/goal', 1)
        self.stop_pub = self.create_publisher(Bool, 'essg/stop', LATCHED)
        self.create_subscription(RGBDFrame, 'essg/frame', self.on_frame, FRAMES)
        # raw: the graphs are read from their bytes (graph_from_cdr), not built as rclpy messages (a room's global
        # graph: ~750 of them, ~11 ms; a local graph's points and view are not read at all)
        self.create_subscription(SceneGraph, 'essg/local_graph', self.on_local, UPDATES, raw=True)
        self.create_subscription(SceneGraph, 'essg/global_graph', self.on_global, LATCHED, raw=True)
        self.create_subscription(EpisodeStatus, 'essg/episode', self.on_status, LATCHED)
        self.frames: dict[tuple[int, int], RGBDFrame] = {}
        self.locals: dict[tuple[int, int], RawGraph] = {}
        self.globals: dict[tuple[int, int], RawGraph] = {}
        self.statuses: dict[tuple[int, int], EpisodeStatus] = {}
        self.episode: int | None = None
        self.acted: set[tuple[int, int]] = set()
        self.last_action = START_ACTION
        # silent inputs: when each topic last delivered, when each step's first input came, what is awaited
        self._heard: dict[str, float] = {}
        self._first_input: dict[tuple[int, int], float] = {}
        self._awaiting: tuple[tuple[int, int], float] | None = None   # (next key, since) after a move
        self._throttle = ReasonThrottle(10.0)
        self.input_timeout = p.input_timeout
        if p.input_timeout > 0:
            self.create_timer(min(1.0, p.input_timeout / 2), self._check_inputs,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'policy up: {self.policy.name} ({self.mode})')

    # inputs -------------------------------------------------------------------------------------
    def on_frame(self, msg: RGBDFrame) -> None:
        """Handle an essg/frame message: keep it and act when the step's inputs are complete."""
        self._keep(self.frames, msg, 'essg/frame')

    def on_local(self, msg: bytes) -> None:
        """Handle an essg/local_graph message (its bytes): keep it and act when the step's inputs are complete."""
        self._keep_raw(self.locals, msg, 'essg/local_graph')

    def on_global(self, msg: bytes) -> None:
        """Handle an essg/global_graph message (its bytes): keep it and act when the step's inputs are complete."""
        self._keep_raw(self.globals, msg, 'essg/global_graph')

    def _keep_raw(self, store: dict, msg: bytes, topic: str) -> None:
        try:
            episode, step = graph_key_from_cdr(msg)
        except EssgError as exc:
            line = self._throttle(f'malformed:{topic}:key', f'dropped an {topic} message: {exc}')
            if line is not None:
                self.get_logger().error(line)
            return
        self._keep(store, RawGraph(episode, step, msg), topic)

    def on_status(self, msg: EpisodeStatus) -> None:
        """The simulator's status of a step: whether the move that led to it was blocked."""
        self._keep(self.statuses, msg, 'essg/episode')

    def _keep(self, store: dict, msg, topic: str) -> None:
        key = (int(msg.episode), int(msg.step))
        now = time.monotonic()
        self._heard[topic] = now
        self._first_input.setdefault(key, now)
        for old in sorted(self._first_input)[:-16]:
            del self._first_input[old]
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
        if self.statuses and key not in self.statuses and key[1] > 0:
            return   # a simulator reports each step's status (blocked or not): act once it is here
        self._act(key, key, key)

    # silent inputs ------------------------------------------------------------------------------
    def _missing(self, key: tuple[int, int]) -> list[str]:
        """The inputs of a lock-step key that have not come (the status only from a simulator that sends it)."""
        out = [topic for topic, store in (('essg/frame', self.frames), ('essg/local_graph', self.locals),
                                          ('essg/global_graph', self.globals)) if key not in store]
        if self.statuses and key not in self.statuses and key[1] > 0:
            out.append('essg/episode')
        return out

    def _heard_from(self, topic: str, now: float) -> str:
        last = self._heard.get(topic)
        return f'{topic}: nothing yet' if last is None else f'{topic}: last message {now - last:.1f} s ago'

    def _check_inputs(self) -> None:
        """WARN, naming what is missing and since when, when the inputs of a step stay incomplete (lock-step),
        no frame follows an action, or (free mode) frames come but no graph does."""
        now, timeout = time.monotonic(), self.input_timeout
        if self.mode == 'free':
            if self.frames and now - self._heard.get('essg/frame', 0.0) < timeout:
                for topic in ('essg/local_graph', 'essg/global_graph'):
                    if now - self._heard.get(topic, -math.inf) >= timeout:
                        self._warn(f'silent:{topic}', f'frames arrive but {self._heard_from(topic, now)}; no action '
                                   'without it')
            return
        if self._awaiting is not None:
            key, since = self._awaiting
            if key in self.frames or key in self.acted:
                self._awaiting = None
            elif now - since >= timeout:
                writers = self.count_publishers(self.resolve_topic_name('essg/frame'))
                self._warn('no_frame', f'no frame of episode {key[0]} step {key[1]} on essg/frame {now - since:.1f} s '
                           f'after the action of step {key[1] - 1} ({self._heard_from("essg/frame", now)}; '
                           f'{writers} publisher(s) on it)')
        done = max(self.acted, default=(-1, -1))
        pending = [k for k in self._first_input if k > done and k not in self.acted]
        if not pending:
            return
        key = max(pending)
        missing = self._missing(key)
        age = now - self._first_input[key]
        if missing and age >= timeout:
            heard = '; '.join(self._heard_from(t, now) for t in missing)
            self._warn('missing:' + ','.join(missing), f'episode {key[0]} step {key[1]}: waiting {age:.1f} s for '
                       f'{", ".join(missing)} ({heard}); no action until they come')

    def _warn(self, reason: str, text: str) -> None:
        line = self._throttle(reason, text)
        if line is not None:
            self.get_logger().warning(line)

    # acting -------------------------------------------------------------------------------------
    def _act(self, frame_key, local_key, global_key) -> None:
        episode, step = global_key
        if episode != self.episode:
            self.episode, self.last_action = episode, START_ACTION
            self.policy.reset(self.seed + episode)
            self.acted = {k for k in self.acted if k[0] == episode}
            self.stop_pub.publish(Bool(data=False))
        self.acted.add(global_key)
        frame_msg = self.frames[frame_key]
        handovers = self._handovers()
        try:
            obs = self.observation(frame_msg, self.locals[local_key], self.globals[global_key], step)
            action = STOP if self.rules.budget_spent(step) else self.policy.act(obs)
        except EssgError as exc:
            self.get_logger().error(f'cannot act on step {step} of episode {episode}: {exc}')
            return
        if self._handovers() > handovers:
            self.get_logger().info(f'episode {episode} step {step}: {self.policy.rules.handover} steps without '
                                   'progress, the frontier explorer drives until the graph gains a node')
        move, rotate = decode_action(action)
        out = NavAction(episode=episode, step=step, move=move, rotate=rotate, stop=action == STOP,
                        policy=self.policy.name)
        out.header.stamp = self.get_clock().now().to_msg()
        out.header.frame_id = frame_msg.header.frame_id or 'map'
        self.action_pub.publish(out)
        self.goal_pub.publish(self.goal(out, obs))
        if action == STOP:
            self.stop_pub.publish(Bool(data=True))
        elif self.mode == 'lockstep':
            self._awaiting = ((episode, step + 1), time.monotonic())
        self.last_action = action

    def _handovers(self) -> int:
        """The frontier hand-overs of a learned policy's episode so far (0 without the rule)."""
        handover = getattr(self.policy, 'handover', None)
        return handover.handovers if handover is not None else 0

    def observation(self, frame_msg: RGBDFrame, local_msg: RawGraph, global_msg: RawGraph,
                    step: int) -> PolicyObservation:
        """The policy's observation of a step, from its three messages (and its status, when one came)."""
        frame = frame_from_msg(frame_msg)
        feature = None
        if self.encoder is not None:
            feature = self.encoder.encode(thumbnail(frame.rgb)[None])[0].astype(np.float32)   # as the cache
        status = self.statuses.get((int(global_msg.episode), step))
        local = self._graph_or_empty(local_msg, 'essg/local_graph', step)
        global_graph = self._graph_or_empty(global_msg, 'essg/global_graph', step)
        return frame_observation(frame, local, global_graph, step, feature=feature, last_action=self.last_action,
                                 blocked=bool(status and status.last_move_blocked), with_scan=self.policy.uses_scan)

    def _graph_or_empty(self, msg: RawGraph, topic: str, step: int) -> GraphData:
        """The graph of a message, or an empty one when it is malformed (logged once per reason): the step
        is still acted on, so a bad graph costs the policy one step's view, never the lock-step."""
        try:
            return graph_from_cdr(msg.data)
        except EssgError as exc:
            line = self._throttle(f'malformed:{topic}', f'malformed {topic} at step {step} of episode '
                                  f'{msg.episode}, acting on an empty graph instead: {exc}')
            if line is not None:
                self.get_logger().error(line)
            return GraphData(episode=int(msg.episode), step=int(msg.step))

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


COMPONENT = Component(PolicyNode, 'policy', config_errors=(EssgError, OSError))


def main(args=None) -> int:
    """Run the policy node until shutdown; return the process exit status."""
    return run_component(COMPONENT, args)


if __name__ == '__main__':
    sys.exit(main())
