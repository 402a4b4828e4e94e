"""Generated houses: seconds per house to generate, and rendering frames per second in a house.

    source env.sh && python bench/bench_houses.py [--split val] [--houses 5] [--start 0] [--frames 200]

Generates ``--houses`` houses of ``--split`` into a temporary houses dir, each as ``essg scene
generate`` does (a fork of a generator process per house, validation on the navigation grid included), and prints
each house's seconds, rooms and viewpoints, then the median, mean and max. Then renders ``--frames``
viewpoints (an even sample) of the largest of them and of the iTHOR room FloorPlan26, interleaved, at
300x300, and prints frames per second for both: the ratio is what to compare on a noisy machine.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--split', default='val', choices=['train', 'val', 'test'])
    parser.add_argument('--houses', type=int, default=5)
    parser.add_argument('--start', type=int, default=0)
    parser.add_argument('--frames', type=int, default=200)
    parser.add_argument('--rounds', type=int, default=3)
    return parser.parse_args(argv)


def render_fps(sim, scene: str, frames: int) -> float:
    sim.load(scene)
    views = sim.viewpoints()
    sample = views[::max(1, len(views) // frames)][:frames]
    started = time.perf_counter()
    for vp in sample:
        sim.render(vp)
    return len(sample) / (time.perf_counter() - started)


def main(argv=None) -> int:
    args = parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='essg-houses-') as folder:
        os.environ['ESSG_HOUSES_DIR'] = folder
        from essg_sim_bridge.houses import generate_task, house_names
        from essg_sim_bridge.simulator import EmbeddedSimulator
        rows = []
        print(f'{"house":<16} {"s":>6} {"rooms":>5} {"objects":>7} {"viewpoints":>10}')
        for name in house_names(args.split, args.houses, args.start):
            row = generate_task(name, overwrite=True)
            rows.append(row)
            print(f'{name:<16} {row["seconds"]:>6.2f} {row["rooms"]:>5} {row["objects"]:>7} {row["viewpoints"]:>10}')
        seconds = [r['seconds'] for r in rows]
        print(f'generation: median {statistics.median(seconds):.2f} s, mean {statistics.mean(seconds):.2f} s, '
              f'max {max(seconds):.2f} s per house ({len(rows)} houses of {args.split})')
        largest = max(rows, key=lambda r: r['viewpoints'])['name']
        sim = EmbeddedSimulator()
        fps: dict[str, list[float]] = {largest: [], 'FloorPlan26': []}
        for _ in range(args.rounds):
            for scene in fps:
                fps[scene].append(render_fps(sim, scene, args.frames))
        for scene, values in fps.items():
            print(f'rendering {scene}: {statistics.median(values):.1f} fps at 300x300 '
                  f'(median of {args.rounds} passes over {args.frames} viewpoints)')
        ratio = statistics.median(fps[largest]) / statistics.median(fps['FloorPlan26'])
        print(f'house / room: x{ratio:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
