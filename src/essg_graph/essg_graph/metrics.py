"""Evaluation of a scene graph against the ground truth: P, R, F1 of nodes and edges, Sim, Div, p_t.

Matching (docs/metrics.md):

- a predicted node matches a ground-truth object one-to-one when the labels are equal and
  the boxes overlap by the ``MatchRule`` (default: the predicted box centre lies inside the
  ground-truth box grown by 0.1 m, fair to partially observed objects whose fused box is
  smaller than the true one); among the candidate pairs the closest centres are matched
  first (greedy), each prediction and each object at most once;
- a predicted edge matches when both of its ends matched, to the two ends of a ground-truth
  edge in the same direction, and the predicates are equal.

P = matched / predicted, R = matched / ground truth, F1 their harmonic mean; 0/0 counts as 0
(an empty prediction scores P = 0, so a first correct node raises the score).

The paper's score (section 5.2.2): Sim (eq. 2) = λ_node (R_node + λ_p P_node) + R_edge + λ_p P_edge,
Div (eq. 3) = Σ_o num_viewpoints(o), p_t (eq. 4) = Sim + λ_d Div − ρ t, reward r_t = p_t − p_{t−1}.

The reinforcement learner evaluates every step: build ``GroundTruthIndex(gt)`` once per
episode and call ``.evaluate(pred)`` (vectorised numpy; bench/bench_metrics.py measures it).
"""
from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from essg_graph.errors import EssgGraphError
from essg_graph.scene_graph import SceneGraph

LAMBDA_NODE = 0.1   # eq. 2: weight of the node terms
LAMBDA_P = 0.5      # eq. 2: weight of precision against recall
LAMBDA_D = 0.001    # eq. 4: weight of the diversity
RHO = 0.001         # eq. 4: cost of one step


class MetricsError(EssgGraphError, ValueError):
    """A ground-truth graph or matching rule is unusable."""


@dataclass(frozen=True)
class MatchRule:
    """How a predicted node's box must overlap a ground-truth box (besides an equal label).

    ``rule='center'``: the predicted centre lies inside the ground-truth box grown by
    ``margin`` metres on every side; pairs are ranked by centre distance.
    ``rule='overlap'``: the intersection of the two boxes covers at least ``min_overlap``
    of the predicted box's volume (flat boxes are thickened to 1 cm); ranked by that fraction.
    """

    rule: str = 'center'
    margin: float = 0.1
    min_overlap: float = 0.5

    def __post_init__(self) -> None:
        if self.rule not in ('center', 'overlap'):
            raise MetricsError(f"match rule {self.rule!r} is not 'center' or 'overlap'")
        if not (self.margin >= 0 and math.isfinite(self.margin)):
            raise MetricsError(f'match margin {self.margin} must be >= 0')
        if not 0 < self.min_overlap <= 1:
            raise MetricsError(f'min_overlap {self.min_overlap} must be in (0, 1]')


@dataclass(frozen=True)
class GraphMetrics:
    """Precision, recall and F1 of nodes and edges, with the counts they come from."""

    p_node: float
    r_node: float
    f1_node: float
    p_edge: float
    r_edge: float
    f1_edge: float
    tp_node: int
    n_pred_node: int
    n_gt_node: int
    tp_edge: int
    n_pred_edge: int
    n_gt_edge: int
    node_matches: dict[int, int] = field(default_factory=dict, compare=False)  # predicted id -> GT id

    def as_dict(self) -> dict[str, float]:
        """The precisions, recalls, F1 scores and counts as a dict (without the node matches)."""
        return {k: getattr(self, k) for k in ('p_node', 'r_node', 'f1_node', 'p_edge', 'r_edge', 'f1_edge',
                                              'tp_node', 'n_pred_node', 'n_gt_node', 'tp_edge',
                                              'n_pred_edge', 'n_gt_edge')}


def _prf(tp: int, n_pred: int, n_gt: int) -> tuple[float, float, float]:
    p = tp / n_pred if n_pred else 0.0
    r = tp / n_gt if n_gt else 0.0
    return p, r, (2 * p * r / (p + r) if p + r > 0 else 0.0)


def _node_arrays(graph: SceneGraph, codes: dict[str, int]):
    """ids, label codes (-1: a label the ground truth lacks), centres (N, 3), sizes (N, 3); one pass."""
    rows = np.array([(n.id, codes.get(n.label, -1), *n.box.center, *n.box.size) for n in graph.nodes.values()],
                    float).reshape(-1, 8)
    return rows[:, 0].astype(np.int64), rows[:, 1].astype(np.int64), rows[:, 2:5], rows[:, 5:8]


class GroundTruthIndex:
    """The ground-truth graph prepared for repeated evaluation (one per episode)."""

    def __init__(self, gt: SceneGraph, rule: MatchRule | None = None):
        self.rule = rule or MatchRule()
        self.gt = gt
        self._label_code = {lab: i for i, lab in enumerate(sorted({n.label for n in gt.nodes.values()}))}
        self._ids, self._labels, self._centers, sizes = _node_arrays(gt, self._label_code)
        self._half = sizes / 2
        self._pos = {int(i): k for k, i in enumerate(self._ids.tolist())}
        self._pred_code = {p: i for i, p in enumerate(sorted({r.predicate for r in gt.edges.values()}))}
        self._n_pred_codes = max(len(self._pred_code), 1)
        try:
            keys = [self._edge_key(self._pos[s], self._pos[o], self._pred_code[r.predicate])
                    for (s, o), r in gt.edges.items()]
        except KeyError as exc:
            raise MetricsError(f'ground-truth edge names node {exc} that is not in the graph') from None
        self._edge_keys = np.sort(np.asarray(keys, np.int64))

    @property
    def num_nodes(self) -> int:
        """Number of ground-truth nodes."""
        return len(self._ids)

    @property
    def num_edges(self) -> int:
        """Number of ground-truth edges."""
        return len(self._edge_keys)

    def _edge_key(self, s, o, p):
        return (s * len(self._ids) + o) * self._n_pred_codes + p

    def match_nodes(self, pred: SceneGraph) -> dict[int, int]:
        """Predicted node id -> ground-truth node id, one-to-one."""
        pred_ids, pairs = self._match(pred)
        return {int(pred_ids[p]): int(self._ids[g]) for p, g in pairs}

    def _match(self, pred: SceneGraph) -> tuple[np.ndarray, list[tuple[int, int]]]:
        """The predicted ids, and the matched (predicted position, GT position) pairs."""
        ids, labels, centers, sizes = _node_arrays(pred, self._label_code)
        if not len(ids) or not len(self._ids):
            return ids, []
        pi, gi = np.nonzero(labels[:, None] == self._labels[None, :])
        if not len(pi):
            return ids, []
        offset = centers[pi] - self._centers[gi]
        dist = np.linalg.norm(offset, axis=1)
        if self.rule.rule == 'center':
            ok = np.all(np.abs(offset) <= self._half[gi] + self.rule.margin, axis=1)
            order_key = (dist,)
        else:
            half_p = np.maximum(sizes[pi], 0.01) / 2
            inter = np.prod(np.clip(np.minimum(centers[pi] + half_p, self._centers[gi] + self._half[gi])
                                    - np.maximum(centers[pi] - half_p, self._centers[gi] - self._half[gi]),
                                    0.0, None), axis=1)
            overlap = inter / np.prod(2 * half_p, axis=1)
            ok = overlap >= self.rule.min_overlap - 1e-12
            order_key = (dist, -overlap)
        pi, gi = pi[ok], gi[ok]
        order = np.lexsort((gi, pi) + tuple(k[ok] for k in order_key))
        used_p, used_g = set(), set()
        pairs = []
        for p, g in zip(pi[order].tolist(), gi[order].tolist()):
            if p not in used_p and g not in used_g:
                used_p.add(p)
                used_g.add(g)
                pairs.append((p, g))
        return ids, pairs

    def _true_edges(self, pred: SceneGraph, matches: dict[int, int]) -> int:
        """How many predicted edges join two matched nodes, in the ground truth's direction and predicate."""
        ids = np.fromiter(matches.keys(), np.int64, len(matches))
        gpos = np.fromiter(matches.values(), np.int64, len(matches))
        order = np.argsort(ids)
        ids, gpos = ids[order], gpos[order]
        ends = np.array(list(pred.edges), np.int64).reshape(-1, 2)
        gs, go = _lookup(ids, gpos, ends[:, 0]), _lookup(ids, gpos, ends[:, 1])
        both = np.flatnonzero((gs >= 0) & (go >= 0))
        if not len(both):
            return 0
        relations = list(pred.edges.values())
        codes = np.fromiter((self._pred_code.get(relations[i].predicate, -1) for i in both.tolist()),
                            np.int64, len(both))
        known = codes >= 0
        keys = self._edge_key(gs[both][known], go[both][known], codes[known])
        if not len(keys):
            return 0
        return int(np.count_nonzero(_lookup(self._edge_keys, self._edge_keys, keys) >= 0))

    def evaluate(self, pred: SceneGraph) -> GraphMetrics:
        """P, R, F1 of the predicted graph's nodes and edges against this ground truth."""
        pred_ids, pairs = self._match(pred)
        matches = {int(pred_ids[p]): g for p, g in pairs}  # predicted id -> GT position
        tp_edge = self._true_edges(pred, matches) if matches and len(self._edge_keys) and pred.edges else 0
        n_pred_node, n_pred_edge = len(pred.nodes), len(pred.edges)
        pn, rn, fn = _prf(len(pairs), n_pred_node, self.num_nodes)
        pe, re_, fe = _prf(tp_edge, n_pred_edge, self.num_edges)
        return GraphMetrics(pn, rn, fn, pe, re_, fe, len(pairs), n_pred_node, self.num_nodes,
                            tp_edge, n_pred_edge, self.num_edges,
                            node_matches={p: int(self._ids[g]) for p, g in matches.items()})


def _lookup(sorted_keys: np.ndarray, values: np.ndarray, query: np.ndarray) -> np.ndarray:
    """values[i] where sorted_keys[i] == query, else -1 (vectorised dictionary lookup)."""
    pos = np.minimum(np.searchsorted(sorted_keys, query), len(sorted_keys) - 1)
    return np.where(sorted_keys[pos] == query, values[pos], -1)


def evaluate(pred: SceneGraph, gt: SceneGraph, rule: MatchRule | None = None) -> GraphMetrics:
    """P, R, F1 of nodes and edges of ``pred`` against ``gt`` (build a GroundTruthIndex to repeat it)."""
    return GroundTruthIndex(gt, rule).evaluate(pred)


def similarity(m: GraphMetrics, *, lambda_node: float = LAMBDA_NODE, lambda_p: float = LAMBDA_P) -> float:
    """Eq. 2: Sim = λ_node (R_node + λ_p P_node) + R_edge + λ_p P_edge."""
    return lambda_node * (m.r_node + lambda_p * m.p_node) + m.r_edge + lambda_p * m.p_edge


def diversity(graph: SceneGraph) -> int:
    """Eq. 3: Div = the number of viewpoints that observed each object, summed over the graph's objects."""
    return sum(len(n.viewpoints) for n in graph.nodes.values())


def score(m: GraphMetrics, graph: SceneGraph, t: int, *, lambda_d: float = LAMBDA_D, rho: float = RHO,
          lambda_node: float = LAMBDA_NODE, lambda_p: float = LAMBDA_P) -> float:
    """Eq. 4: p_t = Sim + λ_d Div − ρ t (``m`` are the metrics of ``graph`` at step ``t``)."""
    return similarity(m, lambda_node=lambda_node, lambda_p=lambda_p) + lambda_d * diversity(graph) - rho * t


def reward(p_t: float, p_prev: float) -> float:
    """The reward of step t: r_t = p_t − p_{t−1}."""
    return p_t - p_prev


# tables ---------------------------------------------------------------------------------------------
TABLE_COLUMNS: tuple[str, ...] = ('NoS', 'P_node', 'R_node', 'F1_node', 'P_edge', 'R_edge', 'F1_edge')
_METRIC_OF = {'P_node': 'p_node', 'R_node': 'r_node', 'F1_node': 'f1_node',
              'P_edge': 'p_edge', 'R_edge': 'r_edge', 'F1_edge': 'f1_edge'}


@dataclass(frozen=True)
class EpisodeResult:
    """The outcome of one episode: its number of steps and the metrics of its final graph."""

    method: str
    steps: int
    metrics: GraphMetrics
    scene: str = ''


def average(results: Sequence[EpisodeResult]) -> dict[str, float]:
    """Mean over episodes of each table column (mean of per-episode values, F1 included)."""
    if not results:
        raise MetricsError('no episodes to average')
    out = {'NoS': float(np.mean([r.steps for r in results]))}
    for col, attr in _METRIC_OF.items():
        out[col] = float(np.mean([getattr(r.metrics, attr) for r in results]))
    return out


class ResultsTable:
    """Episodes of several methods, summarised as the paper's table (NoS, P/R/F1 node, P/R/F1 edge)."""

    def __init__(self, results: Iterable[EpisodeResult] = ()):
        self.results: list[EpisodeResult] = list(results)

    def add(self, method: str, steps: int, metrics: GraphMetrics, scene: str = '') -> None:
        """Add the result of one episode of ``method``."""
        self.results.append(EpisodeResult(method, int(steps), metrics, scene))

    def methods(self) -> list[str]:
        """Methods in the order they were first added."""
        return list(dict.fromkeys(r.method for r in self.results))

    def summary(self) -> dict[str, dict[str, float]]:
        """Per method: the mean of each table column over its episodes, and its number of episodes."""
        return {m: {**average([r for r in self.results if r.method == m]),
                    'episodes': sum(r.method == m for r in self.results)} for m in self.methods()}

    def to_text(self, title: str = '') -> str:
        """The summary as a fixed-width text table, one row per method, under ``title`` when given."""
        width = max([len(m) for m in self.methods()] + [6])
        head = f'{"method":<{width}}  ' + ' '.join(f'{c:>8}' for c in TABLE_COLUMNS) + '  episodes'
        lines = [title] if title else []
        lines += [head, '-' * len(head)]
        for method, row in self.summary().items():
            cells = [f'{row["NoS"]:8.3f}'] + [f'{row[c]:8.3f}' for c in TABLE_COLUMNS[1:]]
            lines.append(f'{method:<{width}}  ' + ' '.join(cells) + f'  {row["episodes"]:8d}')
        return '\n'.join(lines)

    def to_csv(self, path: str | Path | None = None) -> str:
        """The summary as CSV (method, episodes, NoS, ...); also written to ``path`` when given."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator='\n')
        writer.writerow(['method', 'episodes', *TABLE_COLUMNS])
        for method, row in self.summary().items():
            writer.writerow([method, row['episodes'], *(f'{row[c]:.6f}' for c in TABLE_COLUMNS)])
        text = buf.getvalue()
        if path is not None:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            Path(path).write_text(text)
        return text

    def intervals(self, method: str, *, draws: int = 2000, level: float = 0.95,
                  seed: int = 0) -> dict[str, tuple[float, float]]:
        """A percentile bootstrap interval of each column's mean for ``method``.

        Scenes are resampled, not episodes: the starts of one scene share its layout and objects, so
        resampling episodes alone would make the intervals too narrow.
        """
        return _scene_bootstrap(self._by_scene(method), draws, level, seed)

    def difference(self, method: str, versus: str, *, draws: int = 2000, level: float = 0.95,
                   seed: int = 0) -> dict[str, tuple[float, float, float]]:
        """``method`` − ``versus`` per column, paired episode by episode (the k-th episode of a scene of each
        from the same start, as ``evaluate`` adds them): (mean, low, high), scenes resampled."""
        a, b = self._by_scene(method), self._by_scene(versus)
        if [len(x) for x in a.values()] != [len(b.get(s, ())) for s in a]:
            raise MetricsError(f'{method} and {versus} do not have the same episodes per scene: not paired')
        paired = {s: a[s] - b[s] for s in a}
        mean = np.concatenate(list(paired.values())).mean(axis=0)
        ci = _scene_bootstrap(paired, draws, level, seed)
        return {c: (float(mean[i]), *ci[c]) for i, c in enumerate(TABLE_COLUMNS)}

    def _by_scene(self, method: str) -> dict[str, np.ndarray]:
        rows: dict[str, list] = {}
        for r in self.results:
            if r.method == method:
                rows.setdefault(r.scene, []).append([r.steps] + [getattr(r.metrics, a) for a in _METRIC_OF.values()])
        if not rows:
            raise MetricsError(f'no episodes of {method!r}')
        return {s: np.asarray(v, np.float64) for s, v in rows.items()}

    def intervals_text(self, title: str = '', *, draws: int = 2000, versus: str | None = None) -> str:
        """The table's means with their 95 % intervals ('mean ±half-width'); with ``versus``, each other
        method's paired difference from it and its interval (a difference whose interval holds 0 is noise)."""
        width = max([len(m) for m in self.methods()] + [6]) + (len(versus) + 3 if versus else 0)
        head = f'{"method":<{width}}  ' + ' '.join(f'{c:>14}' for c in TABLE_COLUMNS)
        lines = [title] if title else []
        lines += [head, '-' * len(head)]
        for method, row in self.summary().items():
            ci = self.intervals(method, draws=draws)
            lines.append(f'{method:<{width}}  ' + ' '.join(_pm(row[c], *ci[c]) for c in TABLE_COLUMNS))
        if versus:
            for method in self.methods():
                if method in (versus, 'traverse'):
                    continue
                label = f'{method + " - " + versus:<{width}}  '
                try:
                    d = self.difference(method, versus, draws=draws)
                except MetricsError:
                    lines.append(label + 'not paired (other episodes)')
                    continue
                lines.append(label + ' '.join(_pm(*d[c]) for c in TABLE_COLUMNS))
        return '\n'.join(lines)


def _pm(mean: float, low: float, high: float) -> str:
    """'0.864 ±0.012' (the larger side of an asymmetric interval), 14 wide."""
    half = max(mean - low, high - mean)
    digits = 1 if abs(mean) >= 10 else 3
    return f'{mean:>7.{digits}f} ±{half:<5.{digits}f}'.rjust(14)


def _scene_bootstrap(by_scene: dict[str, np.ndarray], draws: int, level: float,
                     seed: int) -> dict[str, tuple[float, float]]:
    """Percentile intervals of the column means over episodes, scenes drawn with replacement."""
    sums = np.stack([v.sum(axis=0) for v in by_scene.values()])
    counts = np.array([len(v) for v in by_scene.values()], np.float64)
    pick = np.random.default_rng(seed).integers(0, len(counts), size=(draws, len(counts)))
    means = sums[pick].sum(axis=1) / counts[pick].sum(axis=1)[:, None]
    low, high = np.percentile(means, [50 * (1 - level), 50 * (1 + level)], axis=0)
    return {c: (float(low[i]), float(high[i])) for i, c in enumerate(TABLE_COLUMNS)}
