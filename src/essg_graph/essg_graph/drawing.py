"""Pictures of scene graphs: the graph as a labelled node-link drawing, and its boxes over a top-down map.

``draw_graph(graph, path)`` writes a PNG; ``draw_graph_on_map(ax, graph)`` draws on any
matplotlib Axes whose data coordinates are map x/y metres, so it composes with the
simulator's ``draw_topdown(ax, scene, ...)``. Matplotlib is used without pyplot (no global
backend, safe in nodes and tests).
"""
from __future__ import annotations

import colorsys
import math
import zlib
from pathlib import Path

import numpy as np

from essg_graph.errors import EssgGraphError
from essg_graph.scene_graph import SceneGraph


class DrawingError(EssgGraphError):
    """A picture cannot be made or written (bad path, unknown layout)."""


def label_color(label: str) -> tuple[float, float, float]:
    """A stable RGB colour (0..1) per label, the same in every picture and in RViz markers."""
    h = zlib.crc32(label.encode()) / 0xFFFFFFFF
    return colorsys.hsv_to_rgb(h, 0.65, 0.85)


def graph_layout(graph: SceneGraph, layout: str = 'spring', seed: int = 0) -> dict[int, tuple[float, float]]:
    """Drawing positions of the nodes: 'map' (box centres x, y) or 'spring': the map positions
    scaled to a unit square and pushed apart until labels no longer overlap (each node also
    pulled back to its place, so the drawing keeps the room's arrangement). Deterministic."""
    ids = sorted(graph.nodes)
    if not ids:
        return {}
    xy = np.array([graph.nodes[i].box.center[:2] for i in ids], float)
    if layout == 'map':
        return {i: (float(x), float(y)) for i, (x, y) in zip(ids, xy)}
    if layout != 'spring':
        raise DrawingError(f"unknown layout {layout!r} (use 'spring' or 'map')")
    span = np.ptp(xy, axis=0)
    anchor = (xy - xy.min(axis=0)) / max(float(span.max()), 1e-6)
    # objects stacked at one x, y must not start at one point: a tiny seeded jitter
    pos = anchor + np.random.default_rng(seed).normal(scale=1e-3, size=anchor.shape)
    spacing = 1.3 / math.sqrt(len(ids))
    for _ in range(300):
        delta = pos[:, None, :] - pos[None, :, :]
        dist = np.linalg.norm(delta, axis=2) + np.eye(len(ids))
        overlap = np.clip(spacing - dist, 0.0, None) / dist  # push pairs closer than `spacing` apart
        pos = pos + 0.25 * (delta * overlap[:, :, None]).sum(axis=1) + 0.02 * (anchor - pos)
    return {i: (float(x), float(y)) for i, (x, y) in zip(ids, pos)}


MAX_EDGE_LABELS = 150   # more predicates than this cover the picture: draw_graph leaves them out (and says so)


def _node_text(node) -> str:
    return f'{node.label}\n#{node.id}'


def draw_graph(graph: SceneGraph, path: str | Path, *, title: str = '', layout: str = 'spring',
               edge_labels: bool = True, dpi: int = 110) -> Path:
    """Write the graph as a PNG: nodes coloured and labelled by class, edges by predicate."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415  heavy: matplotlib
    from matplotlib.figure import Figure  # noqa: PLC0415  heavy: matplotlib

    n = len(graph.nodes)
    side = float(np.clip(4 + 0.12 * n, 6, 16))
    fig = Figure(figsize=(side, side), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.set_axis_off()
    ax.set_title(title or f'scene graph {graph.scene} step {graph.step}: {n} nodes, {len(graph.edges)} edges')
    pos = graph_layout(graph, layout)
    font = float(np.clip(10 - n / 20, 6, 10))
    edges = sorted(graph.edges.items())
    span = _span(list(pos.values()))
    _draw_arrows(ax, [(pos[s], pos[o]) for (s, o), _ in edges], span, color='0.45', lw=0.8, alpha=1.0,
                 zorder=1, shrink=0.025, side=0.006)
    if edge_labels and len(edges) <= MAX_EDGE_LABELS:
        for (s, o), rel in edges:
            (x0, y0), (x1, y1) = pos[s], pos[o]
            ax.text((x0 + x1) / 2, (y0 + y1) / 2, rel.predicate, fontsize=font * 0.8, color='0.2',
                    ha='center', va='center', zorder=2,
                    bbox=dict(boxstyle='round,pad=0.1', fc='white', ec='none', alpha=0.75))
    elif edge_labels:
        ax.text(0.5, 0.0, f'predicates not written: {len(edges)} edges (more than {MAX_EDGE_LABELS})',
                transform=ax.transAxes, ha='center', va='bottom', fontsize=8, color='0.3')
    for node_id in sorted(graph.nodes):
        node = graph.nodes[node_id]
        x, y = pos[node_id]
        ax.text(x, y, _node_text(node), fontsize=font, ha='center', va='center', zorder=3,
                bbox=dict(boxstyle='round,pad=0.3', fc=label_color(node.label), ec='0.2', lw=0.6, alpha=0.95))
    if not n:
        ax.text(0.5, 0.5, 'empty graph', ha='center', va='center', transform=ax.transAxes)
    else:
        xs, ys = zip(*pos.values())
        pad = 0.08 * max(np.ptp(xs), np.ptp(ys), 1e-3)
        ax.set_xlim(min(xs) - pad, max(xs) + pad)
        ax.set_ylim(min(ys) - pad, max(ys) + pad)
    fig.tight_layout()
    return _save(fig, path)


def draw_graph_on_map(ax, graph: SceneGraph, *, labels: bool = True, edges: bool = True,
                      edge_labels: bool = False, alpha: float = 0.3, fontsize: float = 6.0) -> None:
    """Draw the nodes' boxes (x-y footprints), labels and edges on ``ax`` in map metres."""
    from matplotlib.patches import Rectangle  # noqa: PLC0415  heavy: matplotlib

    for node_id in sorted(graph.nodes):
        node = graph.nodes[node_id]
        (x0, y0, _), (sx, sy, _) = node.box.min, node.box.size
        color = label_color(node.label)
        ax.add_patch(Rectangle((x0, y0), sx, sy, facecolor=(*color, alpha), edgecolor=color, lw=1.0, zorder=4))
        if labels:
            ax.text(node.box.center[0], node.box.center[1], node.label, fontsize=fontsize, ha='center',
                    va='center', zorder=6, color='0.1')
    if edges:
        ends = [(graph.nodes[s].box.center[:2], graph.nodes[o].box.center[:2]) for s, o in sorted(graph.edges)]
        centers = [n.box.center[:2] for n in graph.nodes.values()]
        _draw_arrows(ax, ends, _span(centers), color='0.3', lw=0.6, alpha=0.7, zorder=5, shrink=0.006, side=0.0)
        if edge_labels:
            for ((xs, ys), (xo, yo)), rel in zip(ends, (graph.edges[k] for k in sorted(graph.edges))):
                ax.text((xs + xo) / 2, (ys + yo) / 2, rel.predicate, fontsize=fontsize * 0.8, color='0.25',
                        ha='center', va='center', zorder=6)
    ax.set_aspect('equal')
    ax.autoscale_view()


def _span(points) -> float:
    """The larger side of the points' bounding box (1 when there is none): the scale of arrow heads."""
    if not points:
        return 1.0
    xy = np.asarray(points, float)
    return float(max(np.ptp(xy[:, 0]), np.ptp(xy[:, 1]), 1e-3))


def _draw_arrows(ax, ends, span: float, *, color, lw: float, alpha: float, zorder: int, shrink: float,
                 side: float) -> None:
    """One arrow per (start, end) pair, as two collections (shafts, heads): a patch per edge, as
    ``annotate`` makes, took ~15 s to draw for the 700 edges of a room. ``shrink``, ``side``: fractions of
    ``span``; both ends move inwards by ``shrink`` (clear of the node boxes), the arrow by ``side`` to its
    left (the two edges of a pair a -> b, b -> a stay apart)."""
    from matplotlib.collections import LineCollection, PolyCollection  # noqa: PLC0415  heavy: matplotlib

    if not ends:
        return
    a, b = (np.asarray([e[k] for e in ends], float).reshape(-1, 2) for k in (0, 1))
    d = b - a
    length = np.linalg.norm(d, axis=1, keepdims=True)
    keep = length[:, 0] > 1e-9
    a, b, d, length = a[keep], b[keep], d[keep], length[keep]
    u = d / length
    left = np.stack([-u[:, 1], u[:, 0]], axis=1)
    cut = np.minimum(shrink * span, length / 3)
    a, b = a + u * cut + left * side * span, b - u * cut + left * side * span
    ax.add_collection(LineCollection(np.stack([a, b], axis=1), colors=color, linewidths=lw, alpha=alpha,
                                     zorder=zorder))
    head = np.minimum(0.009 * span, (length - 2 * cut) / 2)
    base = b - u * head
    triangles = np.stack([b, base + left * head * 0.45, base - left * head * 0.45], axis=1)
    ax.add_collection(PolyCollection(triangles, facecolors=color, edgecolors='none', alpha=alpha, zorder=zorder))


def draw_map_png(graph: SceneGraph, path: str | Path, *, title: str = '', dpi: int = 110) -> Path:
    """The graph alone over map coordinates, as a PNG (draw_graph_on_map on an empty map)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415  heavy: matplotlib
    from matplotlib.figure import Figure  # noqa: PLC0415  heavy: matplotlib

    fig = Figure(figsize=(8, 8), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    draw_graph_on_map(ax, graph, edge_labels=len(graph.edges) <= 60)
    ax.set_xlabel('x (m, map)')
    ax.set_ylabel('y (m, map)')
    ax.set_title(title or f'scene graph {graph.scene} step {graph.step} over the map')
    fig.tight_layout()
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path)
    except OSError as exc:
        raise DrawingError(f'cannot write picture {path}: {exc}') from exc
    return path
