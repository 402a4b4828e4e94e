"""The global scene graph as visualization_msgs/MarkerArray messages for RViz and Foxglove.

Namespaces and ids, stable for as long as a node or an edge lives: ``boxes`` (a wire-frame box
per node, coloured by label) and ``labels`` (label, id and score above the box), both with
id = node id; ``edges`` (an arrow subject -> object) and ``predicates`` (the predicate at the
arrow's middle), both with id = subject << 16 | object (``edge_marker``: node ids below 2^15
and 2^16; larger ones move the edge to a namespace ``edges/<s>.<o>`` named by the high bits,
so every edge keeps its own id).

One set of markers, two kinds of arrays (docs/visualisation.md):

- ``MarkerBuilder.full(graph)``: a DELETEALL first, then every marker: exactly the graph, for
  a subscriber that has nothing yet (a late joiner, a new episode);
- ``MarkerBuilder.update(graph, nodes, edges)``: only what changed since the builder's last
  array, from a fusion step's operations (``FusionStep.node_ops`` / ``edge_ops``): ADD (which is
  MODIFY) for the markers of nodes and edges that are new or look different (box, label, score to
  2 decimals, predicate, an end that moved) and DELETE for those of nodes and edges that are gone.

The builder remembers the markers it last sent; a node or edge whose markers would look the same
keeps its markers, so an update costs what changed. A marker is a small ``MarkerSpec`` (what it
shows), not an rclpy Marker: building a Marker costs ~70 us and rclpy's conversion of it on
publish ~200 us (its 12 nested messages), while ``MarkerBatch.to_cdr`` writes the CDR bytes of
the whole MarkerArray (``essg_common.cdr``) in ~15 us a marker, and the node publishes those bytes
(``Publisher.publish`` takes serialised messages). ``MarkerBatch.to_msg`` gives the rclpy MarkerArray of the same bytes
(a test holds them equal to rclpy's own serialisation).
"""
from __future__ import annotations

import itertools
import struct
from collections.abc import Iterable
from dataclasses import dataclass

from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from essg_common import cdr
from essg_graph.drawing import label_color
from essg_graph.scene_graph import SceneGraph

# the 12 edges of a box as pairs of corner indices (corner bits: x, y, z)
_BOX_EDGES = [(a, b) for a, b in itertools.combinations(range(8), 2) if (a ^ b).bit_count() == 1]
_WHITE = (1.0, 1.0, 1.0)
_ADD, _DELETE, _DELETEALL = Marker.ADD, Marker.DELETE, Marker.DELETEALL


@dataclass(frozen=True, slots=True)
class MarkerSpec:
    """One visualization_msgs/Marker as this package draws it (orientation identity, no lifetime,
    colours, texture or mesh): what ``MarkerBatch`` turns into a message or its CDR bytes."""

    ns: str
    id: int
    type: int = Marker.ARROW
    action: int = _ADD
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    points: tuple[tuple[float, float, float], ...] = ()
    text: str = ''

    def to_msg(self, frame_id: str, stamp=None) -> Marker:
        """The rclpy Marker (frame ``frame_id``, stamp ``stamp`` or 0)."""
        m = Marker(ns=self.ns, id=self.id, type=self.type, action=self.action, text=self.text)
        m.header.frame_id = frame_id
        if stamp is not None:
            m.header.stamp = stamp
        m.pose.position = Point(x=self.position[0], y=self.position[1], z=self.position[2])
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = self.scale
        m.color = ColorRGBA(r=self.rgba[0], g=self.rgba[1], b=self.rgba[2], a=self.rgba[3])
        m.points = [Point(x=x, y=y, z=z) for x, y, z in self.points]
        return m


class MarkerBatch:
    """A MarkerArray to send: its markers (``MarkerSpec``), frame and stamp; ``to_msg`` gives the rclpy
    message, ``to_cdr`` its serialised bytes (what ``Publisher.publish`` sends as they are)."""

    def __init__(self, markers: list[MarkerSpec], frame_id: str = 'map', stamp=None):
        self.markers, self.frame_id, self.stamp = markers, frame_id, stamp

    def __len__(self) -> int:
        return len(self.markers)

    def to_msg(self) -> MarkerArray:
        """The rclpy MarkerArray (what ``to_cdr`` writes the bytes of)."""
        return MarkerArray(markers=[m.to_msg(self.frame_id, self.stamp) for m in self.markers])

    def to_cdr(self) -> bytes:
        """The CDR (little endian, XCDR1 as rmw_fastrtps writes it) of ``to_msg()``, written directly."""
        header = cdr.header(self.stamp, self.frame_id)
        header += bytes(-len(header) % 4)       # a marker starts 4-byte aligned, so its ns does too
        buf = cdr.cdr_buffer()
        cdr.write_u32(buf, len(self.markers))
        for m in self.markers:
            _write_marker(buf, m, header)
        return bytes(buf)


_INT3 = struct.Struct('<3i')
_POSE_SCALE_COLOR = struct.Struct('<10d4f2iB')   # pose (orientation identity), scale, colour, lifetime 0, not locked
# the fields after a marker's points, before and after its text: all 4-byte aligned (no doubles), so the
# same bytes wherever they start: colors [], texture_resource '', texture (header 0 '', format '', data []),
# uv_coordinates []; then mesh_resource '', mesh_file (filename '', data []), mesh_use_embedded_materials false
_BEFORE_TEXT = cdr.U32.pack(0) + cdr.EMPTY_STRING + cdr.EMPTY_HEADER + cdr.EMPTY_STRING + cdr.U32.pack(0) * 2
_AFTER_TEXT = cdr.EMPTY_STRING * 2 + cdr.U32.pack(0) + b'\0'


def _write_marker(buf: bytearray, m: MarkerSpec, header: bytes) -> None:
    """One Marker in CDR; ``header`` = its std_msgs/Header, padded to 4 bytes. Every
    string is padded to 4 bytes too, so only the doubles need the buffer's length for their alignment."""
    cdr.pad(buf, 4)                # after the previous marker's last bool
    buf += header + cdr.padded_string(m.ns) + _INT3.pack(m.id, m.type, m.action)
    cdr.pad(buf, 8)
    buf += _POSE_SCALE_COLOR.pack(*m.position, 0.0, 0.0, 0.0, 1.0, *m.scale, *m.rgba, 0, 0, 0)
    cdr.pad(buf, 4)
    buf += cdr.U32.pack(len(m.points))
    if m.points:
        cdr.pad(buf, 8)
        buf += struct.pack(f'<{3 * len(m.points)}d', *itertools.chain.from_iterable(m.points))
    text = cdr.string(m.text)   # not padded_string: its cache would keep every score text ever drawn
    buf += _BEFORE_TEXT + text + bytes(-len(text) % 4) + _AFTER_TEXT


def edge_marker(key: tuple[int, int]) -> tuple[str, int]:
    """(namespace suffix, marker id) of the edge ``key`` = (subject, object): '' and s << 16 | o for ids that fit."""
    s, o = key
    high = (s >> 15, o >> 16)
    return ('' if high == (0, 0) else f'/{high[0]}.{high[1]}'), ((s & 0x7FFF) << 16) | (o & 0xFFFF)


class MarkerBuilder:
    """The markers of a graph: full arrays and per-step updates, reusing the markers of what did not change."""

    def __init__(self, *, frame_id: str = 'map', text_size: float = 0.1, line_width: float = 0.015,
                 edges: bool = True, edge_labels: bool = True):
        self.frame_id, self.text_size, self.line_width = frame_id, float(text_size), float(line_width)
        self.edges, self.edge_labels = edges, edge_labels
        # what the last array left on a subscriber's screen: (what it shows, markers) per node and per edge
        self._nodes: dict[int, tuple[tuple, list[Marker]]] = {}
        self._links: dict[tuple[int, int], tuple[tuple, list[Marker]]] = {}
        self._incident: dict[int, set[tuple[int, int]]] = {}   # node id -> keys in _links touching it

    def full(self, graph: SceneGraph, stamp=None) -> MarkerBatch:
        """Every marker of ``graph`` after a DELETEALL, each stamped with ``stamp`` when given."""
        nodes = {i: self._node_entry(graph, i) for i in sorted(graph.nodes)}
        links = {k: self._edge_entry(graph, k) for k in sorted(graph.edges)} if self.edges else {}
        self._nodes, self._links, self._incident = nodes, links, {}
        for key in links:
            self._link(key)
        out = [MarkerSpec('', 0, action=_DELETEALL)]
        for _, markers in itertools.chain(nodes.values(), links.values()):
            out += markers
        return MarkerBatch(out, self.frame_id, stamp)

    def update(self, graph: SceneGraph, nodes: Iterable[int], edges: Iterable[tuple[int, int]] = (),
               stamp=None) -> MarkerBatch:
        """The markers that changed since the last array: ADD for nodes and edges that are new or look
        different, DELETE for those gone; empty when nothing shows differently.

        ``nodes``, ``edges``: the ids and keys that were added, changed or removed since (a fusion step's
        operations); the edges of a node that changed are redrawn when their arrows moved.
        """
        nodes = set(nodes)
        edges = set(edges)
        for node_id in nodes:
            edges |= self._incident.get(node_id, set())
        out = []
        for node_id in sorted(nodes):
            old = self._nodes.get(node_id)
            if node_id in graph.nodes:
                entry = self._node_entry(graph, node_id)
                if entry is not old:
                    self._nodes[node_id] = entry
                    out += entry[1]
            elif old is not None:
                del self._nodes[node_id]
                out += _deletes(old[1])
        if self.edges:
            for key in sorted(edges):
                old = self._links.get(key)
                if key in graph.edges and key[0] in graph.nodes and key[1] in graph.nodes:
                    entry = self._edge_entry(graph, key)
                    if entry is not old:
                        self._links[key] = entry
                        self._link(key)
                        out += entry[1]
                elif old is not None:
                    self._unlink(key)
                    out += _deletes(old[1])
        return MarkerBatch(out, self.frame_id, stamp)

    def _link(self, key: tuple[int, int]) -> None:
        for node_id in key:
            self._incident.setdefault(node_id, set()).add(key)

    def _unlink(self, key: tuple[int, int]) -> None:
        del self._links[key]
        for node_id in key:
            keys = self._incident.get(node_id)
            if keys is not None:
                keys.discard(key)
                if not keys:
                    del self._incident[node_id]

    def _node_entry(self, graph: SceneGraph, node_id: int) -> tuple[tuple, list[MarkerSpec]]:
        """(what the node's markers show, its box and label markers): the cached entry when it shows the same."""
        node = graph.nodes[node_id]
        shown = (node.box, node.label, round(node.score, 2))
        cached = self._nodes.get(node_id)
        if cached is not None and cached[0] == shown:
            return cached
        lo, hi = node.box.bounds()
        corners = [((hi if i & 1 else lo)[0], (hi if i & 2 else lo)[1], (hi if i & 4 else lo)[2]) for i in range(8)]
        box = MarkerSpec('boxes', node_id, Marker.LINE_LIST, scale=(self.line_width, 0.0, 0.0),
                         rgba=(*label_color(node.label), 1.0),
                         points=tuple(corners[i] for edge in _BOX_EDGES for i in edge))
        center = node.box.center
        text = MarkerSpec('labels', node_id, Marker.TEXT_VIEW_FACING,
                          position=(float(center[0]), float(center[1]), float(hi[2]) + self.text_size),
                          scale=(0.0, 0.0, self.text_size), rgba=(*_WHITE, 1.0),
                          text=f'{node.label} #{node.id} ({node.score:.2f})')
        return shown, [box, text]

    def _edge_entry(self, graph: SceneGraph, key: tuple[int, int]) -> tuple[tuple, list[MarkerSpec]]:
        """(what the edge's markers show, its arrow and predicate markers): the cached entry when it shows the same."""
        rel = graph.edges[key]
        a, b = graph.nodes[key[0]].box.center, graph.nodes[key[1]].box.center
        shown = (a, b, rel.predicate)
        cached = self._links.get(key)
        if cached is not None and cached[0] == shown:
            return cached
        suffix, marker_id = edge_marker(key)
        a, b = tuple(float(v) for v in a), tuple(float(v) for v in b)
        w = self.line_width
        markers = [MarkerSpec('edges' + suffix, marker_id, Marker.ARROW, scale=(w * 0.7, w * 2.5, w * 4),
                              rgba=(0.8, 0.8, 0.8, 0.8), points=(a, b))]
        if self.edge_labels:
            markers.append(MarkerSpec('predicates' + suffix, marker_id, Marker.TEXT_VIEW_FACING,
                                      position=((a[0] + b[0]) / 2, (a[1] + b[1]) / 2, (a[2] + b[2]) / 2),
                                      scale=(0.0, 0.0, self.text_size * 0.7), rgba=(1.0, 0.9, 0.4, 1.0),
                                      text=rel.predicate))
        return shown, markers


def _deletes(markers: list[MarkerSpec]) -> list[MarkerSpec]:
    return [MarkerSpec(m.ns, m.id, action=_DELETE) for m in markers]


def apply_markers(screen: dict, array: MarkerArray | MarkerBatch) -> dict:
    """What a viewer (RViz, Foxglove) shows after ``array``: ``screen`` maps (ns, id) to the marker on
    screen (a Marker or a MarkerSpec); DELETEALL clears it, DELETE removes one, ADD / MODIFY sets one.
    Changed in place and returned, so the per-step updates of a recording replay into the graph's picture."""
    for m in array.markers:
        if m.action == _DELETEALL:
            screen.clear()
        elif m.action == _DELETE:
            screen.pop((m.ns, m.id), None)
        else:
            screen[(m.ns, m.id)] = m
    return screen


def graph_to_markers(graph: SceneGraph, *, frame_id: str = 'map', stamp=None, text_size: float = 0.1,
                     line_width: float = 0.015, edges: bool = True, edge_labels: bool = True) -> MarkerArray:
    """The full array of a graph: a DELETEALL, every node (box + label) and, optionally, every edge (arrow +
    predicate)."""
    return MarkerBuilder(frame_id=frame_id, text_size=text_size, line_width=line_width, edges=edges,
                         edge_labels=edge_labels).full(graph, stamp).to_msg()
