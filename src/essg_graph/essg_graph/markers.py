"""The global scene graph as a visualization_msgs/MarkerArray for RViz and Foxglove.

Namespaces: ``boxes`` (a wire-frame box per node, id = node id, coloured by label),
``labels`` (label, id and score above each box, id = node id), ``edges`` (an arrow
subject -> object per edge) and ``predicates`` (the predicate at each arrow's middle). The
first marker is a DELETEALL, so the array always shows exactly the current graph.

Building a Marker message costs ~70 us in rclpy; ``MarkerBuilder`` keeps the markers of
unchanged nodes and edges from one call to the next, so a step pays only for what changed.
"""
from __future__ import annotations

import itertools

from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from essg_graph.drawing import label_color
from essg_graph.scene_graph import SceneGraph

# the 12 edges of a box as pairs of corner indices (corner bits: x, y, z)
_BOX_EDGES = [(a, b) for a, b in itertools.combinations(range(8), 2) if (a ^ b).bit_count() == 1]
_WHITE = (1.0, 1.0, 1.0)


class MarkerBuilder:
    """Markers of a graph, reusing those of nodes and edges that did not change since the last call."""

    def __init__(self, *, frame_id: str = 'map', text_size: float = 0.1, line_width: float = 0.015,
                 edges: bool = True, edge_labels: bool = True):
        self.frame_id, self.text_size, self.line_width = frame_id, float(text_size), float(line_width)
        self.edges, self.edge_labels = edges, edge_labels
        self._nodes: dict[int, tuple[tuple, list[Marker]]] = {}   # node id -> (what it shows, markers)
        self._links: dict[tuple[int, int], tuple[tuple, list[Marker]]] = {}
        self._link_ids: dict[tuple[int, int], int] = {}

    def build(self, graph: SceneGraph, stamp=None) -> MarkerArray:
        """The MarkerArray of ``graph`` (a DELETEALL first), each marker stamped with ``stamp`` when given."""
        clear = Marker(action=Marker.DELETEALL)
        clear.header.frame_id = self.frame_id
        out = [clear]
        self._nodes = {i: self._node_markers(graph, i) for i in sorted(graph.nodes)}
        for _, markers in self._nodes.values():
            out += markers
        if self.edges:
            self._links = {k: self._edge_markers(graph, k) for k in sorted(graph.edges)}
            for _, markers in self._links.values():
                out += markers
        for marker in out[1:]:
            if stamp is not None:
                marker.header.stamp = stamp
        return MarkerArray(markers=out)

    def _new(self, ns: str, marker_id: int, kind: int, rgb, alpha: float = 1.0) -> Marker:
        m = Marker(ns=ns, id=int(marker_id), type=kind, action=Marker.ADD)
        m.header.frame_id = self.frame_id
        m.pose.orientation.w = 1.0
        m.color = ColorRGBA(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=float(alpha))
        return m

    def _node_markers(self, graph: SceneGraph, node_id: int) -> tuple[tuple, list[Marker]]:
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

    def _edge_markers(self, graph: SceneGraph, key: tuple[int, int]) -> tuple[tuple, list[Marker]]:
        rel = graph.edges[key]
        a, b = graph.nodes[key[0]].box.center, graph.nodes[key[1]].box.center
        shown = (a, b, rel.predicate)
        cached = self._links.get(key)
        if cached is not None and cached[0] == shown:
            return cached
        marker_id = self._link_ids.setdefault(key, len(self._link_ids))
        arrow = self._new('edges', marker_id, Marker.ARROW, (0.8, 0.8, 0.8), 0.8)
        arrow.points = [Point(x=a[0], y=a[1], z=a[2]), Point(x=b[0], y=b[1], z=b[2])]
        arrow.scale.x, arrow.scale.y, arrow.scale.z = self.line_width * 0.7, self.line_width * 2.5, self.line_width * 4
        markers = [arrow]
        if self.edge_labels:
            text = self._new('predicates', marker_id, Marker.TEXT_VIEW_FACING, (1.0, 0.9, 0.4))
            text.pose.position = Point(x=(a[0] + b[0]) / 2, y=(a[1] + b[1]) / 2, z=(a[2] + b[2]) / 2)
            text.scale.z = self.text_size * 0.7
            text.text = rel.predicate
            markers.append(text)
        return shown, markers


def graph_to_markers(graph: SceneGraph, *, frame_id: str = 'map', stamp=None, text_size: float = 0.1,
                     line_width: float = 0.015, edges: bool = True, edge_labels: bool = True) -> MarkerArray:
    """Markers of every node (box + label) and, optionally, every edge (arrow + predicate)."""
    return MarkerBuilder(frame_id=frame_id, text_size=text_size, line_width=line_width, edges=edges,
                         edge_labels=edge_labels).build(graph, stamp)
