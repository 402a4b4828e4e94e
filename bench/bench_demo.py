"""Wall time of a 40-step demo episode, split by node: the lock-step loop across separate processes.

    source env.sh && python bench/bench_demo.py [--episodes 1] [--steps 40] [--width 300] [--policy frontier]

Runs ``essg demo``'s orchestration (essg_bringup.demo.run_demo: six node processes, the recorder,
its own ROS domain) for each seed and prints, per episode: the phases (start-up and wiring, the
episode, shutdown, reading the bag, the report), the lock-step rate (steps/s from the first frame
to the last), and per node the time from its input to its output in each step (median / mean /
max ms, from the bag's receive times: transport included) and its CPU time per step (psutil,
so waiting for a core on a loaded machine is not counted). The target is >= 5 steps/s in RelCls
on 2 cores. The runs' directories (bag, report, pictures) are kept under --out.
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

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
    parser.add_argument('--out', type=Path, default=Path(tempfile.gettempdir()) / f'essg-bench-demo-{os.getpid()}')
    return parser.parse_args()


def ms(values: list[float]) -> str:
    if not values:
        return '      -       -       -'
    return f'{1e3 * statistics.median(values):7.1f} {1e3 * statistics.fmean(values):7.1f} {1e3 * max(values):7.1f}'


def main() -> None:
    args = parse_args()
    load = os.getloadavg()
    print(f'bench_demo: {args.scene}, {args.width}x{args.height}, policy {args.policy}, predictor {args.predictor}, '
          f'{args.steps} steps; {os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}')
    rates = []
    for seed in range(args.episodes):
        config = DemoConfig(scene=args.scene, seed=seed, policy=args.policy, predictor=args.predictor,
                            out=args.out / f'seed{seed}', max_steps=args.steps, width=args.width,
                            height=args.height, progress=False)
        t0 = time.monotonic()
        with isolated_domain() as env:
            result = run_demo(config, env=env, say=lambda _: None)
        wall = time.monotonic() - t0
        ep = result.episode
        stages = stage_times(ep.timings)
        rate = loop_rate(ep.timings)
        rates.append(rate)
        steps = max(len(stages['step']), 1)
        cpu = result.cpu
        print(f'\nseed {seed}: {ep.end} after {ep.steps} steps, {result.policy.value} / {result.predictor.value}; '
              f'{len(ep.final_graph.nodes)} nodes, {len(ep.final_graph.edges)} edges; bag {result.bag}')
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
    if len(rates) > 1:
        print(f'\nsteps/s over {len(rates)} episodes: median {statistics.median(rates):.2f}, '
              f'min {min(rates):.2f}, max {max(rates):.2f}')
    load = os.getloadavg()
    print(f'load average at the end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}')


if __name__ == '__main__':
    main()
