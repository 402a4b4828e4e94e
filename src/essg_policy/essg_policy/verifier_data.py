"""Samples for the node verifier (essg_graph.node_verifier): published nodes of SGGen episodes, right or wrong.

Per scene, the policies run from seeded starts and Traverse fuses every viewpoint, exactly as in
``essg evaluate --detector <name>`` (the fusion's defaults, no verifier). At every ``every``-th step
of a policy episode, at its end, and at ``traverse_points`` evenly spaced moments of Traverse,
every published node becomes a sample: its verifier features, its label, and whether the metric's
one-to-one matching pairs it with a ground-truth object of its label. One task per scene
(``essg_common.engine``); a scene's samples are written to ``<out>/<scene>.npz`` when complete, so
a stopped collection resumes scene by scene.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from essg_common.engine import Engine, LocalEngine
from essg_common.files import atomic_path
from essg_graph.fusion import FusionParams
from essg_graph.node_verifier import FEATURES, LABEL_FEATURES, NodeVerifier, fit_verifier
from essg_policy.episode import CachedEpisode, run_episode, start_points
from essg_policy.evaluation import EpisodeSetting, cached_policy
from essg_policy.policies import FORCED_MINIMUM_RULES, ActingRules
from essg_policy.rollouts import num_viewpoints, one_thread, scene_env

SOURCES = ('policy', 'traverse')


@dataclass
class Samples:
    """Verifier samples: features (N, F), labels, real (matched), source (index into SOURCES), scene names."""

    features: np.ndarray
    labels: list[str]
    real: np.ndarray
    source: np.ndarray
    scenes: list[str]

    @classmethod
    def concat(cls, parts: Sequence[Samples]) -> Samples:
        """One set of samples from several."""
        return cls(np.concatenate([p.features for p in parts]), [lab for p in parts for lab in p.labels],
                   np.concatenate([p.real for p in parts]), np.concatenate([p.source for p in parts]),
                   [s for p in parts for s in p.scenes])

    def save(self, path: Path) -> None:
        """Write atomically (plain arrays)."""
        with atomic_path(path) as tmp:
            np.savez_compressed(tmp, features=self.features, labels=np.array(self.labels, dtype=str),
                                real=self.real, source=self.source, scenes=np.array(self.scenes, dtype=str))

    @classmethod
    def load(cls, path: Path) -> Samples:
        """Read a file written by save."""
        with np.load(path, allow_pickle=False) as f:
            return cls(f['features'], f['labels'].tolist(), f['real'], f['source'], f['scenes'].tolist())


class _Recorder:
    """Collects the published nodes of one episode's graph at chosen moments."""

    def __init__(self, env: CachedEpisode, source: int):
        self.env, self.source = env, source
        self.rows: list[np.ndarray] = []
        self.labels: list[str] = []
        self.real: list[np.ndarray] = []

    def record(self) -> None:
        graph = self.env.fusion.graph
        ids = sorted(graph.nodes)
        if not ids:
            return
        matched = self.env.gt.match_nodes(graph)
        self.rows.append(self.env.fusion.verifier_features(ids))
        self.labels += [graph.nodes[n].label for n in ids]
        self.real.append(np.fromiter((n in matched for n in ids), bool, len(ids)))

    def samples(self, scene: str) -> Samples:
        n = len(self.labels)
        return Samples(np.concatenate(self.rows) if self.rows else np.zeros((0, 0)), self.labels,
                       np.concatenate(self.real) if self.real else np.zeros(0, bool),
                       np.full(n, self.source, np.int8), [scene] * n)


def scene_samples(setting: EpisodeSetting, scene: str, policies: Sequence[str], starts: int, seed: int,
                  every: int, traverse_points: int) -> Samples:
    """The verifier samples of one scene (a task of collect_samples)."""
    env = scene_env(setting.cache_root, scene, predictor=setting.predictor, detector=setting.detector,
                    max_steps=setting.max_steps, fusion=setting.fusion)
    parts = []
    for k, start in enumerate(start_points(num_viewpoints(setting.cache_root, scene), starts, seed)):
        for name in policies:
            rec = _Recorder(env, SOURCES.index('policy'))

            def on_graph(_graph, rec=rec) -> None:
                if env.t % every == 0:
                    rec.record()

            with one_thread():
                run_episode(env, cached_policy(name, setting), start, seed=seed * 1000 + k, on_graph=on_graph)
            if env.t % every:
                rec.record()                       # the episode's end
            parts.append(rec.samples(scene))
    n = env.cache.num_viewpoints
    moments = set(np.linspace(0, n - 1, traverse_points).round().astype(int).tolist())
    rec = _Recorder(env, SOURCES.index('traverse'))
    env.fuse_viewpoints(range(n), on_graph=lambda _g: rec.record() if env.t in moments else None)
    parts.append(rec.samples(scene))
    return Samples.concat([p for p in parts if p.labels])


def collect_samples(cache_root: Path, models: Path, scenes: Sequence[str], out: Path, *, detector: str = 'sggen',
                    policies: Sequence[str] = ('frontier', 'ours_v1'), starts: int = 2, seed: int = 0, every: int = 5,
                    traverse_points: int = 10, predictor: str = 'gcn', fusion: FusionParams | None = None,
                    rules: ActingRules = FORCED_MINIMUM_RULES, engine: Engine | None = None) -> Samples:
    """Every scene's samples (``out/<scene>.npz``, kept when present with today's features), concatenated.

    The defaults are those of the shipped verifier: its episodes were ours v1's, under v1's acting rules.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    setting = EpisodeSetting(Path(cache_root), Path(models), predictor=predictor, detector=detector, fusion=fusion,
                             rules=rules)
    todo = [(s, policies, starts, seed, every, traverse_points) for s in scenes if not _current(out / f'{s}.npz')]
    engine = engine or LocalEngine()
    for (scene, *_), samples in zip(todo, engine.map(scene_samples, todo, shared=setting, desc='verifier samples',
                                                     unit='scene')):
        samples.save(out / f'{scene}.npz')
    return Samples.concat([Samples.load(out / f'{s}.npz') for s in scenes])


def _current(path: Path) -> bool:
    """A scene's samples are kept when present and of today's features (a file of other features is redone)."""
    if not path.is_file():
        return False
    with np.load(path, allow_pickle=False) as f:
        rows = f['features']
        return len(rows) == 0 or rows.shape[1:] == (len(FEATURES) - LABEL_FEATURES,)


def scene_folds(scenes: Sequence[str], folds: int) -> list[list[str]]:
    """The scenes dealt into ``folds`` groups in order (k, k + folds, ...)."""
    return [list(scenes[k::folds]) for k in range(folds)]


def fit_on(samples: Samples, scenes: Sequence[str], *, l2: float, traverse_weight: float,
           detector: str = '') -> NodeVerifier:
    """The verifier fitted on the samples of ``scenes`` (Traverse's samples weighted by ``traverse_weight``)."""
    keep = np.isin(np.array(samples.scenes, dtype=str), list(scenes))
    weights = np.where(samples.source[keep] == SOURCES.index('traverse'), traverse_weight, 1.0)
    labels = [lab for lab, k in zip(samples.labels, keep.tolist()) if k]
    return fit_verifier(samples.features[keep], labels, samples.real[keep], weights=weights, l2=l2,
                        detector=detector)


def held_out_report(model: NodeVerifier, samples: Samples, scenes: Sequence[str],
                    thresholds: Sequence[float]) -> dict:
    """On the policy samples of ``scenes``: AUC, log-loss, and per threshold the share of real and of
    false nodes that would stay published (the verifier's trade-off before any episode is rerun)."""
    keep = np.isin(np.array(samples.scenes, dtype=str), list(scenes)) & (samples.source == SOURCES.index('policy'))
    labels = [lab for lab, k in zip(samples.labels, keep.tolist()) if k]
    p = model.probabilities(samples.features[keep], labels)
    y = samples.real[keep].astype(bool)
    order = np.argsort(p)
    ranks = np.empty(len(p))
    ranks[order] = np.arange(1, len(p) + 1)
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    auc = float((ranks[y].sum() - n_pos * (n_pos + 1) / 2) / max(n_pos * n_neg, 1))
    eps = 1e-9
    loss = float(-np.mean(y * np.log(p + eps) + (~y) * np.log(1 - p + eps)))
    kept = {f'{t:.2f}': (float((p[y] >= t).mean()) if n_pos else 0.0, float((p[~y] >= t).mean()) if n_neg else 0.0)
            for t in thresholds}
    return {'samples': len(y), 'real': n_pos, 'precision_before': n_pos / max(len(y), 1), 'auc': auc,
            'log_loss': loss, 'kept_real_false': kept}

