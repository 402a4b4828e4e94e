"""Recorder throughput: 640x480 RGB-D at 30 Hz for 60 s into an MCAP bag; what is lost, CPU, memory.

    source env.sh && python bench/bench_recorder.py [--duration 60] [--rate 30] [--images] [--keep]

A publisher process sends RGBDFrames (rgb8 + 32FC1 depth, reliable, depth 5; with
``--images`` also the separate colour and depth Images, best effort) to the recorder node
in its own process and ROS domain. Printed: per topic published / received / written /
lost (published - written), the recorder's CPU (100 % = one core) and peak RSS sampled
with psutil, the bag's size and written MB/s, and how long the recorder needed after the
last publication to have everything on disk. The bag goes to a temporary directory and is
deleted unless ``--keep``.
"""
from __future__ import annotations

import argparse
import json
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

import psutil
from std_srvs.srv import Trigger
from tqdm import tqdm

from essg_bringup.bags import read_stats, summarize
from essg_bringup.testing import NodeProcesses, RosProbe, isolated_domain, wait_until

PUBLISHER = Path(__file__).parent / 'nodes' / 'rgbd_publisher.py'


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=60.0, help='seconds of publishing (default 60)')
    parser.add_argument('--rate', type=float, default=30.0, help='frames per second (default 30)')
    parser.add_argument('--width', type=int, default=640)
    parser.add_argument('--height', type=int, default=480)
    parser.add_argument('--images', action='store_true', help='also the separate colour and depth Image topics')
    parser.add_argument('--out', default=tempfile.gettempdir(), help='directory of the bag (default: /tmp)')
    parser.add_argument('--keep', action='store_true', help='keep the bag')
    parser.add_argument('--compression', default='none', choices=['none', 'zstd', 'lz4'],
                        help="the recorder's MCAP chunk compression (default none)")
    parser.add_argument('--dds-profile', default='', metavar='XML',
                        help='Fast DDS profile for both processes (FASTRTPS_DEFAULT_PROFILES_FILE), e.g. '
                             'src/essg_bringup/config/fastdds_large_data.xml; default: Fast DDS built-ins')
    return parser.parse_args()


class Sampler:
    """CPU % and RSS of one process, sampled by the caller about once a second."""

    def __init__(self, pid: int):
        self.proc = psutil.Process(pid)
        self.proc.cpu_percent(None)
        self.cpu: list[float] = []
        self.peak_rss = 0

    def sample(self) -> None:
        try:
            self.cpu.append(self.proc.cpu_percent(None))
            self.peak_rss = max(self.peak_rss, self.proc.memory_info().rss)
        except psutil.NoSuchProcess:
            pass


def _with_profile(env: dict, profile: str) -> dict:
    env = dict(env)
    if profile:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(Path(profile).resolve())
    return env


def recorder_stats(probe: RosProbe) -> dict:
    return json.loads(probe.call('/recorder/stats', Trigger, Trigger.Request()).message)


def run(args: argparse.Namespace, bag: Path) -> dict:
    topics = ['/essg/frame'] + (['/camera/color/image_raw', '/camera/depth/image_raw'] if args.images else [])
    with isolated_domain() as env, NodeProcesses(_with_profile(env, args.dds_profile)) as nodes, \
            RosProbe(env) as probe:
        recorder = nodes.start('essg_bringup', 'recorder', params={
            'output_dir': str(bag.parent), 'bag_name': bag.name, 'topics': topics, 'status_period': 0.0,
            'discovery_period': 0.2, 'compression': args.compression})
        sampler = Sampler(recorder.pid)
        publisher = nodes.start(cmd=[sys.executable, str(PUBLISHER)], name='rgbd_publisher', params={
            'rate': args.rate, 'duration': args.duration, 'width': args.width, 'height': args.height,
            'images': args.images})
        wait_until(lambda: 'STREAMING' in publisher.output(), 60, 'the recorder to subscribe to every topic')
        sampler.proc.cpu_percent(None)   # measure from the first publication on
        start = time.monotonic()
        with tqdm(total=int(args.duration), unit='s', desc='publishing') as bar:
            while 'DONE' not in publisher.output():
                time.sleep(1.0)
                sampler.sample()
                bar.update(min(1, bar.total - bar.n))
                nodes.assert_alive()
        published_at = time.monotonic()
        done = json.loads(next(line for line in publisher.output().splitlines() if line.startswith('DONE '))[5:])

        expected = sum(done['published'].values())
        last = {'received': -1, 'since': time.monotonic(), 'written_at': None}

        def drained():
            """Everything received is written, and nothing more arrives (all of it, or quiet for 3 s)."""
            sampler.sample()
            totals = recorder_stats(probe)['totals']
            now = time.monotonic()
            if totals['received'] != last['received']:
                last.update(received=totals['received'], since=now, written_at=None)
            if totals['written'] + totals['dropped'] == totals['received'] and last['written_at'] is None:
                last['written_at'] = now
            quiet = totals['received'] >= expected or now - last['since'] > 3.0
            return quiet and last['written_at'] is not None
        wait_until(drained, 300, 'the recorder to write its backlog', interval=0.2)
        drain_s = max(0.0, last['written_at'] - published_at)
        recorder.send(signal.SIGINT)
        recorder.popen.wait(120)
        wall = time.monotonic() - start
    stats = read_stats(bag)
    summary = summarize(bag)
    return {'published': done, 'stats': stats, 'summary': summary, 'cpu': sampler.cpu,
            'peak_rss': sampler.peak_rss, 'drain_s': drain_s, 'wall_s': wall, 'exit': recorder.poll()}


def report(args: argparse.Namespace, r: dict) -> None:
    stats, summary, published = r['stats'], r['summary'], r['published']['published']
    print(f'\nrecorder benchmark: {args.width}x{args.height} RGB-D at {args.rate:g} Hz for {args.duration:g} s'
          f'{" + separate Images" if args.images else ""}, compression {args.compression}, '
          f'DDS profile: {args.dds_profile or "Fast DDS built-in"}; '
          f'publisher took {r["published"]["seconds"]:.1f} s '
          f'({r["published"]["late_ticks"]} late ticks)')
    print(f'{"topic":<26} {"published":>9} {"received":>9} {"written":>8} {"lost":>6} {"MB":>8}')
    for topic, sent in published.items():
        t = stats['topics'].get(topic, {'received': 0, 'written': 0, 'bytes_received': 0})
        print(f'{topic:<26} {sent:>9} {t["received"]:>9} {t["written"]:>8} {sent - t["written"]:>6} '
              f'{t["bytes_received"] / 1e6:>8.1f}')
    cpu = r['cpu'] or [0.0]
    mb = summary.size_bytes / 1e6
    print(f'recorder CPU: mean {sum(cpu) / len(cpu):.0f} %, max {max(cpu):.0f} % of one core '
          f'({psutil.cpu_count()} cores); peak RSS {r["peak_rss"] / 2**20:.0f} MiB; '
          f'write backlog peak {stats["backlog_peak_bytes"] / 2**20:.0f} MiB')
    print(f'bag: {mb:.0f} MB, {summary.message_count} messages over {summary.duration_s:.1f} s = '
          f'{mb / max(summary.duration_s, 1e-9):.1f} MB/s written; everything on disk '
          f'{r["drain_s"]:.1f} s after the last publication (within the 0.2 s polling); recorder exit code {r["exit"]}')


def main() -> int:
    args = parse_args()
    bag = Path(args.out) / f'essg_bench_recorder_{time.strftime("%Y%m%d_%H%M%S")}'
    try:
        result = run(args, bag)
        report(args, result)
    finally:
        if not args.keep:
            shutil.rmtree(bag, ignore_errors=True)
        else:
            print(f'bag kept at {bag}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
