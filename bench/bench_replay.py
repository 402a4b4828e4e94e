"""Offline replay of a 40-step bag (target: under 5 s), and optionally the online replay for comparison.

    source env.sh && python bench/bench_replay.py [--bag BAG] [--repeat 3] [--online]

Without ``--bag`` it first records one: a 40-step demo episode (300x300, the frontier baseline,
its own ROS domain) under --out. Then it runs ``replay_offline`` ``--repeat`` times and prints
the wall time of each (split into reading the bag and perception + fusion), frames/s, and
whether every run gave the same graph as the recording. ``--online`` adds one lock-step replay
through perception and global_graph processes (start-up included).
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from essg_bringup.replay import replay_offline, replay_online
from essg_bringup.testing import isolated_domain


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--bag', type=Path, default=None, help='bag to replay (default: record a 40-step one)')
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--predictor', default='auto')
    parser.add_argument('--online', action='store_true', help='also one online lock-step replay')
    parser.add_argument('--out', type=Path, default=Path(tempfile.gettempdir()) / f'essg-bench-replay-{os.getpid()}')
    return parser.parse_args()


def record(out: Path) -> Path:
    from essg_bringup.demo import DemoConfig, run_demo
    with isolated_domain() as env:
        result = run_demo(DemoConfig(policy='frontier', out=out, progress=False), env=env, say=lambda _: None)
    print(f'recorded {result.bag}: {result.episode.end} after {result.episode.steps} steps')
    return result.bag


def main() -> None:
    args = parse_args()
    load = os.getloadavg()
    print(f'bench_replay: {os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}')
    bag = args.bag or record(args.out)
    walls, digests = [], set()
    for k in range(args.repeat):
        result = replay_offline(bag, predictor=args.predictor)
        frames = int(result.timings['frames'])
        walls.append(result.wall_s)
        digests.add(tuple(e.digest for e in result.episodes))
        same = all(e.matches_recording for e in result.episodes)
        print(f'offline run {k + 1}: {frames} frames in {result.wall_s:.2f} s '
              f'(read {result.timings["read bag"]:.2f} s, '
              f'perception + fusion {result.timings["perception + fusion"]:.2f} s = '
              f'{1e3 * result.timings["perception + fusion"] / max(frames, 1):.1f} ms/frame); '
              f'predicates {result.predictor}; equals the recording: {same}')
    print(f'offline: median {statistics.median(walls):.2f} s, min {min(walls):.2f} s over {len(walls)} runs; '
          f'{"one graph" if len(digests) == 1 else f"{len(digests)} DIFFERENT graphs"} '
          f'({", ".join(d for ds in digests for d in ds)})')
    if args.online:
        t0 = time.monotonic()
        with isolated_domain() as env:
            online = replay_online(bag, predictor=args.predictor, env=env)
        print(f'online lock-step: {time.monotonic() - t0:.1f} s (start-up {online.timings["start-up"]:.1f} s, '
              f'frames {online.timings["frames"]:.1f} s); same graph as offline: '
              f'{tuple(e.digest for e in online.episodes) in digests}')
    load = os.getloadavg()
    print(f'load average at the end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}')


if __name__ == '__main__':
    main()
