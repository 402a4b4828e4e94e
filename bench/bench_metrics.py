"""Speed of the metrics (essg_graph.metrics): what the reinforcement learner pays per step.

    source env.sh && python bench/bench_metrics.py [--calls 2000]

A synthetic ground truth of 60 objects and 300 edges (an iTHOR room has 20-100 objects);
predicted graphs of 10, 60 and 150 nodes, 80 % of them near a ground-truth object with the
right label, with 5 edges per node, 60 % of them true. Printed: the time to build the
GroundTruthIndex (once per episode), of one ``index.evaluate(pred)`` + ``score`` (every
step), and of the one-shot ``evaluate(pred, gt)``.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from essg_graph.labels import OBJECT_CLASSES, PREDICATES
from essg_graph.metrics import GroundTruthIndex, evaluate, score
from essg_graph.scene_graph import Box3D, ObjectNode, Relation, SceneGraph


def ground_truth(n: int = 60, edges: int = 300, seed: int = 0) -> SceneGraph:
    rng = np.random.default_rng(seed)
    gt = SceneGraph()
    for i in range(1, n + 1):
        gt.add_node(ObjectNode(i, OBJECT_CLASSES[rng.integers(20)], Box3D(tuple(rng.uniform(0, 6, 3)),
                                                                         tuple(rng.uniform(0.1, 1.0, 3)))))
    while len(gt.edges) < edges:
        s, o = (int(v) for v in rng.integers(1, n + 1, 2))
        if s != o:
            gt.add_edge(Relation(s, o, PREDICATES[rng.integers(len(PREDICATES))]))
    return gt


def prediction(gt: SceneGraph, n: int, seed: int = 1) -> SceneGraph:
    rng = np.random.default_rng(seed)
    truth = list(gt.nodes.values())
    pred, mapping = SceneGraph(), {}
    for i in range(1, n + 1):
        src = truth[rng.integers(len(truth))]
        if rng.random() < 0.8:
            center = np.asarray(src.box.center) + rng.normal(0, 0.05, 3)
            label = src.label
            mapping[i] = src.id
        else:
            center, label = rng.uniform(0, 6, 3), OBJECT_CLASSES[rng.integers(117)]
        pred.add_node(ObjectNode(i, label, Box3D(tuple(center), (0.3, 0.3, 0.3)),
                                 viewpoints={(0, 0, int(v)) for v in range(rng.integers(1, 4))}))
    inverse = {g: p for p, g in mapping.items()}
    true_edges = [r for r in gt.edges.values() if r.subject in inverse and r.object in inverse]
    for _ in range(5 * n):
        if rng.random() < 0.6 and true_edges:
            rel = true_edges[rng.integers(len(true_edges))]
            s, o, predicate = inverse[rel.subject], inverse[rel.object], rel.predicate
        else:
            s, o = (int(v) for v in rng.integers(1, n + 1, 2))
            predicate = PREDICATES[rng.integers(16)]
        if s != o:
            pred.edges[(s, o)] = Relation(s, o, predicate)
    return pred


def per_call(fn, calls: int) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - start) / calls


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--calls', type=int, default=2000)
    args = parser.parse_args(argv)
    gt = ground_truth()
    build = per_call(lambda: GroundTruthIndex(gt), max(10, args.calls // 10))
    print(f'ground truth 60 nodes, 300 edges; GroundTruthIndex(gt): {build * 1e6:.0f} us (once per episode)')
    index = GroundTruthIndex(gt)
    for n in (10, 60, 150):
        pred = prediction(gt, n)
        m = index.evaluate(pred)
        step = per_call(lambda pred=pred: score(index.evaluate(pred), pred, 10), args.calls)
        once = per_call(lambda pred=pred: evaluate(pred, gt), max(10, args.calls // 10))
        print(f'  pred {n:3d} nodes, {len(pred.edges):3d} edges (P_node {m.p_node:.2f}, P_edge {m.p_edge:.2f}): '
              f'index.evaluate + score {step * 1e6:6.0f} us ({1 / step:6.0f} /s);  evaluate(pred, gt) '
              f'{once * 1e6:6.0f} us')
    return 0


if __name__ == '__main__':
    sys.exit(main())
