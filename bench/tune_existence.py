"""Choose the global graph's existence-belief thresholds on the validation floorplans (SGGen).

    python bench/tune_existence.py --data data --split val --out runs/tune_existence.json

Each candidate setting of FusionParams (a small grid around global_graph's defaults, or the
``--grid`` JSON list) is evaluated like ``essg evaluate --detector sggen``: the policies from
seeded starts of every scene, plus Traverse, on the detector's cached nodes. Printed per
candidate: P / R / F1 of nodes and edges per method, and the selection score (the mean F1_node
of the policies, then F1_edge). Results are appended to ``--out`` as they come, and candidates
already there are skipped, so a stopped run resumes. Validation only: never pass the test split.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from essg_graph.fusion import FusionParams
from essg_policy.evaluation import evaluate
from essg_sim_bridge.scenes import scene_names

DEFAULT_GRID = [
    {},
    {'existence_confirm': 1e-6, 'existence_miss': 0.0},                      # before: no existence belief
    {'existence_confirm': 1.5},
    {'existence_confirm': 2.0},
    {'existence_confirm': 0.6},
    {'existence_miss': 0.25},
    {'existence_miss': 1.0},
    {'existence_miss': 0.0},
    {'existence_remove': -2.0},
    {'existence_confirm': 1.5, 'existence_miss': 1.0},
    {'existence_confirm': 2.0, 'existence_miss': 1.0, 'existence_remove': -2.0},
    {'visibility_min_pixels': 300},
]


def key(setting: dict) -> str:
    """A stable name for a candidate."""
    return json.dumps(setting, sort_keys=True)


def score(summary: dict, policies: list[str]) -> tuple[float, float]:
    """The selection score: the policies' mean F1_node, then mean F1_edge."""
    rows = [summary[p] for p in policies]
    return (sum(r['F1_node'] for r in rows) / len(rows), sum(r['F1_edge'] for r in rows) / len(rows))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--data', type=Path, default=Path('data'))
    parser.add_argument('--split', default='val', choices=['train', 'val'])
    parser.add_argument('--scenes', nargs='*', help='only these scenes of the split')
    parser.add_argument('--policies', nargs='+', default=['frontier', 'ours'])
    parser.add_argument('--starts', type=int, default=2)
    parser.add_argument('--detector', default='sggen')
    parser.add_argument('--grid', default='', help='JSON list of FusionParams overrides (default: a built-in grid)')
    parser.add_argument('--out', type=Path, default=Path('runs/tune_existence.json'))
    args = parser.parse_args()
    grid = json.loads(args.grid) if args.grid else DEFAULT_GRID
    done = json.loads(args.out.read_text()) if args.out.is_file() else {}
    scenes = scene_names(args.split)
    if args.scenes:
        unknown = set(args.scenes) - set(scenes)
        if unknown:
            parser.error(f'not {args.split} scenes: {sorted(unknown)}')
        scenes = [s for s in scenes if s in args.scenes]
    for setting in grid:
        if key(setting) in done:
            continue
        table, _ = evaluate(args.policies, scenes, args.data / 'cache', args.data / 'models', starts=args.starts,
                            detector=args.detector, fusion=FusionParams(**setting))
        done[key(setting)] = table.summary()
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(done, indent=1))
        print(f'\n{key(setting)}\n{table.to_text()}', flush=True)
    ranked = sorted(done.items(), key=lambda kv: score(kv[1], args.policies), reverse=True)
    print(f'\n{"setting":<80} {"F1_node":>8} {"F1_edge":>8} {"trav P":>7} {"trav F1":>7}')
    for name, summary in ranked:
        f1n, f1e = score(summary, args.policies)
        trav = summary.get('traverse', {})
        print(f'{name:<80} {f1n:8.3f} {f1e:8.3f} {trav.get("P_node", 0):7.3f} {trav.get("F1_node", 0):7.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
