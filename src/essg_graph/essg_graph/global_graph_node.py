"""The global_graph node: fuses local scene graphs into the global one and serves it (docs/topics.md).

In:  essg/local_graph (essg_interfaces/SceneGraph with points; reliable, depth 5).
Out: essg/global_graph (SceneGraph, reliable + transient local, depth 1), essg/graph_update
     (SceneGraphUpdate of each step, reliable, depth 10), essg/graph_markers (MarkerArray,
     reliable + transient local, depth 1: what changed since the last array, from the fusion
     step's operations; the full array, DELETEALL first, when a subscriber joins, when the graph
     starts again and every ``markers.full_every`` arrays; docs/visualisation.md).
Services: essg/get_graph (GetGraph, optional label filter), essg/save_graph (SaveGraph, node-link
     JSON or PNG), essg/reset_graph (std_srvs/Trigger).

A local graph of a new episode number starts a new global graph (one of an older episode is
stale and dropped, unless it is a step 0: its source restarted); one of an (episode, step)
already fused is not fused again (the graph is re-published instead). A local graph that is
rejected (points of unknown nodes, NaN, a malformed message, a foreign frame) is logged (once
per reason, throttled), counted as dropped and answered with the unchanged global graph stamped
with its (episode, step), so that a lock-step loop goes on (a rejected first graph of a new
episode answers with the new episode's empty graph); a node of an unknown label is left out of
the fusion alone (logged and counted the same way). The fusion itself is essg_graph.fusion; its
parameters are ROS parameters ``fusion.<name>``.

Persistence (docs/fusion.md): with a state directory (``state_dir``, or ``$ESSG_STATE_DIR/<node>``
that `essg launch` sets) the whole fusion state is written after every ``state_every`` fused
local graphs, when a new graph starts and at shutdown, and each local graph fused in between is
appended to a journal (``journal``), always before its graph is published (essg_graph.persistence);
a node that starts and finds a snapshot continues its graph and fuses the journal's local graphs
again, so a respawn after a crash loses nothing.
"""
from __future__ import annotations

import os
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, Quaternion
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, UnsupportedEventTypeError
from rclpy.node import Node
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from essg_common.components import Component
from essg_common.config import Config, param
from essg_common.errors import EssgError
from essg_common.node_runner import run_component
from essg_common.parameters import declare_params
from essg_common.qos import LATCHED, UPDATES, keep_last
from essg_common.throttle import ReasonThrottle
from essg_graph.conversions import (
    ConversionError,
    GraphHead,
    fusion_step_to_cdr,
    graph_to_cdr,
    graph_to_msg,
    local_graph_from_cdr,
    local_graph_head_from_cdr,
)
from essg_graph.drawing import draw_graph
from essg_graph.errors import EssgGraphError
from essg_graph.fusion import FusionParams, GlobalGraphFusion, Op
from essg_graph.labels import CLASS_INDEX, OBJECT_CLASSES
from essg_graph.markers import MarkerBuilder
from essg_graph.persistence import (
    JOURNAL_FILE,
    SNAPSHOT_FILE,
    Journal,
    Snapshot,
    SnapshotError,
    load_snapshot,
    new_generation,
    read_journal,
    save_snapshot,
)
from essg_interfaces.msg import GraphStats, SceneGraphUpdate
from essg_interfaces.msg import SceneGraph as SceneGraphMsg
from essg_interfaces.srv import GetGraph, SaveGraph


@dataclass(frozen=True)
class GlobalGraphParams(Config):
    """The global_graph node's own parameters (the fusion's are FusionParams, under ``fusion.``)."""

    frame_id: str = param('map', 'frame of every box and point (LSSGs in another frame are dropped)')
    output_dir: str = param('', 'where save_graph writes relative or empty paths; empty: $ESSG_ROOT/out/graphs '
                            '(or ./out/graphs)')
    publish_period: float = param(
        0.0, 's: publish global_graph and graph_markers at most this often (the last state always goes out '
        'within it); every update is still fused and published on graph_update. 0: after every fusion step '
        '(lock-step). Free-running robots: building and sending the markers of a large graph costs more than a '
        'camera period', low=0.0)
    queue_depth: int = param(5, 'local graphs held while fusing (reliable, keep-last): a free-running camera that '
                             'outpaces fusion for a moment loses none within this many', low=1)
    state_dir: str = param('', "directory of the graph's snapshot (docs/fusion.md, Persistence): a node that starts "
                           "and finds one continues its graph; '' = $ESSG_STATE_DIR/<node name> when set (essg launch "
                           'gives each launch its own), else no persistence')
    state_every: int = param(20, 'write the whole snapshot after every this many fused local graphs (before their '
                             'graph is published), when a new graph starts, and at shutdown; 0 = at shutdown only',
                             low=0)
    journal: bool = param(True, 'between snapshots, append each fused local graph (its message bytes) to a journal '
                          'before its graph is published; a resumed node fuses them again, so a crash loses none '
                          'whatever state_every is (false: the local graphs since the last snapshot are lost)')


@dataclass(frozen=True)
class MarkerParams(Config):
    """How the graph is drawn on essg/graph_markers (under ``markers.``)."""

    edges: bool = param(True, 'draw an arrow per edge in graph_markers')
    edge_labels: bool = param(True, 'write predicates at the arrows')
    text_size: float = param(0.1, 'metres; height of marker texts', low=0.0, low_exclusive=True)
    full_every: int = param(
        20, 'graph_markers carries what changed since the last array; every this many arrays it carries the '
        'full graph instead (DELETEALL first), so that a bag player or a late joiner that missed the '
        'subscriber-joined full array is whole again within it; 0 = only when a subscriber joins and when the '
        'graph starts again', low=0)


def _source_msg(head: GraphHead) -> SceneGraphMsg:
    """A SceneGraph message of a local graph's head alone (no nodes, edges, points): what the node keeps of the
    step it answers (stamp, episode, step, scene, camera pose)."""
    x, y, z, qx, qy, qz, qw = head.camera_pose
    pose = Pose(position=Point(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))
    header = Header(stamp=Time(sec=head.stamp[0], nanosec=head.stamp[1]), frame_id=head.frame_id)
    return SceneGraphMsg(header=header, episode=head.episode, step=head.step, scene=head.scene, camera_pose=pose)


class SaveError(EssgGraphError):
    """A save_graph request names a file outside the output directory, an existing file or a wrong format."""


def save_target(output_dir: Path, requested: str, format_: str, episode: int, step: int, *,
                overwrite: bool = False) -> tuple[Path, str]:
    """(file, format) of a save request, confined to ``output_dir``; SaveError says what is refused."""
    fmt = (format_ or 'json').strip().lower()
    if fmt not in ('json', 'png'):
        raise SaveError(f"unknown format {format_!r} (use 'json' or 'png')")
    name = Path(requested) if requested else Path(f'gssg_e{episode}_s{step}.{fmt}')
    if name.is_absolute() or '..' in name.parts or str(requested).startswith('~'):
        raise SaveError(f'path {requested!r} must be relative to the output directory, without ".."')
    if name.suffix and name.suffix.lower() != f'.{fmt}':
        raise SaveError(f'path {requested!r} does not end in .{fmt} (the format asked for)')
    path = (output_dir / name).with_suffix(f'.{fmt}') if not name.suffix else output_dir / name
    if output_dir.resolve() not in (path.resolve(), *path.resolve().parents):
        raise SaveError(f'path {requested!r} leaves the output directory {output_dir}')
    if path.exists() and not overwrite:
        raise SaveError(f'{path} exists already (set overwrite to replace it)')
    return path, fmt


class GlobalGraphNode(Node):
    """Fuses local graphs into the global one; publishes it, its updates and markers; serves it."""

    def __init__(self, **node_kwargs):
        super().__init__('global_graph', **node_kwargs)
        p = declare_params(self, GlobalGraphParams)
        markers = declare_params(self, MarkerParams, prefix='markers.')
        self.params = declare_params(self, FusionParams, prefix='fusion.')
        self.frame_id = p.frame_id
        self.output_dir = Path(os.path.expanduser(p.output_dir) if p.output_dir else
                               Path(os.environ.get('ESSG_ROOT', '.')) / 'out' / 'graphs')
        self.markers = MarkerBuilder(frame_id=self.frame_id, edges=markers.edges, edge_labels=markers.edge_labels,
                                     text_size=markers.text_size)
        self.markers_full_every = markers.full_every
        self._markers_full = True                  # the next array is a full one (nothing sent yet)
        self._marker_arrays = 0                    # arrays since the last full one
        self._marker_nodes: set[int] = set()       # node ids and edge keys changed since the last array
        self._marker_edges: set[tuple[int, int]] = set()
        self.publish_period = p.publish_period
        self.queue_depth = p.queue_depth
        self.fusion = GlobalGraphFusion(self.params)
        self._episode: int | None = None
        self._fused_steps: set[int] = set()
        self._last_msg: SceneGraphMsg | None = None
        self.state_file = self._state_file(p.state_dir)
        self.journal_file = self.state_file.with_name(JOURNAL_FILE) if self.state_file is not None else None
        self.state_every = p.state_every
        self.journal_enabled = p.journal
        self._journal: Journal | None = None      # the local graphs fused since the snapshot (journal_enabled)
        self._journal_episode: int | None = None  # the episode of the snapshot the journal continues
        self._unsaved = 0                         # fused local graphs not yet in the snapshot
        self._resumed: Snapshot | None = None     # until the first local graph after a resume
        self.fused = self.dropped = 0
        self.skipped_nodes = 0                    # local nodes left out for bad input (unknown labels)
        self._throttle = ReasonThrottle(10.0)
        if self.state_file is not None:
            self._resume()

        self.pub_graph = self.create_publisher(SceneGraphMsg, 'essg/global_graph', LATCHED)
        self.pub_update = self.create_publisher(SceneGraphUpdate, 'essg/graph_update', UPDATES)
        try:   # a subscriber that joins gets the full array (the latched last array may be an update)
            self.pub_markers = self.create_publisher(
                MarkerArray, 'essg/graph_markers', LATCHED,
                event_callbacks=PublisherEventCallbacks(matched=self._on_markers_matched))
        except UnsupportedEventTypeError:   # an RMW without matched events: full_every alone heals late joiners
            self.pub_markers = self.create_publisher(MarkerArray, 'essg/graph_markers', LATCHED)
        self.pub_stats = self.create_publisher(GraphStats, 'essg/graph_stats', UPDATES)
        # raw: read from its bytes (local_graph_from_cdr), not built as an rclpy message per node and edge
        self.create_subscription(SceneGraphMsg, 'essg/local_graph', self.on_local_graph, keep_last(self.queue_depth),
                                 raw=True)
        self.create_service(GetGraph, 'essg/get_graph', self.on_get_graph)
        self.create_service(SaveGraph, 'essg/save_graph', self.on_save_graph)
        self.create_service(Trigger, 'essg/reset_graph', self.on_reset_graph)
        self._pending: SceneGraphMsg | None = None    # the source of a graph not yet published
        self._published_at = 0.0
        if self.publish_period > 0:
            # steady time: under use_sim_time a replay without /clock would never fire a ROS-time timer
            self.create_timer(min(self.publish_period, 0.1), self._publish_pending,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._publish_graph(self._last_msg)
        verifier = (f', node verifier {self.params.node_verifier} at {self.params.verifier_threshold}'
                    if self.params.node_verifier else '')
        self.get_logger().info(f'global graph ready (frame {self.frame_id}, alignment {self.params.alignment}, '
                               f'threshold {self.params.alignment_threshold}{verifier})')

    # fusion ---------------------------------------------------------------------------------------
    def on_local_graph(self, data: bytes) -> None:
        """Handle an essg/local_graph message (its bytes): fuse it into the global graph, publish the update and
        graph. Bytes that are not even a SceneGraph's header and (episode, step) are logged and dropped."""
        try:
            head, local, error = *local_graph_from_cdr(data), None
        except ConversionError as exc:
            try:
                head, local, error = local_graph_head_from_cdr(data), None, str(exc)
            except ConversionError as unreadable:
                self.dropped += 1
                line = self._throttle('reject:unreadable', f'local graph dropped: {unreadable}')
                if line is not None:
                    self.get_logger().error(line)
                return
        self._on_local_graph(_source_msg(head), local, error, data)

    def _on_local_graph(self, msg: SceneGraphMsg, local, error: str | None, data: bytes | None = None) -> None:
        """Fuse ``local`` of ``msg`` (its header, (episode, step), scene and camera pose only), or reject it
        with ``error`` (its bytes did not read as a local graph); ``data``: the message's bytes (the journal's)."""
        log = self.get_logger()
        where = f'local graph (episode {msg.episode}, step {msg.step})'
        new_episode = self._episode is None or msg.episode != self._episode
        resumed, self._resumed = self._resumed, None
        if resumed is not None and not new_episode and msg.step == 0 and resumed.last_step > 0:
            log.info(f'{where}: step 0 of the resumed episode (resumed at step {resumed.last_step}): its source '
                     'restarted; a new global graph')
            new_episode = True
        if new_episode and self._episode is not None and msg.episode < self._episode and msg.step != 0:
            # a late message of an earlier episode; a restarted source begins again at step 0
            log.warning(f'{where} is stale (the current episode is {self._episode}); dropped')
            self.dropped += 1
            return
        if msg.header.frame_id and msg.header.frame_id != self.frame_id:
            self._reject(msg, new_episode, f'frame {msg.header.frame_id!r} is not {self.frame_id!r}')
            return
        if not new_episode and msg.step in self._fused_steps:
            log.info(f'{where} was fused already; re-publishing the global graph')
            self._publish_graph(self._last_msg)
            return
        if error is not None:
            self._reject(msg, new_episode, error)
            return
        # a new episode fuses into a fresh graph, swapped in only when the message was good
        fusion = GlobalGraphFusion(self.params) if new_episode else self.fusion
        if new_episode:
            fusion.reset(scene=msg.scene, episode=msg.episode)
        start = time.perf_counter()
        try:
            result = fusion.fuse(local, msg.step)
        except EssgError as exc:
            self._reject(msg, new_episode, str(exc), fusion if new_episode else None)
            return
        elapsed = (time.perf_counter() - start) * 1e3
        self._log_skipped(where, result.skipped)
        if new_episode:
            if self._episode is not None:
                log.info(f'episode {msg.episode} began: new global graph (episode {self._episode} had '
                         f'{len(self.fusion.graph.nodes)} nodes)')
            self.fusion, self._episode, self._fused_steps = fusion, msg.episode, set()
            self._markers_full = True
        self._marker_nodes.update(op.node_id for op in result.node_ops)
        self._marker_edges.update(op.key for op in result.edge_ops)
        self._fused_steps.add(msg.step)
        self._last_msg = msg
        self.fused += 1
        self._unsaved += 1
        self._persist(data)       # before the graph goes out: what others act on is on disk
        self.pub_update.publish(fusion_step_to_cdr(result, stamp=msg.header.stamp, frame_id=self.frame_id))
        self._pending = msg
        self._publish_pending()
        g = fusion.graph
        self.pub_stats.publish(GraphStats(
            header=self._header(msg), episode=msg.episode, step=msg.step, nodes=len(g.nodes), edges=len(g.edges),
            candidates=len(fusion.candidates.nodes) - len(g.nodes), removed=result.count(Op.REMOVE),
            fusion_ms=float(elapsed), local_graphs_fused=self.fused, local_graphs_dropped=self.dropped))
        # DEBUG, not INFO: rclpy's logger finds its caller's source line on every enabled call (~0.7 ms a line)
        log.debug(f'{result.summary()} -> {len(g.nodes)} nodes, {len(g.edges)} edges ({elapsed:.1f} ms)')

    def _reject(self, msg: SceneGraphMsg, new_episode: bool, reason: str,
                fresh: GlobalGraphFusion | None = None) -> None:
        """A local graph that cannot be fused: log it (once per reason), count it, and answer its (episode, step)
        with the unchanged global graph, so that a lock-step loop (docs/topics.md) is not left waiting for it.

        The first local graph of a new episode answers with that episode's empty graph (``fresh``, or a new one):
        the graph of the old episode never goes out under the new episode's number.
        """
        self.dropped += 1
        line = self._throttle(f'reject:{_reason_key(reason)}',
                              f'local graph (episode {msg.episode}, step {msg.step}) dropped: {reason}; the unchanged '
                              'global graph answers its step')
        if line is not None:
            self.get_logger().error(line)
        if new_episode:
            if fresh is None:
                fresh = GlobalGraphFusion(self.params)
                fresh.reset(scene=msg.scene, episode=msg.episode)
            if self._episode is not None:
                self.get_logger().info(f'episode {msg.episode} began: new global graph (episode {self._episode} '
                                       f'had {len(self.fusion.graph.nodes)} nodes)')
            self.fusion, self._episode, self._fused_steps = fresh, msg.episode, set()
            self._last_msg, self._pending = None, None
            self._markers_full = True
        # the step's stamp and number; the camera pose of the last fused local graph (the rejected one's may be bad)
        source = SceneGraphMsg(header=self._header(msg), episode=msg.episode, step=msg.step, scene=msg.scene)
        if self._last_msg is not None:
            source.camera_pose = self._last_msg.camera_pose
        self._pending = source
        self._publish_pending()
        g = self.fusion.graph
        self.pub_stats.publish(GraphStats(
            header=self._header(msg), episode=msg.episode, step=msg.step, nodes=len(g.nodes), edges=len(g.edges),
            candidates=len(self.fusion.candidates.nodes) - len(g.nodes), removed=0, fusion_ms=0.0,
            local_graphs_fused=self.fused, local_graphs_dropped=self.dropped))

    def _log_skipped(self, where: str, skipped: dict[int, str]) -> None:
        """Count the local nodes the fusion left out for bad input (an unknown label); WARN once per reason."""
        for node_id, reason in sorted(skipped.items()):
            if reason == 'no points' or 'min_points_new_node' in reason:
                continue   # ordinary: too small or too far to become a node
            self.skipped_nodes += 1
            line = self._throttle(f'skip:{_reason_key(reason)}', f'{where}: node {node_id} left out: {reason} '
                                  f'({self.skipped_nodes} local nodes left out so far); the rest is fused')
            if line is not None:
                self.get_logger().warning(line)

    def _header(self, msg: SceneGraphMsg | None) -> Header:
        """The frame id, and the stamp of the local graph the state comes from (else the node clock's now)."""
        header = Header(frame_id=self.frame_id)
        header.stamp = msg.header.stamp if msg is not None else self.get_clock().now().to_msg()
        return header

    def _graph_cdr(self, source: SceneGraphMsg | None) -> bytes:
        """The global graph's serialised message (conversions.graph_to_cdr: a fifth of rclpy's cost); with
        ``source``, stamped with its time, (episode, step) and camera pose."""
        if source is None:
            return graph_to_cdr(self.fusion.graph, stamp=self._header(None).stamp, frame_id=self.frame_id)
        # a rejected step is answered under its number
        return graph_to_cdr(self.fusion.graph, stamp=source.header.stamp, frame_id=self.frame_id,
                            episode=source.episode, step=source.step, camera_pose=source.camera_pose)

    def _publish_pending(self) -> None:
        """Publish the graph of the latest fused step now, or when publish_period has passed."""
        if self._pending is None or time.monotonic() - self._published_at < self.publish_period:
            return
        source, self._pending = self._pending, None
        self._publish_graph(source)

    def _publish_graph(self, source: SceneGraphMsg | None) -> None:
        self._published_at = time.monotonic()
        self.pub_graph.publish(self._graph_cdr(source))
        self._publish_markers(self._header(source).stamp)

    def _publish_markers(self, stamp) -> None:
        """What changed since the last array (nothing: no array), or the full array when one is due."""
        due = self.markers_full_every and self._marker_arrays + 1 >= self.markers_full_every
        if self._markers_full or due:
            array = self.markers.full(self.fusion.graph, stamp=stamp)
            self._markers_full, self._marker_arrays = False, 0
        else:
            array = self.markers.update(self.fusion.graph, self._marker_nodes, self._marker_edges, stamp=stamp)
            if not array.markers:
                return
            self._marker_arrays += 1
        self._marker_nodes, self._marker_edges = set(), set()
        self.pub_markers.publish(array.to_cdr())   # the CDR bytes: a tenth of rclpy's cost (markers.py)

    def _on_markers_matched(self, info) -> None:
        """A subscriber joined essg/graph_markers: send it (and the others) the full array now."""
        if info.total_count_change > 0:
            self._markers_full = True
            self._publish_markers(self._header(self._last_msg).stamp)

    # persistence ----------------------------------------------------------------------------------
    def _state_file(self, state_dir: str) -> Path | None:
        """The snapshot file: under ``state_dir``, else $ESSG_STATE_DIR/<node name>, else None (no persistence)."""
        if state_dir:
            return Path(os.path.expanduser(state_dir)) / SNAPSHOT_FILE
        root = os.environ.get('ESSG_STATE_DIR', '')
        if not root:
            return None
        return Path(root) / self.get_fully_qualified_name().strip('/').replace('/', '_') / SNAPSHOT_FILE

    def _resume(self) -> None:
        """Continue the graph of the snapshot in the state directory, if there is a usable one."""
        log = self.get_logger()
        if not self.state_file.is_file():
            journal = ', each local graph in between on a journal' if self.journal_enabled else ''
            log.info(f'persisting the global graph to {self.state_file} (every {self.state_every} fused local '
                     f'graphs{journal} and at shutdown)' if self.state_every else
                     f'persisting the global graph to {self.state_file} at shutdown')
            return
        try:
            snap = load_snapshot(self.state_file, self.params)
        except SnapshotError as exc:
            log.error(f'not resuming the persisted graph: {exc}; starting with an empty one')
            return
        self.fusion, self._episode, self._fused_steps = snap.fusion, snap.episode, set(snap.fused_steps)
        self.fused = int(snap.extra.get('fused', 0))
        self.dropped = int(snap.extra.get('dropped', 0))
        self._resumed = snap
        if snap.episode is not None:   # what the graph's messages take from their source: stamp, camera pose
            source = SceneGraphMsg(header=Header(frame_id=self.frame_id, stamp=Time(sec=snap.stamp[0],
                                                                                  nanosec=snap.stamp[1])),
                                   episode=snap.episode, step=max(snap.last_step, 0),
                                   scene=self.fusion.graph.scene)
            pose = snap.extra.get('camera_pose')
            if isinstance(pose, list) and len(pose) == 7:
                p, q = source.camera_pose.position, source.camera_pose.orientation
                p.x, p.y, p.z, q.x, q.y, q.z, q.w = (float(v) for v in pose)
            self._last_msg = source
        written = max(0.0, time.time() - snap.saved_at)
        journal = f'; {self._replay_journal(snap)}' if snap.journal and snap.episode is not None else ''
        g = self.fusion.graph
        log.warning(f'resumed the global graph of episode {snap.episode} ({g.scene or "no scene"}) at step '
                    f'{snap.last_step} from {self.state_file} (written {written:.1f} s ago{journal}): '
                    f'{len(g.nodes)} nodes, {len(g.edges)} edges, '
                    f'{len(self.fusion.candidates.nodes) - len(g.nodes)} candidates')
        if self.journal_enabled and self.state_every and snap.episode is not None:
            self.save_state()   # the re-fused local graphs into a snapshot of their own, and a new journal

    def _persist(self, data: bytes | None) -> None:
        """After a fusion step: the whole snapshot when one is due (every state_every fused local graphs, and
        when a new graph started), else the local graph's bytes on the journal (journal_enabled)."""
        if self.state_file is None or not self.state_every:
            return
        if not self.journal_enabled:
            if self._unsaved >= self.state_every:
                self.save_state()
            return
        if self._unsaved >= self.state_every or self._journal is None or data is None \
                or self._episode != self._journal_episode:
            self.save_state()
            return
        try:
            self._journal.append(data)
        except SnapshotError as exc:
            self.get_logger().error(f'{exc}; writing the whole snapshot instead', throttle_duration_sec=10.0)
            self.save_state()

    def _replay_journal(self, snap: Snapshot) -> str:
        """Fuse again the local graphs the journal of ``snap`` holds (after ``_resume`` took its state); a note
        on what was re-fused and left out."""
        records, note = read_journal(self.journal_file, snap.journal)
        fused = 0
        for data in records:
            try:
                head, local = local_graph_from_cdr(data)
                if head.episode != self._episode or head.step in self._fused_steps:
                    continue
                self.fusion.fuse(local, head.step)
            except EssgError as exc:
                note = f'a journal record could not be fused again ({exc}); the rest was left out'
                break
            self._fused_steps.add(head.step)
            self._last_msg = _source_msg(head)
            self.fused += 1
            fused += 1
        snap.fused_steps = set(self._fused_steps)
        text = f'{fused} local graphs fused again from the journal'
        return f'{text}; {note}' if note and note != 'no journal' else text

    def save_state(self) -> None:
        """Write the snapshot now (atomically) and start its journal; an error is logged, never fatal."""
        if self.state_file is None:
            return
        extra = {'fused': self.fused, 'dropped': self.dropped, 'node': self.get_fully_qualified_name()}
        stamp = (0, 0)
        if self._last_msg is not None:
            stamp = (self._last_msg.header.stamp.sec, self._last_msg.header.stamp.nanosec)
            p, q = self._last_msg.camera_pose.position, self._last_msg.camera_pose.orientation
            extra['camera_pose'] = [p.x, p.y, p.z, q.x, q.y, q.z, q.w]
        generation = new_generation() if self.journal_enabled else 0
        snap = Snapshot(self.fusion, self._episode, set(self._fused_steps), stamp=stamp, extra=extra,
                        journal=generation)
        try:
            save_snapshot(self.state_file, snap)
            self._unsaved = 0
        except SnapshotError as exc:   # the previous snapshot and its journal stay: consistent, only older
            self.get_logger().error(f'{exc}; the graph goes on unpersisted', throttle_duration_sec=10.0)
            return
        self._close_journal()
        if generation:
            try:
                self._journal = Journal(self.journal_file, generation)
                self._journal_episode = self._episode
            except SnapshotError as exc:   # the next step writes the whole snapshot again
                self.get_logger().error(f'{exc}; the next step writes the snapshot again', throttle_duration_sec=10.0)

    def _close_journal(self) -> None:
        if self._journal is not None:
            self._journal.close()
            self._journal = None

    def on_shutdown(self) -> None:
        """The last snapshot (a clean stop leaves the graph on disk for the next start)."""
        if self.state_file is not None and (self._unsaved or not self.state_file.exists()) \
                and self._episode is not None:
            self.save_state()
        self._close_journal()

    # services -------------------------------------------------------------------------------------
    def on_get_graph(self, request, response):
        """Serve essg/get_graph: the global graph, or its nodes of one label when ``request.label`` is set."""
        label = request.label.strip()
        if label and label not in CLASS_INDEX:
            response.success = False
            response.message = f'unknown label {label!r}: not one of the {len(OBJECT_CLASSES)} object classes'
            return response
        graph = self.fusion.graph.by_label(label) if label else self.fusion.graph
        response.graph = graph_to_msg(graph, header=self._header(self._last_msg))
        response.success = True
        response.message = f'no node with label {label!r}' if label and not graph.nodes else ''
        return response

    def on_save_graph(self, request, response):
        """Serve essg/save_graph: write the global graph as JSON or PNG, confined to output_dir."""
        g = self.fusion.graph
        try:
            path, fmt = save_target(self.output_dir, request.path, request.format, g.episode, g.step,
                                    overwrite=bool(request.overwrite))
            written = g.save_json(path) if fmt == 'json' else draw_graph(g, path)
        except (OSError, EssgError) as exc:
            response.success, response.message = False, f'cannot save the graph: {exc}'
            self.get_logger().error(response.message)
            return response
        response.success, response.path = True, str(written)
        response.message = f'{len(g.nodes)} nodes, {len(g.edges)} edges'
        self.get_logger().info(f'saved the global graph to {written}')
        return response

    def on_reset_graph(self, request, response):
        """Serve essg/reset_graph (Trigger): empty the global graph and publish the empty graph."""
        n = len(self.fusion.graph.nodes)
        self.fusion.reset()
        self._episode, self._fused_steps, self._last_msg, self._pending = None, set(), None, None
        self._resumed, self._unsaved = None, 0
        self._markers_full = True
        if self.state_file is not None:
            self._close_journal()
            self.state_file.unlink(missing_ok=True)   # a respawn must not bring the old graph back
            self.journal_file.unlink(missing_ok=True)
        self._publish_graph(None)
        response.success, response.message = True, f'global graph reset ({n} nodes dropped)'
        self.get_logger().info(response.message)
        return response


def _reason_key(reason: str) -> str:
    """A reason without its numbers (node ids, values): one log line per kind of reason, not per node."""
    return re.sub(r'[-+]?\d[\d.eE+-]*', '#', reason)


COMPONENT = Component(GlobalGraphNode,
                      'global_graph',
                      config_errors=(EssgError,),
                      on_exit=GlobalGraphNode.on_shutdown)


def main(args=None) -> int:
    """Run the global graph node until shutdown; return the process exit status."""
    return run_component(COMPONENT, args)


if __name__ == '__main__':
    sys.exit(main())
