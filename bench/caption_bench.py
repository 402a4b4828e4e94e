"""Captions of the 120 iTHOR floorplans: room type accuracy, caption size and speed, streaming vs one-shot.

    source env.sh && python bench/caption_bench.py [--example FloorPlan301] [--steps 12] [--seed 0]

The graphs are STAND-INS built here from the procthor metadata (boxes in the map frame;
'on'/'in' from parentReceptacles; next_to / close_by / above / bigger_than / higher_than from box
geometry with fixed thresholds) until the simulator's ground-truth graphs (issue #3,
docs/relationships.md) exist; swap ``standin_graph`` for them then. They have the size of the
real thing (25-90 objects, hundreds of edges), which is what this benchmark is about.

A streaming episode is simulated by revealing a scene's objects by their distance from a
seeded start point over ``--steps`` steps (an exploration that sees everything in the end), and
with label noise: a seeded 10% of the nodes carry a wrong label for some steps (a fusion REPLACE
puts the right one back). Prints:
- room type accuracy on full label sets and on seeded partial ones (30% / 60% of the objects);
- per room type: objects, edges, sentences and words of the reference caption, describe() time;
- streaming: Captioner.update() time per step, final caption vs the reference (BLEU, recalls),
  the same at half of the episode, and the one-shot caption of the half-way graph;
- one example episode's captions as they grew.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from collections import Counter

import numpy as np
import procthor
from tqdm import tqdm

from essg_graph.caption_metrics import CaptionEvaluator, parse_caption, reference_caption
from essg_graph.captioning import Captioner, infer_room_type, select_statements
from essg_graph.labels import CLASS_INDEX
from essg_graph.scene_graph import Box3D, ObjectNode, Relation, SceneGraph

ROOMS = {'kitchens': (0, 'kitchen'), 'living_rooms': (200, 'living room'), 'bedrooms': (300, 'bedroom'),
         'bathrooms': (400, 'bathroom')}
CONTAINERS = {'Fridge', 'Drawer', 'Cabinet', 'Microwave', 'Box', 'Safe', 'GarbageCan', 'Sink', 'SinkBasin',
              'Bathtub', 'BathtubBasin', 'Pot', 'Bowl', 'Mug', 'Cup', 'LaundryHamper'}


def load_scenes() -> dict[str, tuple[str, list[dict]]]:
    path = os.path.join(os.path.dirname(procthor.__file__), 'databases', 'ai2thor-object-metadata.json')
    with open(path) as f:
        data = json.load(f)
    scenes = {}
    for key, (offset, room) in ROOMS.items():
        for i, objects in enumerate(data[key]):
            scenes[f'FloorPlan{offset + i + 1}'] = (room, objects)
    return scenes


def standin_graph(objects: list[dict], name: str) -> SceneGraph:
    """A stand-in ground-truth graph of one floorplan (see the module docstring)."""
    g = SceneGraph(scene=name)
    by_object_id = {}
    for o in objects:
        if o['objectType'] not in CLASS_INDEX:
            continue
        c, s = o['axisAlignedBoundingBox']['center'], o['axisAlignedBoundingBox']['size']
        node = ObjectNode(len(g.nodes) + 1, o['objectType'], Box3D((c['z'], -c['x'], c['y']), (s['z'], s['x'], s['y'])),
                          object_id=o['objectId'])
        g.add_node(node)
        by_object_id[o['objectId']] = node.id
    for o in objects:
        child = by_object_id.get(o['objectId'])
        parents = [by_object_id[p] for p in (o['parentReceptacles'] or []) if p in by_object_id]
        if child is not None and parents:
            parent = parents[0]
            g.add_edge(Relation(child, parent, 'in' if g.nodes[parent].label in CONTAINERS else 'on'))
    ids = sorted(g.nodes)
    for a in ids:
        for b in ids:
            if a >= b or (a, b) in g.edges or (b, a) in g.edges:
                continue
            na, nb = g.nodes[a].box, g.nodes[b].box
            gap = na.gap(nb)
            if gap > 1.5:
                continue
            overlap_xy = all(min(na.max[k], nb.max[k]) > max(na.min[k], nb.min[k]) for k in (0, 1))
            if overlap_xy and na.min[2] > nb.max[2]:
                g.add_edge(Relation(a, b, 'above'))
            elif overlap_xy and nb.min[2] > na.max[2]:
                g.add_edge(Relation(b, a, 'above'))
            elif gap < 0.3:
                g.add_edge(Relation(a, b, 'next_to'))
            elif gap < 1.0:
                g.add_edge(Relation(a, b, 'close_by'))
            elif na.volume > 2 * nb.volume:
                g.add_edge(Relation(a, b, 'bigger_than'))
            elif nb.volume > 2 * na.volume:
                g.add_edge(Relation(b, a, 'bigger_than'))
            else:
                g.add_edge(Relation(a, b, 'higher_than') if na.center[2] > nb.center[2]
                           else Relation(b, a, 'higher_than'))
    return g


def room_accuracy(scenes, seed: int) -> None:
    rng = np.random.default_rng(seed)
    print('room type from the labels present (correct / said / scenes):')
    for fraction in (0.3, 0.6, 1.0):
        correct = said = total = 0
        for room, objects in scenes.values():
            labels = [o['objectType'] for o in objects if o['objectType'] in CLASS_INDEX]
            for _ in range(1 if fraction == 1.0 else 10):
                keep = labels if fraction == 1.0 else list(rng.choice(labels, max(1, int(len(labels) * fraction)),
                                                                      replace=False))
                guess = infer_room_type(keep)
                total += 1
                said += guess is not None
                correct += guess == room
        print(f'  {int(fraction * 100):3d}% of the objects: {correct}/{said}/{total}  '
              f'(accuracy when said {correct / max(said, 1):.3f}, said {said / total:.3f})')


def episode(g: SceneGraph, steps: int, rng) -> list[SceneGraph]:
    """Graphs of a simulated exploration: objects revealed by distance, 10% mislabelled for a while."""
    ids = sorted(g.nodes)
    start = np.asarray(g.nodes[int(rng.choice(ids))].box.center[:2])
    dist = {i: float(np.linalg.norm(np.asarray(g.nodes[i].box.center[:2]) - start)) for i in ids}
    order = sorted(ids, key=lambda i: (dist[i], i))
    noisy = {int(i): (int(rng.integers(1, steps)), int(rng.choice(len(CLASS_INDEX))))
             for i in rng.choice(ids, max(1, len(ids) // 10), replace=False)}
    labels = list(CLASS_INDEX)
    out = []
    for t in range(1, steps + 1):
        seen = order[:math.ceil(len(order) * t / steps)]
        sub = g.subgraph(seen)
        sub.step = t - 1
        for i, (until, wrong) in noisy.items():
            if i in sub.nodes and t <= until:
                n = sub.nodes[i]
                sub.nodes[i] = ObjectNode(n.id, labels[wrong], n.box)
        out.append(sub)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--example', default='FloorPlan301')
    ap.add_argument('--steps', type=int, default=12)
    ap.add_argument('--seed', type=int, default=0)
    args = ap.parse_args()
    scenes = load_scenes()
    room_accuracy(scenes, args.seed)

    stats = {room: Counter() for _, room in ROOMS.values()}
    describe_ms, update_ms = [], []
    unparsed = 0
    final, half, half_oneshot = CaptionEvaluator(), CaptionEvaluator(), CaptionEvaluator()
    example_deltas = None
    for name, (room, objects) in tqdm(scenes.items(), desc='scenes'):
        g = standin_graph(objects, name)
        t0 = time.perf_counter()
        reference = reference_caption(g)
        describe_ms.append((time.perf_counter() - t0) * 1e3)
        parsed = parse_caption(reference)
        unparsed += len(parsed.unparsed)
        assert sum(parsed.objects.values()) == len(g.nodes), name   # every object is said once
        assert len(parsed.relations) == len(select_statements(g)), name
        s = stats[room]
        s['scenes'] += 1
        s['objects'] += len(g.nodes)
        s['edges'] += len(g.edges)
        s['statements'] += len(parsed.relations)
        s['sentences'] += reference.count('. ') + 1
        s['words'] += len(reference.split())
        rng = np.random.default_rng([args.seed, int(name[9:])])
        captioner, deltas = Captioner(), []
        for i, graph in enumerate(episode(g, args.steps, rng)):
            t0 = time.perf_counter()
            deltas.append(captioner.update(graph))
            update_ms.append((time.perf_counter() - t0) * 1e3)
            if i == args.steps // 2 - 1:
                half.add(captioner.caption, reference, key=name)
                half_oneshot.add(None, reference, pred_graph=graph, key=name)
        final.add(captioner.caption, reference, key=name)
        if name == args.example:
            example_deltas = deltas

    print('\nreference captions of the stand-in graphs, mean per scene:')
    print(f'  {"room":12s} {"scenes":>6s} {"objects":>8s} {"edges":>6s} {"said rel.":>9s} {"sentences":>9s} '
          f'{"words":>6s}')
    for room, s in stats.items():
        n = s['scenes']
        print(f'  {room:12s} {n:6d} {s["objects"] / n:8.1f} {s["edges"] / n:6.0f} {s["statements"] / n:9.1f} '
              f'{s["sentences"] / n:9.1f} {s["words"] / n:6.0f}')
    print(f'  sentences outside the grammar: {unparsed}')
    print(f'describe(): median {statistics.median(describe_ms):.2f} ms, max {max(describe_ms):.2f} ms per scene')
    print(f'Captioner.update(): median {statistics.median(update_ms):.2f} ms, max {max(update_ms):.2f} ms per step')
    for label, ev in (('streaming caption at half of the episode', half),
                      ('one-shot caption of the graph at half of the episode', half_oneshot),
                      ('streaming caption at the end of the episode', final)):
        sm = ev.summary()
        print(f'{label} vs reference ({sm.episodes} episodes):\n    '
              f'BLEU {sm.bleu:.1f} (corpus {sm.corpus_bleu:.1f}), object recall {sm.object_recall:.3f} '
              f'precision {sm.object_precision:.3f}, relation recall {sm.relation_recall:.3f} '
              f'precision {sm.relation_precision:.3f}, {sm.words:.0f} words')
    if example_deltas is not None:
        print(f'\n{args.example}: the caption as it grew (stand-in graph, simulated exploration, 10% label noise)')
        for t, delta in enumerate(example_deltas):
            print(f'  step {t:2d}: {" ".join(delta) if delta else "(nothing new)"}')


if __name__ == '__main__':
    main()
