"""SGGen detector figures: the resolution trade-off and inference time on torch vs onnxruntime.

    python bench/bench_sggen_detector.py --data data/detector resolution   # mask ceiling vs network size
    python bench/bench_sggen_detector.py --data data/detector speed        # ms per 300x300 frame (SegNet)
    python bench/bench_sggen_detector.py --data data/detector perception   # the shipped detector + perception

resolution: for each output size the network could predict at, the ground-truth instance masks
of the validation frames (>= 50 px at 300 x 300) are downscaled (nearest) and upsampled back; the
share of objects whose round trip keeps IoU >= 0.5 is the recall any detector at that size can
reach at AP@0.5, and the mean IoU its mask quality ceiling. The network's time at the matching
input size is printed beside (random weights: the time does not depend on them).
speed: the SegNet checkpoint on real frames, network only and the whole detect() (resize,
network, instances, upsampled masks), torch and onnxruntime, 1 and 2 threads.
perception: what the perception node does per frame with ``detector: learned`` (the segment
detector): its stages (patches, patch statistics, merging, classification) and the whole LSSG
(detect + back-projection + predicates + depth view), on one thread. ``--baseline REV`` runs the
same stages on the perception code of git revision REV too, in processes of their own alternating
with the current code (``--rounds`` each), and compares both versions' LSSGs on every validation
frame (``--check-every``): the same instances (label and mask), nodes and edges, and the largest
difference of an instance's score.
"""
from __future__ import annotations

import argparse
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from essg_perception.detection_dataset import iter_split


def timed(fn, repeat: int, clock=time.perf_counter) -> float:
    fn()
    t0 = clock()
    for _ in range(repeat):
        fn()
    return 1000 * (clock() - t0) / repeat


def resolution(data: Path, frames_per_scene: int, threads: int) -> None:
    from essg_perception.learned_detector import OnnxRuntime, export_onnx
    from essg_perception.segnet import SegNet, SegNetConfig
    masks = []
    for fr in iter_split(data, 'val'):
        for i in range(0, len(fr), max(1, len(fr) // frames_per_scene)):
            masks += [m for _, m in fr.ground_truth(i, 50)]
    print(f'{len(masks)} validation objects >= 50 px at 300 x 300')
    print(f'{"input":>6} {"output":>7} {"recall ceiling":>15} {"mean IoU":>9} {"ORT ms":>7}')
    tmp = Path(tempfile.mkdtemp())
    for inp in (96, 128, 160, 208, 304):
        out = inp // 2
        ious = []
        for m in masks:
            small = cv2.resize(m.astype(np.uint8), (out, out), interpolation=cv2.INTER_NEAREST)
            back = cv2.resize(small, m.shape[::-1], interpolation=cv2.INTER_NEAREST).astype(bool)
            ious.append((back & m).sum() / max((back | m).sum(), 1))
        ious = np.array(ious)
        model = SegNet(SegNetConfig(input_size=inp))
        rt = OnnxRuntime(export_onnx(model, tmp / f'{inp}.onnx', inp), threads)
        x = np.zeros((1, 4, inp, inp), np.float32)
        print(f'{inp:>6} {out:>7} {np.mean(ious >= 0.5):>15.3f} {ious.mean():>9.3f} '
              f'{timed(lambda rt=rt, x=x: rt(x), 5):>7.0f}', flush=True)


def speed(data: Path, weights: Path | None, repeat: int) -> None:
    from essg_perception.factory import DEFAULT_DETECTOR, default_checkpoint
    from essg_perception.learned_detector import LearnedDetector, input_tensor, network_size, resize_frame
    weights = weights or default_checkpoint(DEFAULT_DETECTOR)
    fr = next(iter_split(data, 'val'))
    frames = [fr.frame(i) for i in range(min(repeat, len(fr)))]
    print(f'{weights.name}, {len(frames)} frames of {frames[0].shape}')
    print(f'{"runtime":<12} {"threads":>7} {"network ms":>11} {"detect() ms":>12}')
    for runtime in ('onnxruntime', 'torch'):
        for threads in (1, 2):
            torch.set_num_threads(threads)
            det = LearnedDetector.from_checkpoint(weights, runtime=runtime, threads=threads)
            size = network_size(frames[0].shape, det.input_size, det.multiple)
            xs = [input_tensor(*resize_frame(f.rgb, f.depth, size))[None] for f in frames]
            it = iter(range(10 ** 9))
            net = timed(lambda det=det, xs=xs, it=it: det.runtime(xs[next(it) % len(xs)]), len(xs))
            full = timed(lambda det=det, it=it: det.detect(frames[next(it) % len(frames)]), len(frames))
            print(f'{runtime:<12} {threads:>7} {net:>11.1f} {full:>12.1f}', flush=True)


def perception(data: Path, weights: Path | None, repeat: int, dump: Path | None = None, check_every: int = 1) -> None:
    from essg_perception.factory import PerceptionParams, perception_from_params
    from essg_perception.segments import Patches, PatchStats
    params = PerceptionParams(detector='learned', detector_weights=str(weights or ''), predictor='gcn')
    builder = perception_from_params(params)
    det = builder.detector
    if dump is not None:   # every check_every-th validation frame's LSSG, for a comparison of two versions
        frames = [fr.frame(i) for fr in iter_split(data, 'val') for i in range(0, len(fr), check_every)]
        with open(dump, 'wb') as f:
            pickle.dump([_lssg_summary(builder.build(frame)) for frame in frames], f)
        return
    frames = [fr.frame(i) for fr in iter_split(data, 'val') for i in range(0, len(fr), max(1, len(fr) // 3))]
    frames = frames[:repeat]
    print(f'{type(det).__name__}, {len(frames)} validation frames of {frames[0].shape}, 1 thread, CPU ms per frame')
    stages = {'patches': lambda f: Patches(f, det.config.segments)}
    stages['patch statistics'] = lambda f, p=stages['patches']: PatchStats(p(f))
    stages['regions (patches + stats + merging)'] = det.regions
    stages['detect (+ classification, masks)'] = det.detect
    stages['perception LSSG (detect + cloud + predicates + view)'] = builder.build
    previous = 0.0
    for name, fn in stages.items():
        it = iter(range(10 ** 9))
        # CPU time of this (single-threaded) process: on a shared, busy machine it is what one free core takes
        ms = timed(lambda fn=fn, it=it: fn(frames[next(it) % len(frames)]), len(frames), time.process_time)
        print(f'{name:<52} {ms:7.1f} ms  (+{ms - previous:5.1f})', flush=True)
        previous = ms


def _lssg_summary(result) -> tuple:
    """What a version's LSSG of one frame must keep: instances (label, score, packed mask), nodes, edges."""
    graph = result.local.graph
    return ([(i.label, i.score, np.packbits(i.mask)) for i in result.instances],
            {k: n.label for k, n in graph.nodes.items()}, {k: e.predicate for k, e in graph.edges.items()})


def perception_versus(args: argparse.Namespace) -> None:
    """The perception stages of the current code and of ``args.baseline``, alternating in processes of their own."""
    sys.path.insert(0, str(Path(__file__).parent))
    from revision import packages_at, with_packages
    with tempfile.TemporaryDirectory() as tmp:
        old = packages_at(args.baseline, Path(tmp), ['essg_perception', 'essg_graph', 'essg_common'])
        versions = {'current': None, f'baseline {args.baseline}': old}
        base = [sys.executable, __file__, 'perception', '--data', str(args.data), '--repeat', str(args.repeat)]
        base += ['--weights', str(args.weights)] if args.weights else []

        def run(path: str | None, extra: list[str]) -> str:
            env = with_packages(dict(os.environ, OMP_NUM_THREADS='1'), path)
            return subprocess.run(base + extra, env=env, check=True, capture_output=True, text=True).stdout

        for r in range(args.rounds):
            for name, path in versions.items():
                print(f'--- {name}, round {r + 1}\n{run(path, [])}', flush=True)
        dumps = {name: Path(tmp) / f'{k}.pkl' for k, name in enumerate(versions)}
        for name, path in versions.items():
            run(path, ['--dump', str(dumps[name]), '--check-every', str(args.check_every)])
        a, b = (pickle.loads(p.read_bytes()) for p in dumps.values())
    same = [0, 0, 0]
    total = [0, 0, 0]
    score = 0.0
    for (ia, na, ea), (ib, nb, eb) in zip(a, b):
        total[0] += max(len(ia), len(ib))
        same[0] += sum(x[0] == y[0] and np.array_equal(x[2], y[2]) for x, y in zip(ia, ib))
        score = max([score] + [abs(x[1] - y[1]) for x, y in zip(ia, ib)])
        total[1], same[1] = total[1] + max(len(na), len(nb)), same[1] + sum(nb.get(k) == v for k, v in na.items())
        total[2], same[2] = total[2] + max(len(ea), len(eb)), same[2] + sum(eb.get(k) == v for k, v in ea.items())
    print(f'{len(a)} validation frames, current vs baseline: the same instances (label, mask) {same[0]}/{total[0]}, '
          f'nodes {same[1]}/{total[1]}, edges {same[2]}/{total[2]}; largest instance score difference {score:.2g}')


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('part', choices=['resolution', 'speed', 'perception'])
    ap.add_argument('--data', type=Path, default=Path('data/detector'))
    ap.add_argument('--weights', type=Path, default=None)
    ap.add_argument('--frames-per-scene', type=int, default=10)
    ap.add_argument('--repeat', type=int, default=10)
    ap.add_argument('--threads', type=int, default=2)
    ap.add_argument('--baseline', metavar='REV', help='perception: also the code of this git revision, alternating')
    ap.add_argument('--rounds', type=int, default=2, help='perception --baseline: runs of each version')
    ap.add_argument('--check-every', type=int, default=1,
                    help='perception --baseline: compare the LSSGs of every k-th validation frame')
    ap.add_argument('--dump', type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.part == 'resolution':
        resolution(args.data, args.frames_per_scene, args.threads)
    elif args.part == 'speed':
        speed(args.data, args.weights, args.repeat)
    elif args.baseline:
        perception_versus(args)
    else:
        perception(args.data, args.weights, args.repeat, args.dump, args.check_every)


if __name__ == '__main__':
    main()
