"""Learned policies with and without the frontier hand-over (essg_policy.handover), paired start by start.

Both arms are `essg evaluate` runs from the same seeded starts; the second one's rows are renamed
'<policy>, no hand-over', so the table's paired differences (scenes resampled) say whether the
hand-over's gain is beyond the noise of the episodes.

    source env.sh && python bench/handover_ab.py --data data --split val --policies ours ours_houses
    python bench/handover_ab.py --data data --scenes House_val_0 ... House_val_4 --max-steps 200 --starts 3 ...

With ``--versus nearest`` the second arm keeps the hand-over but drives to the nearest frontier (no gain), so
the pairs say what the hand-over's target choice (``--handover-gain``) adds; ``--versus P:G:D`` compares with
the hand-over of patience P, gain G and longest drive D (``5:8:30``: the rules before the last choice).
"""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from essg_common.engine import add_engine_arguments, make_engine
from essg_graph.metrics import ResultsTable
from essg_policy.evaluation import evaluate
from essg_policy.pipeline import Paths
from essg_policy.policies import DEFAULT_RULES, ActingRules
from essg_sim_bridge.scenes import scene_names


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', type=Path, default=Path('data'))
    parser.add_argument('--split', default='val')
    parser.add_argument('--scenes', nargs='+', help='scene names (default: the split)')
    parser.add_argument('--policies', nargs='+', default=['ours'])
    parser.add_argument('--handover', type=int, default=DEFAULT_RULES.handover,
                        help="the patience of the hand-over arm (default: the default rules')")
    parser.add_argument('--handover-gain', type=int, default=DEFAULT_RULES.handover_gain,
                        help="the hand-over arm's target gain (frontier cells; default: the default rules')")
    parser.add_argument('--handover-drive', type=int, default=DEFAULT_RULES.handover_drive,
                        help="the hand-over arm's longest drive (steps; default: the default rules')")
    parser.add_argument('--versus', default='none', metavar='none|nearest|P:G:D',
                        help='the second arm: no hand-over (default), the same hand-over to the nearest frontier, '
                             'or the hand-over of patience P, gain G and longest drive D')
    parser.add_argument('--starts', type=int, default=10)
    parser.add_argument('--max-steps', type=int, default=40)
    add_engine_arguments(parser)
    parser.add_argument('--csv', type=Path, help='the merged table as CSV')
    args = parser.parse_args()
    paths, scenes = Paths(args.data), args.scenes or scene_names(args.split)
    first = dataclasses.replace(DEFAULT_RULES, handover=args.handover, handover_gain=args.handover_gain,
                                handover_drive=args.handover_drive)
    second, other = _second_arm(first, args.versus)
    merged = ResultsTable()
    with make_engine(args.ray, args.ray_workers) as engine:
        for rules, suffix in ((first, ''), (second, other)):
            table, _ = evaluate(args.policies, scenes, paths.cache, paths.models, starts=args.starts,
                                with_traverse=False, max_steps=args.max_steps, rules=rules, engine=engine)
            for r in table.results:
                merged.results.append(dataclasses.replace(r, method=r.method + suffix))
    title = (f'{len(scenes)} scenes x {args.starts} starts, {args.max_steps} steps; {first.describe()}, against '
             f'"{other[2:]}" (paired: "a - b")')
    print(merged.to_text(title))
    for policy in args.policies:
        print()
        print(_pair(merged, policy, other).intervals_text(versus=policy + other))
    if args.csv:
        merged.to_csv(args.csv)
    return 0


def _second_arm(first: ActingRules, versus: str) -> tuple[ActingRules, str]:
    """The rules of the second arm and the suffix of its rows."""
    if versus == 'none':
        return dataclasses.replace(first, handover=0, handover_gain=0), ', no hand-over'
    if versus == 'nearest':
        return dataclasses.replace(first, handover_gain=0), ', nearest frontier'
    try:
        patience, gain, drive = (int(v) for v in versus.split(':'))
    except ValueError:
        raise SystemExit(f'--versus: none, nearest or P:G:D (three integers), got {versus!r}') from None
    return (dataclasses.replace(first, handover=patience, handover_gain=gain, handover_drive=drive),
            f', hand-over {patience}:{gain}:{drive}')


def _pair(table: ResultsTable, policy: str, other: str) -> ResultsTable:
    """The rows of one policy in both arms (``other``: the second arm's suffix)."""
    return ResultsTable(r for r in table.results if r.method in (policy, policy + other))


if __name__ == '__main__':
    raise SystemExit(main())
