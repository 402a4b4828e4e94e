"""The GCN predicate predictor: numpy inference (what perception runs) beside the torch network, per frame and at start.

    source env.sh && python bench/bench_gcn.py [--cache data/cache] [--scene FloorPlan26] [--frames 200]

Per frame: the RelCls local graphs of a viewpoint cache scene (the perception node's objects of
those views; without a cache, random rooms of 5-40 objects), their candidate pairs, and the
predictor's relations; the two runtimes interleaved frame by frame in one process (one thread), so
their ratio is what counts on these noisy 2-core machines. Start: a fresh Python process that
makes the predictor (``make_predictor('gcn')``) and predicts one frame, against one that imports
torch and loads the checkpoint into the torch network, 3 runs each, alternating. Also checks that
both give the same relations.
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from essg_graph.scene_graph import Box3D, ObjectNode
from essg_perception.factory import default_checkpoint, make_predictor
from essg_perception.gcn_features import make_sample
from essg_perception.gcn_predictor import decode_logits, load_gcn
from essg_perception.predicates import candidate_pairs

NUMPY_START = ('import numpy as np; from essg_perception.factory import make_predictor; '
               'from essg_graph.scene_graph import Box3D, ObjectNode; p = make_predictor("gcn"); '
               'p.predict([ObjectNode(1, "Desk", Box3D((1, 0, .4), (1, .6, .8))), '
               'ObjectNode(2, "Laptop", Box3D((1, 0, .82), (.3, .2, .03)))], np.zeros(3), 0.0)')
TORCH_START = ('import torch, numpy as np; from essg_perception.factory import default_checkpoint; '
               'from essg_perception.gcn_predictor import load_gcn; m = load_gcn(default_checkpoint()); '
               'm(torch.zeros(2, dtype=torch.long), torch.zeros(2, 6), torch.zeros(1, 16), '
               'torch.tensor([[0, 1]]))')


def frames(cache: Path, scene: str, count: int) -> list[list[ObjectNode]]:
    """The node lists of ``count`` viewpoints of a cache scene, or of random rooms without one."""
    if (cache / scene / 'meta.json').is_file():
        from essg_policy.cache import SceneCache
        c = SceneCache.open(cache, scene)
        step = max(1, c.num_viewpoints // count)
        return [list(c.local_graph(v, 'geometric').graph.nodes.values()) for v in range(0, c.num_viewpoints, step)]
    rng = np.random.default_rng(0)
    labels = ('Chair', 'DiningTable', 'Book', 'Mug', 'Plate', 'Cabinet', 'CounterTop', 'Bowl')
    out = []
    for _ in range(count):
        n = int(rng.integers(5, 40))
        out.append([ObjectNode(i + 1, labels[i % len(labels)], Box3D(tuple(rng.uniform(0, 3, 3)),
                                                                     tuple(rng.uniform(0.1, 1, 3))))
                    for i in range(n)])
    return out


def torch_relations(model, nodes, pairs):
    sample = make_sample(nodes, pairs, np.zeros(3), 0.0)
    with torch.no_grad():
        logits = model(*(torch.from_numpy(a) for a in (sample.classes, sample.node_geom, sample.edge_geom,
                                                        sample.edges)))[0].numpy()
    return decode_logits(nodes, sample.edges, logits)


def start_time(code: str) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, '-c', code], check=True, capture_output=True)
    return time.perf_counter() - t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--cache', type=Path, default=Path('data/cache'))
    parser.add_argument('--scene', default='FloorPlan26')
    parser.add_argument('--frames', type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(1)
    fast, model = make_predictor('gcn'), load_gcn(default_checkpoint())
    views = [(nodes, candidate_pairs(nodes)) for nodes in frames(args.cache, args.scene, args.frames)]
    views = [(n, p) for n, p in views if p]
    t_np, t_torch, same = [], [], 0
    for nodes, pairs in views:
        t0 = time.process_time()
        a = fast.predict(nodes, np.zeros(3), 0.0)
        t1 = time.process_time()
        b = torch_relations(model, nodes, pairs)
        t2 = time.process_time()
        t_np.append(t1 - t0)
        t_torch.append(t2 - t1)
        same += [(r.subject, r.object, r.predicate) for r in a] == [(r.subject, r.object, r.predicate) for r in b]
    pairs = statistics.median(len(p) for _, p in views)
    print(f'{len(views)} frames with candidate pairs (median {pairs:.0f} pairs); same relations in {same}')
    print(f'{"":<34} {"numpy":>9} {"torch":>9} {"ratio":>7}')
    for name, f in (('median CPU ms per frame', statistics.median), ('mean CPU ms per frame', statistics.fmean)):
        a, b = 1000 * f(t_np), 1000 * f(t_torch)
        print(f'{name:<34} {a:9.2f} {b:9.2f} {a / b:7.2f}')
    starts = {'numpy': [], 'torch': []}
    for _ in range(3):
        starts['numpy'].append(start_time(NUMPY_START))
        starts['torch'].append(start_time(TORCH_START))
    a, b = statistics.median(starts['numpy']), statistics.median(starts['torch'])
    print(f'{"start: import, load, one frame (s)":<34} {a:9.2f} {b:9.2f} {a / b:7.2f}')


if __name__ == '__main__':
    main()
