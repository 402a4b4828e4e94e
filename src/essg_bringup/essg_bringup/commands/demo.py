"""`essg demo`: one episode on the embedded simulator end to end (every node its own process), then the report."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = 'run one episode of the whole node graph on a held-out floorplan, record it, and write the report'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the scene, seed, policy, predictor, output and timeout options to ``parser``."""
    parser.add_argument('--scene', default='FloorPlan26', help='floorplan (default: FloorPlan26, a test scene)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the random start (default 0)')
    parser.add_argument('--policy', default='auto',
                        help='auto (the trained model when installed, else frontier), ours, frontier, random, '
                             'ours_v1, ours_houses, <variant>[:<stage>] or a checkpoint path')
    parser.add_argument('--predictor', default='auto', choices=('auto', 'gcn', 'geometric', 'none'),
                        help='predicate predictor: auto (the GCN when its checkpoint is installed, else geometric)')
    parser.add_argument('--detector', default='relcls',
                        help='relcls (ground-truth masks: RelCls), learned (the shipped SGGen detector: no ground '
                             'truth), segments, segnet, or torchvision / onnx with weights in perception.yaml')
    parser.add_argument('--node-verifier', default='auto',
                        help="global_graph's node verifier: auto (the default: the shipped one of the learned "
                             "detector with --detector learned or segments, none with relcls), none, segments or a "
                             ".npz file; docs/fusion.md")
    parser.add_argument('--out', type=Path, default=None,
                        help='output directory of this run (default: out/demo/<scene>_seed<seed>_<date>_<time>)')
    parser.add_argument('--max-steps', type=int, default=40, help='step budget of the episode (default 40)')
    parser.add_argument('--width', type=int, default=300, help='image width (default 300)')
    parser.add_argument('--height', type=int, default=300, help='image height (default 300)')
    parser.add_argument('--wall-time', action='store_true',
                        help='run the nodes on the wall clock (default: on /clock, the simulation\'s time)')
    parser.add_argument('--step-timeout', type=float, default=60.0,
                        help='seconds without a new step before the episode counts as stalled (default 60)')
    parser.add_argument('--up-timeout', type=float, default=120.0,
                        help='seconds for the nodes to come up and wire (default 120)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    parser.add_argument('--compose', action='store_true',
                        help='the graph\'s nodes in one component container process (one executor; the recorder '
                             'keeps its own): starts faster, docs/launch.md')


def run(args: argparse.Namespace) -> int:
    """Run one demo episode and print its report; return 0, 1 on a failed run, 2 on bad options, 130 on Ctrl-C."""
    from essg_bringup.demo import DemoConfig, DemoError, run_demo
    from essg_bringup.episodes import EpisodeBagError
    from essg_bringup.launch_config import LaunchConfigError
    from essg_bringup.report import ReportError
    from essg_graph.node_verifier import verifier_for

    if args.max_steps < 1 or args.width < 16 or args.height < 16:
        print(f'essg demo: --max-steps must be >= 1 and the image at least 16x16, got {args.max_steps}, '
              f'{args.width}x{args.height}', file=sys.stderr)
        return 2
    config = DemoConfig(scene=args.scene, seed=args.seed, policy=args.policy, predictor=args.predictor,
                        detector=args.detector, node_verifier=verifier_for(args.detector, args.node_verifier),
                        out=args.out, max_steps=args.max_steps, width=args.width, height=args.height,
                        use_sim_time=not args.wall_time, up_timeout=args.up_timeout,
                        step_timeout=args.step_timeout, progress=not args.no_progress, compose=args.compose)
    try:
        result = run_demo(config)
    except (DemoError, LaunchConfigError, EpisodeBagError, ReportError) as exc:
        print(f'essg demo: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('essg demo: interrupted; the nodes are stopped and the bag so far is finished', file=sys.stderr)
        return 130
    print()
    print(result.report)
    return 0
