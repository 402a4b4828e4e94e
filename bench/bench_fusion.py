"""Time of one fusion step (essg_graph.fusion) vs the size of the global graph and the points of the frame.

    source env.sh && python bench/bench_fusion.py [--trials 30] [--quick] [--baseline REV]

A synthetic room holds G global nodes (boxes 0.2-0.6 m on a 0.8 m grid, so the density is
that of a furnished room whatever G is). Each timed step fuses one local graph seen from a
random place: 20 objects, 15 of them re-observations of nodes in view (shifted a little,
partial) and 5 new ones, with 30 edges. The state is copied before every timed step so G
stays fixed, and the garbage collector runs after the copy, outside the timing (a collection
of the copy's objects inside a step would be the bench's cost, not the step's). The bench also
keeps glibc from handing freed heap back to the OS (``mallopt``; ``--heap-trim`` leaves the default):
freeing the previous copy before every step shrank the heap, and the step then took ~170 page
faults (~1 ms on these VMs) to grow it again. A running global_graph node has no such gap: a
GlobalGraphNode fed the demo bag's local graphs takes a median of 0 page faults per fusion step.
The minor page faults per step are printed beside each time. Printed:
median and best time per step; the issue-16 row (100 nodes, 20k points per frame; target
<= 1.5 ms); a recorded episode's local graphs fused in order (``--bag``, default the latest
demo's: real perception output, ~15 objects and ~140 edges per frame, each with its depth view,
so the edges and the miss test weigh more than in the synthetic frames); the per-point cost when
the points per frame grow; what the
global_graph node adds around the fusion (message conversions); and the markers of a run of
steps, the full array every step (as before issue 16) beside the update from the step's
operations (what graph_markers carries now), both built and serialised.

``--baseline REV`` also loads essg_graph/fusion.py and box_index.py as they were at git revision
REV and times that fusion on the same frames (synthetic and recorded), interleaved with the current
one (one run: the ratio is what counts on these noisy machines), and checks that both give
bit-identical results (operations, graph, every stored point).
"""
from __future__ import annotations

import argparse
import copy
import ctypes
import dataclasses
import gc
import hashlib
import math
import pickle
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from revision import module_at

from essg_graph.fusion import FusionParams, GlobalGraphFusion
from essg_graph.scene_graph import Box3D, LocalSceneGraph, ObjectNode, Relation, SceneGraph

ROOT = Path(__file__).resolve().parents[1]

LABELS = ('Chair', 'Book', 'Mug', 'Pillow', 'Vase', 'Box', 'Laptop', 'Bowl', 'Plate', 'Cup')


def scene_boxes(num_nodes: int, seed: int = 0) -> list[tuple[str, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(num_nodes))
    boxes = []
    for k in range(num_nodes):
        cx, cy = 0.8 * (k % side), 0.8 * (k // side)
        size = rng.uniform(0.2, 0.6, 3)
        lo = np.array([cx, cy, rng.uniform(0, 1.0)])
        boxes.append((LABELS[k % len(LABELS)], lo, lo + size))
    return boxes


def local_graph(boxes, rng, *, step: int, objects: int = 20, new: int = 5, points_per_object: int = 1000,
                edges: int = 30) -> LocalSceneGraph:
    """A frame: ``objects - new`` partial re-observations of nearby nodes and ``new`` unseen objects."""
    centre = boxes[rng.integers(len(boxes))][1][:2]
    near = np.argsort([np.linalg.norm(b[1][:2] - centre) for b in boxes])[:objects - new]
    graph, points = SceneGraph(episode=1, step=step), {}
    for i, k in enumerate(near, 1):
        label, lo, hi = boxes[k]
        part_lo = lo + rng.uniform(0, 0.3, 3) * (hi - lo)  # a partial, slightly shifted view
        points[i] = rng.uniform(part_lo, hi + 0.01, size=(points_per_object, 3))
        graph.add_node(ObjectNode(i, label, Box3D.from_points(points[i]), class_scores={label: 0.9, 'Cup': 0.1}))
    for i in range(len(near) + 1, objects + 1):
        lo = np.append(centre + rng.uniform(-1.5, 1.5, 2), 2.2)  # above everything: unseen objects
        points[i] = rng.uniform(lo, lo + 0.3, size=(points_per_object, 3))
        graph.add_node(ObjectNode(i, 'Painting', Box3D.from_points(points[i])))
    ids = sorted(graph.nodes)
    pairs = {(int(a), int(b)) for a, b in rng.integers(1, objects + 1, size=(edges * 2, 2)) if a != b}
    for a, b in sorted(pairs)[:edges]:
        graph.add_edge(Relation(a, b, 'next_to', 0.8))
    assert ids
    return LocalSceneGraph(graph, points, viewpoint=(step, 0, 0))


def build(num_nodes: int, params: FusionParams, fusion_cls=GlobalGraphFusion) -> tuple[GlobalGraphFusion, list]:
    boxes = scene_boxes(num_nodes)
    fusion = fusion_cls(params)
    rng = np.random.default_rng(1)
    for start in range(0, num_nodes, 25):  # create the nodes, 25 per frame
        graph, points = SceneGraph(episode=1, step=start), {}
        for i, (label, lo, hi) in enumerate(boxes[start:start + 25], 1):
            points[i] = rng.uniform(lo, hi, size=(400, 3))
            graph.add_node(ObjectNode(i, label, Box3D.from_points(points[i])))
        fusion.fuse(LocalSceneGraph(graph, points, viewpoint=(start, 1, 0)), step=start)
    assert len(fusion.graph.nodes) == num_nodes, len(fusion.graph.nodes)
    return fusion, boxes


def hold_heap() -> bool:
    """Keep freed memory in this process's heap (glibc: no trimming, no mmap below 32 MB), as a running node's
    heap stays grown; False where the C library has no ``mallopt``."""
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3   # glibc's malloc.h
    return bool(mallopt(m_trim_threshold, 1 << 30)) and bool(mallopt(m_mmap_threshold, 32 << 20))


def minor_faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


class Steps(list):
    """Times of timed steps (s), with the minor page faults each took in ``faults``."""

    def __init__(self):
        super().__init__()
        self.faults: list[int] = []


def time_steps(fusion: GlobalGraphFusion, boxes, trials: int, **frame) -> Steps:
    rng = np.random.default_rng(7)
    times = Steps()
    for t in range(trials):
        local = local_graph(boxes, rng, step=1000 + t, **frame)
        state = copy.deepcopy(fusion)
        gc.collect()   # the copy's garbage is the bench's, not the step's: no collection of it inside the timing
        faults, start = minor_faults(), time.perf_counter()
        state.fuse(local, step=1000 + t)
        times.append(time.perf_counter() - start)
        times.faults.append(minor_faults() - faults)
    return times


def fmt(times: list[float]) -> str:
    faults = getattr(times, 'faults', None)
    tail = f'   {statistics.median(faults):4.0f} page faults' if faults else ''
    return f'median {statistics.median(times) * 1e3:7.2f} ms   best {min(times) * 1e3:7.2f} ms{tail}'


def load_baseline(rev: str):
    """essg_graph.fusion as it was at git revision ``rev``, as a module of its own, with the spatial index
    (box_index) of that revision too; scene_graph stays the current one."""
    fusion = module_at(rev, 'src/essg_graph/essg_graph/fusion.py', 'fusion_baseline')
    fusion.BoxIndex = module_at(rev, 'src/essg_graph/essg_graph/box_index.py', 'box_index_baseline').BoxIndex
    return fusion


def digest(fusion, step) -> str:
    """A hash of a step's operations and the whole fusion state after it, read from the attributes that
    every version has, not from ``state()`` (whose layout changed with the snapshot's version 2); its
    parameters left out: a newer version has more of them. Floats go in as ``repr(float(x))``: bit for bit."""
    h = hashlib.sha256()
    h.update(pickle.dumps(([(int(o.op), o.node_id, repr(o.before), repr(o.after)) for o in step.node_ops],
                           [(int(o.op), o.key, repr(o.before), repr(o.after)) for o in step.edge_ops],
                           sorted(step.alignment.items()), sorted(step.skipped.items()))))
    g, public, index, stores = fusion._graph, fusion._public, fusion._index, fusion._stores

    def floats(values) -> tuple:
        return tuple(float(v) for v in values)

    def node(n) -> tuple:
        box = tuple(floats(c) for c in index.box(n.id)) if n.id in index else None
        store, evidence = stores.get(n.id), fusion._evidence.get(n.id)
        return (int(n.id), n.label, floats(n.box.center), floats(n.box.size), float(n.score),
                [(k, float(v)) for k, v in n.class_scores.items()], int(n.num_points), sorted(n.viewpoints),
                [int(s) for s in n.observed_steps], n.object_id, None if evidence is None else float(evidence),
                None if store is None else (float(store.voxel), store.points.shape, store.keys.shape), box)

    def edges(graph) -> list:
        return [(key, r.subject, r.object, r.predicate, float(r.score)) for key, r in graph.edges.items()]

    h.update(repr((g.scene, g.episode, g.step, [node(n) for n in g.nodes.values()], edges(g),
                   [(key, [(p, float(v)) for p, v in votes.items()]) for key, votes in fusion._edge_votes.items()],
                   [(i, float(e)) for i, e in fusion._evidence.items()], sorted(fusion._confirmed),
                   (public.scene, public.episode, public.step, [node(n) for n in public.nodes.values()], edges(public)),
                   list(stores), fusion._next_id, fusion.steps_fused)).encode())
    for store in stores.values():
        h.update(np.ascontiguousarray(store.points, np.float64).tobytes())
        h.update(np.ascontiguousarray(store.keys, np.int64).tobytes())
    return h.hexdigest()


def same_as(old_params) -> FusionParams:
    """The current parameters set to a baseline's values: the comparison is of code, not of defaults
    (``existence_confirm`` 1.0 before 93128b2); a field the baseline lacks (``merge_co_observed``) is 0,
    its old rule."""
    names = {f.name for f in dataclasses.fields(FusionParams)}
    values = {f.name: getattr(old_params, f.name) for f in dataclasses.fields(old_params) if f.name in names}
    values.setdefault('merge_co_observed', 0.0)
    return FusionParams(**values)


def versus_baseline(baseline, trials: int) -> None:
    """The current fusion beside the baseline's on the same frames (G = 100, 20k points), interleaved."""
    old_params = baseline.FusionParams()
    current, boxes = build(100, same_as(old_params))
    old, _ = build(100, old_params, baseline.GlobalGraphFusion)
    rng = np.random.default_rng(7)
    times = {'baseline': [], 'current': []}
    same = True
    for t in range(trials * 3):
        local = local_graph(boxes, rng, step=1000 + t)
        results = {}
        for name, fusion in (('baseline', old), ('current', current))[::1 if t % 2 else -1]:
            state = copy.deepcopy(fusion)
            gc.collect()
            start = time.perf_counter()
            step = state.fuse(local, step=1000 + t)
            times[name].append(time.perf_counter() - start)
            results[name] = digest(state, step)
        same &= results['baseline'] == results['current']
    # and a run of steps on one growing state, each compared
    a, b = copy.deepcopy(old), copy.deepcopy(current)
    for t in range(40):
        local = local_graph(boxes, rng, step=2000 + t, points_per_object=(100, 1000, 3000)[t % 3])
        same &= digest(a, a.fuse(local, step=2000 + t)) == digest(b, b.fuse(local, step=2000 + t))
    old_ms, new_ms = (statistics.median(times[k]) * 1e3 for k in ('baseline', 'current'))
    print(f'  baseline {old_ms:6.2f} ms   current {new_ms:6.2f} ms   current / baseline x{new_ms / old_ms:.2f}   '
          f'results bit-identical: {same}')


def recorded_episode(bag: Path, baseline, repeats: int) -> None:
    """The local graphs of a recorded episode (real perception: ~15 objects, ~140 edges, a depth view per frame)
    fused in order from an empty graph, ``repeats`` times; with ``baseline`` also through its fusion, the two
    alternating episode by episode, each step's results compared."""
    from essg_bringup.bags import read_raw_messages
    from essg_graph.conversions import local_graph_from_cdr
    frames = [local_graph_from_cdr(bytes(m.data)) for m in read_raw_messages(bag, ['/essg/local_graph'])]
    if not frames:
        print(f'  {bag}: no /essg/local_graph messages')
        return
    arms = [('current', GlobalGraphFusion, same_as(baseline.FusionParams()) if baseline else FusionParams())]
    if baseline:
        arms.insert(0, ('baseline', baseline.GlobalGraphFusion, baseline.FusionParams()))
    times: dict[str, list[float]] = {name: [] for name, _, _ in arms}
    same = True
    for r in range(repeats):
        digests = {}
        for name, fusion_cls, params in arms[::1 if r % 2 else -1]:
            fusion, steps = fusion_cls(params), []
            gc.collect()
            for head, local in frames:
                start = time.perf_counter()
                step = fusion.fuse(local, head.step)
                times[name].append(time.perf_counter() - start)
                if r < 2:
                    steps.append(digest(fusion, step))
            digests[name] = steps
        same &= len(set(map(tuple, digests.values()))) == 1
    objects = statistics.mean(len(local.graph.nodes) for _, local in frames)
    edges = statistics.mean(len(local.graph.edges) for _, local in frames)
    print(f'recorded episode {bag} ({len(frames)} local graphs, {objects:.0f} objects and {edges:.0f} edges each), '
          f'{repeats} runs:')
    for name, values in times.items():
        print(f'  {name:9s} per step: median {statistics.median(values) * 1e3:6.2f} ms   '
              f'mean {statistics.mean(values) * 1e3:6.2f} ms')
    if baseline:
        ratio = statistics.mean(times['current']) / statistics.mean(times['baseline'])
        print(f'  current / baseline (mean) x{ratio:.2f}   results bit-identical: {same}')


def markers_per_step(steps: int) -> None:
    """The markers of ``steps`` fusion steps at G = 100: the full array every step vs the update from the ops,
    each as the node sends it (CDR bytes written by ``MarkerBatch.to_cdr``) and as rclpy messages serialised
    by rclpy (how the node sent them before)."""
    from rclpy.serialization import serialize_message

    from essg_graph.markers import MarkerBuilder
    fusion, boxes = build(100, FusionParams())
    rng = np.random.default_rng(11)
    graphs, changes = [], []
    for t in range(steps):
        step = fusion.fuse(local_graph(boxes, rng, step=3000 + t), step=3000 + t)
        graphs.append(fusion.snapshot())
        changes.append(({o.node_id for o in step.node_ops}, {o.key for o in step.edge_ops}))
    first = MarkerBuilder().full(graphs[0])
    ways = {'full array every step, rclpy': ('full', lambda b: serialize_message(b.to_msg())),
            'full array every step, CDR': ('full', lambda b: b.to_cdr()),
            "update from the step's ops, rclpy": ('update', lambda b: serialize_message(b.to_msg())),
            "update from the step's ops, CDR (now)": ('update', lambda b: b.to_cdr())}
    rows, sizes = {name: [] for name in ways}, {name: [] for name in ways}
    builders = {name: MarkerBuilder() for name in ways}
    for builder in builders.values():
        builder.full(graphs[0])
    for graph, (nodes, edges) in zip(graphs[1:], changes[1:]):
        for name, (kind, send) in ways.items():
            builder = builders[name]
            start = time.perf_counter()
            batch = builder.full(graph) if kind == 'full' else builder.update(graph, nodes, edges)
            data = send(batch)
            rows[name].append(time.perf_counter() - start)
            sizes[name].append(len(data))
    print(f'markers of {steps - 1} fusion steps at G = 100 ({len(first.markers) - 1} markers), built + serialised:')
    base = statistics.median(rows['full array every step, rclpy'])
    for name, times in rows.items():
        print(f'  {name:40s} {fmt(times)}   {statistics.median(sizes[name]) / 1e3:6.1f} kB   '
              f'x{statistics.median(times) / base:.2f}')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--trials', type=int, default=30)
    parser.add_argument('--quick', action='store_true', help='fewer trials and sizes (a smoke run)')
    parser.add_argument('--baseline', metavar='REV', help='also time essg_graph/fusion.py of this git revision')
    parser.add_argument('--bag', type=Path, default=ROOT / 'out' / 'demo' / 'latest' / 'bag',
                        help="a recorded episode whose local graphs are fused too (default: the latest demo's; "
                             'skipped when absent)')
    parser.add_argument('--heap-trim', action='store_true',
                        help="glibc's default heap trimming (the bench before it held the heap)")
    args = parser.parse_args(argv)
    trials = 5 if args.quick else args.trials
    params = FusionParams()
    held = not args.heap_trim and hold_heap()
    print(f'fusion step, 20 objects x 1000 points (20k points), 30 edges; {trials} trials each; '
          f'defaults: {params.alignment} alignment, max {params.max_points_per_object} points per object; '
          f'heap {"held (mallopt)" if held else "trimmed (C library default)"}')
    base = {}
    for g in (10, 100, 300):
        fusion, boxes = build(g, params)
        times = time_steps(fusion, boxes, trials)
        base[g] = statistics.median(times)
        target = '   <- issue 16: 100 nodes, 20k points per frame, target <= 1.5 ms' if g == 100 else ''
        print(f'  G = {g:3d} global nodes: {fmt(times)}{target}')
    print(f'  growth: 10 -> 100 nodes x{base[100] / base[10]:.2f}, 100 -> 300 nodes x{base[300] / base[100]:.2f}')
    if args.baseline:
        print(f'G = 100, 20k points: essg_graph/fusion.py of {args.baseline} beside the current one, '
              f'{trials * 3} frames interleaved:')
        versus_baseline(load_baseline(args.baseline), trials)
    if args.bag.exists():
        recorded_episode(args.bag, load_baseline(args.baseline) if args.baseline else None,
                         2 if args.quick else max(4, trials // 3))

    fusion, boxes = build(100, params)
    for cap in (params.max_points_per_object, 0):
        label = f'max_points_per_object={cap}' + (' (all points)' if cap == 0 else ' (default)')
        print(f'vs points per frame at G = 100, {label}:')
        fusion.params = FusionParams(max_points_per_object=cap)
        sizes = (100, 500, 2000) if args.quick else (100, 250, 500, 1000, 2500, 5000)
        for per_object in sizes:
            times = time_steps(fusion, boxes, max(3, trials // 3), points_per_object=per_object)
            med = statistics.median(times)
            print(f'  {20 * per_object:7d} points: {fmt(times)}   {med / (20 * per_object) * 1e6:6.2f} us/point')

    print('the global_graph node around it (G = 100, 20k-point LSSG):')
    from essg_graph.conversions import graph_to_msg, msg_to_local_graph
    from essg_graph.markers import MarkerBuilder
    fusion, boxes = build(100, params)
    local = local_graph(boxes, np.random.default_rng(3), step=5)
    msg = graph_to_msg(local.graph, local=local)
    builder = MarkerBuilder()
    builder.full(fusion.graph)
    for name, fn in (('LSSG message -> LocalSceneGraph', lambda: msg_to_local_graph(msg)),
                     ('GSSG -> SceneGraph message', lambda: graph_to_msg(fusion.graph)),
                     ('GSSG -> full MarkerArray CDR, all new', lambda: MarkerBuilder().full(fusion.graph).to_cdr()),
                     ('GSSG -> full MarkerArray CDR, none new', lambda: builder.full(fusion.graph).to_cdr())):
        times = []
        for _ in range(max(3, trials // 3)):
            start = time.perf_counter()
            fn()
            times.append(time.perf_counter() - start)
        print(f'  {name:36s} {fmt(times)}')
    markers_per_step(10 if args.quick else 40)
    return 0


if __name__ == '__main__':
    sys.exit(main())
