"""Offline replay of a 40-step bag (target: under 5 s), and optionally the online replay for comparison.

    source env.sh && python bench/bench_replay.py [--bag BAG] [--repeat 3] [--online]

Without ``--bag`` it first records one: a demo episode (300x300, ours, which takes 38-40 steps in
the default scene; its own ROS domain) under --out. Then it runs ``replay_offline`` ``--repeat`` times and prints
the wall time of each (split into reading the bag and perception + fusion), frames/s, and
whether every run gave the same graph as the recording. ``--online`` adds one lock-step replay
through perception and global_graph processes (start-up included).

``--baseline REV``: also the offline replay of the same bag by the essg packages of git revision REV
(bench/revision.py), each version in processes of its own, alternating, ``--repeat`` warm runs per
process and three processes per version; printed beside each other with the graphs' digests.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from revision import packages_at, with_packages

from essg_bringup.replay import replay_offline, replay_online
from essg_bringup.testing import isolated_domain


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--bag', type=Path, default=None, help='bag to replay (default: record a 40-step one)')
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--predictor', default='auto')
    parser.add_argument('--online', action='store_true', help='also one online lock-step replay')
    parser.add_argument('--out', type=Path, default=Path(tempfile.gettempdir()) / f'essg-bench-replay-{os.getpid()}')
    parser.add_argument('--baseline', metavar='REV', help='also time the offline replay of git revision REV')
    parser.add_argument('--child', action='store_true', help=argparse.SUPPRESS)   # one process's warm runs, JSON
    return parser.parse_args()


PACKAGES = ['essg_common', 'essg_graph', 'essg_perception', 'essg_bringup']


def child_runs(bag: Path, repeat: int, predictor: str) -> dict:
    """``repeat`` offline replays after a warm-up one, in this process: their wall times and digests."""
    replay_offline(bag, predictor=predictor)
    walls, digests = [], set()
    for _ in range(repeat):
        result = replay_offline(bag, predictor=predictor)
        walls.append(result.wall_s)
        digests.add(','.join(e.digest for e in result.episodes))
    return {'walls': walls, 'digests': sorted(digests), 'frames': int(result.timings['frames'])}


def versus_baseline(bag: Path, args: argparse.Namespace) -> None:
    """Offline replays of the baseline's code and the current code, alternating processes."""
    path = packages_at(args.baseline, args.out / 'baseline', PACKAGES)
    runs: dict[str, list] = {'baseline': [], 'current': []}
    digests: dict[str, set] = {'baseline': set(), 'current': set()}
    for _ in range(3):
        for name, python_path in (('baseline', path), ('current', '')):
            out = subprocess.run([sys.executable, __file__, '--child', '--bag', str(bag), '--repeat', str(args.repeat),
                                  '--predictor', args.predictor], env=with_packages(dict(os.environ), python_path),
                                 capture_output=True, text=True, check=True, cwd=Path(__file__).parent)
            result = json.loads(out.stdout.strip().splitlines()[-1])
            runs[name] += result['walls']
            digests[name].update(result['digests'])
    medians = {k: statistics.median(v) for k, v in runs.items()}
    for name, walls in runs.items():
        print(f'  {name:8s} {args.baseline if name == "baseline" else "":10s} median {medians[name]:.2f} s, '
              f'min {min(walls):.2f} s over {len(walls)} warm runs; graphs {", ".join(sorted(digests[name]))}')
    print(f'  current / baseline x{medians["current"] / medians["baseline"]:.2f}; '
          f'same graphs: {digests["baseline"] == digests["current"]}')


def record(out: Path) -> Path:
    from essg_bringup.demo import DemoConfig, run_demo
    with isolated_domain() as env:
        result = run_demo(DemoConfig(policy='ours', out=out, progress=False), env=env, say=lambda _: None)
    print(f'recorded {result.bag}: {result.episode.end} after {result.episode.steps} steps')
    return result.bag


def main() -> None:
    args = parse_args()
    if args.child:
        print(json.dumps(child_runs(args.bag, args.repeat, args.predictor)))
        return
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
    if args.baseline:
        print(f'offline replay, baseline {args.baseline} beside the current code (processes alternating):')
        versus_baseline(bag, args)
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
