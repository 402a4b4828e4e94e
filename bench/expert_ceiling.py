"""The expert of §5.2.1 replayed through the cached episodes: the privileged ceiling imitation aims at.

The expert knows what every viewpoint shows; its demonstrations, replayed through the same
fusion and metrics as the policies (CachedEpisode), give the figures a learned policy can at best
approach from the same seeded starts as `essg evaluate`.

    source env.sh && python bench/expert_ceiling.py --data data --split val
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from tqdm import tqdm

from essg_policy.cache import SceneCache
from essg_policy.episode import CachedEpisode, run_episode, start_viewpoints
from essg_policy.pipeline import scene_demos
from essg_policy.policies import ReplayPolicy
from essg_sim_bridge.scenes import scene_names


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', type=Path, default=Path('data'))
    parser.add_argument('--split', default='val', choices=('train', 'val', 'test'))
    parser.add_argument('--starts', type=int, default=3)
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args()
    rows = []
    for scene in tqdm(scene_names(args.split), desc='expert', unit='scene'):
        cache = SceneCache.open(args.data / 'cache', scene)
        env = CachedEpisode(cache, predictor='gcn')
        for demo in scene_demos(cache, start_viewpoints(cache, args.starts, args.seed)):
            m = run_episode(env, ReplayPolicy(demo.actions, 'expert'), demo.start).metrics
            rows.append((len(demo.actions), m.p_node, m.r_node, m.f1_node, m.p_edge, m.r_edge, m.f1_edge))
    names = ('NoS', 'P_node', 'R_node', 'F1_node', 'P_edge', 'R_edge', 'F1_edge')
    print(f'expert on the {args.split} floorplans ({len(rows)} episodes, RelCls, gcn predicates)')
    print('  '.join(f'{n}={v:.3f}' for n, v in zip(names, np.mean(rows, 0))))


if __name__ == '__main__':
    main()
