"""Learned policies with and without the frontier hand-over (essg_policy.handover), paired start by start.

Both arms are `essg evaluate` runs from the same seeded starts; the second one's rows are renamed
'<policy>, no hand-over', so the table's paired differences (scenes resampled) say whether the
hand-over's gain is beyond the noise of the episodes.

    source env.sh && python bench/handover_ab.py --data data --split val --policies ours ours_houses --handover 5
    python bench/handover_ab.py --data data --scenes House_val_0 ... House_val_4 --max-steps 200 --starts 3 ...

With ``--versus nearest`` the second arm keeps the hand-over but drives to the nearest frontier (no gain), so
the pairs say what the hand-over's target choice (``--handover-gain``) adds.
"""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from essg_common.engine import add_engine_arguments, make_engine
from essg_graph.metrics import ResultsTable
from essg_policy.evaluation import evaluate
from essg_policy.pipeline import Paths
from essg_policy.policies import DEFAULT_RULES
from essg_sim_bridge.scenes import scene_names


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', type=Path, default=Path('data'))
    parser.add_argument('--split', default='val')
    parser.add_argument('--scenes', nargs='+', help='scene names (default: the split)')
    parser.add_argument('--policies', nargs='+', default=['ours'])
    parser.add_argument('--handover', type=int, default=5, help='the patience of the hand-over arm (default 5)')
    parser.add_argument('--handover-gain', type=int, default=DEFAULT_RULES.handover_gain,
                        help="the hand-over arm's target gain (frontier cells; default: the default rules')")
    parser.add_argument('--versus', choices=('none', 'nearest'), default='none',
                        help='the second arm: no hand-over (default), or the hand-over to the nearest frontier')
    parser.add_argument('--starts', type=int, default=10)
    parser.add_argument('--max-steps', type=int, default=40)
    add_engine_arguments(parser)
    parser.add_argument('--csv', type=Path, help='the merged table as CSV')
    args = parser.parse_args()
    paths, scenes = Paths(args.data), args.scenes or scene_names(args.split)
    merged = ResultsTable()
    with make_engine(args.ray, args.ray_workers) as engine:
        arms = ((args.handover, args.handover_gain, ''),
                (0, 0, ', no hand-over') if args.versus == 'none' else (args.handover, 0, ', nearest frontier'))
        for handover, gain, suffix in arms:
            rules = dataclasses.replace(DEFAULT_RULES, handover=handover, handover_gain=gain)
            table, _ = evaluate(args.policies, scenes, paths.cache, paths.models, starts=args.starts,
                                with_traverse=False, max_steps=args.max_steps, rules=rules, engine=engine)
            for r in table.results:
                merged.results.append(dataclasses.replace(r, method=r.method + suffix))
    other = arms[1][2]
    title = (f'{len(scenes)} scenes x {args.starts} starts, {args.max_steps} steps; hand-over after {args.handover} '
             f'steps without progress (target gain {args.handover_gain}), against "{other[2:]}" (paired: "a - b")')
    print(merged.to_text(title))
    for policy in args.policies:
        print()
        print(_pair(merged, policy, other).intervals_text(versus=policy + other))
    if args.csv:
        merged.to_csv(args.csv)
    return 0


def _pair(table: ResultsTable, policy: str, other: str) -> ResultsTable:
    """The rows of one policy in both arms (``other``: the second arm's suffix)."""
    return ResultsTable(r for r in table.results if r.method in (policy, policy + other))


if __name__ == '__main__':
    raise SystemExit(main())
