"""`essg evaluate`: policies over the test floorplans, several seeded starts each, as the paper's tables."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from tqdm import tqdm

from essg_graph.metrics import ResultsTable
from essg_policy.cache import SceneCache
from essg_policy.episode import CachedEpisode, Rollout, run_episode, start_viewpoints, traverse
from essg_policy.policies import FixedPathPolicy, FrontierPolicy, LearnedPolicy, Policy, PolicyError, RandomPolicy

BASELINES = ('random', 'frontier')


def policy_checkpoint(models: Path, variant: str, stage: str = 'il_rl') -> Path:
    """Where `essg train` puts a variant's weights: models/policy_<variant>_<stage>.pt."""
    return Path(models) / f'policy_{variant}_{stage}.pt'


def make_policy(name: str, models: Path) -> Policy:
    """A policy by name: random, frontier, fixed, ours (= lssg_gssg IL+RL), <variant>[:<stage>], or a .pt path."""
    if name == 'random':
        return RandomPolicy()
    if name == 'frontier':
        return FrontierPolicy()
    if name == 'fixed':
        return FixedPathPolicy()
    if name.endswith('.pt'):
        return LearnedPolicy.from_checkpoint(name)
    variant, _, stage = name.partition(':')
    variant = {'ours': 'lssg_gssg'}.get(variant, variant)
    path = policy_checkpoint(models, variant, stage or 'il_rl')
    if not path.is_file():
        raise PolicyError(f'no checkpoint for policy {name!r} at {path}; train it with essg train')
    return LearnedPolicy.from_checkpoint(path, name=name)


def evaluate(policies: Sequence[str], scenes: Sequence[str], cache_root: Path, models: Path, *,
             starts: int = 3, seed: int = 0, predictor: str = 'gcn', with_traverse: bool = True,
             max_steps: int = 40) -> tuple[ResultsTable, list[Rollout]]:
    """Every policy from the same seeded starts of every scene; Traverse once per scene."""
    made = {name: make_policy(name, models) for name in policies}
    table, rollouts = ResultsTable(), []
    for scene in tqdm(scenes, desc='evaluate', unit='scene'):
        cache = SceneCache.open(cache_root, scene)
        env = CachedEpisode(cache, predictor=predictor, max_steps=max_steps)
        for k, start in enumerate(start_viewpoints(cache, starts, seed)):
            for name, policy in made.items():
                r = run_episode(env, policy, start, seed=seed * 1000 + k)
                r.policy = name
                table.add(name, r.steps, r.metrics, scene)
                rollouts.append(r)
        if with_traverse:
            r = traverse(env)
            table.add('traverse', r.steps, r.metrics, scene)
    return table, rollouts
