"""`essg evaluate`: the paper's table (text and CSV), from the viewpoint cache (--policies) or recorded bags
(--bags)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from essg_common.engine import add_engine_arguments

HELP = 'the paper\'s table (NoS, P/R/F1 of nodes and edges): policies on the viewpoint cache, or recorded bags'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the bag, policy, split, predictor, detector and output options to ``parser``."""
    parser.add_argument('--bags', nargs='+', type=Path, metavar='DIR',
                        help='evaluate recorded episodes instead: every bag at or below these directories; '
                             'each episode\'s final recorded global graph against its recorded ground truth, '
                             'rows grouped by the policy named in its actions')
    parser.add_argument('--complete-only', action='store_true',
                        help='--bags: leave out episodes the recording cut short')
    parser.add_argument('--policies', nargs='+', default=['random', 'frontier', 'lstm_act_pose', 'ours'],
                        help='random, frontier, fixed, expert, ours, ours_v1, ours_houses, <variant>[:<stage>] '
                             '(stages il, rl, il_rl, dagger, dagger_rl, dagger_ppo_c0.01, ...), or checkpoint paths')
    parser.add_argument('--data', type=Path, default=Path('data'))
    parser.add_argument('--split', default='test', choices=('train', 'val', 'test'))
    parser.add_argument('--scenes', nargs='*', help='instead of --split')
    parser.add_argument('--starts', type=int, default=3, help='seeded starts per scene')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--predictor', default='gcn', choices=('gcn', 'geometric'))
    parser.add_argument('--detector', default='relcls',
                        help="relcls (ground-truth instances) or the name of cached detector nodes (SGGen: "
                             "'sggen', written by essg detector nodes)")
    parser.add_argument('--node-verifier', default='auto',
                        help="the global graph's node verifier: auto (the default: the shipped one of the segment "
                             "detector with --detector sggen, none with relcls), none, segments or a .npz file; "
                             "docs/fusion.md")
    parser.add_argument('--verifier-threshold', type=float, default=None,
                        help="with a node verifier: the smallest probability of a published node (default: "
                             "global_graph's, 0.3)")
    parser.add_argument('--min-steps', type=int,
                        help='learned policies: a stop before this step is not taken (default 0: the policy '
                             'decides; 35: the rules of ours v1\'s tables); see docs/policy.md, "Acting rules"')
    parser.add_argument('--handover', type=int, metavar='STEPS',
                        help='learned policies: after this many steps without progress the frontier explorer drives '
                             'until the graph gains a node (default: the default rules\'; 0: never); docs/policy.md, '
                             '"Frontier hand-over"')
    parser.add_argument('--handover-gain', type=int, metavar='CELLS', default=None,
                        help='learned policies: the hand-over drives to the nearest frontier with this many frontier '
                             'occupancy cells within 1 m (default: the default rules\'; 0: the nearest frontier)')
    parser.add_argument('--handover-drive', type=int, metavar='STEPS', default=None,
                        help='learned policies: the hand-over hands back after this many steps at most (default: '
                             'the default rules\')')
    parser.add_argument('--hold-stop', type=int, metavar='CELLS', default=None,
                        help='learned policies with the hand-over: a stop is not taken while a frontier with this '
                             'many frontier cells within 1 m is reachable (default: the default rules\'; 0: taken)')
    parser.add_argument('--repeat-blocked', action='store_true',
                        help='learned policies: may repeat a move that was just blocked (the paper\'s plain argmax)')
    parser.add_argument('--max-steps', type=int, default=40,
                        help='step budget of an episode (default 40, the paper\'s; houses: docs/houses.md)')
    parser.add_argument('--no-traverse', action='store_true')
    parser.add_argument('--captions', action='store_true',
                        help='also caption every episode as it grows and score it against the reference (issue 9)')
    parser.add_argument('--budgets', nargs='+', type=int, metavar='STEPS',
                        help='also the table at these step budgets (e.g. 10 20 30 40; the episodes cut after that '
                             'many steps) and its plot, F1 against the budget, beside --csv (or --plot)')
    parser.add_argument('--plot', type=Path, help='--budgets: the PNG (default: beside --csv, or budgets.png)')
    parser.add_argument('--ci', action='store_true',
                        help='also every mean with its 95 %% bootstrap interval (scenes resampled, 2000 draws), and '
                             'each policy\'s paired difference from --versus')
    parser.add_argument('--versus', default='frontier', help='--ci: the policy the others are compared with')
    parser.add_argument('--csv', type=Path, help='write the table as CSV here')
    parser.add_argument('--title', default='')
    add_engine_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Print the table of the recorded bags (``--bags``) or of the policies on the cache; return 0, or 1 on errors."""
    return _bags(args) if args.bags else _cache(args)


def _bags(args: argparse.Namespace) -> int:
    from essg_bringup.episodes import EpisodeBagError, evaluate_bags, find_bags

    try:
        bags = find_bags(args.bags)
    except EpisodeBagError as exc:
        print(f'essg evaluate: {exc}', file=sys.stderr)
        return 1
    result = evaluate_bags(bags, include_incomplete=not args.complete_only, progress=len(bags) > 3)
    for line in result.skipped:
        print(f'skipped {line}', file=sys.stderr)
    if not result.table.results:
        print('essg evaluate: no episode to evaluate in ' + ', '.join(map(str, args.bags)), file=sys.stderr)
        return 1
    cut = sum(not ep.complete for ep, _ in result.episodes)
    title = args.title or (f'recorded episodes: {len(result.episodes)} in {len(bags)} bag(s)'
                           + (f', {cut} cut short' if cut else ''))
    print(result.table.to_text(title))
    if args.csv:
        result.table.to_csv(args.csv)
        print(f'CSV: {args.csv}')
    return 0


def _cache(args: argparse.Namespace) -> int:
    from essg_common.engine import EngineError, make_engine
    from essg_graph.fusion import FusionConfigError, FusionParams
    from essg_graph.node_verifier import verifier_for
    from essg_policy.cache import CacheError
    from essg_policy.evaluation import evaluate
    from essg_policy.pipeline import Paths
    from essg_policy.policies import DEFAULT_RULES, PolicyError
    from essg_sim_bridge.scenes import scene_names
    paths = Paths(args.data)
    scenes = args.scenes or scene_names(args.split)
    try:
        rules = DEFAULT_RULES.overridden(min_steps=args.min_steps, avoid_blocked=not args.repeat_blocked,
                                         handover=args.handover, handover_gain=args.handover_gain,
                                         hold_stop=args.hold_stop, handover_drive=args.handover_drive)
    except PolicyError as exc:
        print(f'essg evaluate: {exc}', file=sys.stderr)
        return 1
    fusion = None
    verifier = verifier_for(args.detector, args.node_verifier)
    if verifier:
        threshold = {} if args.verifier_threshold is None else {'verifier_threshold': args.verifier_threshold}
        fusion = FusionParams(node_verifier=verifier, **threshold)
    try:
        with make_engine(args.ray, args.ray_workers) as engine:
            table, rollouts = evaluate(args.policies, scenes, paths.cache, paths.models, starts=args.starts,
                                       seed=args.seed, predictor=args.predictor, with_traverse=not args.no_traverse,
                                       captions=args.captions, detector=args.detector, rules=rules,
                                       budgets=args.budgets or (), fusion=fusion, engine=engine,
                                       max_steps=args.max_steps)
    except (PolicyError, CacheError, EngineError, FusionConfigError) as exc:
        print(f'essg evaluate: {exc}', file=sys.stderr)
        return 1
    setting = 'RelCls' if args.detector == 'relcls' else f'SGGen ({_detectors(paths.cache, scenes, args.detector)})'
    if fusion is not None:
        setting += f', node verifier {fusion.node_verifier} at {fusion.verifier_threshold}'
    where = f'{len(scenes)} scenes' if args.scenes else f'{args.split} floorplans ({len(scenes)} scenes)'
    title = args.title or f'{setting}, {where} x {args.starts} starts, budget {args.max_steps} steps, ' \
                          f'predicates: {args.predictor}, learned policies: {rules.describe()}'
    print(table.to_text(title))
    if args.captions:
        from essg_policy.evaluation import caption_table
        print()
        print('streaming captions vs the reference caption of the ground-truth graph:')
        print(caption_table(rollouts, paths.cache))
    if args.csv:
        table.to_csv(args.csv)
        print(f'CSV: {args.csv}')
    if args.ci:
        versus = args.versus if args.versus in table.methods() else None
        print()
        print(table.intervals_text('95 % bootstrap intervals (scenes resampled); "a - b": paired differences',
                                   versus=versus))
        if args.csv:
            _intervals_csv(table, args.csv.with_name(args.csv.stem + '_ci.csv'), versus)
    if args.budgets:
        _budgets(args, rollouts, table, title)
    return 0


def _intervals_csv(table, path: Path, versus: str | None) -> None:
    """method, column, mean, low, high: the intervals of every mean and of every difference from ``versus``."""
    lines = ['method,column,mean,low,high']
    for method, row in table.summary().items():
        for column, (low, high) in table.intervals(method).items():
            lines.append(f'{method},{column},{row[column]:.6f},{low:.6f},{high:.6f}')
        if versus and method not in (versus, 'traverse'):
            for column, (mean, low, high) in table.difference(method, versus).items():
                lines.append(f'{method} - {versus},{column},{mean:.6f},{low:.6f},{high:.6f}')
    path.write_text('\n'.join(lines) + '\n')
    print(f'intervals: {path}')


def _budgets(args, rollouts, table, title: str) -> None:
    """Print the budget table, write its CSV beside --csv and the plot of F1 against the budget."""
    from essg_graph.metrics import ResultsTable
    from essg_policy.evaluation import budget_plot, budget_table
    budgets = budget_table(rollouts)
    print()
    print(budgets.to_text(f'step budgets {", ".join(map(str, sorted(set(args.budgets))))}: ' + title))
    if args.ci:
        print(budgets.intervals_text('step budgets, 95 % bootstrap intervals (scenes resampled)'))
    ceilings = ResultsTable([r for r in table.results if r.method == 'traverse'])   # the expert: a curve
    if args.csv:
        budgets.to_csv(args.csv.with_name(args.csv.stem + '_budgets.csv'))
    png = args.plot or (args.csv.with_name(args.csv.stem + '_budgets.png') if args.csv else Path('budgets.png'))
    print(f'plot: {budget_plot(budgets, ceilings, png, title)}')


def _detectors(cache, scenes: list[str], name: str) -> str:
    """'<name> nodes of detector <fingerprint>'; warns when the scenes' nodes come from several detectors."""
    from essg_policy.detector_nodes import fingerprints
    groups = fingerprints(cache, scenes, name)
    if len(groups) > 1:
        detail = '; '.join(f'{fp or "unknown (no fingerprint)"}: {", ".join(s)}' for fp, s in groups.items())
        print(f'essg evaluate: warning: the {name} nodes of these scenes come from {len(groups)} different '
              f'detectors ({detail}); rerun essg detector nodes to make them one', file=sys.stderr)
    return f'{name} nodes of detector ' + ' + '.join(fp or 'unknown' for fp in groups)
