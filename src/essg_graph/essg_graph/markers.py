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
keeps its Marker objects (building one costs ~70 us in rclpy), so an update costs what changed.
"""
from __future__ import annotations

import itertools
from collections.abc import Iterable

from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from essg_graph.drawing import label_color
from essg_graph.scene_graph import SceneGraph

# the 12 edges of a box as pairs of corner indices (corner bits: x, y, z)
_BOX_EDGES = [(a, b) for a, b in itertools.combinations(range(8), 2) if (a ^ b).bit_count() == 1]
_WHITE = (1.0, 1.0, 1.0)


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

    def full(self, graph: SceneGraph, stamp=None) -> MarkerArray:
        """Every marker of ``graph`` after a DELETEALL, each stamped with ``stamp`` when given."""
        clear = Marker(action=Marker.DELETEALL)
        clear.header.frame_id = self.frame_id
        nodes = {i: self._node_entry(graph, i) for i in sorted(graph.nodes)}
        links = {k: self._edge_entry(graph, k) for k in sorted(graph.edges)} if self.edges else {}
        self._nodes, self._links, self._incident = nodes, links, {}
        for key in links:
            self._link(key)
        out = [clear]
        for _, markers in itertools.chain(nodes.values(), links.values()):
            out += markers
        self._stamp(out[1:], stamp)
        return MarkerArray(markers=out)

    def update(self, graph: SceneGraph, nodes: Iterable[int], edges: Iterable[tuple[int, int]] = (),
               stamp=None) -> MarkerArray:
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
                out += self._deletes(old[1])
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
                    out += self._deletes(old[1])
        self._stamp(out, stamp)
        return MarkerArray(markers=out)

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

    def _deletes(self, markers: list[Marker]) -> list[Marker]:
        out = []
        for m in markers:
            gone = Marker(ns=m.ns, id=m.id, action=Marker.DELETE)
            gone.header.frame_id = self.frame_id
            out.append(gone)
        return out

    @staticmethod
    def _stamp(markers: list[Marker], stamp) -> None:
        if stamp is not None:
            for marker in markers:
                marker.header.stamp = stamp

    def _new(self, ns: str, marker_id: int, kind: int, rgb, alpha: float = 1.0) -> Marker:
        m = Marker(ns=ns, id=int(marker_id), type=kind, action=Marker.ADD)
        m.header.frame_id = self.frame_id
        m.pose.orientation.w = 1.0
        m.color = ColorRGBA(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=float(alpha))
        return m

    def _node_entry(self, graph: SceneGraph, node_id: int) -> tuple[tuple, list[Marker]]:
        """(what the node's markers show, its box and label markers): the cached entry when it shows the same."""
        node = graph.nodes[node_id]
        shown = (node.box, node.label, round(node.score, 2))
        cached = self._nodes.get(node_id)
        if cached is not None and cached[0] == shown:
            return cached
        lo, hi = node.box.min, node.box.max
        corners = [Point(x=float((hi if i & 1 else lo)[0]), y=float((hi if i & 2 else lo)[1]),
                         z=float((hi if i & 4 else lo)[2])) for i in range(8)]
        box = self._new('boxes', node_id, Marker.LINE_LIST, label_color(node.label))
        box.scale.x = self.line_width
        box.points = [corners[i] for edge in _BOX_EDGES for i in edge]
        text = self._new('labels', node_id, Marker.TEXT_VIEW_FACING, _WHITE)
        text.pose.position = Point(x=node.box.center[0], y=node.box.center[1], z=float(hi[2]) + self.text_size)
        text.scale.z = self.text_size
        text.text = f'{node.label} #{node.id} ({node.score:.2f})'
        return shown, [box, text]

    def _edge_entry(self, graph: SceneGraph, key: tuple[int, int]) -> tuple[tuple, list[Marker]]:
        """(what the edge's markers show, its arrow and predicate markers): the cached entry when it shows the same."""
        rel = graph.edges[key]
        a, b = graph.nodes[key[0]].box.center, graph.nodes[key[1]].box.center
        shown = (a, b, rel.predicate)
        cached = self._links.get(key)
        if cached is not None and cached[0] == shown:
            return cached
        suffix, marker_id = edge_marker(key)
        arrow = self._new('edges' + suffix, marker_id, Marker.ARROW, (0.8, 0.8, 0.8), 0.8)
        arrow.points = [Point(x=a[0], y=a[1], z=a[2]), Point(x=b[0], y=b[1], z=b[2])]
        arrow.scale.x, arrow.scale.y, arrow.scale.z = self.line_width * 0.7, self.line_width * 2.5, self.line_width * 4
        markers = [arrow]
        if self.edge_labels:
            text = self._new('predicates' + suffix, marker_id, Marker.TEXT_VIEW_FACING, (1.0, 0.9, 0.4))
            text.pose.position = Point(x=(a[0] + b[0]) / 2, y=(a[1] + b[1]) / 2, z=(a[2] + b[2]) / 2)
            text.scale.z = self.text_size * 0.7
            text.text = rel.predicate
            markers.append(text)
        return shown, markers


def apply_markers(screen: dict, array: MarkerArray) -> dict:
    """What a viewer (RViz, Foxglove) shows after ``array``: ``screen`` maps (ns, id) to the marker on
    screen; DELETEALL clears it, DELETE removes one, ADD / MODIFY sets one. Changed in place and
    returned, so the per-step updates of a recording replay into the graph's picture."""
    for m in array.markers:
        if m.action == Marker.DELETEALL:
            screen.clear()
        elif m.action == Marker.DELETE:
            screen.pop((m.ns, m.id), None)
        else:
            screen[(m.ns, m.id)] = m
    return screen


def graph_to_markers(graph: SceneGraph, *, frame_id: str = 'map', stamp=None, text_size: float = 0.1,
                     line_width: float = 0.015, edges: bool = True, edge_labels: bool = True) -> MarkerArray:
    """The full array of a graph: a DELETEALL, every node (box + label) and, optionally, every edge (arrow +
    predicate)."""
    return MarkerBuilder(frame_id=frame_id, text_size=text_size, line_width=line_width, edges=edges,
                         edge_labels=edge_labels).full(graph, stamp)
