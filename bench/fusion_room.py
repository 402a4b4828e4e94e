"""Fusion + metrics on a real iTHOR layout with synthetic observations (until the simulator lands).

    source env.sh && python bench/fusion_room.py [--room kitchens --index 0] [--steps 40] [--noise 0.2]
                                                 [--params JSON] [--out out/fusion_room]
    source env.sh && python bench/fusion_room.py --sweep '{}' '{"alignment": "paper"}'   # parameter study

The objects of one floorplan come from the procthor wheel's AI2-THOR metadata (boxes, map
frame per docs/topics.md); the ground-truth graph is those objects (edges: parentReceptacles
as ``on``, a stand-in for docs/relationships.md). A random walk on the 0.25 m grid with the 4
headings stands in for the agent; each step "sees" the objects whose box points fall in a 90°
field of view within 5 m (no occlusion), as points sampled in the visible part of the box
with 1 cm noise. ``--noise`` is the SGGen-like share of detections with a wrong label (score
0.6). Printed per step: the fusion time and the metrics; written: the final graph (JSON),
drawn as a graph and over the map.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from essg_graph.fusion import FusionParams, GlobalGraphFusion
from essg_graph.labels import CLASS_INDEX, OBJECT_CLASSES
from essg_graph.metrics import GroundTruthIndex, score
from essg_graph.scene_graph import Box3D, LocalSceneGraph, ObjectNode, Relation, SceneGraph, viewpoint_key


def load_room(room: str, index: int) -> list[dict]:
    import procthor
    path = Path(procthor.__file__).parent / 'databases' / 'ai2thor-object-metadata.json'
    return json.loads(path.read_text())[room][index]


def ground_truth(objects: list[dict]) -> SceneGraph:
    gt, ids = SceneGraph(scene='room'), {}
    for obj in objects:
        if obj['objectType'] not in CLASS_INDEX:
            continue
        c, s = obj['axisAlignedBoundingBox']['center'], obj['axisAlignedBoundingBox']['size']
        node_id = len(ids) + 1
        ids[obj['objectId']] = node_id
        gt.add_node(ObjectNode(node_id, obj['objectType'], Box3D((c['z'], -c['x'], c['y']), (s['z'], s['x'], s['y'])),
                               object_id=obj['objectId']))
    for obj in objects:
        for parent in obj.get('parentReceptacles') or []:
            if obj['objectId'] in ids and parent in ids:
                gt.add_edge(Relation(ids[obj['objectId']], ids[parent], 'on'))
    return gt


def observe(gt: SceneGraph, position, yaw, step, rng, noise: float) -> LocalSceneGraph:
    """The local graph of one view: objects in a 90° field of view within 5 m, points in their visible part."""
    local, points = SceneGraph(scene=gt.scene, episode=1, step=step), {}
    forward = np.array([math.cos(yaw), math.sin(yaw)])
    seen = {}
    for node in gt.nodes.values():
        n = int(np.clip(node.box.volume ** (1 / 3) * 400, 20, 1500))
        pts = rng.uniform(node.box.min, node.box.max, size=(n, 3))
        rel = pts[:, :2] - np.asarray(position[:2])
        dist = np.linalg.norm(rel, axis=1)
        ahead = rel @ forward
        visible = (dist < 5.0) & (ahead > np.cos(np.pi / 4) * dist)
        if visible.sum() < 10:
            continue
        label, scores = node.label, {node.label: 1.0}
        if rng.random() < noise:
            label = OBJECT_CLASSES[rng.integers(len(OBJECT_CLASSES))]
            scores = {label: 0.6}
        local_id = len(seen) + 1
        seen[node.id] = local_id
        points[local_id] = pts[visible] + rng.normal(0, 0.01, size=(int(visible.sum()), 3))
        local.add_node(ObjectNode(local_id, label, Box3D.from_points(points[local_id]), class_scores=scores))
    for (s, o), rel in gt.edges.items():
        if s in seen and o in seen:
            local.add_edge(Relation(seen[s], seen[o], rel.predicate, 0.8))
    return LocalSceneGraph(local, points, viewpoint_key(position[0], position[1], yaw),
                           camera_position=tuple(position), camera_yaw=yaw)


def episode(gt: SceneGraph, params: FusionParams, steps: int, noise: float, seed: int, log=None):
    """A random walk on the 0.25 m grid (4 headings) fused step by step; the fusion and the step times."""
    rng = np.random.default_rng(seed)
    index = GroundTruthIndex(gt)
    lo = np.min([n.box.min for n in gt.nodes.values()], axis=0)
    hi = np.max([n.box.max for n in gt.nodes.values()], axis=0)
    fusion = GlobalGraphFusion(params)
    pos = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 1.5])
    yaw, times = 0.0, []
    for step in range(steps):
        local = observe(gt, pos, yaw, step, rng, noise)
        start = time.perf_counter()
        result = fusion.fuse(local, step)
        times.append(time.perf_counter() - start)
        if log is not None:
            m = index.evaluate(fusion.graph)
            log(f'  step {step:2d}: {len(local.graph.nodes):2d} objects seen, {times[-1] * 1e3:5.2f} ms  '
                f'nodes P {m.p_node:.2f} R {m.r_node:.2f}  edges P {m.p_edge:.2f} R {m.r_edge:.2f}  '
                f'p_t {score(m, fusion.graph, step + 1):.3f}  [{result.summary().split(": ", 1)[1]}]')
        # a random move on the 0.25 m grid, then maybe a 90 degree turn
        pos[:2] = np.clip(pos[:2] + 0.25 * rng.integers(-2, 3, 2), lo[:2] + 0.3, hi[:2] - 0.3)
        yaw = (yaw + (math.pi / 2) * rng.integers(-1, 2)) % (2 * math.pi)
    return fusion, index.evaluate(fusion.graph), times


SWEEP_ROOMS = ([('kitchens', i) for i in range(0, 30, 6)] + [('living_rooms', i) for i in range(0, 30, 6)]
               + [('bedrooms', i) for i in range(0, 30, 10)])


def sweep(settings: list[dict], steps: int, seed: int) -> None:
    """Mean final metrics over 13 rooms, without and with 20 % label noise, per parameter setting."""
    rooms = {r: ground_truth(load_room(*r)) for r in SWEEP_ROOMS}
    for setting in settings:
        for noise in (0.0, 0.2):
            rows = []
            for gt in rooms.values():
                fusion, m, _ = episode(gt, FusionParams(**setting), steps, noise, seed)
                rows.append((m.p_node, m.r_node, m.p_edge, m.r_edge, len(fusion.graph.nodes) / len(gt.nodes)))
            r = np.mean(rows, axis=0)
            print(f'{json.dumps(setting)} noise {noise}: P_node {r[0]:.3f} R_node {r[1]:.3f} '
                  f'P_edge {r[2]:.3f} R_edge {r[3]:.3f} nodes/objects {r[4]:.2f}', flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--room', default='kitchens', choices=('kitchens', 'living_rooms', 'bedrooms', 'bathrooms'))
    parser.add_argument('--index', type=int, default=0, help='floorplan index within the room type (0-29)')
    parser.add_argument('--steps', type=int, default=40)
    parser.add_argument('--noise', type=float, default=0.0, help='share of detections with a wrong label')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--params', default='{}', help='FusionParams fields as JSON, e.g. \'{"alignment": "paper"}\'')
    parser.add_argument('--sweep', nargs='+', metavar='JSON', help='instead: the mean over 13 rooms of each '
                        'FusionParams setting (JSON), without and with 20 %% label noise')
    parser.add_argument('--out', type=Path, default=Path(os.environ.get('ESSG_ROOT', '.')) / 'out' / 'fusion_room')
    args = parser.parse_args(argv)
    if args.sweep:
        sweep([json.loads(s) for s in args.sweep], args.steps, args.seed)
        return 0
    gt = ground_truth(load_room(args.room, args.index))
    print(f'{args.room}[{args.index}]: {len(gt.nodes)} objects, {len(gt.edges)} "on" edges; '
          f'{args.steps} steps, label noise {args.noise}')
    fusion, _, times = episode(gt, FusionParams(**json.loads(args.params)), args.steps, args.noise, args.seed,
                               log=print)
    print(f'fusion step: median {np.median(times) * 1e3:.2f} ms, max {max(times) * 1e3:.2f} ms; '
          f'final graph {len(fusion.graph.nodes)} nodes, {len(fusion.graph.edges)} edges')
    from essg_graph.drawing import draw_graph, draw_map_png
    args.out.mkdir(parents=True, exist_ok=True)
    name = f'{args.room}_{args.index}_noise{args.noise:g}'.replace('.', 'p')
    fusion.graph.save_json(args.out / f'{name}.json')
    draw_graph(fusion.graph, args.out / f'{name}.graph.png', title=f'GSSG of {args.room}[{args.index}], '
               f'{args.steps} synthetic steps, label noise {args.noise:g}')
    draw_map_png(fusion.graph, args.out / f'{name}.map.png')
    print(f'wrote {args.out / name}.json, .graph.png, .map.png')
    return 0


if __name__ == '__main__':
    sys.exit(main())
