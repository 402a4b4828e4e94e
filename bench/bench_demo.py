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

``--compose``: each seed also runs with the graph's nodes in one component container (essg demo
--compose), once per executor of ``--executors`` (events, single, multi), right after the processes.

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

from revision import packages_at, with_packages

from essg_bringup.container import EXECUTOR_ENV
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
    parser.add_argument('--compose', action='store_true', help='also each seed with the nodes in one container')
    parser.add_argument('--executors', nargs='+', default=['single'], choices=['events', 'single', 'multi'],
                        help='--compose: the container executors to measure (default: single)')
    return parser.parse_args()


PACKAGES = ['essg_common', 'essg_graph', 'essg_perception', 'essg_policy', 'essg_sim_bridge', 'essg_bringup']


def ms(values: list[float]) -> str:
    if not values:
        return '      -       -       -'
    return f'{1e3 * statistics.median(values):7.1f} {1e3 * statistics.fmean(values):7.1f} {1e3 * max(values):7.1f}'


def run_episode(args, seed: int, label: str, python_path: str | None,
                executor: str | None = None) -> tuple[float, float, float]:
    """One demo episode (a fresh node set; composed with ``executor``); prints its phases and per-node
    table; returns its steps/s, start-up seconds and whole wall time."""
    config = DemoConfig(scene=args.scene, seed=seed, policy=args.policy, predictor=args.predictor,
                        detector=args.detector,
                        out=args.out / label.replace(' ', '_') / f'seed{seed}', max_steps=args.steps,
                        width=args.width, height=args.height, progress=False, compose=executor is not None)
    t0 = time.monotonic()
    with isolated_domain() as env:
        env = with_packages(env, python_path)
        if executor is not None:
            env = {**env, EXECUTOR_ENV: executor}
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
    return rate, result.phases[0][1], wall


def main() -> None:
    args = parse_args()
    load = os.getloadavg()
    print(f'bench_demo: {args.scene}, {args.width}x{args.height}, policy {args.policy}, predictor {args.predictor}, '
          f'detector {args.detector}, {args.steps} steps; {os.cpu_count()} CPUs, load average '
          f'{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}')
    runs: dict[str, list[tuple[float, float, float]]] = {}
    with tempfile.TemporaryDirectory(prefix='essg-bench-demo-code-') as tmp:
        old = packages_at(args.baseline, Path(tmp), PACKAGES) if args.baseline else None
        for seed in range(args.episodes):
            if old is not None:
                runs.setdefault(f'baseline {args.baseline}', []).append(
                    run_episode(args, seed, f'baseline {args.baseline}', old))
            runs.setdefault('current', []).append(run_episode(args, seed, 'current', None))
            for executor in args.executors if args.compose else ():
                label = f'composed ({executor} executor)'
                runs.setdefault(label, []).append(run_episode(args, seed, label, None, executor))
    print()
    print(f'{"":<30} {"steps/s (median, min, max)":>28} {"start-up s":>11} {"whole demo s":>13}   {len(runs)} set(s)')
    for label, values in runs.items():
        rates = [v[0] for v in values]
        print(f'{label:<30} {statistics.median(rates):>10.2f} {min(rates):>8.2f} {max(rates):>8.2f} '
              f'{statistics.median(v[1] for v in values):>11.1f} {statistics.median(v[2] for v in values):>13.1f}')
    if 'current' in runs:
        base = [statistics.median(v[i] for v in runs['current']) for i in range(3)]
        for label, values in runs.items():
            if label != 'current':
                now = [statistics.median(v[i] for v in values) for i in range(3)]
                print(f'{label} / current: steps/s x{now[0] / base[0]:.2f}, start-up x{now[1] / base[1]:.2f}, '
                      f'whole demo x{now[2] / base[2]:.2f}')
    load = os.getloadavg()
    print(f'load average at the end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}')


if __name__ == '__main__':
    main()
