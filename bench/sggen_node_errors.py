"""What Traverse's false SGGen nodes are: the published nodes of its final graph, split by cause.

    python bench/sggen_node_errors.py --data data --split val [--params '{"verifier_threshold": 0.25}']

Every viewpoint of each scene of the split is fused in cache order (Traverse, as ``essg evaluate
--detector sggen`` runs it: the detector's cached nodes, global_graph's defaults, the node
verifier ``segments`` unless ``--params`` says otherwise). The final published graph is matched to
the ground truth by ``essg_graph.metrics``' rule, and every unmatched node is put in one class by
where its centre lies (inside a ground-truth box grown by the rule's margin, or not):

- wrong label, object unmatched: on an object no node matched, with another label;
- wrong label, object matched: on an object another node matched, with another label;
- duplicate: on an object of its own label that another node matched;
- near its label: within 0.6 m of an object of its label, outside its box;
- label not in the room; on no object.

Printed per scene and pooled. Validation only: it informs choices, so never point it at the test floorplans.
"""
from __future__ import annotations

import json
from collections import Counter

import numpy as np
from sggen_edge_errors import validation_parser

from essg_graph.fusion import FusionParams
from essg_graph.metrics import GroundTruthIndex, MatchRule
from essg_graph.scene_graph import SceneGraph
from essg_policy.rollouts import scene_env
from essg_sim_bridge.scenes import scene_names

CLASSES = ('real', 'wrong label, object unmatched', 'wrong label, object matched', 'duplicate', 'near its label',
           'label not in the room', 'on no object')
HEADERS = ('real', 'label, free', 'label, taken', 'duplicate', 'near label', 'not in room', 'no object')


def classify(graph: SceneGraph, gt: SceneGraph, rule: MatchRule | None = None) -> Counter:
    """The published nodes of ``graph`` counted by CLASSES."""
    rule = rule or MatchRule()
    matches = GroundTruthIndex(gt, rule).match_nodes(graph)
    taken = set(matches.values())
    objects = list(gt.nodes.values())
    centres = np.array([o.box.center for o in objects], float).reshape(-1, 3)
    halves = np.array([o.box.size for o in objects], float).reshape(-1, 3) / 2 + rule.margin
    labels = np.array([o.label for o in objects], dtype=str)
    ids = np.array([o.id for o in objects], np.int64)
    counts = Counter()
    for node in graph.nodes.values():
        if node.id in matches:
            counts['real'] += 1
            continue
        centre = np.asarray(node.box.center, float)
        inside = np.all(np.abs(centre - centres) <= halves, axis=1)
        same = labels == node.label
        if (inside & same).any():
            counts['duplicate'] += 1
        elif inside.any():
            free = [i not in taken for i in ids[inside].tolist()]
            counts['wrong label, object unmatched' if any(free) else 'wrong label, object matched'] += 1
        elif same.any() and np.linalg.norm(centres[same] - centre, axis=1).min() < 0.6:
            counts['near its label'] += 1
        else:
            counts['label not in the room' if not same.any() else 'on no object'] += 1
    return counts


def main() -> None:
    parser = validation_parser(__doc__)
    parser.add_argument('--params', default='{"node_verifier": "segments"}', help='FusionParams fields as JSON')
    args = parser.parse_args()
    params = FusionParams(**json.loads(args.params))
    scenes = [s for s in scene_names(args.split) if not args.scenes or s in args.scenes]
    pooled = Counter()
    print(f'{"scene":<14}' + ''.join(f'{h:>14}' for h in HEADERS))
    for scene in scenes:
        env = scene_env(args.data / 'cache', scene, predictor='gcn', detector=args.name, fusion=params)
        env.fuse_viewpoints(range(env.cache.num_viewpoints))
        counts = classify(env.fusion.graph, env.gt.gt)
        pooled += counts
        print(f'{scene:<14}' + ''.join(f'{counts[c]:>14}' for c in CLASSES), flush=True)
    total = sum(pooled.values())
    print(f'\npooled over {len(scenes)} scenes: {total} published nodes, P_node {pooled["real"] / max(total, 1):.3f}')
    for c in CLASSES:
        print(f'  {c:<32} {pooled[c]:6d}  {pooled[c] / max(total, 1):.3f}')


if __name__ == '__main__':
    main()
