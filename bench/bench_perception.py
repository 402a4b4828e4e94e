"""CPU time of the perception node's work per frame (RelCls): the local graph, then the detections message.

    source env.sh && python bench/bench_perception.py [--sizes 300x300 640x480] [--predictor gcn]
                                                      [--rounds 3] [--baseline REV]

Renders 20 viewpoints of FloorPlan26 with the embedded simulator, then times, on one thread, what
perception_node does with each frame: LocalGraphBuilder.build (RelCls instances, back-projection,
boxes, predicates) and the DetectionArray's parts (the instance image and each instance's box and
pixel count). Prints per image size the median and best of ``--rounds`` passes over the frames, in
ms per frame, and a digest of the outputs (local graphs, points, boxes, counts).

``--baseline REV``: the same measurement in a process whose essg_perception (and essg_graph) are
those of git revision REV (bench/revision.py), interleaved with the current code round by round,
and whether both give the same digest.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from revision import packages_at, with_packages

FRAMES = 20


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--sizes', nargs='+', default=['300x300', '640x480'])
    parser.add_argument('--predictor', default='gcn', help='gcn (the demo) or geometric (the robot stream)')
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--baseline', metavar='REV')
    parser.add_argument('--measure', metavar='WxH', help=argparse.SUPPRESS)   # one measurement (a child process)
    return parser.parse_args(argv)


def measure(size: str, predictor: str) -> dict:
    """One pass over the frames after a warm-up: seconds per frame and the outputs' digest."""
    import numpy as np
    from threadpoolctl import threadpool_limits

    from essg_perception.factory import make_detector, make_predictor
    from essg_perception.frame import Frame
    from essg_perception.local_graph import LocalGraphBuilder
    from essg_sim_bridge.simulator import EmbeddedSimulator, SimConfig
    threadpool_limits(1)
    width, height = map(int, size.split('x'))
    sim = EmbeddedSimulator(SimConfig(width=width, height=height))
    sim.load('FloorPlan26')
    frames = [Frame.from_observation(sim.render(vp)) for vp in sim.viewpoints()[::25][:FRAMES]]
    builder = LocalGraphBuilder(make_detector('relcls'), make_predictor(predictor))

    def node_work(frame, digest=None):
        result = builder.build(frame)
        image = np.zeros(frame.depth.shape, np.uint16)    # perception_node.detections_msg
        rows = []
        for inst in result.instances:
            window = getattr(inst, 'window', None)   # as the node of each revision: the box once it has one
            if window is not None:
                image[window][inst.mask[window]] = inst.instance_id
            else:
                image[inst.mask] = inst.instance_id
            rows.append((inst.instance_id, inst.box2d(), inst.pixel_count))
        if digest is not None:
            for nid, node in sorted(result.local.graph.nodes.items()):
                digest.update(f'{nid}{node.label}{node.box.center}{node.box.size}{node.num_points}'.encode())
                digest.update(result.local.points[nid].tobytes())
            digest.update(str(sorted((e.subject, e.object, e.predicate, round(e.score, 6))
                                     for e in result.local.graph.edges.values())).encode())
            digest.update(str(rows).encode() + image.tobytes())

    digest = hashlib.sha256()
    for frame in frames:
        node_work(frame, digest)
    start = time.process_time()
    for frame in frames:
        node_work(frame)
    return {'ms': (time.process_time() - start) / len(frames) * 1e3, 'digest': digest.hexdigest()[:16]}


def child(size: str, predictor: str, pythonpath: str = '') -> dict:
    env = with_packages(dict(os.environ), pythonpath)
    out = subprocess.run([sys.executable, __file__, '--measure', size, '--predictor', predictor], env=env,
                         capture_output=True, text=True, check=True, cwd=Path(__file__).parent)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.measure:
        print(json.dumps(measure(args.measure, args.predictor)))
        return 0
    sets = {'current': ''}
    if args.baseline:
        tmp = Path(tempfile.mkdtemp(prefix='essg-bench-perception-'))
        sets = {f'baseline {args.baseline}': packages_at(args.baseline, tmp, ['essg_perception', 'essg_graph']),
                **sets}
    print(f'bench_perception: RelCls, {args.predictor} predicates, {FRAMES} frames of FloorPlan26, one thread, '
          f'CPU ms per frame of build + detections message; {args.rounds} rounds, {os.cpu_count()} CPUs')
    for size in args.sizes:
        runs: dict[str, list[dict]] = {name: [] for name in sets}
        for _ in range(args.rounds):            # interleaved: both sets see the same load
            for name, path in sets.items():
                runs[name].append(child(size, args.predictor, path))
        for name, results in runs.items():
            ms = [r['ms'] for r in results]
            print(f'  {size:>8}  {name:<22} median {statistics.median(ms):6.2f}  best {min(ms):6.2f} ms/frame  '
                  f'digest {results[0]["digest"]}')
        if len(runs) == 2:
            (base, cur) = (statistics.median(r['ms'] for r in results) for results in runs.values())
            same = len({r['digest'] for results in runs.values() for r in results}) == 1
            print(f'  {size:>8}  current / baseline x{cur / base:.2f}; same outputs: {same}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
