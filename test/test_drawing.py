"""Pictures of scene graphs (PNG, over a map Axes), RViz markers, and the `essg graph` command."""
import subprocess
import sys

import numpy as np
import pytest

from essg_graph.drawing import DrawingError, draw_graph, draw_graph_on_map, graph_layout, label_color
from essg_graph.markers import MarkerBuilder
from essg_graph.scene_graph import Box3D, ObjectNode, Relation, SceneGraph


def room(n=50, seed=0) -> SceneGraph:
    rng = np.random.default_rng(seed)
    g = SceneGraph(scene='FloorPlan1', step=3)
    labels = ['Chair', 'Apple', 'Book', 'Mug', 'DiningTable']
    for i in range(1, n + 1):
        g.add_node(ObjectNode(i, labels[i % 5], Box3D(tuple(rng.uniform(0, 5, 3)), (0.3, 0.3, 0.3))))
    for i in range(1, n):
        g.add_edge(Relation(i, i + 1, 'next_to'))
    return g


def test_draw_graph_writes_a_png_and_is_deterministic(tmp_path):
    g = room()
    path = draw_graph(g, tmp_path / 'sub' / 'g.png')
    assert path.read_bytes()[:4] == b'\x89PNG'
    assert graph_layout(g) == graph_layout(g)
    assert draw_graph(SceneGraph(), tmp_path / 'empty.png').exists()
    with pytest.raises(DrawingError):
        draw_graph(g, '/proc/essg/g.png')
    with pytest.raises(DrawingError, match='radial'):
        graph_layout(g, 'radial')


def test_draw_graph_on_map_draws_a_box_per_node():
    from matplotlib.figure import Figure
    ax = Figure().add_subplot(1, 1, 1)
    g = room(5)
    draw_graph_on_map(ax, g, edge_labels=True)
    assert len(ax.patches) == 5
    assert {t.get_text() for t in ax.texts} >= {'Chair', 'Apple', 'next_to'}
    assert label_color('Chair') == label_color('Chair') != label_color('Apple')


def test_markers_show_the_graph_and_reuse_unchanged_ones():
    g = room(3)
    builder = MarkerBuilder()
    first = builder.full(g)
    kinds = [(m.ns, m.id) for m in first.markers[1:]]
    assert first.markers[0].action == 3
    assert kinds.count(('boxes', 1)) == 1 and ('labels', 3) in kinds
    assert sum(ns == 'edges' for ns, _ in kinds) == 2 and sum(ns == 'predicates' for ns, _ in kinds) == 2
    again = builder.full(g)
    assert all(a is b for a, b in zip(first.markers[1:], again.markers[1:]))
    g.nodes[2].box = Box3D((9, 9, 9), (1, 1, 1))  # node 2 moved: its markers and its edges' are new
    moved = builder.full(g)
    fresh = {(m.ns, m.id) for a, m in zip(first.markers[1:], moved.markers[1:]) if a is not m}
    e12, e23 = 1 << 16 | 2, 2 << 16 | 3
    assert fresh == {('boxes', 2), ('labels', 2), ('edges', e12), ('edges', e23), ('predicates', e12),
                     ('predicates', e23)}
    del g.nodes[3], g.edges[(2, 3)]
    assert len(builder.full(g).markers) == 1 + 2 * 2 + 2


def test_essg_graph_command(tmp_path):
    g = room(6)
    pred = g.save_json(tmp_path / 'pred.json')
    essg = [sys.executable, '-m', 'essg_bringup.cli', 'graph']
    out = subprocess.run(essg + ['eval', str(pred), str(pred)], capture_output=True, text=True, check=True).stdout
    assert 'nodes: P 1.000  R 1.000' in out and 'edges: P 1.000' in out
    out = subprocess.run(essg + ['draw', str(pred)], capture_output=True, text=True, check=True).stdout
    assert (tmp_path / 'pred.png').exists() and 'wrote' in out
    bad = subprocess.run(essg + ['eval', str(tmp_path / 'missing.json'), str(pred)], capture_output=True, text=True,
                         check=False)
    assert bad.returncode == 1 and 'missing.json' in bad.stderr
