"""Episodes as tasks: what training (DAgger, REINFORCE) and evaluation map over (essg_common.engine).

A task names its scene and start and carries its own seed, and its worker opens the scene's cached
episode itself (kept per process), so the same task gives the same episode here or on any Ray
worker. Models travel as ``PolicyWeights`` (configuration and weights), sent once per map.
"""
from __future__ import annotations

import json
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from essg_graph.fusion import FusionParams
from essg_policy.cache import SceneCache
from essg_policy.episode import CachedEpisode
from essg_policy.models import PolicyConfig, PolicyNet
from essg_policy.policies import ActingRules
from essg_policy.training import ExpertLabeler, Sequence_, rollout
from essg_sim_bridge.houses import is_house_name

MIN_PIXELS = 50   # RelCls: the detector's smallest instance, also the expert's notion of "seen"
MAX_OPEN_SCENES = 128
ROOM_STEPS = 40     # the paper's budget in a single room
HOUSE_STEPS = 200   # a multi-room house's budget (chosen on the validation houses, docs/houses.md)


def scene_budget(scene: str, room_steps: int = ROOM_STEPS) -> int:
    """The step budget of a training or validation episode in ``scene``: HOUSE_STEPS in a house."""
    return HOUSE_STEPS if is_house_name(scene) else room_steps


@dataclass
class PolicyWeights:
    """A policy network as a task receives it: its configuration and its weights."""

    config: PolicyConfig
    state: dict

    @classmethod
    def of(cls, model: PolicyNet) -> PolicyWeights:
        """The weights of ``model`` (copied to plain CPU tensors)."""
        return cls(model.config, {k: v.detach().cpu().clone() for k, v in model.state_dict().items()})

    def model(self) -> PolicyNet:
        """A network with these weights, in eval mode."""
        net = PolicyNet(self.config)
        net.load_state_dict(self.state)
        return net.eval()


@dataclass
class EpisodeResult:
    """What a training rollout task returns: the episode's inputs and actions, rewards and final F1s."""

    sequence: Sequence_
    rewards: list[float]
    f1_node: float
    f1_edge: float


_OPEN: OrderedDict[tuple, CachedEpisode] = OrderedDict()
_VISIBLE: OrderedDict[tuple, list[frozenset]] = OrderedDict()


def _stamp(directory: Path, names: Sequence[str]) -> tuple:
    """The modification times of a cache scene's files: an episode opened before they changed is stale."""
    return tuple((directory / n).stat().st_mtime_ns if (directory / n).exists() else 0 for n in names)


def scene_env(cache_root: Path, scene: str, *, predictor: str = 'gcn', detector: str = 'relcls',
              max_steps: int = 40, fusion: FusionParams | None = None) -> CachedEpisode:
    """The cached episode of ``scene`` (opened once per process, reopened when its files change)."""
    root = Path(cache_root) / scene
    files = ('meta.json', 'features.npy', f'edges_{predictor}.npz', f'nodes_{detector}.npz',
             f'edges_{detector}_{predictor}.npz')
    key = (str(root), predictor, detector, max_steps, repr(fusion), _stamp(root, files))
    if key not in _OPEN:
        _OPEN[key] = CachedEpisode(SceneCache.open(cache_root, scene), predictor=predictor, detector=detector,
                                   max_steps=max_steps, fusion=fusion)
    return _kept(_OPEN, key)


def scene_visible(cache: SceneCache) -> list[frozenset]:
    """What the expert counts as seen at each viewpoint of a scene's cache (computed once per scene and
    process, whichever predictor or detector its episodes use)."""
    key = (str(cache.root), _stamp(Path(cache.root), ('meta.json', 'visible.npz')))
    if key not in _VISIBLE:
        _VISIBLE[key] = visible_sets(cache)
    return _kept(_VISIBLE, key)


def _kept(store: OrderedDict, key: tuple):
    """``store[key]``, marked most recently used; the least recently used beyond MAX_OPEN_SCENES dropped."""
    store.move_to_end(key)
    while len(store) > MAX_OPEN_SCENES:
        store.popitem(last=False)
    return store[key]


def visible_sets(cache: SceneCache) -> list[frozenset]:
    """What the expert counts as seen at each viewpoint (the RelCls detector's threshold)."""
    return [frozenset(cache.visible(v, MIN_PIXELS)) for v in range(cache.num_viewpoints)]


def num_viewpoints(cache_root: Path, scene: str) -> int:
    """The number of cached viewpoints of ``scene``, from its meta.json alone."""
    return len(json.loads((Path(cache_root) / scene / 'meta.json').read_text())['viewpoints'])


def episode_seed(*parts: int) -> int:
    """A seed for one episode from integers that name it (run seed, round or update, scene, start)."""
    return int(np.random.SeedSequence([int(p) % (2 ** 32) for p in parts]).generate_state(1)[0])


@contextmanager
def one_thread() -> Iterator[None]:
    """torch with one thread inside: a batch-1 rollout gains nothing from more, and one thread makes its
    sums the same in this process and in a one-CPU Ray worker."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def dagger_episode(weights: PolicyWeights, cache_root: Path, scene: str, start: int, beta: float,
                   seed: int, detector: str = 'relcls') -> Sequence_:
    """One DAgger episode: the model acts (the expert with probability ``beta``), the expert labels every step.
    ``detector``: whose graphs the model sees (the expert's labels come from the ground truth either way)."""
    env = scene_env(cache_root, scene, max_steps=scene_budget(scene), detector=detector)
    label = ExpertLabeler(env.cache.transitions, scene_visible(env.cache))
    with one_thread():
        return rollout(weights.model(), env, start, torch.Generator().manual_seed(seed), expert=label, beta=beta)[0]


def policy_episode(weights: PolicyWeights, cache_root: Path, scene: str, start: int, seed: int,
                   greedy: bool = False, max_steps: int = 40, detector: str = 'relcls',
                   rules: ActingRules | None = None) -> EpisodeResult:
    """One episode of the model (sampled, or greedy for validation): inputs, actions, rewards, final F1s,
    on the graphs of ``detector`` (its rewards and F1s scored on them too); with ``rules``, their frontier
    hand-over drives as when acting (training.rollout)."""
    env = scene_env(cache_root, scene, max_steps=max_steps, detector=detector)
    with one_thread():
        seq, rewards = rollout(weights.model(), env, start, torch.Generator().manual_seed(seed), greedy=greedy,
                               rules=rules)
    return EpisodeResult(seq, rewards, env.metrics.f1_node, env.metrics.f1_edge)
