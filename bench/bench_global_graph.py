"""What the global_graph node spends per fused local graph, part by part, in-process.

    source env.sh && OMP_NUM_THREADS=1 python bench/bench_global_graph.py [--bag BAG] [--repeat 3] [--baseline REV]

The local graphs of a recorded episode (default: the latest demo's bag, out/demo/latest/bag) go
through a real ``GlobalGraphNode`` (rclpy, its own ROS domain, a snapshot directory as under
``essg launch``) by calling its subscription callback in order. Each part of the callback is
timed by wrapping the function the node calls: the fusion, the snapshot, the graph message,
the markers (built, then published: their CDR bytes written and handed to rclpy), the other
publishes. Printed: CPU ms per step of each part (median over the steps, and the sum over the
episode), the markers per array, and the whole callback.

``--baseline REV``: the same episodes through the node as it was at git revision REV (its
essg_graph and essg_common from ``git archive``, first on the path; the message types of this
checkout), alternating with the current code, one episode each per round, each in a process of
its own; the table puts the two side by side.
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from revision import packages_at, with_packages

ROOT = Path(__file__).resolve().parents[1]


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--bag', type=Path, default=ROOT / 'out' / 'demo' / 'latest' / 'bag')
    parser.add_argument('--repeat', type=int, default=3, help='episodes replayed (a fresh node each)')
    parser.add_argument('--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='a global_graph parameter, e.g. markers.full_every:=0 (repeatable)')
    parser.add_argument('--baseline', metavar='REV', help='also the node of this git revision, alternating')
    parser.add_argument('--worker', action='store_true', help=argparse.SUPPRESS)   # one run, JSON out
    return parser.parse_args(argv)


def local_graphs(bag: Path) -> list:
    """The bag's local graphs as the node's callback takes them: their bytes (a raw subscription, since the
    LSSG is read by local_graph_from_cdr), or deserialised messages (the node before it)."""
    from essg_bringup.bags import deserialize_rclpy, read_raw_messages
    from essg_graph import global_graph_node as ggn
    raw = hasattr(ggn, 'local_graph_from_cdr')
    msgs = [bytes(m.data) if raw else deserialize_rclpy(m.data, m.msgtype)
            for m in read_raw_messages(bag, ['/essg/local_graph'])]
    if not msgs:
        sys.exit(f'{bag} has no /essg/local_graph messages')
    return msgs


class Timers:
    """CPU seconds per part for the current step; ``wrap`` times a callable under a part's name."""

    def __init__(self):
        self.step: dict[str, float] = defaultdict(float)
        self.steps: list[dict[str, float]] = []
        self.markers: list[int] = []

    def wrap(self, name: str, fn):
        @functools.wraps(fn)
        def timed(*args, **kwargs):
            start = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.step[name] += time.process_time() - start
        return timed

    def close_step(self, total: float) -> None:
        self.step['whole callback'] = total
        self.steps.append(dict(self.step))
        self.step = defaultdict(float)


def instrument_modules(timers: Timers) -> None:
    """Time the module functions the node's callback calls (once per process)."""
    from essg_graph import global_graph_node as ggn
    from essg_graph import markers
    from essg_graph.fusion import GlobalGraphFusion
    # what the node calls, at any revision: absent names are skipped (graph_to_msg became graph_to_cdr)
    for name in ('save_snapshot', 'graph_to_msg', 'graph_to_cdr', 'fusion_step_to_msg', 'fusion_step_to_cdr',
                 'msg_to_local_graph', 'local_graph_from_cdr'):
        if hasattr(ggn, name):
            setattr(ggn, name, timers.wrap(name, getattr(ggn, name)))
    GlobalGraphFusion.fuse = timers.wrap('fuse', GlobalGraphFusion.fuse)
    if hasattr(ggn, 'Journal'):   # the local graphs between snapshots (since the journal)
        ggn.Journal.append = timers.wrap('Journal.append', ggn.Journal.append)
    if hasattr(markers, 'MarkerBatch'):
        markers.MarkerBatch.to_cdr = timers.wrap('MarkerBatch.to_cdr', markers.MarkerBatch.to_cdr)


def instrument(node, timers: Timers) -> None:
    """Time ``node``'s marker builder and publishers."""
    for name in ('update', 'full'):
        build = timers.wrap(f'MarkerBuilder.{name}', getattr(node.markers, name))

        def counted(*args, _build=build, **kwargs):
            batch = _build(*args, **kwargs)   # a MarkerBatch, or before it a MarkerArray
            timers.markers.append(len(batch.markers))
            return batch
        setattr(node.markers, name, counted)
    for attr, label in (('pub_graph', 'publish global_graph'), ('pub_markers', 'publish graph_markers'),
                        ('pub_update', 'publish graph_update'), ('pub_stats', 'publish graph_stats')):
        pub = getattr(node, attr)
        pub.publish = timers.wrap(label, pub.publish)


def run_episode(msgs: list, params: list[str], state_dir: str, timers: Timers) -> Timers:
    import rclpy

    from essg_graph.global_graph_node import GlobalGraphNode
    args = ['--ros-args', '-p', f'state_dir:={state_dir}'] + [a for p in params for a in ('-p', p)]
    rclpy.init(args=args)
    try:
        node = GlobalGraphNode()
        instrument(node, timers)
        for msg in msgs:
            start = time.process_time()
            node.on_local_graph(msg)
            timers.close_step(time.process_time() - start)
        node.destroy_node()
        return timers
    finally:
        rclpy.shutdown()


def worker(args) -> int:
    """One episode through the node of the code on the path; prints one JSON line: per part, CPU ms per step."""
    from essg_bringup.testing import isolated_domain
    msgs = local_graphs(args.bag)
    timers = Timers()
    instrument_modules(timers)
    with isolated_domain() as env, tempfile.TemporaryDirectory(prefix='essg-bench-gg-') as state_dir:
        os.environ.update(env)
        run_episode(msgs, args.param, state_dir, timers)
    steps = {part: [s.get(part, 0.0) * 1e3 for s in timers.steps] for part in {k for s in timers.steps for k in s}}
    print(json.dumps({'steps': steps, 'episodes': {part: [sum(v)] for part, v in steps.items()},
                      'markers': timers.markers, 'local_graphs': len(msgs)}))
    return 0


def run_worker(args, old_path: str | None) -> dict:
    """One worker process (one episode) on the current code, or with ``old_path`` first on its path."""
    env = with_packages(dict(os.environ), old_path)
    cmd = [sys.executable, __file__, '--worker', '--bag', str(args.bag)]
    cmd += [a for p in args.param for a in ('--param', p)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if out.returncode:
        sys.exit(f'worker failed ({"baseline" if old_path else "current"}):\n{out.stderr[-3000:]}')
    return json.loads(out.stdout.strip().splitlines()[-1])


def merge(results: list[dict]) -> dict:
    out = {'steps': defaultdict(list), 'episodes': defaultdict(list), 'markers': results[0]['markers']}
    for r in results:
        for key in ('steps', 'episodes'):
            for part, values in r[key].items():
                out[key][part] += values
    return out


def report(columns: dict[str, dict], steps: int) -> None:
    parts = sorted({p for c in columns.values() for p in c['steps']}, key=lambda k: (k == 'whole callback', k))
    names = list(columns)
    head = ''.join(f'{n + " median":>22s}{"mean":>9s}{"ms/ep":>9s}' for n in names)
    print(f'{"part (CPU ms per step)":28s}{head}' + ('   ratio of whole' if len(names) == 2 else ''))
    for part in parts:
        row = ''
        for name in names:
            values = columns[name]['steps'].get(part)
            if values:
                row += (f'{statistics.median(values):22.2f}{statistics.mean(values):9.2f}'
                        f'{statistics.median(columns[name]["episodes"][part]):9.1f}')
            else:
                row += f'{"-":>22s}{"":9s}{"":9s}'
        print(f'{part:28s}{row}')
    if len(names) == 2:
        a, b = (statistics.mean(columns[n]['steps']['whole callback']) for n in names)
        print(f'whole callback, mean: {names[1]} / {names[0]} = x{b / a:.2f}')
    for name in names:
        counts = columns[name]['markers']
        print(f'{name}: markers per array (empty ones not sent): median {statistics.median(counts):.0f}, '
              f'max {max(counts)}, {len(counts)} arrays for {steps} steps')


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.worker:
        return worker(args)
    from essg_graph.conversions import graph_from_cdr
    msgs = local_graphs(args.bag)
    nodes = sum(len(graph_from_cdr(m).nodes) if isinstance(m, bytes) else len(m.nodes) for m in msgs)
    print(f'{args.bag}: {len(msgs)} local graphs, {nodes} local nodes; params '
          f'{args.param or "defaults"}; {args.repeat} episode(s) per code, alternating')
    with tempfile.TemporaryDirectory(prefix='essg-bench-gg-code-') as tmp:
        old = packages_at(args.baseline, Path(tmp), ['essg_graph', 'essg_common']) if args.baseline else None
        runs: dict[str, list[dict]] = defaultdict(list)
        for _ in range(args.repeat):
            if old is not None:
                runs[f'baseline {args.baseline}'].append(run_worker(args, old))
            runs['current'].append(run_worker(args, None))
    report({name: merge(results) for name, results in runs.items()}, len(msgs))
    return 0


if __name__ == '__main__':
    sys.exit(main())
