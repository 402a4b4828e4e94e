"""`essg caption`: caption saved scene graphs (node-link JSON), streamed in order, and score them."""
from __future__ import annotations

import argparse
import json
import sys

HELP = 'caption scene graph files (one per step, in order) and optionally score against a ground-truth graph'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the graph files and the reference, comparison and JSON options to ``parser``."""
    parser.add_argument('graphs', nargs='+', help='node-link JSON graphs (essg/save_graph), one per step')
    parser.add_argument('--reference', metavar='GT_JSON', help='ground-truth graph: print the caption scores')
    parser.add_argument('--comparisons', action='store_true', help='also say size and height comparisons')
    parser.add_argument('--json', action='store_true', help='print one JSON object instead of text')


def run(args: argparse.Namespace) -> int:
    """Caption the graphs in order and print the captions (and scores); return 1 on a bad graph, else 0."""
    from essg_graph.caption_metrics import caption_scores, reference_caption
    from essg_graph.captioning import Captioner, CaptionError
    from essg_graph.scene_graph import GraphError, SceneGraph

    captioner = Captioner(comparisons=args.comparisons)
    steps = []
    try:
        for path in args.graphs:
            steps.append({'graph': path, 'new': captioner.update(SceneGraph.load_json(path))})
        reference = reference_caption(SceneGraph.load_json(args.reference)) if args.reference else None
    except (GraphError, CaptionError) as exc:
        print(f'essg caption: {exc}', file=sys.stderr)
        return 1
    scores = caption_scores(captioner.caption, reference).as_dict() if reference is not None else None
    if args.json:
        print(json.dumps({'steps': steps, 'caption': captioner.caption, 'reference': reference, 'scores': scores},
                         indent=1))
        return 0
    for i, step in enumerate(steps):
        print(f'step {i} ({step["graph"]}): {" ".join(step["new"]) or "(nothing new)"}')
    print(f'\ncaption: {captioner.caption}')
    if scores is not None:
        print(f'\nreference: {reference}\n')
        print(' '.join(f'{k}={v:.3f}' if isinstance(v, float) else f'{k}={v}' for k, v in scores.items()))
    return 0
