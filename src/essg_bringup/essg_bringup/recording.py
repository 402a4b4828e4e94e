"""What the recorder does, without ROS: topic selection, QoS adaptation, and a queue + writer thread.

The recorder node (recorder_node.py) only wires these to rclpy: its subscription callbacks
hand raw bytes to :meth:`BagRecorder.on_message`, which counts and enqueues them and never
blocks; one writer thread appends them to the bag. Every message received is either
written or counted as dropped (only when the backlog exceeds its memory bound or the disk
fails), so ``received == written + dropped`` always holds and is checked at the end.
"""
from __future__ import annotations

import queue
import re
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from essg_bringup.bags import BagError, BagWriter, make_qos, message_definition, write_stats
from essg_bringup.errors import EssgBringupError

DEFAULT_EXCLUDE = ('/rosout', '/parameter_events')


class RecordingError(EssgBringupError):
    """The recorder was configured wrongly (bad topic name, QoS override) or used out of order."""


# which topics ---------------------------------------------------------------------------------
def absolute_topic(name: str) -> str:
    """``'essg/frame'`` -> ``'/essg/frame'``; RecordingError for an empty or malformed name."""
    name = name.strip()
    if not name or not re.fullmatch(r'/?[A-Za-z_~{][A-Za-z0-9_/{}~]*', name) or '//' in name:
        raise RecordingError(f'malformed topic name {name!r}')
    return name if name.startswith('/') else '/' + name


@dataclass
class TopicSelection:
    """Which discovered topics to record: a fixed list, or all but the excluded and hidden ones."""

    topics: tuple[str, ...] = ()                   # empty: every topic (like ``ros2 bag record -a``)
    exclude: tuple[str, ...] = DEFAULT_EXCLUDE     # exact names or regular expressions (full match)

    def __post_init__(self) -> None:
        self.topics = tuple(absolute_topic(t) for t in self.topics if t.strip())
        patterns = []
        for pattern in self.exclude:
            try:
                patterns.append(re.compile(pattern))
            except re.error as exc:
                raise RecordingError(f'malformed exclude pattern {pattern!r}: {exc}') from None
        self._exclude = patterns

    def wants(self, topic: str) -> bool:
        """Listed topics are always recorded (even /rosout); in "all" mode hidden and excluded are not."""
        if self.topics:
            return topic in self.topics
        if any(part.startswith('_') for part in topic.split('/')):
            return False  # hidden topics (ROS convention), e.g. service introspection
        return not any(p.fullmatch(topic) for p in self._exclude)


# which QoS --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EndpointQos:
    """The QoS policies of one endpoint that matter for matching, as lower-case ROS names."""

    reliability: str = 'reliable'       # 'reliable' | 'best_effort'
    durability: str = 'volatile'        # 'volatile' | 'transient_local'
    depth: int = 10
    history: str = 'keep_last'          # 'keep_last' | 'keep_all' ('unknown' for discovered publishers)

    def compatible_with(self, offered: EndpointQos) -> bool:
        """Whether a subscription with this QoS matches a publisher offering ``offered``."""
        if self.reliability == 'reliable' and offered.reliability == 'best_effort':
            return False
        return not (self.durability == 'transient_local' and offered.durability == 'volatile')


_QOS_VALUES = {'reliability': ('reliable', 'best_effort'), 'durability': ('volatile', 'transient_local'),
               'history': ('keep_last', 'keep_all')}


def parse_qos_override(topic: str, spec: Mapping) -> dict:
    """Validate one topic's override (``{reliability, durability, depth, history}``); return it."""
    out = {}
    for key, value in dict(spec).items():
        if key == 'depth':
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise RecordingError(f'QoS override of {topic}: depth must be a positive integer, got {value!r}')
            out[key] = value
        elif key in _QOS_VALUES:
            value = str(value).lower()
            if value not in _QOS_VALUES[key]:
                raise RecordingError(f'QoS override of {topic}: {key} must be one of {_QOS_VALUES[key]}, '
                                     f'got {value!r}')
            out[key] = value
        else:
            raise RecordingError(f'QoS override of {topic}: unknown policy {key!r} '
                                 f'(reliability, durability, depth, history)')
    return out


def choose_qos(publishers: Sequence[EndpointQos], *, depth: int = 100,
               override: Mapping | None = None) -> EndpointQos:
    """The subscription QoS that matches every publisher and keeps what they keep.

    Best effort when any publisher is best effort (a reliable subscription would not match
    it), else reliable; transient local when every publisher is (so latched messages
    published before the recorder started are delivered), else volatile. ``override``
    (validated by :func:`parse_qos_override`) replaces any of these.
    """
    reliability = 'best_effort' if any(p.reliability == 'best_effort' for p in publishers) else 'reliable'
    latched = bool(publishers) and all(p.durability == 'transient_local' for p in publishers)
    chosen = EndpointQos(reliability, 'transient_local' if latched else 'volatile', depth, 'keep_last')
    if override:
        chosen = EndpointQos(**{**asdict(chosen), **override})
    return chosen


# recording ----------------------------------------------------------------------------------------
@dataclass
class TopicStats:
    """The counts of one recorded topic: messages received, written and dropped, and bytes received."""

    msgtype: str
    qos: str = ''
    received: int = 0
    written: int = 0
    dropped: int = 0
    bytes_received: int = 0


@dataclass
class _Backlog:
    messages: int = 0          # queued and not yet written
    bytes: int = 0
    peak_bytes: int = 0
    closing: bool = False      # close() began: later messages are dropped (counted)
    lock: threading.Lock = field(default_factory=threading.Lock)


_STOP = object()


class BagRecorder:
    """Counts and enqueues raw messages from any thread; one writer thread writes them to a bag.

    >>> rec = BagRecorder('/tmp/bag')                         # doctest: +SKIP
    >>> rec.start()                                           # creates the bag (never overwrites)
    >>> rec.add_topic('/chatter', 'std_msgs/msg/String')
    >>> rec.on_message('/chatter', time.time_ns(), raw_bytes)  # from subscription callbacks
    >>> stats = rec.close('SIGINT')                           # drains the queue, finishes the bag
    """

    def __init__(self, bag_path: str | Path, *, typestore=None, max_backlog_bytes: int = 2 << 30,
                 flush_period: float = 1.0, log: Callable[[str, str], None] | None = None,
                 compression: str = 'none'):
        self.path = Path(bag_path)
        self.compression = compression
        self.max_backlog_bytes = int(max_backlog_bytes)
        self.flush_period = float(flush_period)   # s: at most this much is lost if the recorder is killed
        self.log = log or (lambda level, text: None)
        self.topics: dict[str, TopicStats] = {}
        self.skipped: dict[str, str] = {}       # topic -> why it is not recorded
        self.write_errors = 0
        self._typestore = typestore
        self._writer: BagWriter | None = None
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._backlog = _Backlog()
        self._started = ''
        self._closed: dict | None = None

    # lifecycle --------------------------------------------------------------------------------
    def start(self) -> None:
        """Create the bag (BagError when the path exists) and start the writer thread."""
        if self._writer is not None:
            raise RecordingError('recorder already started')
        writer = BagWriter(self.path, typestore=self._typestore, compression=self.compression)
        writer.open()
        self._writer = writer
        self._started = _now_iso()
        self._thread = threading.Thread(target=self._write_loop, name='bag-writer', daemon=True)
        self._thread.start()

    def add_topic(self, topic: str, msgtype: str, *, offered_qos: Iterable[EndpointQos] = (),
                  subscribed_qos: EndpointQos | None = None) -> None:
        """Declare a topic before its first message; BagError when its type cannot be resolved."""
        if self._writer is None:
            raise RecordingError('add_topic before start()')
        if topic in self.topics:
            return
        msgdef = message_definition(self._writer.typestore, msgtype)  # here, not in the writer thread
        qos = [make_qos(q.reliability, q.durability, history=q.history, depth=q.depth) for q in offered_qos]
        self.topics[topic] = TopicStats(msgtype, _qos_text(subscribed_qos))
        self._queue.put(('topic', topic, msgtype, qos, msgdef))

    def skip(self, topic: str, reason: str) -> None:
        """Note that ``topic`` is not recorded, and why (listed in the stats)."""
        self.skipped[topic] = reason

    def on_message(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Count and enqueue one message; never blocks (drops, counted, only past the backlog bound)."""
        stats = self.topics[topic]
        size = len(data)
        backlog = self._backlog
        with backlog.lock:
            stats.received += 1
            stats.bytes_received += size
            if backlog.closing or backlog.bytes + size > self.max_backlog_bytes:
                stats.dropped += 1
                return
            backlog.messages += 1
            backlog.bytes += size
            backlog.peak_bytes = max(backlog.peak_bytes, backlog.bytes)
        self._queue.put(('msg', topic, timestamp_ns, data))

    def close(self, stop_reason: str = 'stopped', timeout: float | None = None) -> dict:
        """Write everything queued, finish the bag (summary, footer, metadata.yaml), write the stats."""
        if self._closed is not None:
            return self._closed
        if self._writer is None:
            raise RecordingError('close before start()')
        with self._backlog.lock:
            self._backlog.closing = True
        self._queue.put(_STOP)
        assert self._thread is not None
        self._thread.join(timeout)
        if self._thread.is_alive():
            raise RecordingError(f'the writer thread did not finish within {timeout} s')
        try:
            self._writer.close()
        except BagError as exc:
            self.log('error', str(exc))
        stats = self.stats(stop_reason)
        self._closed = stats
        try:
            write_stats(self.path, stats)
        except OSError as exc:  # the bag itself is finished; say what is missing
            self.log('error', f'cannot write {self.path}/recording_stats.yaml: {exc}')
        return stats

    # queries ------------------------------------------------------------------------------------
    @property
    def backlog_bytes(self) -> int:
        """Bytes queued and not yet written."""
        return self._backlog.bytes

    @property
    def backlog_messages(self) -> int:
        """Messages queued and not yet written."""
        return self._backlog.messages

    def stats(self, stop_reason: str = '') -> dict:
        """Counts per topic and in total (the content of recording_stats.yaml)."""
        topics = {name: asdict(s) for name, s in sorted(self.topics.items())}
        totals = {key: sum(t[key] for t in topics.values())
                  for key in ('received', 'written', 'dropped', 'bytes_received')}
        return {'bag': str(self.path), 'started': self._started, 'stopped': _now_iso() if stop_reason else '',
                'stop_reason': stop_reason, 'complete': totals['received'] == totals['written'],
                'totals': totals, 'backlog_peak_bytes': self._backlog.peak_bytes,
                'write_errors': self.write_errors, 'topics': topics, 'skipped_topics': dict(self.skipped)}

    # the writer thread ----------------------------------------------------------------------------
    def _write_loop(self) -> None:
        assert self._writer is not None
        last_flush, dirty = time.monotonic(), False
        while True:
            try:
                item = self._queue.get(timeout=self.flush_period)
            except queue.Empty:
                item = None
            if dirty and time.monotonic() - last_flush >= self.flush_period:
                self._flush()
                last_flush, dirty = time.monotonic(), False
            if item is None:
                continue
            if item is _STOP:
                return
            dirty = True
            if item[0] == 'topic':
                _, topic, msgtype, qos, msgdef = item
                try:
                    self._writer.add_topic(topic, msgtype, qos=qos, msgdef=msgdef)
                except BagError as exc:
                    self.log('error', str(exc))
                continue
            _, topic, stamp, data = item
            try:
                self._writer.write(topic, stamp, data)
                self.topics[topic].written += 1
            except Exception as exc:  # disk full, ...: count it, say it, keep going (never die)
                with self._backlog.lock:
                    self.topics[topic].dropped += 1
                self.write_errors += 1
                if self.write_errors <= 5:
                    self.log('error', f'{topic}: {exc}')
            with self._backlog.lock:  # after the write: an empty backlog means all is written
                self._backlog.messages -= 1
                self._backlog.bytes -= len(data)

    def _flush(self) -> None:
        try:
            self._writer.flush()
        except Exception as exc:  # a failed flush is retried at the next one; the data stays queued in rosbags
            self.log('warning', f'cannot flush {self.path}: {exc}')


def _qos_text(qos: EndpointQos | None) -> str:
    return '' if qos is None else f'{qos.reliability}, {qos.durability}, depth {qos.depth}'


def _now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec='milliseconds')


def wait_drained(recorder: BagRecorder, timeout: float) -> bool:
    """Wait until the writer thread has caught up (for tests and the stats service)."""
    deadline = time.monotonic() + timeout
    while recorder.backlog_messages > 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    return recorder.backlog_messages == 0
