"""`essg replay BAG`: a recorded episode's frames through perception and the global graph again, evaluated."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "replay a bag's frames through perception + global graph (processes, or --offline in-process) and evaluate"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the bag, the online / offline mode, the predictor and the output options to ``parser``."""
    parser.add_argument('bag', type=Path, help='bag directory written by the recorder (e.g. out/demo/latest/bag)')
    parser.add_argument('--offline', action='store_true',
                        help='run the pure modules in this process instead of node processes (fast, no ROS graph)')
    parser.add_argument('--rate', choices=('lockstep', 'recorded'), default='lockstep',
                        help='online: publish frame t after the graph of t-1 (lockstep) or at the recorded rate')
    parser.add_argument('--predictor', choices=('auto', 'gcn', 'geometric', 'none'), default='auto',
                        help='predicate predictor (auto: the GCN when its checkpoint is installed, else geometric)')
    parser.add_argument('--out', type=Path, default=None, help='write graph JSON + PNG and the summary here')
    parser.add_argument('--step-timeout', type=float, default=60.0, help='online: seconds to wait for one graph')
    parser.add_argument('--verbose', action='store_true', help='online: show the nodes\' log lines')


def run(args: argparse.Namespace) -> int:
    """Replay the bag, print its summary and write the outputs; return 0, or 1 on a failed replay."""
    from essg_bringup.launch_config import LaunchConfigError
    from essg_bringup.launcher import LaunchError
    from essg_bringup.replay import ReplayError, replay_offline, replay_online, save_outputs, summary_text
    from essg_perception.factory import PerceptionConfigError

    try:
        if args.offline:
            result = replay_offline(args.bag, predictor=args.predictor, progress=True)
        else:
            result = replay_online(args.bag, predictor=args.predictor, rate=args.rate,
                                   step_timeout=args.step_timeout, sink=sys.stdout if args.verbose else None,
                                   progress=True)
    except (ReplayError, LaunchError, LaunchConfigError, PerceptionConfigError) as exc:
        print(f'essg replay: {exc}', file=sys.stderr)
        return 1
    print(summary_text(result))
    if args.out:
        for path in save_outputs(result, args.out):
            print(f'wrote {path}')
    return 0
