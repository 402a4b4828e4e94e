"""`essg evaluate`: policies over the test floorplans, several seeded starts each, as the paper's tables."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from tqdm import tqdm

from essg_graph.caption_metrics import CaptionEvaluator
from essg_graph.captioning import Captioner
from essg_graph.fusion import FusionParams
from essg_graph.metrics import ResultsTable
from essg_policy.cache import SceneCache
from essg_policy.episode import CachedEpisode, Rollout, run_episode, start_viewpoints, traverse
from essg_policy.policies import (
    DEFAULT_RULES,
    ActingRules,
    FixedPathPolicy,
    FrontierPolicy,
    LearnedPolicy,
    Policy,
    PolicyError,
    RandomPolicy,
)

BASELINES = ('random', 'frontier')
# 'ours': the shipped policy, LSSG+GSSG inputs, behaviour cloning + DAgger, then REINFORCE
OURS = ('lssg_gssg', 'dagger_rl')


def policy_checkpoint(models: Path, variant: str, stage: str = 'il_rl') -> Path:
    """Where `essg train` puts a variant's weights: models/policy_<variant>_<stage>.pt."""
    return Path(models) / f'policy_{variant}_{stage}.pt'


def make_policy(name: str, models: Path, rules: ActingRules = DEFAULT_RULES) -> Policy:
    """A policy by name: random, frontier, fixed, ours (= OURS), <variant>[:<stage>], or a .pt path.

    ``rules`` apply to every learned policy alike (ours, the ablations, LSTM+Act+Pose).
    """
    if name == 'random':
        return RandomPolicy()
    if name == 'frontier':
        return FrontierPolicy()
    if name == 'fixed':
        return FixedPathPolicy()
    if name.endswith('.pt'):
        return LearnedPolicy.from_checkpoint(name, rules=rules)
    variant, _, stage = name.partition(':')
    if variant == 'ours':
        variant, stage = OURS[0], stage or OURS[1]
    path = policy_checkpoint(models, variant, stage or 'il_rl')
    if not path.is_file():
        raise PolicyError(f'no checkpoint for policy {name!r} at {path}; train it with essg train')
    return LearnedPolicy.from_checkpoint(path, name=name, rules=rules)


def evaluate(policies: Sequence[str], scenes: Sequence[str], cache_root: Path, models: Path, *,
             starts: int = 3, seed: int = 0, predictor: str = 'gcn', with_traverse: bool = True,
             max_steps: int = 40, captions: bool = False, detector: str = 'relcls',
             rules: ActingRules = DEFAULT_RULES, fusion: FusionParams | None = None
             ) -> tuple[ResultsTable, list[Rollout]]:
    """Every policy from the same seeded starts of every scene; Traverse once per scene.

    With ``captions``, each episode's streaming caption (essg_graph.captioning, updated after
    every fused frame as the captioner node does) is kept in ``Rollout.caption``. ``detector``
    'relcls' (the paper's RelCls setting) or a detector's cached nodes (SGGen, see CachedEpisode);
    ``fusion``: the global graph's parameters (default: global_graph's defaults).
    """
    made = {name: make_policy(name, models, rules) for name in policies}
    table, rollouts = ResultsTable(), []
    for scene in tqdm(scenes, desc='evaluate', unit='scene'):
        cache = SceneCache.open(cache_root, scene)
        env = CachedEpisode(cache, predictor=predictor, max_steps=max_steps, detector=detector, fusion=fusion)
        for k, start in enumerate(start_viewpoints(cache, starts, seed)):
            for name, policy in made.items():
                captioner = Captioner() if captions else None
                r = run_episode(env, policy, start, seed=seed * 1000 + k,
                                on_graph=captioner.update if captioner else None)
                r.policy = name
                r.caption = captioner.caption if captioner else ''
                table.add(name, r.steps, r.metrics, scene)
                rollouts.append(r)
        if with_traverse:
            r = traverse(env)
            table.add('traverse', r.steps, r.metrics, scene)
    return table, rollouts


def caption_table(rollouts: Sequence[Rollout], cache_root: Path) -> str:
    """Caption metrics per policy: each episode's caption against its scene's reference caption."""
    evaluators: dict[str, CaptionEvaluator] = {}
    gts: dict[str, object] = {}
    for r in rollouts:
        if r.scene not in gts:
            gts[r.scene] = SceneCache.open(cache_root, r.scene).ground_truth()
        evaluators.setdefault(r.policy, CaptionEvaluator()).add(r.caption, gt_graph=gts[r.scene], key=r.scene)
    w = max([16] + [len(name) for name in evaluators])
    head = (f'{"method":<{w}} {"BLEU":>7} {"corpusBLEU":>10} {"obj.R":>7} {"obj.P":>7} {"rel.R":>7} {"rel.P":>7} '
            f'{"words":>7}')
    lines = [head, '-' * len(head)]
    for name, ev in evaluators.items():
        s = ev.summary()
        lines.append(f'{name:<{w}} {s.bleu:7.2f} {s.corpus_bleu:10.2f} {s.object_recall:7.3f} '
                     f'{s.object_precision:7.3f} {s.relation_recall:7.3f} {s.relation_precision:7.3f} {s.words:7.1f}')
    return '\n'.join(lines)
