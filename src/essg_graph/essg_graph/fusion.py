"""Global scene graph fusion (paper, section 4): each local scene graph merged into the global one.

One step, ``GlobalGraphFusion.fuse(local, step)``:

1. every local object is aligned with at most one global node by its points: the fraction of
   the object's points inside the node's 3D box (grown by ``box_margin``); pairs above
   ``alignment_threshold`` are matched one-to-one, best first, so an object takes the node
   that holds most of it and a node goes to the object it holds best (the paper's
   bidirectional rule; docs/fusion.md has the details and the ``symmetric`` refinement);
2. an aligned object votes into its node's class score distribution (detector score x
   number of points) and adds its points to the node's bounded, voxel-downsampled point
   set, from which the node's robust box is recomputed: UPDATE, or REPLACE when the vote
   changes the node's label; an object that aligns with nothing becomes a new node: ADD;
3. optionally, a node that now (nearly) contains another node of the same label that was
   never seen in the same frame absorbs it (REMOVE of the absorbed node);
4. every local edge maps through the alignment to a pair of global nodes and votes into that
   pair's predicate score distribution: ADD, UPDATE (same predicate), REPLACE (argmax changed).

Everything is deterministic: the same local graphs in the same order give the same graph.
No ROS here; the global_graph node, training and replay all run this module.
"""
from __future__ import annotations

import bisect
import itertools
import math
import operator
from collections.abc import Iterable
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from essg_common.config import Config, param
from essg_common.errors import ConfigError
from essg_graph.box_index import BoxIndex
from essg_graph.errors import EssgGraphError
from essg_graph.labels import CLASS_INDEX, PREDICATE_INDEX
from essg_graph.node_verifier import NodeVerifier, NodeVerifierError, load_verifier, node_features
from essg_graph.scene_graph import Box3D, DepthView, LocalSceneGraph, ObjectNode, Relation, SceneGraph


class FusionError(EssgGraphError, ValueError):
    """A local scene graph cannot be fused (unknown predicate, bad points, bad scores); nothing changed.

    A node of an unknown label does not raise: it is left out alone (``FusionStep.skipped``).
    """


class Op(IntEnum):
    """Operations on nodes and edges; the values are those of essg_interfaces NodeOperation/EdgeOperation."""

    ADD = 0
    UPDATE = 1
    REPLACE = 2
    REMOVE = 3


class FusionConfigError(FusionError, ConfigError):
    """A fusion parameter out of its range or choice set."""


@dataclass
class FusionParams(Config):
    """Parameters of the fusion; every field is also a ROS parameter ``fusion.<name>`` of global_graph."""

    error_type = FusionConfigError

    alignment_threshold: float = param(
        0.3, 'an object aligns with a node when at least this fraction of its points lies inside '
        "the node's box grown by box_margin (symmetric mode: or this fraction of the node's points "
        "inside the object's box)", low=0.0, low_exclusive=True, high=1.0)
    alignment: str = param(
        'symmetric', "'paper': rank and threshold by the object-in-node fraction only; 'symmetric': "
        'also measure the node-in-object fraction, rank by the product of both and require both '
        'to reach min_reverse_fraction (keeps a small object from aligning with a large node '
        'that merely contains it)', choices=('paper', 'symmetric'))
    min_reverse_fraction: float = param(
        0.05, 'symmetric mode: the smaller of the two fractions must reach this', low=0.0, high=1.0)
    box_margin: float = param(0.05, 'metres added on every side of boxes when counting points inside', low=0.0)
    voxel_size: float = param(0.03, 'metres; edge of the voxels of the per-node point set (one point per voxel)',
                              low=0.0, low_exclusive=True)
    max_points_per_node: int = param(
        2000, 'bound on the point set of a node; beyond it the node voxel grows by 1.5x until it fits', low=1)
    max_points_per_object: int = param(
        300, "a local object with more points is subsampled (every k-th point) before it joins a node's "
        'point set; 0 = use all points. The vote always counts all points', low=0)
    alignment_points: int = param(
        256, 'point fractions are measured on at most this many points of an object or node (every '
        'k-th point; 256 points: +-3 % on a fraction); 0 = all points', low=0)
    min_points_new_node: int = param(
        10, 'an unaligned local object with fewer points is dropped instead of becoming a new node', low=1)
    box_percentile: float = param(
        1.0, "percent of a node's points cut at each end of each axis for its robust box (0 = min/max); < 50",
        low=0.0, high=50.0)
    edge_vote: str = param(
        'score', "what a local edge adds to its predicate distribution: 'score' (the predictor's "
        "score) or 'unit' (1 per observation)", choices=('score', 'unit'))
    merge_containment: float = param(
        0.8, 'a node absorbs another node of the same label when this fraction of either one\'s '
        'points lies inside the other\'s box and they were never observed in the same frame; 0 = never',
        low=0.0, high=1.0)
    merge_co_observed: float = param(
        0.8, 'nodes of the same label that were observed in the same frame are merged too when this '
        "fraction of either one's points lies inside the other's box (a learned detector splits one "
        'object into fragments that are seen together; chosen on validation); 0 = never', low=0.0, high=1.0)
    merge_label_overlap: float = param(
        0.3, 'the merge rules take two nodes of different labels as the same object too when their class '
        'distributions overlap this much (sum over classes of the smaller normalised score: a cabinet door the '
        'detector half calls a drawer); 0 = same label only; 0.3 chosen on validation', low=0.0, high=1.0)
    index_cell: float = param(1.0, 'metres; cell edge of the spatial index over node boxes', low=0.0,
                              low_exclusive=True)
    validate_labels: bool = param(
        True, 'check labels and predicates against essg_graph.labels: a node of an unknown label is left out '
        '(with its edges), an edge of an unknown predicate rejects the local graph')
    existence_confirm: float = param(
        0.7, "a node is published once its existence evidence reaches this (each aligned detection adds "
        "existence_hit x its score; 0.7 with the defaults: one RelCls detection, one learned detection of "
        "score >= 0.7 or several weaker ones; chosen on validation, docs/fusion.md)", low=0.0,
        low_exclusive=True)
    existence_hit: float = param(
        1.0, 'existence evidence an aligned detection adds, times its score', low=0.0, low_exclusive=True)
    existence_miss: float = param(
        0.5, "existence evidence removed by a frame in which the node is in view, not occluded (the frame's "
        'depth view) and large enough, and yet not detected; 0 = no negative evidence', low=0.0)
    label_confirm: float = param(
        0.0, "a confirmed node is published only while its label's share of its class scores is at least this "
        '(a node the detector keeps calling different things is withheld); 0 = always', low=0.0, high=1.0)
    node_verifier: str = param(
        '', "a confirmed node is published only while the node verifier (essg_graph.node_verifier, a model of its "
        "detections, votes, size and label fitted for one detector) gives it at least verifier_threshold: '' = "
        "none, a name = the shipped node_verifier_<name>.npz (segments: the segment detector's), or a file")
    verifier_threshold: float = param(
        0.3, "the smallest verifier probability of a published node (with node_verifier; 0.3: the best SGGen "
        "F1 of the policies on held-out validation floorplans with the detector v3 and the run-length feature, "
        "docs/fusion.md; 0.5 for far fewer false nodes at some recall)", low=0.0, high=1.0)
    existence_remove: float = param(
        -1.0, 'a node whose evidence falls to this is removed (REMOVE on the wire when it was published)',
        high=0.0)
    existence_max: float = param(
        4.0, 'cap on the accumulated evidence, so that a node detected for long can still be removed once '
        'it keeps being missed', low=0.0, low_exclusive=True)
    visibility_min_pixels: int = param(
        100, 'a node counts as missed only when its visible, unoccluded part covers at least this many '
        'pixels of the frame', low=1)
    visibility_min_fraction: float = param(
        0.5, '... and at least this fraction of its (sampled) points lie in the image, in front of the '
        'camera and unoccluded', low=0.0, high=1.0, low_exclusive=True)
    visibility_tolerance: float = param(
        0.08, "metres (plus 3 % of the depth): a point is occluded only when the view's depth at its pixel "
        'is nearer than its own by more than this', low=0.0)
    visibility_detected_tolerance: float = param(
        0.02, "metres: a point is also occluded where an object detected in the same frame lies nearer than "
        'it by more than this (a pan hides the burner under it, within visibility_tolerance)', low=0.0)
    visibility_max_depth: float = param(
        6.0, 'metres: points farther from the camera are not expected to be detected', low=0.0,
        low_exclusive=True)

    def check(self) -> None:
        """box_percentile stays below 50 (both ends cut); existence_remove < existence_confirm <= existence_max."""
        if self.box_percentile >= 50.0:
            raise FusionConfigError(f'parameter box_percentile={self.box_percentile!r} must be < 50')
        if not self.existence_remove < self.existence_confirm <= self.existence_max:
            raise FusionConfigError(f'existence_remove={self.existence_remove} < existence_confirm='
                                    f'{self.existence_confirm} <= existence_max={self.existence_max} must hold')


@dataclass(frozen=True)
class NodeOp:
    """One node operation of a step: the node before (None for ADD) and after (None for REMOVE)."""

    op: Op
    node_id: int
    before: ObjectNode | None
    after: ObjectNode | None

    @property
    def node(self) -> ObjectNode:
        """The node after the operation (before it, for REMOVE)."""
        return self.after if self.after is not None else self.before

    @property
    def previous_label(self) -> str:
        """The label a REPLACE replaced ('' for every other operation)."""
        return self.before.label if self.op == Op.REPLACE and self.before is not None else ''


@dataclass(frozen=True)
class EdgeOp:
    """One edge operation of a step, keyed by the (subject, object) node ids after the step."""

    op: Op
    key: tuple[int, int]
    before: Relation | None
    after: Relation | None

    @property
    def relation(self) -> Relation:
        """The edge after the operation (before it, for REMOVE)."""
        return self.after if self.after is not None else self.before

    @property
    def previous_predicate(self) -> str:
        """The predicate a REPLACE replaced ('' for every other operation)."""
        return self.before.predicate if self.op == Op.REPLACE and self.before is not None else ''


@dataclass
class FusionStep:
    """What one ``fuse`` call did: the operations, and where each local object went."""

    episode: int
    step: int
    node_ops: list[NodeOp] = field(default_factory=list)
    edge_ops: list[EdgeOp] = field(default_factory=list)
    alignment: dict[int, int] = field(default_factory=dict)  # local node id -> global node id
    skipped: dict[int, str] = field(default_factory=dict)    # local node id -> why it was dropped

    def count(self, op: Op, edges: bool = False) -> int:
        """How many node (or, with ``edges``, edge) operations of kind ``op`` the step made."""
        return sum(1 for o in (self.edge_ops if edges else self.node_ops) if o.op == op)

    def summary(self) -> str:
        """One log line: the counts of every operation on nodes and edges, and the skipped objects."""
        n = ' '.join(f'{o.name.lower()}={self.count(o)}' for o in Op)
        e = ' '.join(f'{o.name.lower()}={self.count(o, True)}' for o in Op)
        return f'step {self.step}: nodes {n}; edges {e}; skipped {len(self.skipped)}'


# ---------------------------------------------------------------------------------------------
# Point sets are (3, N) arrays (x, y, z rows): numpy compares and reduces contiguous rows much
# faster than the 3 columns of an (N, 3) array. The work of a step is batched over all objects
# of the frame (one call for all fractions, one for all voxel keys): with ~20 objects, numpy's
# per-call cost, not the number of points, is what a step pays.
_KEY_BITS = 17                                 # per axis: +-65536 voxels (+-1.9 km at 3 cm)
_KEY_OFFSET = float(1 << (_KEY_BITS - 1))
_AXIS_MASK = (1 << _KEY_BITS) - 1
_VOXEL_BITS = 3 * _KEY_BITS                    # the object's index in the frame goes above
_VOXEL_MASK = (1 << _VOXEL_BITS) - 1
_MAX_OBJECTS = (1 << (63 - _VOXEL_BITS)) - 1   # 4095 objects per frame
_BOX_SAMPLE_BITS = 8
_BOX_SAMPLE = 1 << _BOX_SAMPLE_BITS            # robust boxes are computed on this many points per set
_BOX_RANKS = np.arange(_BOX_SAMPLE)
_VISIBILITY_SAMPLES = 48                       # points per node tested against a frame's depth view
_NEAR = 0.1                                    # m: points nearer to the camera than this are not tested
_NO_POINTS = np.zeros((0, 3))
_NO_POINTS.flags.writeable = False


def _columns(point_sets: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(N_i, 3) point sets as the columns of one C-contiguous (3, sum N_i) array, and the (K + 1,) starts."""
    starts = np.array(list(itertools.accumulate(map(len, point_sets), initial=0)), np.int64)
    out = np.empty((3, int(starts[-1])))
    np.concatenate([s.T for s in point_sets], axis=1, out=out)
    return out, starts


def _voxel_keys(points: np.ndarray, inv_voxel) -> np.ndarray:
    """One int64 per point of a (3, N) array naming its voxel (``inv_voxel``: 1 / size, scalar or (N,)).

    The offset makes every index positive, so truncation is floor; coordinates beyond the
    range wrap around (a harmless key collision, never an error).
    """
    scaled = points * inv_voxel
    scaled += _KEY_OFFSET
    idx = scaled.astype(np.int64)
    idx &= _AXIS_MASK
    return (idx[0] << (2 * _KEY_BITS)) | (idx[1] << _KEY_BITS) | idx[2]


def _overlap(a: dict[str, float], b: dict[str, float]) -> float:
    """Overlap of two class-score distributions, each normalised: the sum of the smaller share per class."""
    ta, tb = sum(a.values()), sum(b.values())
    if ta <= 0 or tb <= 0:
        return 0.0
    return sum(min(v / ta, b[k] / tb) for k, v in a.items() if k in b)


class _PointStore:
    """The bounded, voxel-downsampled point set of one global node (first point per voxel kept)."""

    __slots__ = ('keys', 'points', 'voxel')

    def __init__(self, voxel: float):
        self.points = np.zeros((3, 0))
        self.keys = np.zeros(0, np.int64)  # sorted; the columns of points are in the same order
        self.voxel = voxel

    def add_points(self, points: np.ndarray, max_points: int) -> bool:
        return _merge_points([self], _voxel_keys(points, 1.0 / self.voxel), points, max_points)[0]

    def bound(self, max_points: int) -> None:
        """Coarsen the voxel by 1.5x until at most ``max_points`` points remain."""
        while self.points.shape[1] > max_points:
            self.voxel *= 1.5
            self.keys, first = _unique_first(_voxel_keys(self.points, 1.0 / self.voxel))
            self.points = np.take(self.points, first, axis=1)


def _merge_points(stores: list[_PointStore], keys: np.ndarray, source: np.ndarray, max_points: int,
                  index: np.ndarray | None = None) -> list[bool]:
    """Add points to several stores at once; per store, whether any of its points was new.

    ``keys``: int64 voxel keys (each at its store's voxel) with the store's index in ``stores``
    above _VOXEL_BITS, in any order, repeats allowed; the point of ``keys[j]`` is ``source[:, j]``
    (``source[:, index[j]]`` with an ascending ``index``). A store keeps its own point of a voxel
    it has already, else a new voxel takes its first point in ``keys``. Each store's keys are
    sorted and its index is above them, so the stores' keys laid end to end are one sorted run:
    one stable argsort of them and the new keys (timsort sorts the new ones and merges the run in
    linear time) puts each voxel's points together, the store's own first, then the new ones in
    order, and each store gathers its merged columns with one np.take.
    """
    sizes = np.fromiter((len(s.keys) for s in stores), np.int64, len(stores))
    m = int(sizes.sum())
    if not m + len(keys):
        return [False] * len(stores)
    old_keys = np.concatenate([s.keys for s in stores])
    old_keys |= np.repeat(np.arange(len(stores), dtype=np.int64) << _VOXEL_BITS, sizes)
    both = np.concatenate([old_keys, keys])
    order = np.argsort(both, kind='stable')
    ordered = both[order]
    first = np.empty(len(ordered), bool)
    first[0] = True
    np.not_equal(ordered[1:], ordered[:-1], out=first[1:])
    merged_keys, columns = ordered[first], order[first]
    if index is not None:   # the merged columns in ``points`` below: a store's own column, or the new point's
        columns = np.concatenate([np.arange(m), index + m])[columns]
    points = np.concatenate([*(s.points for s in stores), source], axis=1)
    total = np.bincount(merged_keys >> _VOXEL_BITS, minlength=len(stores))
    ends, out = np.cumsum(total).tolist(), (total > sizes).tolist()
    total = total.tolist()
    for i, store in enumerate(stores):
        if out[i]:
            a, b = ends[i] - total[i], ends[i]
            store.keys, store.points = merged_keys[a:b] & _VOXEL_MASK, np.take(points, columns[a:b], axis=1)
            if b - a > max_points:
                store.bound(max_points)
    return out


def _unique_first(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(keys, return_index=True)`` (sorted unique keys, the index of each one's first occurrence)
    without its stable sort: an unstable argsort, then the smallest index in each run of equal keys."""
    if not len(keys):
        return keys, np.zeros(0, np.intp)
    order = np.argsort(keys)
    ordered = keys[order]
    starts = np.flatnonzero(np.concatenate(([True], ordered[1:] != ordered[:-1])))
    return ordered[starts], np.minimum.reduceat(order, starts)


def _starts(counts: np.ndarray) -> np.ndarray:
    """Where each of the sets of ``counts`` (int64 sizes) begins when they are laid end to end."""
    starts = np.zeros(len(counts), np.int64)
    np.cumsum(counts[:-1], out=starts[1:])
    return starts


def _stride(n: int, limit: int) -> int:
    """The step of an every-k-th subsample leaving at most ``limit`` of ``n`` items (0: all)."""
    return math.ceil(n / limit) if limit and n > limit else 1


def _nearest_depth(shape: tuple[int, int], row: np.ndarray, col: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The nearest depth ``z`` of points in each (row, col) of an image of ``shape`` (row -1: none; inf where
    no point falls)."""
    nearest = np.full(shape, np.inf, np.float64)
    hit = row >= 0
    np.minimum.at(nearest, (row[hit], col[hit]), z[hit])
    return nearest


def _sample(points: np.ndarray, limit: int) -> np.ndarray:
    """Every k-th column of a (3, N) array so that at most ``limit`` remain (0: all)."""
    return points[:, ::_stride(points.shape[1], limit)]


def _robust_bounds_many(point_sets: list[np.ndarray], percentile: float) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) robust min and max corners of K non-empty (3, n_i) point sets, in one pass."""
    counts = np.fromiter((s.shape[1] for s in point_sets), np.int64, len(point_sets))
    points = np.concatenate(point_sets, axis=1) if len(point_sets) > 1 else point_sets[0]
    return _robust_bounds(points, _starts(counts), counts, percentile)


def _robust_bounds(points: np.ndarray, starts: np.ndarray, counts: np.ndarray,
                   percentile: float) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) robust min and max corners of the K non-empty sets ``points[:, starts[i]:starts[i] + counts[i]]``.

    Each set is resampled to _BOX_SAMPLE evenly spaced points (repeating points of smaller
    sets), so one np.partition finds the same k-th smallest / largest in every row.
    """
    n = _BOX_SAMPLE
    k = int(percentile / 100.0 * (n - 1))
    if k <= 0:  # exact extremes: no resampling
        return np.minimum.reduceat(points, starts, axis=1).T, np.maximum.reduceat(points, starts, axis=1).T
    idx = starts[:, None] + (_BOX_RANKS[None, :] * counts[:, None] >> _BOX_SAMPLE_BITS)   # // n: n = 2 ** bits
    sample = np.take(points, idx, axis=1)  # (3, K, n); np.take: a third of the time of points[:, idx]
    # a whole sort in place: numpy's SIMD sort of these short rows takes half the time of two partitions
    # (one kth each), which took half the time of one partition with both kths
    sample.sort(axis=2)
    return sample[:, :, k].T.copy(), sample[:, :, n - 1 - k].T.copy()


def _fraction_inside(points: np.ndarray, lo, hi) -> float:
    """Fraction of the (3, N) points inside the box lo..hi (sequences of 3 floats)."""
    x, y, z = points
    inside = x >= lo[0]
    inside &= x <= hi[0]
    inside &= y >= lo[1]
    inside &= y <= hi[1]
    inside &= z >= lo[2]
    inside &= z <= hi[2]
    return np.count_nonzero(inside) / max(points.shape[1], 1)


def _fractions(point_sets: list[np.ndarray], lo: np.ndarray, hi: np.ndarray,
               counts: np.ndarray | None = None) -> np.ndarray:
    """(P,) fraction of point set i (a non-empty (3, n_i) array) inside box lo[i]..hi[i], in one pass
    (``counts``: the sets' sizes, when the caller knows them)."""
    if counts is None:
        counts = np.fromiter((s.shape[1] for s in point_sets), np.int64, len(point_sets))
    points = np.concatenate(point_sets, axis=1)
    # the corners repeated as (3, n) rows (not an (n, 3) array's transpose: contiguous rows compare 4x faster)
    inside = points >= np.repeat(lo.T, counts, axis=1)
    inside &= points <= np.repeat(hi.T, counts, axis=1)
    inside = inside.all(axis=0)
    return np.add.reduceat(inside, _starts(counts), dtype=np.int64) / counts


def _argmax_label(scores: dict[str, float], keep: str = '') -> str:
    """The label with the highest score; ``keep`` wins ties (no flip-flop), then the alphabet."""
    best = max(scores.values())
    if keep in scores and scores[keep] >= best:
        return keep
    return min(k for k, v in scores.items() if v >= best)


def _copy_node(node: ObjectNode) -> ObjectNode:
    """A copy of the node that shares nothing mutable with it (the box is frozen)."""
    state = node.__dict__.copy()   # without the dataclass __init__: a third of the time
    state['class_scores'] = dict(node.class_scores) or {node.label: float(node.score)}
    state['viewpoints'], state['observed_steps'] = set(node.viewpoints), list(node.observed_steps)
    copy = object.__new__(ObjectNode)
    copy.__dict__ = state
    return copy


@dataclass
class _Frame:
    """The objects of one local graph that have points, as flat arrays (object k: columns starts[k]:starts[k+1])."""

    ids: list[int]            # local node ids, ascending
    labels: list[str]
    scores: list[float]       # the detector's confidence of each object (its existence evidence)
    counts: list[int]         # points the local graph gave per object
    votes: list[dict[str, float]]
    points: np.ndarray        # (3, S): <= max_points_per_object per object, what joins a node's point set
    starts: np.ndarray        # (K + 1,)
    probe: np.ndarray         # (3, Q): <= alignment_points per object, what fractions are measured on
    probe_starts: np.ndarray  # (K + 1,)
    box_lo: np.ndarray        # (K, 3): robust box of each object's probe, grown by the margin
    box_hi: np.ndarray


class GlobalGraphFusion:
    """The global scene graph of one episode, grown by ``fuse`` one local scene graph at a time."""

    def __init__(self, params: FusionParams | None = None):
        self.params = params or FusionParams()
        self.params.validate()
        self.verifier: NodeVerifier | None = None
        if self.params.node_verifier:
            try:
                self.verifier = load_verifier(self.params.node_verifier)
            except NodeVerifierError as exc:
                raise FusionConfigError(f'parameter node_verifier={self.params.node_verifier!r}: {exc}') from None
        self.reset()

    # state ------------------------------------------------------------------------------------
    def reset(self, scene: str = '', episode: int = 0) -> None:
        """Forget everything: an empty graph, node ids start again at 1."""
        self._graph = SceneGraph(scene=scene, episode=episode, step=0)      # every node, confirmed or not
        self._public = SceneGraph(scene=scene, episode=episode, step=0)     # what is published: confirmed
        self._evidence: dict[int, float] = {}                               # node id -> existence evidence
        self._confirmed: set[int] = set()
        self._stores: dict[int, _PointStore] = {}
        self._edge_votes: dict[tuple[int, int], dict[str, float]] = {}
        self._index = BoxIndex(self.params.index_cell)
        self._next_id = 1
        self.steps_fused = 0

    @property
    def graph(self) -> SceneGraph:
        """The live global graph: its confirmed nodes and their edges (do not modify it; ``snapshot()`` copies)."""
        return self._public

    @property
    def candidates(self) -> SceneGraph:
        """Every node the fusion holds, confirmed or not yet (do not modify it)."""
        return self._graph

    def existence(self, node_id: int) -> float:
        """The existence evidence of a node (confirmed at ``existence_confirm``, removed at ``existence_remove``)."""
        return self._evidence[node_id]

    def verifier_features(self, node_ids: list[int]) -> np.ndarray:
        """The node verifier's features (node_features) of candidate nodes, one row each."""
        rows = [node_features(self._graph.nodes[n], self._evidence[n], self._stores[n].points.shape[1],
                              *self._containment(n), frames=self.steps_fused) for n in node_ids]
        return np.asarray(rows, float).reshape(len(node_ids), -1)

    def _containment(self, node_id: int) -> tuple[float, float]:
        """The largest share of the node's box inside another confirmed node's box: any, and of a similar label."""
        nodes = self._graph.nodes
        node = nodes[node_id]
        lo, hi = node.box.min, node.box.max
        volume = max(float(np.prod(hi - lo)), 1e-9)
        inside_any = inside_similar = 0.0
        for other in self._index.query(lo, hi):
            if other == node_id or other not in self._confirmed:
                continue
            cand = nodes[other]
            share = float(np.prod(np.clip(np.minimum(hi, cand.box.max) - np.maximum(lo, cand.box.min), 0.0, None)))
            share /= volume
            inside_any = max(inside_any, share)
            if share > inside_similar and self._may_be_one_object(node, cand):
                inside_similar = share
        return inside_any, inside_similar

    def _verified(self, node_ids: list[int]) -> set[int]:
        """Those of ``node_ids`` the verifier lets through (all without a verifier)."""
        if self.verifier is None or not node_ids:
            return set(node_ids)
        p = self.verifier.probabilities(self.verifier_features(node_ids),
                                        [self._graph.nodes[n].label for n in node_ids])
        return {n for n, q in zip(node_ids, p.tolist()) if q >= self.params.verifier_threshold}

    def snapshot(self) -> SceneGraph:
        """A deep copy of the global graph (the published one)."""
        g = self._public
        return SceneGraph(nodes={i: _copy_node(n) for i, n in g.nodes.items()}, edges=dict(g.edges),
                          scene=g.scene, episode=g.episode, step=g.step)

    def node_points(self, node_id: int) -> np.ndarray:
        """The (M, 3) stored point set of a global node (a copy)."""
        return self._stores[node_id].points.T.copy()

    def predicate_scores(self, subject: int, obj: int) -> dict[str, float]:
        """The accumulated predicate score distribution of the edge subject -> obj (a copy)."""
        return dict(self._edge_votes.get((subject, obj), {}))

    # one step ---------------------------------------------------------------------------------
    def fuse(self, local: LocalSceneGraph, step: int | None = None) -> FusionStep:
        """Merge one local scene graph; return its operations. Raises FusionError before changing anything."""
        step = int(local.graph.step if step is None else step)
        frame, skipped = self._prepare(local)
        self._node_before: dict[int, ObjectNode | None] = {}
        self._edge_before: dict[tuple[int, int], Relation | None] = {}
        self._redirect: dict[int, int] = {}
        viewpoint = tuple(int(v) for v in local.viewpoint)

        matched = self._align(frame)
        targets: dict[int, int] = {}  # object index in the frame -> global node id
        for k, local_id in enumerate(frame.ids):
            if k in matched:
                targets[k] = matched[k]
            elif frame.counts[k] >= self.params.min_points_new_node:
                targets[k] = self._new_node(frame, k, step, viewpoint)
            else:
                skipped[local_id] = f'{frame.counts[k]} points, fewer than min_points_new_node'
        changed = self._add_points(frame, targets)
        for k, node_id in targets.items():
            self._support(node_id, frame.scores[k])
            if k in matched:  # (the snapshot taken here still has the old box: boxes follow below)
                self._observe(node_id, frame.votes[k], step, viewpoint)
        self._refresh_geometry(changed)
        if self.params.merge_containment > 0 or self.params.merge_co_observed > 0:
            self._merge_contained(self._merge_candidates(changed))
        alignment = {frame.ids[k]: self._resolve(node_id) for k, node_id in targets.items()}
        if local.view is not None and self.params.existence_miss > 0:
            aligned = set(alignment.values())
            known = [n for n in self._graph.nodes if n not in aligned and self._node_before.get(n, True) is not None]
            for node_id in self._missed(local.view, known, frame.points):
                self._touch_node(node_id)
                self._evidence[node_id] -= self.params.existence_miss
        self._settle_existence()
        self._fuse_edges(local.graph, alignment)

        for g in (self._graph, self._public):
            g.step, g.episode = step, int(local.graph.episode)
            g.scene = local.graph.scene or g.scene
        self.steps_fused += 1
        node_ops = self._node_ops()
        return FusionStep(episode=self._graph.episode, step=step, node_ops=node_ops,
                          edge_ops=self._edge_ops(node_ops), alignment=alignment, skipped=skipped)

    # input --------------------------------------------------------------------------------------
    def _prepare(self, local: LocalSceneGraph) -> tuple[_Frame, dict[int, str]]:
        """Validate the whole local graph first (so a bad one changes nothing); flatten its objects.

        A node of an unknown label is left out (``skipped``, with its edges); the rest of the graph is fused.
        """
        p = self.params
        graph = local.graph
        if len(tuple(local.viewpoint)) != 3:
            raise FusionError(f'viewpoint key must have 3 values, got {local.viewpoint!r}')
        unknown = sorted(set(local.points) - set(graph.nodes))
        if unknown:
            raise FusionError(f'points given for nodes that are not in the local graph: {unknown[:5]}')
        if len(graph.nodes) > _MAX_OBJECTS:
            raise FusionError(f'a local graph of {len(graph.nodes)} objects; at most {_MAX_OBJECTS} are fused')
        dropped: dict[int, str] = {}   # nodes of an unknown label: left out with their edges, the rest is fused
        for node_id, node in graph.nodes.items():
            reason = self._check_scores(node)
            if reason is not None:
                dropped[node_id] = reason
        if dropped or not self._edges_valid(graph.edges.values()):   # else the loop finds nothing: skip it
            for rel in graph.edges.values():
                if rel.subject in dropped or rel.object in dropped:
                    continue
                if p.validate_labels and rel.predicate not in PREDICATE_INDEX:
                    raise FusionError(f'edge {rel.subject}->{rel.object}: unknown predicate {rel.predicate!r}')
                if not (math.isfinite(rel.score) and rel.score >= 0):
                    raise FusionError(f'edge {rel.subject}->{rel.object}: score {rel.score} is not finite and >= 0')
        ids, labels, scores, counts, votes, samples, probes, skipped = [], [], [], [], [], [], [], dict(dropped)
        for node_id in sorted(graph.nodes):
            if node_id in dropped:
                continue
            node = graph.nodes[node_id]
            pts = local.points.get(node_id, _NO_POINTS)
            if type(pts) is not np.ndarray or pts.dtype != np.float64:
                pts = np.asarray(pts, float)
            if pts.ndim != 2 or pts.shape[1] != 3:
                raise FusionError(f'node {node_id}: points must be (N, 3), got shape {pts.shape}')
            if not math.isfinite(np.add.reduce(pts, None)):  # a NaN or infinity anywhere makes the sum one
                raise FusionError(f'node {node_id}: points contain NaN or infinite values')
            n = len(pts)
            if not n:
                skipped[node_id] = 'no points'
                continue
            weight = node.num_points if node.num_points > 0 else n
            vote = {k: v * weight for k, v in node.class_scores.items() if v > 0} or {node.label: float(weight)}
            sample = pts[::_stride(n, p.max_points_per_object)]
            ids.append(node_id)
            labels.append(node.label)
            scores.append(min(max(float(node.score), 0.0), 1.0))
            counts.append(n)
            votes.append(vote)
            samples.append(sample)
            stride = _stride(len(sample), p.alignment_points)
            probes.append(sample if stride == 1 else sample[::stride])   # the sample itself: reused below
        if not ids:
            empty = np.zeros((3, 0))
            return _Frame([], [], [], [], [], empty, np.zeros(1, np.int64), empty, np.zeros(1, np.int64),
                          np.zeros((0, 3)), np.zeros((0, 3))), skipped
        points, starts = _columns(samples)
        if all(map(operator.is_, probes, samples)):   # every object's sample is small enough to be its probe
            probe, probe_starts = points, starts
        else:
            probe, probe_starts = _columns(probes)
        box_lo, box_hi = _robust_bounds(probe, probe_starts[:-1], np.diff(probe_starts), p.box_percentile)
        box_lo -= p.box_margin
        box_hi += p.box_margin
        return _Frame(ids, labels, scores, counts, votes, points, starts, probe, probe_starts, box_lo,
                      box_hi), skipped

    def _edges_valid(self, relations) -> bool:
        """Every edge's predicate is known (``validate_labels``) and its score finite and >= 0, in two passes: the
        scores' sum is finite when they all are (NaN propagates; an overflow only sends it to the per-edge checks)."""
        scores = [rel.score for rel in relations]
        if scores and not (min(scores) >= 0 and math.isfinite(sum(scores))):
            return False
        return not self.params.validate_labels or all(rel.predicate in PREDICATE_INDEX for rel in relations)

    def _check_scores(self, node: ObjectNode) -> str | None:
        """Why the node is left out (an unknown label, ``validate_labels``), else None; FusionError for bad scores."""
        scores = node.class_scores
        if self.params.validate_labels:
            if node.label not in CLASS_INDEX:
                return f'unknown label {node.label!r}'
            for label in scores:
                if label not in CLASS_INDEX:
                    return f'unknown label {label!r}'
        for label, value in scores.items():
            if not (value >= 0 and math.isfinite(value)):
                raise FusionError(f'node {node.id}: class score {label}={value} is not finite and >= 0')
        return None

    # alignment ----------------------------------------------------------------------------------
    def _align(self, frame: _Frame) -> dict[int, int]:
        """Object index -> global node id: one-to-one, best pairs first (the bidirectional rule)."""
        p = self.params
        if not frame.ids or not len(self._index):
            return {}
        # the boxes the probes span, all objects at once: which node boxes may hold their points
        lows = np.minimum.reduceat(frame.probe, frame.probe_starts[:-1], axis=1).T
        highs = np.maximum.reduceat(frame.probe, frame.probe_starts[:-1], axis=1).T
        objs, nodes, node_lo, node_hi = self._index.query_many(lows, highs)
        if not len(objs):
            return {}
        pair_obj, pair_node = objs.tolist(), nodes.tolist()
        bounds = frame.probe_starts.tolist()
        probes = [frame.probe[:, a:b] for a, b in zip(bounds[:-1], bounds[1:])]
        f_obj = _fractions([probes[k] for k in pair_obj], node_lo, node_hi,
                           np.diff(frame.probe_starts)[objs])
        if p.alignment == 'symmetric':
            stores, limit = self._stores, p.alignment_points
            f_node = _fractions([_sample(stores[n].points, limit) for n in pair_node],
                                frame.box_lo[objs], frame.box_hi[objs])
            ok = (np.maximum(f_obj, f_node) >= p.alignment_threshold) & \
                (np.minimum(f_obj, f_node) >= p.min_reverse_fraction)
            score = f_obj * f_node
        else:
            ok, score = f_obj >= p.alignment_threshold, f_obj
        ok &= f_obj > 0
        objs, nodes = objs[ok], nodes[ok]
        order = np.lexsort((nodes, objs, -f_obj[ok], -score[ok]))  # best score first; ties: ids
        matched: dict[int, int] = {}
        taken: set[int] = set()
        for k, node_id in zip(objs[order].tolist(), nodes[order].tolist()):
            if k not in matched and node_id not in taken:
                matched[k] = node_id
                taken.add(node_id)
        return matched

    # nodes ----------------------------------------------------------------------------------------
    def _touch_node(self, node_id: int) -> ObjectNode:
        node = self._graph.nodes[node_id]
        if node_id not in self._node_before:
            self._node_before[node_id] = _copy_node(node)
        return node

    def _refresh_geometry(self, node_ids: list[int]) -> None:
        """New robust boxes (and index entries) of nodes whose point sets changed, in one pass."""
        if not node_ids:
            return
        p = self.params
        stores, nodes = self._stores, self._graph.nodes
        los, his = _robust_bounds_many([stores[n].points for n in node_ids], p.box_percentile)
        centers, sizes = ((los + his) / 2).tolist(), (his - los).tolist()
        for i, node_id in enumerate(node_ids):
            node = nodes[node_id]
            node.box = Box3D.trusted(tuple(centers[i]), tuple(sizes[i]))   # finite; size >= 0: hi >= lo
            node.num_points = stores[node_id].points.shape[1]
        self._index.insert_many(node_ids, los - p.box_margin, his + p.box_margin)

    @staticmethod
    def _relabel(node: ObjectNode) -> None:
        node.label = _argmax_label(node.class_scores, keep=node.label)
        node.score = node.class_scores[node.label] / sum(node.class_scores.values())

    def _add_points(self, frame: _Frame, targets: dict[int, int]) -> list[int]:
        """Every target node takes its object's points (voxel keys and merge of all objects in one pass);
        the nodes whose point sets changed."""
        if not targets:
            return []
        objs = sorted(targets)
        stores = [self._stores[targets[k]] for k in objs]
        lengths = np.diff(frame.starts)
        voxels = {s.voxel for s in stores}
        if len(voxels) == 1 and len(objs) == len(frame.ids):   # one voxel size for all points: a scalar
            inv_voxel = 1.0 / voxels.pop()
        else:
            inv_voxel = np.zeros(len(frame.ids))
            inv_voxel[objs] = [1.0 / s.voxel for s in stores]
            inv_voxel = np.repeat(inv_voxel, lengths)
        keys = _voxel_keys(frame.points, inv_voxel)
        slot = np.full(len(frame.ids), -1, np.int64)   # object index -> its store's index in ``stores``
        slot[objs] = np.arange(len(objs))
        keys |= np.repeat(slot, lengths) << _VOXEL_BITS
        index = None
        if len(objs) < len(frame.ids):   # objects without a target (too few points) have slot -1: left out
            index = np.flatnonzero(keys >= 0)
            keys = keys[index]
        added = _merge_points(stores, keys, frame.points, self.params.max_points_per_node, index)
        return [targets[k] for k, new in zip(objs, added) if new]

    def _observe(self, node_id: int, votes: dict[str, float], step: int, viewpoint) -> None:
        node = self._touch_node(node_id)
        for label, vote in votes.items():
            node.class_scores[label] = node.class_scores.get(label, 0.0) + vote
        self._relabel(node)
        node.viewpoints.add(viewpoint)
        if step not in node.observed_steps:
            bisect.insort(node.observed_steps, step)

    def _new_node(self, frame: _Frame, k: int, step: int, viewpoint) -> int:
        """A node for object k with its votes; its points and box follow in _add_points."""
        node_id = self._next_id
        self._next_id += 1
        scores = dict(frame.votes[k])
        label = _argmax_label(scores, keep=frame.labels[k])
        self._stores[node_id] = _PointStore(self.params.voxel_size)
        self._graph.add_node(ObjectNode(
            id=node_id, label=label, box=Box3D.trusted((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
            score=scores[label] / sum(scores.values()), class_scores=scores,
            viewpoints={viewpoint}, observed_steps=[step]))
        self._node_before[node_id] = None
        self._evidence[node_id] = 0.0
        return node_id

    def _resolve(self, node_id: int) -> int:
        while node_id in self._redirect:
            node_id = self._redirect[node_id]
        return node_id

    def _merge_candidates(self, changed: list[int]) -> list[int]:
        """Nodes whose containment may have changed: new ones, relabelled ones, and boxes grown by a voxel."""
        grow, changed = self.params.voxel_size, set(changed)

        def grew(before: ObjectNode, node: ObjectNode) -> bool:
            (b_lo, b_hi), (n_lo, n_hi) = before.box.bounds(), node.box.bounds()
            return any(b_lo[i] - n_lo[i] > grow or n_hi[i] - b_hi[i] > grow for i in range(3))

        return sorted(node_id for node_id, before in self._node_before.items()
                      if before is None or before.label != self._graph.nodes[node_id].label
                      or (node_id in changed and grew(before, self._graph.nodes[node_id])))

    def _merge_contained(self, changed: list[int]) -> None:
        """Let nodes whose box changed absorb same-label nodes they contain or that contain them."""
        nodes = self._graph.nodes
        for node_id in sorted(changed):
            while node_id in nodes:
                other = self._containment_partner(node_id)
                if other is None:
                    break
                keep, gone = min(node_id, other), max(node_id, other)
                self._absorb(keep, gone)
                node_id = keep

    def _containment_partner(self, node_id: int) -> int | None:
        nodes, p = self._graph.nodes, self.params
        node = nodes[node_id]
        lo, hi = node.box.bounds()
        steps = set(node.observed_steps)
        for other in self._index.query(lo, hi):
            cand = nodes[other]
            if other == node_id or not self._may_be_one_object(node, cand):
                continue
            threshold = p.merge_co_observed if steps.intersection(cand.observed_steps) else p.merge_containment
            if threshold <= 0:
                continue
            a_in_b = _fraction_inside(_sample(self._stores[node_id].points, p.alignment_points), *cand.box.bounds())
            b_in_a = _fraction_inside(_sample(self._stores[other].points, p.alignment_points), lo, hi)
            if max(a_in_b, b_in_a) >= threshold:
                return other
        return None

    def _may_be_one_object(self, a: ObjectNode, b: ObjectNode) -> bool:
        """The labels of two nodes allow a merge: the same, or class distributions that overlap enough."""
        limit = self.params.merge_label_overlap
        return a.label == b.label or (limit > 0 and _overlap(a.class_scores, b.class_scores) >= limit)

    def _absorb(self, keep: int, gone: int) -> None:
        """Merge node ``gone`` into node ``keep``: votes, points, viewpoints, steps and edges."""
        nodes = self._graph.nodes
        survivor = self._touch_node(keep)
        self._touch_node(gone)
        absorbed = nodes[gone]
        for label, vote in absorbed.class_scores.items():
            survivor.class_scores[label] = survivor.class_scores.get(label, 0.0) + vote
        self._relabel(survivor)
        self._stores[keep].add_points(self._stores[gone].points, self.params.max_points_per_node)
        survivor.viewpoints |= absorbed.viewpoints
        survivor.observed_steps = sorted(set(survivor.observed_steps) | set(absorbed.observed_steps))
        moved = []   # the votes of gone's edges, onto keep's
        for key in [k for k in self._edge_votes if gone in k]:
            self._touch_edge(key)
            votes = self._edge_votes.pop(key)
            new_key = tuple(keep if n == gone else n for n in key)
            if new_key[0] != new_key[1]:
                moved.extend((new_key, predicate, vote) for predicate, vote in votes.items())
        self._vote_edges(moved)
        self._evidence[keep] = min(self._evidence[keep] + self._evidence[gone], self.params.existence_max)
        self._forget(gone)
        self._redirect[gone] = keep
        self._refresh_geometry([keep])

    def _forget(self, node_id: int) -> None:
        """Remove a node from the fusion's state (its edges must be handled by the caller)."""
        self._graph.remove_node(node_id)
        del self._stores[node_id]
        self._index.remove(node_id)
        del self._evidence[node_id]
        self._confirmed.discard(node_id)

    # existence ------------------------------------------------------------------------------------
    def _support(self, node_id: int, score: float) -> None:
        """An aligned (or new) detection of confidence ``score`` is evidence that the node exists."""
        p = self.params
        self._evidence[node_id] = min(self._evidence[node_id] + p.existence_hit * score, p.existence_max)

    def _missed(self, view: DepthView, node_ids: list[int], detected: np.ndarray) -> list[int]:
        """The nodes the camera of ``view`` should have detected.

        Enough of their (sampled) points lie in the image, in front of the camera within
        visibility_max_depth and are not occluded, and the visible part covers at least
        visibility_min_pixels of the frame. Occluded: a nearer surface of the view, or a nearer point
        of an object detected in this frame (``detected``, (3, S) map points): a detection in front
        explains the pixels even when its surface is within the depth tolerance. One vectorised pass.
        """
        p = self.params
        samples = [_sample(self._stores[n].points, _VISIBILITY_SAMPLES) for n in node_ids]
        pairs = [(n, s) for n, s in zip(node_ids, samples) if s.shape[1]]
        if not pairs:
            return []
        node_ids, samples = [n for n, _ in pairs], [s for _, s in pairs]
        counts = np.fromiter((s.shape[1] for s in samples), np.int64, len(samples))
        m = int(counts.sum())
        # the nodes' samples and the detected points projected in one pass, then split
        u, v, z = view.pixels(np.concatenate([*samples, detected], axis=1).T)
        row, col = view.cells(u, v, z)
        front = _nearest_depth(view.depth.shape, row[m:], col[m:], z[m:])
        u, v, z, row, col = u[:m], v[:m], z[:m], row[:m], col[:m]
        inside = (row >= 0) & (z > _NEAR) & (z < p.visibility_max_depth)
        seen = np.full(len(z), np.nan, np.float32)
        seen[inside] = view.depth[row[inside], col[inside]]
        # occluded: the view saw a surface nearer than the point, beyond the tolerance (no return: free)
        occluded = np.isfinite(seen) & (seen < z - (p.visibility_tolerance + 0.03 * z))
        occluded |= front[np.maximum(row, 0), np.maximum(col, 0)] < z - p.visibility_detected_tolerance
        visible = inside & ~occluded
        starts = _starts(counts)
        fraction = np.add.reduceat(visible.astype(np.int64), starts) / counts
        # the visible part's extent in full-resolution pixels (binned cells would round a 40 px burner up to 144)
        u0 = np.minimum.reduceat(np.where(visible, u, np.inf), starts)
        v0 = np.minimum.reduceat(np.where(visible, v, np.inf), starts)
        u1 = np.maximum.reduceat(np.where(visible, u, -np.inf), starts)
        v1 = np.maximum.reduceat(np.where(visible, v, -np.inf), starts)
        with np.errstate(invalid='ignore'):
            area = np.where(np.isfinite(u0), (u1 - u0) * (v1 - v0), 0.0)
        expected = (fraction >= p.visibility_min_fraction) & (area >= p.visibility_min_pixels)
        return [n for n, e in zip(node_ids, expected.tolist()) if e]

    def _settle_existence(self) -> None:
        """Confirm nodes whose evidence reached existence_confirm; drop those at or below existence_remove."""
        p = self.params
        for node_id in sorted(self._node_before):
            if node_id not in self._graph.nodes:
                continue
            evidence = self._evidence[node_id]
            if evidence <= p.existence_remove:
                for key in [k for k in self._edge_votes if node_id in k]:
                    self._touch_edge(key)
                    del self._edge_votes[key]
                self._forget(node_id)
            elif evidence >= p.existence_confirm:
                self._confirmed.add(node_id)

    # edges ----------------------------------------------------------------------------------------
    def _touch_edge(self, key: tuple[int, int]) -> None:
        if key not in self._edge_before:
            self._edge_before[key] = self._graph.edges.get(key)

    def _vote_edges(self, votes: Iterable[tuple[tuple[int, int], str, float]]) -> None:
        """Add the votes (edge key, predicate, vote); each edge voted for becomes the argmax of its votes (its
        current predicate wins ties) with that predicate's share as its score."""
        edges, edge_before, edge_votes = self._graph.edges, self._edge_before, self._edge_votes
        voted: dict[tuple[int, int], Relation | None] = {}   # the edges voted for, as they were, in vote order
        for key, predicate, vote in votes:
            if key not in voted:
                voted[key] = current = edges.get(key)
                if key not in edge_before:
                    edge_before[key] = current
            dist = edge_votes.get(key)
            if dist is None:
                dist = edge_votes[key] = {}
            dist[predicate] = dist.get(predicate, 0.0) + vote
        for key, current in voted.items():
            dist = edge_votes[key]
            if len(dist) == 1:   # most edges: one predicate (the same values as the general case, sooner)
                (predicate, value), = dist.items()
                total = value
            else:
                predicate = _argmax_label(dist, keep=current.predicate if current else '')
                value, total = dist[predicate], sum(dist.values())
            score = float(value / total if total > 0 else 1.0)
            # an edge voted for again with its one predicate keeps its value: the frozen Relation can stay
            if current is None or current.predicate != predicate or current.score != score:
                edges[key] = Relation.trusted(key[0], key[1], predicate, score)

    def _fuse_edges(self, local: SceneGraph, alignment: dict[int, int]) -> None:
        unit = self.params.edge_vote == 'unit'
        votes = []
        for (ls, lo), rel in sorted(local.edges.items()):
            gs, go = alignment.get(ls), alignment.get(lo)
            if gs is None or go is None or gs == go:
                continue
            vote = 1.0 if unit else float(rel.score)
            if vote > 0:  # a zero-score edge is no evidence
                votes.append(((gs, go), rel.predicate, vote))
        self._vote_edges(votes)

    # operations -------------------------------------------------------------------------------------
    def _node_ops(self) -> list[NodeOp]:
        """The step's operations on the published graph, which they bring up to date.

        A node is published while confirmed: ADD when it becomes confirmed, UPDATE / REPLACE while
        it is, REMOVE when it is absorbed or its existence evidence falls to existence_remove.
        """
        public = self._public.nodes
        ops = []
        touched = sorted(self._node_before)
        verified = self._verified([n for n in touched if n in self._graph.nodes and n in self._confirmed
                                   and self._graph.nodes[n].score >= self.params.label_confirm])
        for node_id in touched:
            node = self._graph.nodes.get(node_id)
            now = node is not None and node_id in verified
            before = self._node_before[node_id] if node_id in public else None
            if before is None and not now:
                continue  # not published before nor now (a candidate, or added and gone within the step)
            after = _copy_node(node) if now else None
            if before is None:
                op = Op.ADD
            elif after is None:
                op = Op.REMOVE
            else:
                op = Op.REPLACE if after.label != before.label else Op.UPDATE
            ops.append(NodeOp(op, node_id, before, after))
            if now:
                public[node_id] = node
            else:
                del public[node_id]
        return ops

    def _edge_ops(self, node_ops: list[NodeOp]) -> list[EdgeOp]:
        """The step's operations on the published edges: an edge is published while both its ends are."""
        public, nodes, edges, touched = self._public.edges, self._public.nodes, self._graph.edges, self._edge_before
        keys = set(touched)
        # a node published or withdrawn publishes or withdraws its edges (one pass over the edges for each kind)
        for kind, pool in ((Op.ADD, edges), (Op.REMOVE, public)):
            ends = {op.node_id for op in node_ops if op.op == kind}
            if ends:
                keys.update(k for k in pool if k[0] in ends or k[1] in ends)
        ops = []
        for key in sorted(keys):
            rel = edges.get(key)
            after = rel if rel is not None and key[0] in nodes and key[1] in nodes else None
            before = public.get(key)
            if before is None:
                if after is None:
                    continue
                op = Op.ADD
            elif after is None:
                op = Op.REMOVE
            elif key in touched:
                op = Op.REPLACE if after.predicate != before.predicate else Op.UPDATE
            else:
                continue
            ops.append(EdgeOp(op, key, before, after))
            if after is None:
                del public[key]
            else:
                public[key] = after
        return ops

    # persistence (essg_graph.persistence writes and reads it) -------------------------------------
    def state(self) -> tuple[dict, dict[str, np.ndarray]]:
        """The whole fusion state: (a small JSON-able dict, arrays); ``from_state`` rebuilds an identical fusion.

        Everything a later ``fuse`` reads is in it, in the same order: every node (confirmed or
        candidate) with its votes, box, index box and existence evidence, the published subset, the
        edges and their predicate votes, each node's stored points, voxel keys and voxel size.

        The values per node and per edge are arrays (``_STATE_ARRAYS`` lists them; floats are
        float64, so every one is kept bit for bit, and none is formatted as text: JSON floats were
        what a snapshot cost). Row k of the ``node_*`` arrays is the k-th node of the graph (its
        insertion order); a part of variable length (class scores, viewpoints, observed steps,
        points, predicate votes) is one flat array in that order, with a count or a row index per
        entry, and every dict's entries keep their insertion order. Strings are indices into the
        name tables ``meta['classes']`` (labels and class names) and ``meta['predicates']``; the
        dict holds those, the nodes' object ids and the scalars.
        """
        g, nodes = self._graph, list(self._graph.nodes.values())
        ids = [n.id for n in nodes]
        stores = [self._stores[i] for i in ids]
        classes: dict[str, int] = {}      # name -> its index in meta['classes'], first seen first
        predicates: dict[str, int] = {}
        scores = [n.class_scores for n in nodes]
        votes = list(self._edge_votes.values())
        viewpoints = [sorted(n.viewpoints) for n in nodes]
        boxes = [self._index.box(i) if i in self._index else None for i in ids]
        arrays = {
            'node_id': np.array(ids, np.int64),
            'node_label': _name_indices([n.label for n in nodes], classes),
            'node_center': np.array([n.box.center for n in nodes], np.float64).reshape(-1, 3),
            'node_size': np.array([n.box.size for n in nodes], np.float64).reshape(-1, 3),
            'node_score': np.array([n.score for n in nodes], np.float64),
            'node_num_points': np.array([n.num_points for n in nodes], np.int64),
            'node_evidence': np.array([self._evidence[i] for i in ids], np.float64),
            'node_voxel': np.array([s.voxel for s in stores], np.float64),
            'node_index_box': np.array([b or _NO_BOX for b in boxes], np.float64).reshape(-1, 2, 3),
            'node_has_index_box': np.array([b is not None for b in boxes], bool),
            'class_row': np.repeat(np.arange(len(nodes), dtype=np.int64), [len(s) for s in scores]),
            'class_name': _name_indices([k for s in scores for k in s], classes),
            'class_value': np.array([v for s in scores for v in s.values()], np.float64),
            'viewpoint_counts': np.array([len(v) for v in viewpoints], np.int64),
            'viewpoints': np.array([v for vs in viewpoints for v in vs], np.int64).reshape(-1, 3),
            'step_counts': np.array([len(n.observed_steps) for n in nodes], np.int64),
            'observed_steps': np.array([s for n in nodes for s in n.observed_steps], np.int64),
            'confirmed': np.array(sorted(self._confirmed), np.int64),
            **_edge_arrays('edge', list(g.edges.values()), predicates),
            'vote_subject': np.fromiter([k[0] for k in self._edge_votes], np.int64, len(votes)),
            'vote_object': np.fromiter([k[1] for k in self._edge_votes], np.int64, len(votes)),
            'vote_row': np.repeat(np.arange(len(votes), dtype=np.int64), [len(v) for v in votes]),
            'vote_predicate': _name_indices([p for v in votes for p in v], predicates),
            'vote_value': np.array([x for v in votes for x in v.values()], np.float64),
            'public_node': np.array(list(self._public.nodes), np.int64),
            **_edge_arrays('public_edge', list(self._public.edges.values()), predicates),
            'points': np.concatenate([s.points for s in stores], axis=1) if stores else np.zeros((3, 0)),
            'keys': np.concatenate([s.keys for s in stores]) if stores else np.zeros(0, np.int64),
            'counts': np.array([s.points.shape[1] for s in stores], np.int64),
        }
        meta = {
            'params': self.params.as_dict(), 'scene': g.scene, 'episode': g.episode, 'step': g.step,
            'public': {'scene': self._public.scene, 'episode': self._public.episode, 'step': self._public.step},
            'classes': list(classes), 'predicates': list(predicates), 'object_ids': [n.object_id for n in nodes],
            'next_id': self._next_id, 'steps_fused': self.steps_fused,
        }
        return meta, arrays

    @classmethod
    def from_state(cls, meta: dict, arrays: dict[str, np.ndarray],
                   params: FusionParams | None = None) -> GlobalGraphFusion:
        """The fusion ``state()`` described; FusionError when the state is malformed or inconsistent.

        Refused: a missing array or one of another kind or number of dimensions, arrays whose
        lengths disagree, counts that do not add up to their flat array, an index outside its name
        table or rows, repeated node ids or dict keys, values that are not finite, an unknown
        published node, and what ``reset`` and the spatial index refuse.
        """
        fusion = cls(params)
        try:
            fusion._restore(meta, arrays)
        except (KeyError, TypeError, ValueError, IndexError, OverflowError, EssgGraphError) as exc:
            raise FusionError(f'not a fusion state: {exc!r}') from exc
        return fusion

    def _restore(self, meta: dict, arrays: dict[str, np.ndarray]) -> None:
        a = _state_arrays(arrays)
        self.reset(scene=str(meta['scene']), episode=int(meta['episode']))
        g = self._graph
        g.step = int(meta['step'])
        classes, predicates = _name_table(meta, 'classes'), _name_table(meta, 'predicates')
        ids = a['node_id'].tolist()
        n = len(ids)
        if len(set(ids)) != n:
            raise ValueError('a node id appears twice')
        object_ids = meta['object_ids']
        if not isinstance(object_ids, list) or len(object_ids) != n:
            raise ValueError(f'object_ids must be a list of {n} strings, one per node')
        for name in ('node_center', 'node_size', 'node_score', 'node_evidence', 'class_value', 'edge_score',
                     'vote_value', 'public_edge_score', 'points'):
            if not np.isfinite(a[name]).all():
                raise ValueError(f'array {name!r} holds a value that is not finite')
        if (a['node_size'] < 0).any() or not (np.isfinite(a['node_voxel']) & (a['node_voxel'] > 0)).all():
            raise ValueError('a node box of negative size or a voxel size that is not positive')
        labels = _names_at(a['node_label'], classes, 'node_label')
        class_scores = _grouped(a['class_row'], n, _names_at(a['class_name'], classes, 'class_name'),
                                a['class_value'].tolist(), 'class scores')
        viewpoints = _split(a['viewpoints'].tolist(), a['viewpoint_counts'], 'viewpoints')
        steps = _split(a['observed_steps'].tolist(), a['step_counts'], 'observed_steps')
        counts = a['counts']
        if (counts < 0).any() or int(counts.sum()) != a['points'].shape[1]:
            raise ValueError(f"the point counts add up to {int(counts.sum())}, not the {a['points'].shape[1]} points")
        starts = np.concatenate([[0], np.cumsum(counts)]).tolist()
        centers, sizes, scores = a['node_center'].tolist(), a['node_size'].tolist(), a['node_score'].tolist()
        num_points, evidence = a['node_num_points'].tolist(), a['node_evidence'].tolist()
        voxels = a['node_voxel'].tolist()
        has_box, index_boxes = a['node_has_index_box'].tolist(), a['node_index_box'].tolist()
        points, keys = a['points'], a['keys']
        for k, node_id in enumerate(ids):
            g.add_node(ObjectNode(
                id=node_id, label=labels[k], box=Box3D.trusted(tuple(centers[k]), tuple(sizes[k])), score=scores[k],
                class_scores=class_scores[k], num_points=num_points[k], viewpoints=set(map(tuple, viewpoints[k])),
                observed_steps=steps[k], object_id=str(object_ids[k])))
            store = _PointStore(voxels[k])
            store.points = np.ascontiguousarray(points[:, starts[k]:starts[k + 1]])
            store.keys = keys[starts[k]:starts[k + 1]].copy()
            self._stores[node_id] = store
            self._evidence[node_id] = evidence[k]
            if has_box[k]:
                self._index.insert(node_id, index_boxes[k][0], index_boxes[k][1])
        g.edges = _relations(a, 'edge', predicates)
        pairs = list(zip(a['vote_subject'].tolist(), a['vote_object'].tolist()))
        votes = _grouped(a['vote_row'], len(pairs), _names_at(a['vote_predicate'], predicates, 'vote_predicate'),
                         a['vote_value'].tolist(), 'predicate votes')
        self._edge_votes = dict(zip(pairs, votes))
        if len(self._edge_votes) != len(pairs):
            raise ValueError('an edge appears twice in the predicate votes')
        self._confirmed = set(a['confirmed'].tolist()) & set(g.nodes)
        public = meta['public']
        self._public = SceneGraph(scene=str(public['scene']), episode=int(public['episode']), step=int(public['step']))
        for node_id in a['public_node'].tolist():
            if node_id not in g.nodes or node_id in self._public.nodes:
                raise ValueError(f'published node {node_id} is not a node, or is published twice')
            self._public.nodes[node_id] = g.nodes[node_id]
        self._public.edges = _relations(a, 'public_edge', predicates, same=g.edges)
        self._next_id = int(meta['next_id'])
        self.steps_fused = int(meta['steps_fused'])
        if self._next_id <= max(g.nodes, default=0):
            raise ValueError(f'next_id {self._next_id} is not above every node id')


# ---------------------------------------------------------------------------------------------
# The arrays of ``GlobalGraphFusion.state()``: name -> (kind, shape). Kinds: 'i' int64, 'f' float64,
# 'b' bool. A letter in a shape is a length that every array naming it shares: N nodes, C class
# scores, V viewpoints, S observed steps, K confirmed nodes, E edges, W edges with predicate votes,
# M predicate votes, P published nodes, Q published edges, T stored points.
_STATE_ARRAYS: dict[str, tuple[str, tuple[int | str, ...]]] = {
    'node_id': ('i', ('N',)),                  # in the graph's order
    'node_label': ('i', ('N',)),               # index into meta['classes']
    'node_center': ('f', ('N', 3)),
    'node_size': ('f', ('N', 3)),
    'node_score': ('f', ('N',)),
    'node_num_points': ('i', ('N',)),
    'node_evidence': ('f', ('N',)),            # existence evidence
    'node_voxel': ('f', ('N',)),               # voxel size of the node's point set
    'node_index_box': ('f', ('N', 2, 3)),      # (min, max) corners in the spatial index ...
    'node_has_index_box': ('b', ('N',)),       # ... where the node is in it
    'class_row': ('i', ('C',)),                # the node (row) of each class score, ascending
    'class_name': ('i', ('C',)),               # index into meta['classes']
    'class_value': ('f', ('C',)),
    'viewpoint_counts': ('i', ('N',)),
    'viewpoints': ('i', ('V', 3)),             # per node, sorted
    'step_counts': ('i', ('N',)),
    'observed_steps': ('i', ('S',)),
    'confirmed': ('i', ('K',)),                # ascending
    'edge_subject': ('i', ('E',)),             # in the graph's order
    'edge_object': ('i', ('E',)),
    'edge_predicate': ('i', ('E',)),           # index into meta['predicates']
    'edge_score': ('f', ('E',)),
    'vote_subject': ('i', ('W',)),             # the edges with predicate votes, in their order
    'vote_object': ('i', ('W',)),
    'vote_row': ('i', ('M',)),                 # the edge (row of vote_subject) of each vote, ascending
    'vote_predicate': ('i', ('M',)),
    'vote_value': ('f', ('M',)),
    'public_node': ('i', ('P',)),              # the published nodes, in their order
    'public_edge_subject': ('i', ('Q',)),
    'public_edge_object': ('i', ('Q',)),
    'public_edge_predicate': ('i', ('Q',)),
    'public_edge_score': ('f', ('Q',)),
    'points': ('f', (3, 'T')),                 # every node's stored points, node after node ...
    'keys': ('i', ('T',)),                     # ... their voxel keys ...
    'counts': ('i', ('N',)),                   # ... and how many are each node's
}
_KINDS = {'i': ('i', np.int64, 'integers'), 'f': ('f', np.float64, 'floats'), 'b': ('b', bool, 'booleans')}
_NO_BOX = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def _name_indices(names: list[str], table: dict[str, int]) -> np.ndarray:
    """The index of each name in ``table`` (a name not in it yet is appended, first seen first), as int64."""
    for name in dict.fromkeys(names):   # the few distinct names, in order
        if name not in table:
            table[name] = len(table)
    return np.fromiter(map(table.__getitem__, names), np.int64, len(names))


def _edge_arrays(prefix: str, relations: list[Relation], predicates: dict[str, int]) -> dict[str, np.ndarray]:
    return {f'{prefix}_subject': np.fromiter([r.subject for r in relations], np.int64, len(relations)),
            f'{prefix}_object': np.fromiter([r.object for r in relations], np.int64, len(relations)),
            f'{prefix}_predicate': _name_indices([r.predicate for r in relations], predicates),
            f'{prefix}_score': np.array([r.score for r in relations], np.float64)}


def _state_arrays(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The arrays of a state checked against ``_STATE_ARRAYS`` (kind, dimensions, shared lengths) and
    converted to int64 / float64 / bool; ValueError for the first that does not fit."""
    lengths: dict[str, tuple[int, str]] = {}   # letter -> (length, the array that set it)
    out = {}
    for name, (kind, shape) in _STATE_ARRAYS.items():
        if name not in arrays:
            raise ValueError(f'no array {name!r}')
        value = np.asarray(arrays[name])
        dtype_kind, dtype, what = _KINDS[kind]
        if value.dtype.kind != dtype_kind or value.ndim != len(shape):
            raise ValueError(f'array {name!r} is {value.dtype} of shape {value.shape}, not {len(shape)}-dimensional '
                             f'{what}')
        for axis, (size, want) in enumerate(zip(value.shape, shape)):
            if isinstance(want, int):
                if size != want:
                    raise ValueError(f'array {name!r} has shape {value.shape}: axis {axis} must be {want} long')
            elif want in lengths and lengths[want][0] != size:
                raise ValueError(f'array {name!r} has shape {value.shape}: axis {axis} must be as long as '
                                 f'{lengths[want][1]!r}\'s ({lengths[want][0]}); the arrays disagree in length')
            else:
                lengths[want] = (size, name)
        out[name] = value.astype(dtype, copy=False)
    return out


def _name_table(meta: dict, key: str) -> list[str]:
    names = meta[key]
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ValueError(f'{key} must be a list of strings')
    return names


def _names_at(indices: np.ndarray, table: list[str], what: str) -> list[str]:
    """The names at int64 ``indices`` of ``table``; ValueError for an index outside it (no negative wrap-around)."""
    if len(indices) and (indices.min() < 0 or indices.max() >= len(table)):
        raise ValueError(f'array {what!r}: an index outside the {len(table)} names')
    return [table[i] for i in indices.tolist()]


def _split(flat: list, counts: np.ndarray, what: str) -> list[list]:
    """``flat`` cut into consecutive runs of ``counts`` items (>= 0, adding up to its length)."""
    if (counts < 0).any() or int(counts.sum()) != len(flat):
        raise ValueError(f'the counts of {what} add up to {int(counts.sum())}, not its {len(flat)} items')
    ends = np.cumsum(counts).tolist()
    return [flat[end - c:end] for end, c in zip(ends, counts.tolist())]


def _grouped(rows: np.ndarray, groups: int, names: list[str], values: list[float], what: str) -> list[dict]:
    """One dict per group: the (name, value) entries whose row (ascending, in 0..groups-1) is its index."""
    if len(rows) and (rows[0] < 0 or rows[-1] >= groups or (np.diff(rows) < 0).any()):
        raise ValueError(f'the rows of the {what} must ascend within 0..{groups - 1}')
    out: list[dict] = [{} for _ in range(groups)]
    for row, name, value in zip(rows.tolist(), names, values):   # ascending rows: each dict in flat order
        out[row][name] = value
    if sum(map(len, out)) != len(rows):
        raise ValueError(f'a name appears twice in a row of the {what}')
    return out


def _relations(a: dict[str, np.ndarray], prefix: str, predicates: list[str],
               same: dict[tuple[int, int], Relation] | None = None) -> dict[tuple[int, int], Relation]:
    """The edges of arrays ``<prefix>_subject / _object / _predicate / _score`` by (subject, object), in order.

    An edge equal to the one of its key in ``same`` is that object (a published edge is the graph's
    edge, as in the live fusion). The others are made by ``Relation.trusted`` (a state has thousands).
    """
    subjects, objects = a[f'{prefix}_subject'].tolist(), a[f'{prefix}_object'].tolist()
    names = _names_at(a[f'{prefix}_predicate'], predicates, f'{prefix}_predicate')
    same, trusted = same or {}, Relation.trusted
    edges = {}
    for s, o, p, score in zip(subjects, objects, names, a[f'{prefix}_score'].tolist()):
        rel = same.get((s, o))
        if rel is None or rel.predicate != p or rel.score != score:
            rel = trusted(s, o, p, score)
        edges[(s, o)] = rel
    if len(edges) != len(subjects):
        raise ValueError(f'an edge appears twice in {prefix}_subject / _object')
    return edges
