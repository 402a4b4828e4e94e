"""`essg graph draw|eval`: pictures of a saved scene graph, and its metrics against a ground truth."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = 'draw a saved scene graph (node-link JSON) or evaluate it against a ground-truth graph'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the actions draw and eval and their options to ``parser``."""
    sub = parser.add_subparsers(dest='action', metavar='ACTION', required=True)
    draw = sub.add_parser('draw', help='write a PNG of a graph (node-link JSON, e.g. from essg/save_graph)')
    draw.add_argument('graph', type=Path)
    draw.add_argument('-o', '--out', type=Path, help='PNG to write (default: next to the JSON)')
    draw.add_argument('--map', action='store_true', help='draw boxes over map x/y instead of a node-link layout')
    ev = sub.add_parser('eval', help='P/R/F1 of nodes and edges, Sim (eq. 2), Div (eq. 3), p_t (eq. 4)')
    ev.add_argument('pred', type=Path, help='predicted graph (node-link JSON)')
    ev.add_argument('gt', type=Path, help='ground-truth graph (node-link JSON)')
    ev.add_argument('--rule', choices=('center', 'overlap'), default='center', help='node match rule (docs/metrics.md)')
    ev.add_argument('--margin', type=float, default=0.1, help="metres; the 'center' rule's margin")
    ev.add_argument('--min-overlap', type=float, default=0.5, help="the 'overlap' rule's threshold")
    ev.add_argument('--step', type=int, default=None, help='t of eq. 4 (default: the graph\'s step)')


def run(args: argparse.Namespace) -> int:
    """Draw or evaluate the saved graph; return 0, or 1 on a bad graph or failed drawing."""
    from essg_graph.drawing import DrawingError, draw_graph, draw_map_png
    from essg_graph.metrics import MatchRule, MetricsError, diversity, evaluate, score, similarity
    from essg_graph.scene_graph import GraphError, SceneGraph

    try:
        if args.action == 'draw':
            graph = SceneGraph.load_json(args.graph)
            out = args.out or args.graph.with_suffix('.map.png' if args.map else '.png')
            written = (draw_map_png if args.map else draw_graph)(graph, out)
            print(f'wrote {written} ({len(graph.nodes)} nodes, {len(graph.edges)} edges)')
            return 0
        pred, gt = SceneGraph.load_json(args.pred), SceneGraph.load_json(args.gt)
        m = evaluate(pred, gt, MatchRule(args.rule, args.margin, args.min_overlap))
        t = pred.step if args.step is None else args.step
        print(f'nodes: P {m.p_node:.3f}  R {m.r_node:.3f}  F1 {m.f1_node:.3f}  '
              f'({m.tp_node} matched of {m.n_pred_node} predicted, {m.n_gt_node} true)')
        print(f'edges: P {m.p_edge:.3f}  R {m.r_edge:.3f}  F1 {m.f1_edge:.3f}  '
              f'({m.tp_edge} matched of {m.n_pred_edge} predicted, {m.n_gt_edge} true)')
        print(f'Sim {similarity(m):.4f}  Div {diversity(pred)}  p_t {score(m, pred, t):.4f} (t = {t})')
        return 0
    except (GraphError, DrawingError, MetricsError) as exc:
        print(f'essg graph: {exc}', file=sys.stderr)
        return 1
