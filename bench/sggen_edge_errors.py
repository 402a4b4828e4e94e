"""Where the SGGen edges go wrong: the published edges and the ground-truth edges, split by cause.

    python bench/sggen_edge_errors.py --data data --split val [--policy ours] [--starts 2] [--predictors gcn geometric]

Episodes of ``--policy`` from the seeded starts of every scene of the split (as ``essg evaluate
--detector sggen`` runs them: the detector's cached nodes, global_graph's defaults for the learned
detector, the node verifier ``segments`` at its threshold). Each final published graph is matched to
the ground truth as ``essg_graph.metrics`` matches it, and every edge is put in one class:

- published edges: true (both ends matched, the ground truth has that relation); wrong predicate
  (both ends matched, the ground truth relates the pair in that direction by another predicate);
  no such relation (both ends matched, the ground truth has no relation of the pair in that
  direction); an end unmatched (a false or mislabelled node);
- ground-truth edges: found; both ends published but no edge between them; wrong predicate;
  an end not published.

Printed summed over the episodes, per predictor, with the predicate confusion of the matched pairs.
Validation only: it informs choices, so never point it at the test floorplans.
"""
from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

from essg_graph.fusion import FusionParams
from essg_graph.metrics import GroundTruthIndex
from essg_graph.scene_graph import SceneGraph
from essg_policy.episode import run_episode, start_points
from essg_policy.evaluation import EpisodeSetting, cached_policy
from essg_policy.rollouts import one_thread, scene_env
from essg_sim_bridge.scenes import scene_names


def classify(graph: SceneGraph, gt: SceneGraph) -> tuple[Counter, Counter, Counter]:
    """(published edge classes, ground-truth edge classes, (true, predicted) predicate pairs) of one graph."""
    matches = GroundTruthIndex(gt).match_nodes(graph)         # published id -> ground-truth id
    truth = {key: rel.predicate for key, rel in gt.edges.items()}
    published, missed, confusion = Counter(), Counter(), Counter()
    found = set()
    for (s, o), rel in graph.edges.items():
        if s not in matches or o not in matches:
            published['an end unmatched'] += 1
            continue
        key = (matches[s], matches[o])
        if key not in truth:
            published['no such relation'] += 1
            continue
        confusion[(truth[key], rel.predicate)] += 1
        if truth[key] == rel.predicate:
            published['true'] += 1
            found.add(key)
        else:
            published['wrong predicate'] += 1
    predicted_pairs = {(matches[s], matches[o]) for s, o in graph.edges if s in matches and o in matches}
    shown = set(matches.values())
    for key in truth:
        if key in found:
            missed['found'] += 1
        elif key[0] not in shown or key[1] not in shown:
            missed['an end not published'] += 1
        elif key in predicted_pairs:
            missed['wrong predicate'] += 1
        else:
            missed['both ends published, no edge'] += 1
    return published, missed, confusion


def final_graphs(args: argparse.Namespace, scenes: list[str], predictor: str, fusion: FusionParams):
    """(final published graph, ground truth) of every episode of the policy."""
    setting = EpisodeSetting(args.data / 'cache', args.data / 'models', predictor, detector=args.name, fusion=fusion)
    policy = cached_policy(args.policy, setting)
    for scene in scenes:
        env = scene_env(setting.cache_root, scene, predictor=predictor, detector=args.name, fusion=fusion)
        for k, start in enumerate(start_points(env.cache.num_viewpoints, args.starts, 0)):
            with one_thread():
                run_episode(env, policy, start, seed=k)
            yield env.fusion.graph, env.cache.ground_truth()


def report(title: str, counts: Counter) -> None:
    total = sum(counts.values())
    print(f'  {title}: {total}')
    for k, n in counts.most_common():
        print(f'    {k:<32} {n:>7}  {n / max(total, 1):6.1%}')


def validation_parser(doc: str) -> argparse.ArgumentParser:
    """The arguments of the SGGen error benches: the data, a split that is not test, its scenes, the cached nodes."""
    parser = argparse.ArgumentParser(description=doc.split('\n')[0])
    parser.add_argument('--data', type=Path, default=Path('data'))
    parser.add_argument('--split', default='val', choices=['train', 'val'])
    parser.add_argument('--scenes', nargs='*', help='only these scenes of the split')
    parser.add_argument('--name', default='sggen', help='cached detector nodes (nodes_<name>.npz)')
    return parser


def main() -> None:
    parser = validation_parser(__doc__)
    parser.add_argument('--policy', default='ours')
    parser.add_argument('--starts', type=int, default=2)
    parser.add_argument('--predictors', nargs='+', default=['gcn', 'geometric'])
    parser.add_argument('--node-verifier', default='segments')
    parser.add_argument('--verifier-threshold', type=float, default=FusionParams().verifier_threshold)
    args = parser.parse_args()
    scenes = args.scenes or scene_names(args.split)
    params = FusionParams(node_verifier=args.node_verifier, verifier_threshold=args.verifier_threshold)
    for predictor in args.predictors:
        published, missed, confusion = Counter(), Counter(), Counter()
        for graph, gt in final_graphs(args, scenes, predictor, params):
            p, m, c = classify(graph, gt)
            published, missed, confusion = published + p, missed + m, confusion + c
        tp = published['true']
        precision, recall = tp / max(sum(published.values()), 1), tp / max(sum(missed.values()), 1)
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
        print(f'{predictor}: {args.policy}, {args.starts} starts x {len(scenes)} {args.split} scenes; pooled '
              f'P_edge {precision:.3f} R_edge {recall:.3f} F1_edge {f1:.3f}')
        report('published edges', published)
        report('ground-truth edges', missed)
        print('  matched pairs related in the ground truth, (true -> predicted) predicate, most common:')
        for (t, q), n in confusion.most_common(12):
            print(f'    {t:>14} -> {q:<14} {n:>6}')


if __name__ == '__main__':
    main()
