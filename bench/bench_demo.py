"""Wall time of a 40-step demo episode, split by node: the lock-step loop across separate processes.

    source env.sh && python bench/bench_demo.py [--episodes 1] [--steps 40] [--width 300] [--policy frontier]
                                                [--detector learned] [--baseline REV]

Runs ``essg demo``'s orchestration (essg_bringup.demo.run_demo: six node processes, the recorder,
its own ROS domain) for each seed and prints, per episode: the phases (start-up and wiring, the
episode, shutdown, reading the bag, the report), the lock-step rate (steps/s from the first frame
to the last), and per node the time from its input to its output in each step (median / mean /
max ms, from the bag's receive times: transport included) and its CPU time per step (psutil,
so waiting for a core on a loaded machine is not counted). The target is >= 5 steps/s in RelCls
on 2 cores. The runs' directories (bag, report, pictures) are kept under --out.

``--baseline REV``: each seed also runs with the node processes on the Python packages of git
revision REV (``git archive``, first on their PYTHONPATH; the built messages, configs and
models of this checkout), before the current code, so the two are measured under the same load.
The orchestration (this process) is the current code in both.
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from revision import packages_at

from essg_bringup.demo import DemoConfig, run_demo
from essg_bringup.episodes import STAGES, loop_rate, stage_times
from essg_bringup.testing import isolated_domain


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--episodes', type=int, default=1, help='episodes (seeds 0, 1, ...), each a fresh node set')
    parser.add_argument('--steps', type=int, default=40, help='step budget (default 40)')
    parser.add_argument('--scene', default='FloorPlan26')
    parser.add_argument('--width', type=int, default=300)
    parser.add_argument('--height', type=int, default=300)
    parser.add_argument('--policy', default='frontier', help='frontier (default), random, auto, ours, ...')
    parser.add_argument('--predictor', default='auto', help='auto, gcn, geometric, none')
    parser.add_argument('--detector', default='relcls', help='relcls (ground-truth masks) or learned (SGGen)')
    parser.add_argument('--out', type=Path, default=Path(tempfile.gettempdir()) / f'essg-bench-demo-{os.getpid()}')
    parser.add_argument('--baseline', metavar='REV', help="also each seed on the nodes' code of this git revision")
    return parser.parse_args()


PACKAGES = ['essg_common', 'essg_graph', 'essg_perception', 'essg_policy', 'essg_sim_bridge', 'essg_bringup']


def ms(values: list[float]) -> str:
    if not values:
        return '      -       -       -'
    return f'{1e3 * statistics.median(values):7.1f} {1e3 * statistics.fmean(values):7.1f} {1e3 * max(values):7.1f}'


def run_episode(args, seed: int, label: str, python_path: str | None) -> float:
    """One demo episode (a fresh node set); prints its phases and per-node table; returns its steps/s."""
    config = DemoConfig(scene=args.scene, seed=seed, policy=args.policy, predictor=args.predictor,
                        detector=args.detector,
                        out=args.out / label.replace(' ', '_') / f'seed{seed}', max_steps=args.steps,
                        width=args.width, height=args.height, progress=False)
    t0 = time.monotonic()
    with isolated_domain() as env:
        if python_path is not None:
            env = {**env, 'PYTHONPATH': os.pathsep.join([python_path, env.get('PYTHONPATH', '')])}
        result = run_demo(config, env=env, say=lambda _: None)
    wall = time.monotonic() - t0
    ep = result.episode
    stages = stage_times(ep.timings)
    rate = loop_rate(ep.timings)
    steps = max(len(stages['step']), 1)
    cpu = result.cpu
    print(f'\n{label}, seed {seed}: {ep.end} after {ep.steps} steps, {result.policy.value} / '
          f'{result.predictor.value}; {len(ep.final_graph.nodes)} nodes, {len(ep.final_graph.edges)} edges; '
          f'bag {result.bag}')
    for name, seconds in result.phases:
        print(f'  {name:<52} {seconds:6.1f} s')
    print(f'  {"whole demo (essg demo wall time)":<52} {wall:6.1f} s')
    print(f'  lock-step loop: {len(stages["step"])} steps in {sum(stages["step"]):.2f} s = {rate:.2f} steps/s')
    print(f'  {"node":<14} {"median":>7} {"mean":>7} {"max":>7}   ms per step, input -> output    CPU ms / step')
    for name in STAGES:
        per_step = f'{1e3 * cpu[name] / steps:8.1f}' if name in cpu else '       -'
        print(f'  {name:<14} {ms(stages[name])}   {" " * 27}{per_step}')
    print(f'  {"one step":<14} {ms(stages["step"])}')
    others = {n: s for n, s in cpu.items() if n not in STAGES}
    print('  CPU s in the episode, other processes: ' + ', '.join(f'{n} {s:.2f}' for n, s in others.items()))
    return rate


def main() -> None:
    args = parse_args()
    load = os.getloadavg()
    print(f'bench_demo: {args.scene}, {args.width}x{args.height}, policy {args.policy}, predictor {args.predictor}, '
          f'detector {args.detector}, {args.steps} steps; {os.cpu_count()} CPUs, load average '
          f'{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}')
    rates: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory(prefix='essg-bench-demo-code-') as tmp:
        old = packages_at(args.baseline, Path(tmp), PACKAGES) if args.baseline else None
        for seed in range(args.episodes):
            if old is not None:
                rates.setdefault(f'baseline {args.baseline}', []).append(
                    run_episode(args, seed, f'baseline {args.baseline}', old))
            rates.setdefault('current', []).append(run_episode(args, seed, 'current', None))
    print()
    for label, values in rates.items():
        print(f'{label}: steps/s over {len(values)} episode(s): median {statistics.median(values):.2f}, '
              f'min {min(values):.2f}, max {max(values):.2f}')
    if len(rates) == 2:
        base, now = (statistics.median(v) for v in rates.values())
        print(f'current / baseline: x{now / base:.2f}')
    load = os.getloadavg()
    print(f'load average at the end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}')


if __name__ == '__main__':
    main()
