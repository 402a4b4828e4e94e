"""The global scene graph as a visualization_msgs/MarkerArray for RViz and Foxglove.

Namespaces: ``boxes`` (a wire-frame box per node, id = node id, coloured by label),
``labels`` (the label and id above each box), ``edges`` (an arrow subject -> object per
edge) and ``predicates`` (the predicate at each arrow's middle). The first marker is a
DELETEALL, so the array always shows exactly the current graph.
"""
from __future__ import annotations

import itertools

from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from essg_graph.drawing import label_color
from essg_graph.scene_graph import SceneGraph

# the 12 edges of a box as pairs of corner indices (corner bits: x, y, z)
_BOX_EDGES = [(a, b) for a, b in itertools.combinations(range(8), 2) if bin(a ^ b).count('1') == 1]


def _marker(ns: str, marker_id: int, kind: int, frame_id: str, stamp) -> Marker:
    m = Marker(ns=ns, id=int(marker_id), type=kind, action=Marker.ADD)
    m.header.frame_id = frame_id
    if stamp is not None:
        m.header.stamp = stamp
    m.pose.orientation.w = 1.0
    return m


def graph_to_markers(graph: SceneGraph, *, frame_id: str = 'map', stamp=None, text_size: float = 0.1,
                     line_width: float = 0.015, edges: bool = True, edge_labels: bool = True) -> MarkerArray:
    """Markers of every node (box + label) and, optionally, every edge (arrow + predicate)."""
    clear = Marker(action=Marker.DELETEALL)
    clear.header.frame_id = frame_id
    out = [clear]
    for node_id in sorted(graph.nodes):
        node = graph.nodes[node_id]
        r, g, b = label_color(node.label)
        lo, hi = node.box.min, node.box.max
        corners = [Point(x=float((hi if i & 1 else lo)[0]), y=float((hi if i & 2 else lo)[1]),
                         z=float((hi if i & 4 else lo)[2])) for i in range(8)]
        box = _marker('boxes', node_id, Marker.LINE_LIST, frame_id, stamp)
        box.scale.x = line_width
        box.color = ColorRGBA(r=r, g=g, b=b, a=1.0)
        box.points = [corners[i] for edge in _BOX_EDGES for i in edge]
        text = _marker('labels', node_id, Marker.TEXT_VIEW_FACING, frame_id, stamp)
        text.pose.position = Point(x=node.box.center[0], y=node.box.center[1], z=float(hi[2]) + text_size)
        text.scale.z = text_size
        text.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
        text.text = f'{node.label} #{node.id} ({node.score:.2f})'
        out += [box, text]
    if edges:
        for k, ((s, o), rel) in enumerate(sorted(graph.edges.items())):
            a, b = graph.nodes[s].box.center, graph.nodes[o].box.center
            arrow = _marker('edges', k, Marker.ARROW, frame_id, stamp)
            arrow.points = [Point(x=a[0], y=a[1], z=a[2]), Point(x=b[0], y=b[1], z=b[2])]
            arrow.scale.x, arrow.scale.y, arrow.scale.z = line_width * 0.7, line_width * 2.5, line_width * 4
            arrow.color = ColorRGBA(r=0.8, g=0.8, b=0.8, a=0.8)
            out.append(arrow)
            if edge_labels:
                text = _marker('predicates', k, Marker.TEXT_VIEW_FACING, frame_id, stamp)
                text.pose.position = Point(x=(a[0] + b[0]) / 2, y=(a[1] + b[1]) / 2, z=(a[2] + b[2]) / 2)
                text.scale.z = text_size * 0.7
                text.color = ColorRGBA(r=1.0, g=0.9, b=0.4, a=1.0)
                text.text = rel.predicate
                out.append(text)
    return MarkerArray(markers=out)
