"""`essg evaluate`: policies over the test floorplans as the paper's table (text and CSV)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = 'evaluate policies on the test floorplans (NoS, P/R/F1 of nodes and edges) from the viewpoint cache'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--policies', nargs='+', default=['random', 'frontier', 'lstm_act_pose', 'ours'],
                        help='random, frontier, ours, <variant>[:il|rl|il_rl], or checkpoint paths')
    parser.add_argument('--data', type=Path, default=Path('data'))
    parser.add_argument('--split', default='test', choices=('train', 'val', 'test'))
    parser.add_argument('--scenes', nargs='*', help='instead of --split')
    parser.add_argument('--starts', type=int, default=3, help='seeded starts per scene')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--predictor', default='gcn', choices=('gcn', 'geometric'))
    parser.add_argument('--no-traverse', action='store_true')
    parser.add_argument('--csv', type=Path, help='write the table as CSV here')
    parser.add_argument('--title', default='')


def run(args: argparse.Namespace) -> int:
    from essg_policy.cache import CacheError
    from essg_policy.evaluation import evaluate
    from essg_policy.pipeline import Paths
    from essg_policy.policies import PolicyError
    from essg_sim_bridge.scenes import scene_names
    paths = Paths(args.data)
    scenes = args.scenes or scene_names(args.split)
    try:
        table, _ = evaluate(args.policies, scenes, paths.cache, paths.models, starts=args.starts, seed=args.seed,
                            predictor=args.predictor, with_traverse=not args.no_traverse)
    except (PolicyError, CacheError) as exc:
        print(f'essg evaluate: {exc}', file=sys.stderr)
        return 1
    title = args.title or f'RelCls, {args.split} floorplans ({len(scenes)} scenes x {args.starts} starts), ' \
                          f'predicates: {args.predictor}'
    print(table.to_text(title))
    if args.csv:
        table.to_csv(args.csv)
        print(f'CSV: {args.csv}')
    return 0
