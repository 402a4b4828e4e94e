"""`essg evaluate`: policies over the test floorplans, several seeded starts each, as the paper's tables."""
from __future__ import annotations

import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from essg_common.engine import Engine, LocalEngine
from essg_graph.caption_metrics import CaptionEvaluator
from essg_graph.captioning import Captioner
from essg_graph.fusion import FusionParams
from essg_graph.metrics import GraphMetrics, ResultsTable
from essg_policy.cache import SceneCache
from essg_policy.episode import Rollout, run_episode, start_points, traverse
from essg_policy.expert import expert_demonstration
from essg_policy.policies import (
    DEFAULT_RULES,
    ActingRules,
    Policy,
    ReplayPolicy,
    make_policy,
)
from essg_policy.rollouts import num_viewpoints, one_thread, scene_env, scene_visible

BASELINES = ('random', 'frontier')


@dataclass(frozen=True)
class EpisodeSetting:
    """What every evaluation episode of one table shares (its worker opens the scenes with it)."""

    cache_root: Path
    models: Path
    predictor: str = 'gcn'
    max_steps: int = 40
    detector: str = 'relcls'
    rules: ActingRules = DEFAULT_RULES
    fusion: FusionParams | None = None
    captions: bool = False
    budgets: tuple[int, ...] = ()


_POLICIES: dict[tuple, Policy] = {}


def cached_policy(name: str, setting: EpisodeSetting) -> Policy:
    """The policy ``name`` of this process (made once, reset by every episode)."""
    key = (name, str(setting.models), setting.rules)
    if key not in _POLICIES:
        _POLICIES[key] = make_policy(name, setting.models, setting.rules)
    return _POLICIES[key]


def evaluation_episode(setting: EpisodeSetting, name: str, scene: str, start: int, seed: int) -> Rollout:
    """One episode of policy ``name`` from ``start`` (a task of evaluate; runs in any worker).

    'expert' replays the privileged expert's demonstration from that start (the ceiling of imitation).
    With budgets, ``Rollout.budget_metrics[b]`` is the graph after at most b steps (the episode's
    first b steps: no policy sees the budget, so a shorter budget is a prefix of the episode).
    """
    env = scene_env(setting.cache_root, scene, predictor=setting.predictor, detector=setting.detector,
                    max_steps=setting.max_steps, fusion=setting.fusion)
    if name == 'expert':
        policy: Policy = ReplayPolicy(expert_demonstration(scene, env.cache.transitions,
                                                           scene_visible(env.cache), start,
                                                           setting.max_steps).actions, 'expert')
    else:
        policy = cached_policy(name, setting)
    captioner = Captioner() if setting.captions else None
    budget_metrics: dict[int, GraphMetrics] = {}

    def on_graph(graph) -> None:
        if captioner is not None:
            captioner.update(graph)
        if env.t in setting.budgets:
            budget_metrics[env.t] = env.gt.evaluate(graph)

    with one_thread():
        r = run_episode(env, policy, start, seed=seed, on_graph=on_graph)
    r.policy = name
    r.caption = captioner.caption if captioner else ''
    r.budget_metrics = {b: budget_metrics.get(b, r.metrics) for b in setting.budgets}
    return r


def traverse_episode(setting: EpisodeSetting, scene: str) -> Rollout:
    """The Traverse oracle of ``scene`` (a task of evaluate)."""
    return traverse(scene_env(setting.cache_root, scene, predictor=setting.predictor, detector=setting.detector,
                              max_steps=setting.max_steps, fusion=setting.fusion))


def evaluate(policies: Sequence[str], scenes: Sequence[str], cache_root: Path, models: Path, *,
             starts: int = 3, seed: int = 0, predictor: str = 'gcn', with_traverse: bool = True,
             max_steps: int = 40, captions: bool = False, detector: str = 'relcls',
             rules: ActingRules = DEFAULT_RULES, fusion: FusionParams | None = None,
             budgets: Sequence[int] = (), engine: Engine | None = None
             ) -> tuple[ResultsTable, list[Rollout]]:
    """Every policy from the same seeded starts of every scene; Traverse once per scene. One task per episode.

    With ``captions``, each episode's streaming caption (essg_graph.captioning, updated after
    every fused frame as the captioner node does) is kept in ``Rollout.caption``. ``detector``
    'relcls' (the paper's RelCls setting) or a detector's cached nodes (SGGen, see CachedEpisode);
    ``fusion``: the global graph's parameters (default: global_graph's defaults); ``budgets``: also
    the metrics after at most that many steps (budget_table); ``engine``: where the episodes run.
    """
    for name in policies:
        if name != 'expert':
            make_policy(name, models, rules)            # a missing checkpoint fails here, before any episode
    setting = EpisodeSetting(Path(cache_root), Path(models), predictor, max_steps, detector, rules, fusion,
                             captions, tuple(sorted(set(budgets))))
    plan = [(name, scene, start, seed * 1000 + k) for scene in scenes
            for k, start in enumerate(start_points(num_viewpoints(cache_root, scene), starts, seed))
            for name in policies]
    engine = engine or LocalEngine()
    rollouts = list(engine.map(evaluation_episode, plan, shared=setting, desc='evaluate', unit='episode'))
    oracle = list(engine.map(traverse_episode, [(s,) for s in scenes], shared=setting, desc='traverse',
                             unit='scene')) if with_traverse else []
    table = ResultsTable()
    for scene in scenes:                               # the table's rows in the order of old: policies, traverse
        for r in rollouts:
            if r.scene == scene:
                table.add(r.policy, r.steps, r.metrics, scene)
        for r in oracle:
            if r.scene == scene:
                table.add('traverse', r.steps, r.metrics, scene)
    return table, rollouts


def budget_table(rollouts: Sequence[Rollout]) -> ResultsTable:
    """The episodes cut at each step budget of their evaluation: rows '<policy>@<budget>'."""
    table = ResultsTable()
    for r in rollouts:
        for b, m in sorted(r.budget_metrics.items()):
            table.add(f'{r.policy}@{b}', min(r.steps, b), m, r.scene)
    return table


def budget_plot(budgets: ResultsTable, ceilings: ResultsTable, path: Path, title: str = '') -> Path:
    """F1_node and F1_edge against the step budget, one line per policy, ``ceilings``' rows (Traverse,
    the expert) as dashed horizontal lines; written as a PNG to ``path``."""
    import matplotlib  # noqa: PLC0415  heavy: matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415  heavy: matplotlib
    rows, lines = budgets.summary(), {}
    for method, row in rows.items():
        name, _, b = method.rpartition('@')
        lines.setdefault(name, []).append((int(b), row))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, column in zip(axes, ('F1_node', 'F1_edge')):
        for name, points in lines.items():
            points.sort()
            ax.plot([b for b, _ in points], [r[column] for _, r in points], marker='o', label=name)
        for k, (name, row) in enumerate(ceilings.summary().items()):
            ax.axhline(row[column], linestyle='--', color=f'C{len(lines) + k}', label=f'{name} (ceiling)')
        ax.set_xlabel('step budget')
        ax.set_ylabel(column)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=8, loc='lower right')
    fig.suptitle(textwrap.fill(title or 'F1 against the step budget', 110), fontsize=9)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


def caption_summaries(rollouts: Sequence[Rollout], cache_root: Path) -> dict:
    """Per policy, the caption metrics (CaptionEvaluator.summary) of its episodes against their scenes' references."""
    evaluators: dict[str, CaptionEvaluator] = {}
    gts: dict[str, object] = {}
    for r in rollouts:
        if r.scene not in gts:
            gts[r.scene] = SceneCache.open(cache_root, r.scene).ground_truth()
        evaluators.setdefault(r.policy, CaptionEvaluator()).add(r.caption, gt_graph=gts[r.scene], key=r.scene)
    return {name: ev.summary() for name, ev in evaluators.items()}


def caption_table(rollouts: Sequence[Rollout], cache_root: Path) -> str:
    """Caption metrics per policy: each episode's caption against its scene's reference caption."""
    summaries = caption_summaries(rollouts, cache_root)
    w = max([16] + [len(name) for name in summaries])
    head = (f'{"method":<{w}} {"BLEU":>7} {"corpusBLEU":>10} {"obj.R":>7} {"obj.P":>7} {"rel.R":>7} {"rel.P":>7} '
            f'{"words":>7}')
    lines = [head, '-' * len(head)]
    for name, s in summaries.items():
        lines.append(f'{name:<{w}} {s.bleu:7.2f} {s.corpus_bleu:10.2f} {s.object_recall:7.3f} '
                     f'{s.object_precision:7.3f} {s.relation_recall:7.3f} {s.relation_precision:7.3f} {s.words:7.1f}')
    return '\n'.join(lines)
