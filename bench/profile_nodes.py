"""Where each node of the demo spends its CPU during an episode: py-spy on every node process.

    pip install py-spy    # not a dependency of the project: a profiler, for this script only
    source env.sh && python bench/profile_nodes.py [--policy ours] [--detector relcls] [--top 12]
                                                    [--seconds 8] [--native] [--py-spy PATH] [--keep DIR]

Runs ``essg demo`` (its own ROS domain), waits for the episode to start, then samples every node
process with ``py-spy record --format raw --nonblocking`` for ``--seconds`` (the lock-step
episode; start-up and imports are not in the samples; idle waits are left out by py-spy), and
prints per node the functions with the most samples: self (the function itself was running)
and total (it was on the stack). Samples are at 100 Hz, so 100 samples are one CPU second.
"""
from __future__ import annotations

import argparse
import collections
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from essg_bringup.testing import isolated_domain

NODES = ('sim_bridge', 'perception', 'global_graph', 'policy', 'captioner', 'recorder')


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--policy', default='ours')
    parser.add_argument('--detector', default='relcls')
    parser.add_argument('--scene', default='FloorPlan26')
    parser.add_argument('--seconds', type=float, default=8.0, help='how long to sample once the episode started')
    parser.add_argument('--top', type=int, default=12, help='functions per node')
    parser.add_argument('--py-spy', default=shutil.which('py-spy') or 'py-spy', help='the py-spy executable')
    parser.add_argument('--native', action='store_true', help="also sample native frames (C/C++: DDS, numpy's loops)")
    parser.add_argument('--keep', type=Path, help='keep the raw profiles (collapsed stacks) in this directory')
    return parser.parse_args()


def node_pids(demo_pid: int) -> dict[str, int]:
    """The node processes below the demo, by name (their executables are lib/<package>/<name>)."""
    out = subprocess.run(['ps', '-eo', 'pid=,ppid=,args='], capture_output=True, text=True, check=True).stdout
    children: dict[int, list[tuple[int, str]]] = collections.defaultdict(list)
    for line in out.splitlines():
        pid, ppid, args = line.split(None, 2)
        children[int(ppid)].append((int(pid), args))
    found, todo = {}, [demo_pid]
    while todo:
        for pid, args in children.get(todo.pop(), []):
            todo.append(pid)
            for name in NODES:
                if any(part.endswith(f'/{name}') for part in args.split()[:2]):
                    found[name] = pid
    return found


def summarize(raw: Path, top: int) -> list[str]:
    """The functions with the most samples in a py-spy raw file (one 'frame;frame;... count' per line)."""
    own, total = collections.Counter(), collections.Counter()
    samples = 0
    for line in raw.read_text().splitlines():
        stack, _, count = line.rpartition(' ')
        if not stack or not count.isdigit():
            continue
        frames = stack.split(';')
        n = int(count)
        samples += n
        own[frames[-1]] += n
        for frame in set(frames):
            total[frame] += n
    rows = [f'    {samples} samples ({samples / 100:.2f} CPU s at 100 Hz)', '    self  total  function']
    rows += [f'  {own[f]:6d} {total[f]:6d}  {f}' for f, _ in own.most_common(top)]
    return rows


def main() -> int:
    args = parse_args()
    if not shutil.which(args.py_spy) and not Path(args.py_spy).is_file():
        print(f'profile_nodes: no py-spy at {args.py_spy!r}: pip install py-spy (or --py-spy PATH)', file=sys.stderr)
        return 2
    work = Path(args.keep or tempfile.mkdtemp(prefix='essg-profile-'))
    work.mkdir(parents=True, exist_ok=True)
    with isolated_domain() as env:
        demo = subprocess.Popen([sys.executable, '-m', 'essg_bringup.cli', 'demo', '--scene', args.scene,
                                 '--policy', args.policy, '--detector', args.detector, '--out', str(work / 'demo'),
                                 '--no-progress'], env=env, stdout=subprocess.PIPE, text=True)
        for line in demo.stdout:
            if ' started at ' in line:
                break
        pids = node_pids(demo.pid)
        spy = [args.py_spy, 'record', '--format', 'raw', '--nonblocking', '--duration', str(int(round(args.seconds)))]
        spy += ['--native'] if args.native else []
        spies = {name: subprocess.Popen(spy + ['--pid', str(pid), '-o', str(work / f'{name}.txt')],
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                 for name, pid in pids.items()}
        for spy in spies.values():
            spy.wait()
        demo.stdout.read()
        demo.wait()
    print(f'profile_nodes: {args.scene}, policy {args.policy}, detector {args.detector}; {args.seconds:.0f} s of '
          f'the episode sampled per node; {os.cpu_count()} CPUs; raw profiles in {work}')
    for name in NODES:
        raw = work / f'{name}.txt'
        print(f'\n{name}' + ('' if raw.is_file() else ': no profile (py-spy could not attach)'))
        if raw.is_file():
            print('\n'.join(summarize(raw, args.top)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
