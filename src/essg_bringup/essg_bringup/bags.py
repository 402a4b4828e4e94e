"""Rosbag2 bags with MCAP storage: the one typestore, writing, reading back, summaries (no rclpy).

The recorder writes with :class:`BagWriter`; replay, tests and tools read with
:func:`read_messages` / :func:`read_raw_messages` / :func:`summarize`. Every bag embeds the
full ``ros2msg`` definition of each of its types (with all the types they use), so any
rosbag2/MCAP reader (rosbags, ``mcap_ros2``, Foxglove, ``ros2 bag``) decodes our custom
messages without essg_interfaces installed.

    ts = make_typestore()
    with BagWriter('/tmp/episode', typestore=ts) as bag:
        bag.add_topic('/essg/frame', 'essg_interfaces/msg/RGBDFrame')
        bag.write('/essg/frame', stamp_ns, serialized_bytes)
    for m in read_messages('/tmp/episode', topics=['/essg/frame']):
        print(m.topic, m.msgtype, m.timestamp, m.message.step)

A bag whose recorder was killed (no ``metadata.yaml``, an MCAP without summary and footer) is
read too, transparently: its MCAP is scanned record by record up to the last complete chunk
(what the recorder flushed, every ``flush_period``); :attr:`BagSummary.complete` is then False.
:func:`recover_bag` still makes a finished copy of it.

Only :func:`deserialize_rclpy` and :func:`message_class` import ROS Python packages, and only
when called.
"""
from __future__ import annotations

import importlib
import re
import struct
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Nodetype, Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from essg_bringup.errors import EssgBringupError
from essg_common.files import atomic_write

CUSTOM_PACKAGES = ('essg_interfaces',)
STATS_FILE = 'recording_stats.yaml'
BAG_VERSION = 9  # rosbag2 metadata version of Jazzy (QoS profiles as a YAML list)
ROS_DISTRO = 'jazzy'
BAG_LIBRARY = 'bags.BagWriter (mcap)'
_MSGTYPE = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/msg/([A-Za-z][A-Za-z0-9_]*)$')


class BagError(EssgBringupError):
    """A bag is missing, corrupt or cannot be written, or a message type cannot be resolved."""


# types ---------------------------------------------------------------------------------------
def split_msgtype(msgtype: str) -> tuple[str, str]:
    """``'pkg/msg/Type'`` -> ``('pkg', 'Type')``; BagError for anything else."""
    match = _MSGTYPE.match(msgtype)
    if not match:
        raise BagError(f'malformed message type {msgtype!r}, expected "package/msg/Type"')
    return match.group(1), match.group(2)


def find_msg_dir(package: str) -> Path | None:
    """``<prefix>/share/<package>/msg`` from the ament index (AMENT_PREFIX_PATH), or None."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory  # noqa: PLC0415  optional: may be missing
    except ImportError:  # no ament index at all: only the built-in types are known
        return None
    try:
        path = Path(get_package_share_directory(package)) / 'msg'
    except (PackageNotFoundError, ValueError):
        return None
    return path if path.is_dir() else None


def register_package(typestore: Typestore, package: str, msg_dir: Path | None = None) -> list[str]:
    """Register every ``.msg`` of ``package`` (from ``msg_dir`` or the ament index); return the names."""
    msg_dir = msg_dir or find_msg_dir(package)
    if msg_dir is None:
        raise BagError(f'package {package!r} has no msg/ directory under AMENT_PREFIX_PATH '
                       f'(is it built and env.sh sourced?)')
    types: dict = {}
    for path in sorted(Path(msg_dir).glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'{package}/msg/{path.stem}'))
    typestore.register(types)
    return sorted(types)


def make_typestore(custom_packages: Sequence[str] = CUSTOM_PACKAGES) -> Typestore:
    """The ROS 2 Jazzy types of rosbags plus ours (essg_interfaces), as the writer and readers use them.

    A custom package that is not installed is skipped here; :func:`resolve_type` then says
    clearly which type is missing when one of it is needed.
    """
    typestore = get_typestore(Stores.ROS2_JAZZY)
    for package in custom_packages:
        if find_msg_dir(package) is not None:
            register_package(typestore, package)
    return typestore


def resolve_type(typestore: Typestore, msgtype: str) -> None:
    """Make sure ``msgtype`` and every type it uses are in ``typestore``.

    Types not yet known are read from their package's ``.msg`` files in the ament index,
    so the recorder can record any installed message type, not only the built-in ones.
    """
    pending, seen = [msgtype], set()
    while pending:
        name = pending.pop()
        if name in seen:
            continue
        seen.add(name)
        if name not in typestore.fielddefs:
            package, short = split_msgtype(name)
            msg_dir = find_msg_dir(package)
            if msg_dir is None or not (msg_dir / f'{short}.msg').is_file():
                raise BagError(f'cannot resolve message type {name!r}: no {short}.msg of package '
                               f'{package!r} under AMENT_PREFIX_PATH')
            typestore.register(get_types_from_msg((msg_dir / f'{short}.msg').read_text(), name))
        pending.extend(_used_types(typestore, name))


def _used_types(typestore: Typestore, msgtype: str) -> list[str]:
    """Names of the message types the fields of ``msgtype`` refer to."""
    _consts, fields = typestore.fielddefs[msgtype]
    used = []
    for _name, desc in fields:
        node = desc[1][0] if desc[0] in (Nodetype.ARRAY, Nodetype.SEQUENCE) else desc
        if node[0] == Nodetype.NAME:   # a nested message (arrays and sequences: of their element)
            used.append(node[1])
    return used


def message_definition(typestore: Typestore, msgtype: str) -> tuple[str, str]:
    """The full ``ros2msg`` definition (with every used type) and the RIHS01 hash of ``msgtype``."""
    resolve_type(typestore, msgtype)
    try:
        text, _ = typestore.generate_msgdef(msgtype, ros_version=2)
        return text, typestore.hash_rihs01(msgtype)
    except Exception as exc:  # rosbags raises several kinds for an unusable definition
        raise BagError(f'cannot build the definition of {msgtype!r}: {exc}') from exc


def message_class(msgtype: str) -> type:
    """The generated Python class of ``'pkg/msg/Type'`` (rclpy's message classes)."""
    package, short = split_msgtype(msgtype)
    try:
        module = importlib.import_module(f'{package}.msg')
        return getattr(module, short)
    except (ImportError, AttributeError) as exc:
        raise BagError(f'cannot import message type {msgtype!r}: {exc}') from exc


def deserialize_rclpy(raw: bytes | memoryview, msgtype: str) -> Any:
    """The rclpy message of ``msgtype`` from its CDR bytes, exactly as it was published."""

    try:
        return deserialize_message(bytes(raw), message_class(msgtype))
    except BagError:
        raise
    except Exception as exc:  # rclpy raises a bare RuntimeError-like for bad buffers
        raise BagError(f'cannot deserialize {len(raw)} bytes as {msgtype!r}: {exc}') from exc


# QoS ---------------------------------------------------------------------------------------
_INFINITE_NS = 2**63 - 1


def _qos_time(ns: int) -> QosTime:
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def make_qos(reliability: str = 'reliable', durability: str = 'volatile', *, history: str = 'keep_last',
             depth: int = 0, liveliness: str = 'automatic', deadline_ns: int = _INFINITE_NS,
             lifespan_ns: int = _INFINITE_NS, lease_ns: int = _INFINITE_NS) -> Qos:
    """A rosbags QoS profile (as stored in metadata.yaml) from policy names like ``'best_effort'``."""
    try:
        return Qos(QosHistory[history.upper()], int(depth), QosReliability[reliability.upper()],
                   QosDurability[durability.upper()], _qos_time(deadline_ns), _qos_time(lifespan_ns),
                   QosLiveliness[liveliness.upper()], _qos_time(lease_ns), False)
    except KeyError as exc:
        raise BagError(f'unknown QoS policy value {exc.args[0]!r}') from None


# writing -----------------------------------------------------------------------------------
COMPRESSIONS = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4}


class BagWriter:
    """A rosbag2 bag (one MCAP file and metadata.yaml) written from serialized messages, as rosbag2 on Jazzy does.

    The MCAP file has the ``ros2`` profile, one ``ros2msg`` schema per type with the full definition
    (every type it uses embedded), one ``cdr`` channel per topic with the channel metadata rosbag2
    writes (``offered_qos_profiles``, ``topic_type_hash``), CRCs over every chunk, the data section
    and the summary, chunk indexes and statistics; ``metadata.yaml`` is rosbag2's version 9 with
    ``ros_distro: jazzy``. Chunks are ``compression``-compressed (``none``, ``zstd``, ``lz4``) and
    at most ``chunk_size`` bytes, so that a killed recorder loses little (``flush``).
    Keys connections by topic and never overwrites: a path that exists raises BagError. Not
    thread-safe: one thread writes (the recorder's writer thread).
    """

    def __init__(self, path: str | Path, *, typestore: Typestore | None = None, compression: str = 'none',
                 chunk_size: int = 1 << 20):
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'{self.path} exists already, not overwriting')
        if compression not in COMPRESSIONS:
            raise BagError(f'compression {compression!r} is not one of {", ".join(COMPRESSIONS)}')
        self.typestore = typestore or make_typestore()
        self.compression = compression
        self.chunk_size = int(chunk_size)
        self.file = self.path / f'{self.path.name}_0.mcap'
        self._stream = None
        self._writer: McapWriter | None = None
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, tuple[int, str, str, list]] = {}   # topic -> (channel, type, hash, qos)
        self.counts: dict[str, int] = {}
        self._first = self._last = None

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> None:
        """Create the bag on disk; BagError if it cannot be created."""
        try:
            self.path.mkdir(parents=True)
            self._stream = self.file.open('wb')
        except OSError as exc:
            raise BagError(f'cannot create bag {self.path}: {exc}') from exc
        self._writer = McapWriter(self._stream, chunk_size=self.chunk_size, compression=COMPRESSIONS[self.compression],
                                  enable_crcs=True, enable_data_crcs=True)
        self._writer.start(profile='ros2', library=f'essg {BAG_LIBRARY}')

    def add_topic(self, topic: str, msgtype: str, *, qos: Sequence[Qos] = (),
                  msgdef: tuple[str, str] | None = None) -> None:
        """Declare ``topic`` of ``msgtype`` (and the publishers' QoS); ``msgdef`` = (text, rihs01)."""
        if topic in self._topics:
            raise BagError(f'topic {topic} is already in bag {self.path}')
        if self._writer is None:
            raise BagError(f'bag {self.path} is not open')
        text, rihs01 = msgdef or message_definition(self.typestore, msgtype)
        if msgtype not in self._schemas:
            self._schemas[msgtype] = self._writer.register_schema(name=msgtype, encoding='ros2msg',
                                                                  data=text.encode())
        profiles = dump_qos_v9(list(qos))
        channel = self._writer.register_channel(
            topic=topic, message_encoding='cdr', schema_id=self._schemas[msgtype],
            metadata={'offered_qos_profiles': yaml.safe_dump(profiles, sort_keys=False) if profiles else '',
                      'topic_type_hash': rihs01})
        self._topics[topic] = (channel, msgtype, rihs01, profiles)
        self.counts[topic] = 0

    def has_topic(self, topic: str) -> bool:
        """Whether ``topic`` was declared with :meth:`add_topic`."""
        return topic in self._topics

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized message of a declared topic."""
        entry = self._topics.get(topic)
        if entry is None:
            raise BagError(f'topic {topic} was not added to bag {self.path}')
        t = int(timestamp_ns)
        try:
            self._writer.add_message(channel_id=entry[0], log_time=t, publish_time=t, data=bytes(data),
                                     sequence=self.counts[topic])
        except (McapError, OSError, ValueError) as exc:
            raise BagError(f'cannot write to {self.path}: {exc}') from exc
        self.counts[topic] += 1
        self._first = t if self._first is None else min(self._first, t)
        self._last = t if self._last is None else max(self._last, t)

    def flush(self) -> None:
        """Put the pending chunk on disk: if the process is killed later, :func:`recover_bag` gets it.

        The recorder calls this about once a second so that a SIGKILL loses at most that second.
        """
        if self._writer is None:
            return
        finalize = getattr(self._writer, '_Writer__finalize_chunk', None)   # mcap's Writer (private API)
        if finalize is not None:
            finalize()
        self._stream.flush()

    def close(self) -> None:
        """Write the MCAP summary and footer and metadata.yaml (idempotent)."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        try:
            writer.finish()
            self._stream.close()
            atomic_write(self.path / 'metadata.yaml', yaml.safe_dump(self.metadata(), sort_keys=False))
        except (McapError, OSError) as exc:
            raise BagError(f'cannot finish bag {self.path}: {exc}') from exc

    def metadata(self) -> dict:
        """The bag's metadata.yaml content (rosbag2 version 9, as Jazzy writes it)."""
        start = self._first or 0
        duration = (self._last - self._first) if self._first is not None else 0
        total = sum(self.counts.values())
        return {'rosbag2_bagfile_information': {
            'version': BAG_VERSION, 'storage_identifier': 'mcap', 'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start}, 'message_count': total,
            'topics_with_message_count': [
                {'topic_metadata': {'name': topic, 'type': msgtype, 'serialization_format': 'cdr',
                                    'offered_qos_profiles': qos, 'type_description_hash': rihs01},
                 'message_count': self.counts[topic]}
                for topic, (_, msgtype, rihs01, qos) in self._topics.items()],
            'compression_format': '', 'compression_mode': '',
            'relative_file_paths': [self.file.name],
            'files': [{'path': self.file.name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': total}],
            'custom_data': {}, 'ros_distro': ROS_DISTRO}}


# reading -----------------------------------------------------------------------------------
class BagMessage(NamedTuple):
    """One decoded message: a rosbags dataclass (fields as in the .msg; arrays are numpy)."""

    topic: str
    msgtype: str
    timestamp: int   # receive time, nanoseconds (the recorder's node clock)
    message: Any


class RawBagMessage(NamedTuple):
    """One message as the CDR bytes that were received (re-publishable as is)."""

    topic: str
    msgtype: str
    timestamp: int
    data: bytes


def _check_bag(path: Path) -> Path | None:
    """None for a finished bag; the MCAP file of an unfinished one (a directory without metadata.yaml)."""
    if not path.exists():
        raise BagError(f'no bag at {path}')
    if path.is_dir() and not (path / 'metadata.yaml').is_file():
        files = sorted(f for f in path.glob('*.mcap') if f.is_file())
        if not files:
            raise BagError(f'{path} is not a rosbag2 bag: metadata.yaml is missing and there is no .mcap file')
        return files[0]
    return None


@dataclass
class _Scan:
    """What a pass over an unfinished MCAP found: its channels, types and counts, up to the last complete record."""

    channels: dict[int, tuple[str, str, list]]    # channel id -> (topic, msgtype, offered QoS)
    schemas: dict[str, str]                       # msgtype -> ros2msg definition
    counts: dict[str, int]
    start: int = 0
    end: int = 0


def _records(file: Path) -> Iterator:
    """Schema, Channel and Message records of an MCAP in file order, stopping at its unfinished end."""
    with file.open('rb') as stream:
        try:
            yield from StreamReader(stream).records
        except (McapError, EOFError, ValueError, KeyError, struct.error):
            return   # a chunk or record cut by the kill: everything before it was yielded


_MCAP_MAGIC = b'\x89MCAP0\r\n'


def _scan(file: Path) -> _Scan:
    scan = _Scan({}, {}, {})
    with file.open('rb') as stream:
        head = stream.read(len(_MCAP_MAGIC))
    if not _MCAP_MAGIC.startswith(head):   # (a file just created may hold less than the magic yet)
        raise BagError(f'cannot read bag {file.parent}: {file.name} is not an MCAP file')
    schemas: dict[int, Schema] = {}
    try:
        for record in _records(file):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel) and record.schema_id in schemas:
                schema = schemas[record.schema_id]
                if not _is_ros2(schema, record):
                    continue   # not a ROS 2 topic: rosbags would not read it either
                qos = yaml.safe_load(record.metadata.get('offered_qos_profiles', '') or '') or []
                scan.channels[record.id] = (record.topic, schema.name, qos if isinstance(qos, list) else [])
                scan.schemas.setdefault(schema.name, schema.data.decode())
                scan.counts.setdefault(record.topic, 0)
            elif isinstance(record, Message) and record.channel_id in scan.channels:
                first = not any(scan.counts.values())
                scan.counts[scan.channels[record.channel_id][0]] += 1
                t = record.log_time
                scan.start, scan.end = (t, t) if first else (min(scan.start, t), max(scan.end, t))
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        raise BagError(f'cannot read the unfinished bag {file}: {exc!r}') from exc
    return scan


def _iter_unfinished(file: Path, wanted: set[str] | None, decode: bool, missing_ok: bool) -> Iterator:
    """The messages of an unfinished MCAP in the order they were written (the recorder's receive order)."""
    scan = _scan(file)
    topics = {t for t, _, _ in scan.channels.values()}
    if wanted is not None and not missing_ok and (unknown := wanted - topics):
        raise BagError(f'topics {sorted(unknown)} are not in bag {file.parent}')
    typestore = get_typestore(Stores.EMPTY)
    if decode:
        try:
            for msgtype, text in scan.schemas.items():
                typestore.register(_types_of_msgdef(text, msgtype))
        except Exception as exc:  # rosbags raises several kinds for an unusable definition
            raise BagError(f'cannot read the unfinished bag {file}: bad definition: {exc!r}') from exc
    for record in _records(file):
        if not isinstance(record, Message) or record.channel_id not in scan.channels:
            continue
        topic, msgtype, _ = scan.channels[record.channel_id]
        if wanted is not None and topic not in wanted:
            continue
        if decode:
            try:
                message = typestore.deserialize_cdr(record.data, msgtype)
            except Exception as exc:  # as rosbags' own reader: a bad buffer raises anything
                raise BagError(f'cannot decode a {msgtype} of {topic} in {file}: {exc!r}') from exc
            yield BagMessage(topic, msgtype, record.log_time, message)
        else:
            yield RawBagMessage(topic, msgtype, record.log_time, bytes(record.data))


def _single_mcap(path: Path) -> Path | None:
    """The MCAP file of a finished bag that has exactly one (what the recorder writes), else None (split bags,
    other storage: rosbags reads them)."""
    files = sorted(path.glob('*.mcap')) if path.is_dir() else [path] if path.suffix == '.mcap' else []
    return files[0] if len(files) == 1 and files[0].is_file() else None


def _is_ros2(schema: Schema | None, channel: Channel) -> bool:
    """A ROS 2 topic: a ros2msg schema and CDR messages (what rosbags reads; other channels are left out)."""
    return schema is not None and schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'


def _iter_raw_indexed(reader, summary, wanted: set[str] | None, missing_ok: bool, where: Path
                      ) -> Iterator[RawBagMessage]:
    """The raw messages of one finished, indexed MCAP file in log-time order (mcap's reader).

    rosbags parses every channel's QoS YAML and message definition on opening: ~0.5 s of a replay's
    read of a demo bag, against 0.03 s here. The same messages in the same order (test_bags.py).
    """
    topics = {c.topic for c in summary.channels.values()}
    if wanted is not None and not missing_ok and (unknown := wanted - topics):
        raise BagError(f'topics {sorted(unknown)} are not in bag {where}')
    for schema, channel, message in reader.iter_messages(topics=None if wanted is None else sorted(wanted),
                                                         log_time_order=True):
        if _is_ros2(schema, channel):
            yield RawBagMessage(channel.topic, schema.name, message.log_time, bytes(message.data))


def _iter(bag_path: str | Path, topics: Iterable[str] | None, decode: bool, missing_ok: bool = False) -> Iterator:

    path = Path(bag_path)
    unfinished = _check_bag(path)
    wanted = None if topics is None else set(topics)
    if unfinished is not None:
        yield from _iter_unfinished(unfinished, wanted, decode, missing_ok)
        return
    single = None if decode else _single_mcap(path)
    if single is not None:
        try:
            with single.open('rb') as stream:
                reader = make_reader(stream)
                summary = reader.get_summary()
                if summary is not None:   # indexed (without a summary rosbags reads it, below)
                    yield from _iter_raw_indexed(reader, summary, wanted, missing_ok, path)
                    return
        except BagError:
            raise
        except Exception as exc:  # a corrupt file makes mcap raise anything from struct to decoding errors
            raise BagError(f'cannot read bag {path}: {exc!r}') from exc
    try:
        with AnyReader([path]) as reader:
            if wanted is not None and not missing_ok and (unknown := wanted - {c.topic for c in reader.connections}):
                raise BagError(f'topics {sorted(unknown)} are not in bag {path}')
            connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
            if not connections:
                return
            for conn, stamp, raw in reader.messages(connections=connections):
                if decode:
                    yield BagMessage(conn.topic, conn.msgtype, stamp, reader.deserialize(raw, conn.msgtype))
                else:
                    yield RawBagMessage(conn.topic, conn.msgtype, stamp, bytes(raw))
    except BagError:
        raise
    except Exception as exc:  # a corrupt file makes rosbags raise anything from struct to overflow errors
        raise BagError(f'cannot read bag {path}: {exc!r}') from exc


def read_messages(bag_path: str | Path, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """Every message of the bag (or of ``topics``) decoded, in time order: (topic, msgtype, ns, msg).

    An unfinished bag (recorder killed) gives what reached the disk, in the order it was written.
    """
    return _iter(bag_path, topics, decode=True)


def read_raw_messages(bag_path: str | Path, topics: Iterable[str] | None = None, *,
                      missing_ok: bool = False) -> Iterator[RawBagMessage]:
    """Like :func:`read_messages` but the serialized bytes (use :func:`deserialize_rclpy` on them).

    ``missing_ok``: the ``topics`` that are not in the bag are left out instead of a BagError (one
    opening of the bag instead of a :func:`summarize` first: rosbags parses every channel's QoS YAML
    and message definition on each opening).
    """
    return _iter(bag_path, topics, decode=False, missing_ok=missing_ok)


@dataclass
class TopicSummary:
    """One topic of a bag: its name, type, message count and the publishers' offered QoS."""

    name: str
    msgtype: str
    count: int
    qos: list[dict] = field(default_factory=list)   # offered QoS profiles of the publishers


@dataclass
class BagSummary:
    """What :func:`summarize` reads from a bag: its topics, message count, time span, size and recorder stats."""

    path: Path
    topics: dict[str, TopicSummary]
    message_count: int
    start_ns: int
    end_ns: int
    size_bytes: int
    stats: dict | None = None    # the recorder's recording_stats.yaml, when present
    complete: bool = True        # False: the recorder did not finish it (read up to its last complete chunk)

    @property
    def duration_s(self) -> float:
        """Seconds from the first message to the last (0 for an empty bag)."""
        return max(0, self.end_ns - self.start_ns) / 1e9

    def format(self) -> str:
        """A human-readable table, like ``ros2 bag info``."""
        lines = [f'bag:       {self.path}' + ('' if self.complete else
                                                  '  (UNFINISHED: its recorder did not close it; read up to the '
                                                  'last complete chunk; `essg bag recover` makes a finished copy)'),
                 f'size:      {self.size_bytes / 1e6:.1f} MB',
                 f'duration:  {self.duration_s:.3f} s',
                 f'messages:  {self.message_count}',
                 f'{"topic":<34} {"type":<40} {"count":>7}']
        for t in sorted(self.topics.values(), key=lambda t: t.name):
            lines.append(f'{t.name:<34} {t.msgtype:<40} {t.count:>7}')
        if self.stats:
            totals = self.stats.get('totals', {})
            lines.append(f'recorder:  received {totals.get("received")}, written {totals.get("written")}, '
                         f'dropped {totals.get("dropped")}; stopped by {self.stats.get("stop_reason")}')
        return '\n'.join(lines)


def summarize(bag_path: str | Path) -> BagSummary:
    """Topics, types, counts, time span and size of a bag (from its metadata and index).

    An unfinished bag (no metadata.yaml: its recorder was killed) is scanned instead: what reached
    the disk, ``complete`` False.
    """

    path = Path(bag_path)
    unfinished = _check_bag(path)
    if unfinished is not None:
        scan = _scan(unfinished)
        topics = {}
        for topic, msgtype, qos in scan.channels.values():
            topics.setdefault(topic, TopicSummary(topic, msgtype, scan.counts[topic], qos))
        size = sum(f.stat().st_size for f in path.iterdir() if f.is_file())
        count = sum(scan.counts.values())
        return BagSummary(path, topics, count, scan.start if count else 0, scan.end if count else 0, size,
                          read_stats(path), complete=False)
    try:
        with AnyReader([path]) as reader:
            topics = {name: TopicSummary(name, info.msgtype or '?', info.msgcount,
                                         dump_qos_v9(list(info.connections[0].ext.offered_qos_profiles))
                                         if info.connections else [])
                      for name, info in reader.topics.items()}
            count = reader.message_count
            start, end = (reader.start_time, reader.end_time) if count else (0, 0)
    except Exception as exc:  # as in _iter: corrupt files raise many kinds
        raise BagError(f'cannot read bag {path}: {exc!r}') from exc
    size = sum(f.stat().st_size for f in path.iterdir()) if path.is_dir() else path.stat().st_size
    return BagSummary(path, topics, count, start, end, size, read_stats(path))


# salvaging --------------------------------------------------------------------------------------
def recover_bag(source: str | Path, target: str | Path) -> dict[str, int]:
    """Copy the complete chunks of an unfinished MCAP (recorder killed: no footer, no metadata.yaml) into a new bag.

    ``source`` is the bag directory or its ``.mcap`` file. A recorder that was SIGKILLed
    loses what it had not flushed yet (its last chunk, about 1 MB); everything before is
    recovered. Returns the message count per topic of the new bag at ``target``.
    """

    source = Path(source)
    files = sorted(source.glob('*.mcap')) if source.is_dir() else [source]
    if not files or not files[0].is_file():
        raise BagError(f'no MCAP file at {source}')
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with BagWriter(target, typestore=get_typestore(Stores.EMPTY)) as bag, files[0].open('rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message) and record.channel_id in channels:
                    channel = channels[record.channel_id]
                    if not bag.has_topic(channel.topic):
                        _add_recovered_topic(bag, channel, schemas[channel.schema_id])
                    bag.write(channel.topic, record.log_time, record.data)
        except (McapError, EOFError, ValueError, KeyError):
            pass  # the unfinished end of the file: stop at the last complete record
    return dict(bag.counts)


def _add_recovered_topic(bag: BagWriter, channel, schema) -> None:
    if schema.encoding != 'ros2msg':
        raise BagError(f'cannot recover {channel.topic}: schema encoding {schema.encoding!r}, expected ros2msg')
    text = schema.data.decode()
    typestore = get_typestore(Stores.EMPTY)
    typestore.register(_types_of_msgdef(text, schema.name))
    qos_text = channel.metadata.get('offered_qos_profiles', '')
    qos = [make_qos(q.get('reliability', 'reliable'), q.get('durability', 'volatile'),
                    history=q.get('history', 'keep_last'), depth=q.get('depth', 0))
           for q in (yaml.safe_load(qos_text) or []) if isinstance(q, dict)]
    bag.add_topic(channel.topic, schema.name, qos=qos, msgdef=(text, typestore.hash_rihs01(schema.name)))


def _types_of_msgdef(text: str, msgtype: str) -> dict:
    """The types of a concatenated ros2msg definition (``===`` separated ``MSG: pkg/Type`` parts)."""
    parts = re.split(r'^=+\n', text, flags=re.MULTILINE)
    types = dict(get_types_from_msg(parts[0], msgtype))
    for part in parts[1:]:
        header, _, body = part.partition('\n')
        name = header.removeprefix('MSG: ').strip()
        if '/msg/' not in name:
            name = name.replace('/', '/msg/', 1)
        types.update(get_types_from_msg(body, name))
    return types


# the recorder's sidecar ----------------------------------------------------------------------
def write_stats(bag_path: str | Path, stats: dict) -> Path:
    """Write the recorder's counts next to the bag's files (``<bag>/recording_stats.yaml``)."""
    target = Path(bag_path) / STATS_FILE
    return atomic_write(target, yaml.safe_dump(stats, sort_keys=False))


def read_stats(bag_path: str | Path) -> dict | None:
    """The recorder's counts of a bag, or None when it has no sidecar."""
    target = Path(bag_path) / STATS_FILE
    if not target.is_file():
        return None
    try:
        return yaml.safe_load(target.read_text())
    except yaml.YAMLError as exc:
        raise BagError(f'malformed {target}: {exc}') from exc
