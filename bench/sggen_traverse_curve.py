"""P_node and R_node against the number of fused views: the Traverse oracle with a detector's cached nodes.

    python bench/sggen_traverse_curve.py --data data --scenes FloorPlan26 FloorPlan226 --name sggen --out out/curve.png

Each scene's viewpoints are fused in cache order (Traverse): with the fusion as it was before the
existence belief (every detection published at once, no negative evidence: ``existence_confirm``
~ 0, ``existence_miss`` 0, no node verifier), then once per ``--params`` setting (FusionParams
fields as JSON; default one setting, global_graph's defaults). The published graph is evaluated
at every 5 % of the viewpoints; the curves are averaged over scenes at the same fraction of the
scene's viewpoints. Prints the table and writes the picture.

    python bench/sggen_traverse_curve.py --data data --scenes <the 20 test floorplans> --out out/curve.png \
        --params '{}' '{"node_verifier": "segments", "verifier_threshold": 0.5}'
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt
import numpy as np

from essg_graph.fusion import FusionParams, GlobalGraphFusion
from essg_graph.metrics import GroundTruthIndex
from essg_policy.cache import SceneCache
from essg_policy.detector_nodes import detector_local_graph

FRACTIONS = np.linspace(0.0, 1.0, 21)[1:]
BEFORE = {'existence_confirm': 1e-6, 'existence_miss': 0.0, 'node_verifier': ''}


def curve(cache: SceneCache, params: FusionParams, name: str, predictor: str) -> np.ndarray:
    """(len(FRACTIONS), 3): P_node, R_node, F1_node after each fraction of the viewpoints."""
    fusion = GlobalGraphFusion(params)
    fusion.reset(scene=cache.scene)
    gt = GroundTruthIndex(cache.ground_truth())
    marks = {max(1, int(round(f * cache.num_viewpoints))): i for i, f in enumerate(FRACTIONS)}
    out = np.zeros((len(FRACTIONS), 3))
    for v in range(cache.num_viewpoints):
        fusion.fuse(detector_local_graph(cache, v, predictor, name, step=v), v)
        if v + 1 in marks:
            m = gt.evaluate(fusion.graph)
            out[marks[v + 1]] = (m.p_node, m.r_node, m.f1_node)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--data', type=Path, default=Path('data'))
    parser.add_argument('--scenes', nargs='+', required=True)
    parser.add_argument('--name', default='sggen', help='cached detector nodes (nodes_<name>.npz)')
    parser.add_argument('--predictor', default='gcn')
    parser.add_argument('--params', nargs='+', default=['{}'], help='FusionParams fields as JSON, one per setting')
    parser.add_argument('--out', type=Path, default=Path('out/sggen_traverse_curve.png'))
    args = parser.parse_args()
    settings = {'no existence belief': FusionParams(**BEFORE)}
    for text in args.params:
        fields = json.loads(text)
        name = ', '.join(f'{k} {Path(v).stem if isinstance(v, str) and "/" in v else v}' for k, v in fields.items())
        settings[name or 'defaults'] = FusionParams(**fields)
    curves = {name: [] for name in settings}
    for scene in args.scenes:
        cache = SceneCache.open(args.data / 'cache', scene)
        for name, params in settings.items():
            curves[name].append(curve(cache, params, args.name, args.predictor))
        print(f'{scene}: {cache.num_viewpoints} viewpoints')
    mean = {k: np.mean(v, axis=0) for k, v in curves.items()}
    for k, name in enumerate(mean):
        print(f'setting {k}: {name}')
    print(f'{"views":>6} ' + ' '.join(f'{f"setting {k} P/R/F1":>17}' for k in range(len(mean))))
    for i, f in enumerate(FRACTIONS):
        cells = ' '.join(f'{m[i, 0]:.3f}/{m[i, 1]:.3f}/{m[i, 2]:.3f}' for m in mean.values())
        print(f'{f:>6.0%} {cells}')
    fig, ax = plt.subplots(figsize=(7, 4))
    for (label, m), style in zip(mean.items(), (':', '--', '-', '-.')):
        ax.plot(FRACTIONS, m[:, 0], 'C0' + style, label=f'P_node, {label}')
        ax.plot(FRACTIONS, m[:, 1], 'C1' + style, label=f'R_node, {label}')
    ax.set_xlabel('fraction of the scene\'s viewpoints fused (Traverse, cache order)')
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='lower left', ncol=2)
    ax.set_title(f'SGGen ({args.name} nodes), {len(args.scenes)} scenes')
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f'picture: {args.out}')


if __name__ == '__main__':
    main()
