"""The recorder node: the graph's topics (all, or a list), raw, into a rosbag2 bag with MCAP storage.

    recorder --ros-args --params-file ros2_ws/params/recorder.yaml -p bag_name:=episode_01

Subscribes with ``raw=True`` (the serialized bytes are stored as received, never decoded)
and re-scans the graph every ``discovery_period`` seconds like ``ros2 bag record -a``.
QoS follows the publishers (see recording.choose_qos), so best-effort sensor topics and
latched topics published before the recorder started are recorded too. Callbacks only
count and enqueue; a writer thread writes. The bag's timestamps are receive times on the
node clock (sim time under ``use_sim_time``), as rosbag2 does; header stamps stay inside
the messages. SIGINT and SIGTERM (and SIGHUP) stop it cleanly: everything received is
written, the MCAP summary/footer and metadata.yaml are finished and the counts per topic
are logged and written to ``<bag>/recording_stats.yaml``; ``~/stats`` (std_srvs/Trigger)
answers the same counts as JSON while recording.
"""
from __future__ import annotations

import json
import os
import signal
import sys
from dataclasses import dataclass
from datetime import datetime
from functools import partial
from pathlib import Path

import rclpy
import yaml
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from essg_bringup.bags import BagError, message_class
from essg_bringup.errors import EssgBringupError
from essg_bringup.recording import (
    DEFAULT_EXCLUDE,
    BagRecorder,
    EndpointQos,
    RecordingError,
    TopicSelection,
    absolute_topic,
    choose_qos,
    parse_qos_override,
)
from essg_common.config import Config, param
from essg_common.errors import ConfigError, EssgError
from essg_common.executors import make_executor
from essg_common.node_runner import TEARDOWN_TIMEOUT, exit_now, tear_down
from essg_common.parameters import declare_params


class RecorderNodeError(EssgBringupError):
    """The recorder cannot start: bag exists, bad parameter, unreadable QoS override file."""


@dataclass(frozen=True)
class RecorderParams(Config):
    """The recorder node's parameters (ros2_ws/params/recorder.yaml)."""

    output_dir: str = param('', 'directory of the bag; empty: $ESSG_ROOT/out/bags')
    bag_name: str = param('', 'bag directory name; empty: essg_<date>_<time>; an existing bag is never overwritten')
    topics: list = param([], 'topics to record; empty: every topic, re-scanned (like ros2 bag record -a)',
                         item_type=str)
    exclude_topics: list = param(list(DEFAULT_EXCLUDE), 'names or regular expressions not recorded in all-topics '
                                 'mode')
    qos_overrides_path: str = param('', 'YAML file {topic: {reliability, durability, depth, history}}')
    qos_depth: int = param(100, 'history depth of the subscriptions (keep-last)', low=1)
    discovery_period: float = param(1.0, 'seconds between scans of the graph for new topics', low=0.0,
                                    low_exclusive=True)
    max_backlog_mb: float = param(2048.0, 'memory bound of the write queue; beyond it messages are dropped '
                                  '(counted)', low=0.0, low_exclusive=True)
    flush_period: float = param(1.0, 's between writes of the pending chunk to disk (what a SIGKILL can lose)',
                                low=0.0, low_exclusive=True)
    status_period: float = param(10.0, 'seconds between status log lines; 0: none', low=0.0)
    storage: str = param('mcap', 'storage plugin; only mcap', choices=('mcap',))
    compression: str = param('none', "MCAP chunk compression: 'none', 'zstd' or 'lz4' (bench/bench_recorder.py "
                             'measures their cost)', choices=('none', 'zstd', 'lz4'))
    executor: str = param('events', "rclpy executor: 'events' (its EventsExecutor: callbacks from C++ queues; "
                          "the demo's recorder 0.37-0.46 CPU s per episode instead of 0.96-1.44 with 'single') "
                          "or 'single' (SingleThreadedExecutor, rclpy's stable one); in a component container, the "
                          "container's", choices=('events', 'single'))


_RELIABILITY = {ReliabilityPolicy.RELIABLE: 'reliable', ReliabilityPolicy.BEST_EFFORT: 'best_effort'}
_DURABILITY = {DurabilityPolicy.TRANSIENT_LOCAL: 'transient_local', DurabilityPolicy.VOLATILE: 'volatile'}


_HISTORY = {HistoryPolicy.KEEP_LAST: 'keep_last', HistoryPolicy.KEEP_ALL: 'keep_all'}


def endpoint_qos(profile: QoSProfile) -> EndpointQos:
    """The policies of a discovered endpoint; DDS discovery does not carry history and depth
    (unknown, 0), which is also what ``ros2 bag record`` stores for them."""
    return EndpointQos(_RELIABILITY.get(profile.reliability, 'reliable'),
                       _DURABILITY.get(profile.durability, 'volatile'), int(profile.depth),
                       _HISTORY.get(profile.history, 'unknown'))


def rclpy_qos(qos: EndpointQos) -> QoSProfile:
    """The rclpy QoSProfile of ``qos`` (unknown history is keep-last)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if qos.history == 'keep_all' else HistoryPolicy.KEEP_LAST,
        depth=qos.depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if qos.reliability == 'best_effort' else ReliabilityPolicy.RELIABLE,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if qos.durability == 'transient_local'
                    else DurabilityPolicy.VOLATILE))


def default_output_dir() -> Path:
    """``$ESSG_ROOT/out/bags`` (git-ignored), else ``./out/bags``."""
    root = os.environ.get('ESSG_ROOT')
    return (Path(root) if root else Path.cwd()) / 'out' / 'bags'


def load_qos_overrides(path: str) -> dict[str, dict]:
    """``{topic: {reliability, durability, depth, history}}`` from a YAML file (ros2 bag's format)."""
    if not path:
        return {}
    try:
        data = yaml.safe_load(Path(path).expanduser().read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise RecorderNodeError(f'cannot read qos_overrides_path {path!r}: {exc}') from exc
    if not isinstance(data, dict):
        raise RecorderNodeError(f'qos_overrides_path {path!r}: expected a mapping topic -> policies')
    try:
        return {absolute_topic(str(topic)): parse_qos_override(str(topic), spec or {})
                for topic, spec in data.items()}
    except (RecordingError, TypeError, ValueError) as exc:
        raise RecorderNodeError(f'qos_overrides_path {path!r}: {exc}') from exc


class Recorder(Node):
    """Discovers topics, subscribes raw with adapted QoS, and feeds a BagRecorder."""

    def __init__(self):
        super().__init__('recorder')
        p = self.params = declare_params(self, RecorderParams)
        output_dir = Path(p.output_dir).expanduser() if p.output_dir else default_output_dir()
        name = p.bag_name or datetime.now().strftime('essg_%Y%m%d_%H%M%S')
        self.bag_path = output_dir / name
        try:
            self.selection = TopicSelection(tuple(p.topics), tuple(p.exclude_topics))
        except RecordingError as exc:
            raise RecorderNodeError(str(exc)) from exc
        self.qos_overrides = load_qos_overrides(p.qos_overrides_path)
        self.depth = p.qos_depth
        self.recorder = BagRecorder(self.bag_path, max_backlog_bytes=int(p.max_backlog_mb * 2**20),
                                    flush_period=p.flush_period, log=self._log, compression=p.compression)
        output_dir.mkdir(parents=True, exist_ok=True)
        try:
            self.recorder.start()
        except BagError as exc:
            raise RecorderNodeError(str(exc)) from exc
        self.subscriptions_by_topic: dict[str, tuple] = {}   # topic -> (subscription, EndpointQos)
        self.create_service(Trigger, '~/stats', self._on_stats)
        self.create_timer(p.discovery_period, self.scan)
        if p.status_period > 0:
            self.create_timer(p.status_period, self._log_status)
        what = ', '.join(self.selection.topics) if self.selection.topics else 'all topics'
        self.get_logger().info(f'recording {what} to {self.bag_path}')
        self.scan()

    # discovery ---------------------------------------------------------------------------------
    def scan(self) -> None:
        """Subscribe to new wanted topics that have a publisher; adapt QoS of known ones."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.recorder.skipped or not self.selection.wants(topic):
                continue
            try:
                publishers = [endpoint_qos(i.qos_profile) for i in self.get_publishers_info_by_topic(topic)]
                if topic in self.subscriptions_by_topic:
                    self._adapt_qos(topic, publishers)
                elif publishers:  # a topic with only subscribers: wait for its publisher's QoS
                    self._subscribe(topic, types, publishers)
            except Exception as exc:  # one odd topic must not stop the recording of the others
                if topic in self.subscriptions_by_topic:
                    self.get_logger().warning(f'{topic}: cannot check its publishers\' QoS: {exc!r}')
                else:
                    self._skip(topic, f'cannot subscribe: {exc!r}')

    def _subscribe(self, topic: str, types: list[str], publishers: list[EndpointQos]) -> None:
        if len(types) != 1:
            return self._skip(topic, f'published with several types {types}')
        msgtype = types[0]
        qos = choose_qos(publishers, depth=self.depth, override=self.qos_overrides.get(topic))
        try:
            cls = message_class(msgtype)
            self.recorder.add_topic(topic, msgtype, offered_qos=publishers, subscribed_qos=qos)
        except BagError as exc:
            return self._skip(topic, str(exc))
        self.subscriptions_by_topic[topic] = (self._create_raw_subscription(cls, topic, qos), qos)
        self.get_logger().info(f'subscribed to {topic} ({msgtype}; {qos.reliability}, {qos.durability})')

    def _create_raw_subscription(self, cls: type, topic: str, qos: EndpointQos):
        return self.create_subscription(cls, topic, partial(self._on_message, topic), rclpy_qos(qos), raw=True)

    def _adapt_qos(self, topic: str, publishers: list[EndpointQos]) -> None:
        """A publisher that joined later with weaker QoS would not match: re-subscribe to match it."""
        sub, qos = self.subscriptions_by_topic[topic]
        if topic in self.qos_overrides or all(qos.compatible_with(p) for p in publishers):
            return
        new_qos = choose_qos(publishers, depth=self.depth)
        # the new subscription first, so nothing is missed in between (a message may come twice)
        new_sub = self._create_raw_subscription(sub.msg_type, topic, new_qos)
        self.destroy_subscription(sub)
        self.subscriptions_by_topic[topic] = (new_sub, new_qos)
        self.recorder.topics[topic].qos = f'{new_qos.reliability}, {new_qos.durability}, depth {new_qos.depth}'
        self.get_logger().warning(f'{topic}: a publisher offers weaker QoS; re-subscribed '
                                  f'{new_qos.reliability}, {new_qos.durability}')

    def _skip(self, topic: str, reason: str) -> None:
        self.recorder.skip(topic, reason)
        self.get_logger().error(f'not recording {topic}: {reason}')

    # data path ---------------------------------------------------------------------------------
    def _on_message(self, topic: str, data: bytes) -> None:
        self.recorder.on_message(topic, self.get_clock().now().nanoseconds, data)

    def _on_stats(self, request, response):
        response.success = True
        response.message = json.dumps(self.recorder.stats())
        return response

    def _log(self, level: str, text: str) -> None:
        getattr(self.get_logger(), level if level in ('info', 'warning', 'error') else 'info')(text)

    def _log_status(self) -> None:
        totals = self.recorder.stats()['totals']
        self.get_logger().info(f'{len(self.subscriptions_by_topic)} topics, received {totals["received"]}, '
                               f'written {totals["written"]}, backlog '
                               f'{self.recorder.backlog_bytes / 2**20:.1f} MB')

    # shutdown ----------------------------------------------------------------------------------
    def finish(self, reason: str) -> dict:
        """Stop receiving, write the backlog, close the bag, log and return the counts."""
        for sub, _qos in self.subscriptions_by_topic.values():
            self.destroy_subscription(sub)
        self.subscriptions_by_topic.clear()
        for topic in self.selection.topics:
            if topic not in self.recorder.topics and topic not in self.recorder.skipped:
                self.recorder.skip(topic, 'never published while recording')
        stats = self.recorder.close(reason)
        log = self.get_logger()
        log.info(f'bag {self.bag_path} closed ({reason}):')
        for topic, t in stats['topics'].items():
            log.info(f'  {topic}: received {t["received"]}, written {t["written"]}, dropped {t["dropped"]}')
        totals = stats['totals']
        summary = f'received {totals["received"]}, written {totals["written"]}, dropped {totals["dropped"]}'
        (log.info if stats['complete'] else log.error)(f'total: {summary}')
        return stats


class _StopFlag:
    """Set by SIGINT / SIGTERM / SIGHUP; later signals while closing are only reported.

    One death of a launcher can deliver SIGTERM several times (PR_SET_PDEATHSIG fires each
    time the child is re-parented to another of the dying launcher's threads), and by then
    stderr may be a pipe nobody reads. So the handler never raises: an exception here would
    surface inside whatever the main thread is doing, e.g. writing metadata.yaml.
    """

    def __init__(self):
        self.reason = ''

    def __call__(self, signum, _frame) -> None:
        if not self.reason:
            self.reason = signal.Signals(signum).name
            return
        note = (f'[recorder] {signal.Signals(signum).name}: already stopping, finishing the bag '
                f'(SIGKILL aborts it)\n')
        try:   # os.write, not print: print is not reentrant and raises on a broken pipe
            os.write(2, note.encode())
        except OSError:
            pass


def main(args: list[str] | None = None) -> int:
    """Run the recorder node until SIGINT, SIGTERM or SIGHUP, then finish its bag.

    Returns 1 when the node cannot start (2 on a bad configuration); once it ran, the process ends
    with 0, or 2 after an unexpected error.
    """
    # our own handlers, not rclpy's: they only set a flag, so the bag is always finished
    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = _StopFlag()
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, stop)
    try:
        node = Recorder()
    except EssgError as exc:
        print(f'[recorder] cannot start: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2 if isinstance(exc, ConfigError) else 1
    # every message is one callback: with ~30 topics, SingleThreadedExecutor's wait-set handling in Python
    # cost more CPU than writing the bag, CPU taken from the lock-step's nodes on 2 cores (docs/recording.md)
    executor = make_executor(node.params.executor)
    executor.add_node(node)
    code = 0
    try:
        while not stop.reason and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except Exception as exc:  # a bug in a callback must not lose the bag
        node.get_logger().error(f'stopping on an unexpected error: {exc!r}')
        stop.reason, code = stop.reason or f'error: {exc!r}', 2
    finally:
        node.finish(stop.reason or 'context shut down')
        if not tear_down(node, timeout=TEARDOWN_TIMEOUT, executor=executor):
            # the bag is finished; a middleware teardown that hangs (seen after peers were SIGKILLed)
            # must not turn a clean stop into a SIGKILL from the launcher
            print(f'[recorder] the ROS teardown did not end within {TEARDOWN_TIMEOUT:.0f} s; the bag is '
                  'finished, exiting without it', file=sys.stderr, flush=True)
        # The bag is finished and ROS is down: leave without the interpreter's finalization, where
        # rclpy's EventsExecutor objects were once collected after their handles (a SIGSEGV in CI,
        # exit code -11 after a complete bag).
        exit_now(code)


if __name__ == '__main__':
    sys.exit(main())
