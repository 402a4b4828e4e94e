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
import math
from dataclasses import dataclass, field, fields
from enum import IntEnum

import numpy as np

from essg_graph.box_index import BoxIndex
from essg_graph.labels import CLASS_INDEX, PREDICATE_INDEX
from essg_graph.scene_graph import Box3D, LocalSceneGraph, ObjectNode, Relation, SceneGraph


class FusionError(ValueError):
    """A local scene graph cannot be fused (unknown label, bad points, bad scores); nothing changed."""


class Op(IntEnum):
    """Operations on nodes and edges; the values are those of essg_interfaces NodeOperation/EdgeOperation."""

    ADD = 0
    UPDATE = 1
    REPLACE = 2
    REMOVE = 3


def _param(default, help: str, **kw):
    return field(default=default, metadata={'help': help, **kw})


@dataclass
class FusionParams:
    """Parameters of the fusion; every field is also a ROS parameter ``fusion.<name>`` of global_graph."""

    alignment_threshold: float = _param(
        0.5, 'an object aligns with a node when at least this fraction of its points lies inside '
        "the node's box grown by box_margin (symmetric mode: or this fraction of the node's points "
        "inside the object's box)")
    alignment: str = _param(
        'symmetric', "'paper': rank and threshold by the object-in-node fraction only; 'symmetric': "
        'also measure the node-in-object fraction, rank by the product of both and require both '
        'to reach min_reverse_fraction (keeps a small object from aligning with a large node '
        'that merely contains it)', choices=('paper', 'symmetric'))
    min_reverse_fraction: float = _param(
        0.1, 'symmetric mode: the smaller of the two fractions must reach this')
    box_margin: float = _param(0.05, 'metres added on every side of boxes when counting points inside')
    voxel_size: float = _param(0.03, 'metres; edge of the voxels of the per-node point set (one point per voxel)')
    max_points_per_node: int = _param(
        2000, 'bound on the point set of a node; beyond it the node voxel grows by 1.5x until it fits')
    max_points_per_object: int = _param(
        1000, 'a local object with more points is subsampled (every k-th point) for alignment and '
        'the point set; 0 = use all points. The vote always counts all points')
    min_points_new_node: int = _param(
        10, 'an unaligned local object with fewer points is dropped instead of becoming a new node')
    box_percentile: float = _param(
        1.0, "percent of a node's points cut at each end of each axis for its robust box (0 = min/max)")
    edge_vote: str = _param(
        'score', "what a local edge adds to its predicate distribution: 'score' (the predictor's "
        "score) or 'unit' (1 per observation)", choices=('score', 'unit'))
    merge_containment: float = _param(
        0.8, 'a node absorbs another node of the same label when this fraction of either one\'s '
        'points lies inside the other\'s box and they were never observed in the same frame; 0 = never')
    index_cell: float = _param(1.0, 'metres; cell edge of the spatial index over node boxes')
    validate_labels: bool = _param(
        True, 'reject local graphs with labels or predicates outside essg_graph.labels')

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise FusionError naming the first out-of-range parameter."""
        checks = [
            ('alignment_threshold', 0.0 < self.alignment_threshold <= 1.0, 'in (0, 1]'),
            ('alignment', self.alignment in ('paper', 'symmetric'), "'paper' or 'symmetric'"),
            ('min_reverse_fraction', 0.0 <= self.min_reverse_fraction <= 1.0, 'in [0, 1]'),
            ('box_margin', 0.0 <= self.box_margin < math.inf, '>= 0'),
            ('voxel_size', 0.0 < self.voxel_size < math.inf, '> 0'),
            ('max_points_per_node', self.max_points_per_node >= 1, '>= 1'),
            ('max_points_per_object', self.max_points_per_object >= 0, '>= 0'),
            ('min_points_new_node', self.min_points_new_node >= 1, '>= 1'),
            ('box_percentile', 0.0 <= self.box_percentile < 50.0, 'in [0, 50)'),
            ('edge_vote', self.edge_vote in ('score', 'unit'), "'score' or 'unit'"),
            ('merge_containment', 0.0 <= self.merge_containment <= 1.0, 'in [0, 1]'),
            ('index_cell', 0.0 < self.index_cell < math.inf, '> 0'),
        ]
        for name, ok, want in checks:
            if not ok:
                raise FusionError(f'fusion parameter {name}={getattr(self, name)!r} must be {want}')

    @classmethod
    def describe(cls) -> dict[str, str]:
        """Name -> help text of every parameter (the ROS parameter descriptions)."""
        return {f.name: f.metadata['help'] for f in fields(cls)}


@dataclass(frozen=True)
class NodeOp:
    """One node operation of a step: the node before (None for ADD) and after (None for REMOVE)."""

    op: Op
    node_id: int
    before: ObjectNode | None
    after: ObjectNode | None

    @property
    def node(self) -> ObjectNode:
        return self.after if self.after is not None else self.before

    @property
    def previous_label(self) -> str:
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
        return self.after if self.after is not None else self.before

    @property
    def previous_predicate(self) -> str:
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
        return sum(1 for o in (self.edge_ops if edges else self.node_ops) if o.op == op)

    def summary(self) -> str:
        n = ' '.join(f'{o.name.lower()}={self.count(o)}' for o in Op)
        e = ' '.join(f'{o.name.lower()}={self.count(o, True)}' for o in Op)
        return f'step {self.step}: nodes {n}; edges {e}; skipped {len(self.skipped)}'


# ---------------------------------------------------------------------------------------------
_KEY_BITS = 21
_KEY_OFFSET = 1 << (_KEY_BITS - 1)
_KEY_MAX = (1 << _KEY_BITS) - 1


def _voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    """One int64 per point naming its voxel (21 bits per axis: +-31 km at 3 cm)."""
    idx = np.clip(np.floor(points / voxel).astype(np.int64) + _KEY_OFFSET, 0, _KEY_MAX)
    return (idx[:, 0] << (2 * _KEY_BITS)) | (idx[:, 1] << _KEY_BITS) | idx[:, 2]


class _PointStore:
    """The bounded, voxel-downsampled point set of one global node (first point per voxel kept)."""

    __slots__ = ('points', 'keys', 'voxel')

    def __init__(self, voxel: float):
        self.points = np.zeros((0, 3))
        self.keys = np.zeros(0, np.int64)  # sorted; points are in the same order
        self.voxel = voxel

    def add(self, points: np.ndarray, max_points: int) -> None:
        if not len(points):
            return
        ukeys, first = np.unique(_voxel_keys(points, self.voxel), return_index=True)
        if len(self.keys):
            pos = np.minimum(np.searchsorted(self.keys, ukeys), len(self.keys) - 1)
            fresh = self.keys[pos] != ukeys
            ukeys, first = ukeys[fresh], first[fresh]
            if not len(ukeys):
                return
            keys = np.concatenate([self.keys, ukeys])
            pts = np.concatenate([self.points, points[first]])
            order = np.argsort(keys, kind='stable')
            self.keys, self.points = keys[order], pts[order]
        else:
            self.keys, self.points = ukeys, points[first]
        while len(self.points) > max_points:
            self.voxel *= 1.5
            self.keys, first = np.unique(_voxel_keys(self.points, self.voxel), return_index=True)
            self.points = self.points[first]


def _robust_bounds(points: np.ndarray, percentile: float) -> tuple[np.ndarray, np.ndarray]:
    if percentile > 0 and len(points) > 2:
        lo, hi = np.percentile(points, [percentile, 100.0 - percentile], axis=0)
        return lo, hi
    return points.min(axis=0), points.max(axis=0)


def _fraction_inside(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(K,) fraction of the (N, 3) points inside each of K boxes lo[k]..hi[k]."""
    inside = np.all((points[:, None, :] >= lo[None]) & (points[:, None, :] <= hi[None]), axis=2)
    return inside.mean(axis=0)


def _argmax_label(scores: dict[str, float], keep: str = '') -> str:
    """The label with the highest score; ``keep`` wins ties (no flip-flop), then the alphabet."""
    best = max(scores.values())
    if keep in scores and scores[keep] >= best:
        return keep
    return min(k for k, v in scores.items() if v >= best)


def _copy_node(node: ObjectNode) -> ObjectNode:
    return ObjectNode(id=node.id, label=node.label, box=node.box, score=node.score,
                      class_scores=dict(node.class_scores), num_points=node.num_points,
                      viewpoints=set(node.viewpoints), observed_steps=list(node.observed_steps),
                      object_id=node.object_id)


@dataclass
class _LocalObject:
    id: int
    label: str
    points: np.ndarray      # (n, 3), subsampled to max_points_per_object
    votes: dict[str, float]
    lo: np.ndarray          # robust box of the points, grown by the margin
    hi: np.ndarray


class GlobalGraphFusion:
    """The global scene graph of one episode, grown by ``fuse`` one local scene graph at a time."""

    def __init__(self, params: FusionParams | None = None):
        self.params = params or FusionParams()
        self.params.validate()
        self.reset()

    # state ------------------------------------------------------------------------------------
    def reset(self, scene: str = '', episode: int = 0) -> None:
        """Forget everything: an empty graph, node ids start again at 1."""
        self._graph = SceneGraph(scene=scene, episode=episode, step=0)
        self._stores: dict[int, _PointStore] = {}
        self._edge_votes: dict[tuple[int, int], dict[str, float]] = {}
        self._index = BoxIndex(self.params.index_cell)
        self._next_id = 1
        self.steps_fused = 0

    @property
    def graph(self) -> SceneGraph:
        """The live global graph (do not modify it; ``snapshot()`` gives a copy)."""
        return self._graph

    def snapshot(self) -> SceneGraph:
        """A deep copy of the global graph."""
        g = self._graph
        return SceneGraph(nodes={i: _copy_node(n) for i, n in g.nodes.items()}, edges=dict(g.edges),
                          scene=g.scene, episode=g.episode, step=g.step)

    def node_points(self, node_id: int) -> np.ndarray:
        """The (M, 3) stored point set of a global node (a copy)."""
        return self._stores[node_id].points.copy()

    def predicate_scores(self, subject: int, obj: int) -> dict[str, float]:
        """The accumulated predicate score distribution of the edge subject -> obj (a copy)."""
        return dict(self._edge_votes.get((subject, obj), {}))

    # one step ---------------------------------------------------------------------------------
    def fuse(self, local: LocalSceneGraph, step: int | None = None) -> FusionStep:
        """Merge one local scene graph; return its operations. Raises FusionError before changing anything."""
        step = int(local.graph.step if step is None else step)
        objects, skipped = self._prepare(local)
        self._node_before: dict[int, ObjectNode | None] = {}
        self._edge_before: dict[tuple[int, int], Relation | None] = {}
        self._redirect: dict[int, int] = {}
        viewpoint = tuple(int(v) for v in local.viewpoint)

        alignment: dict[int, int] = {}
        matched = self._align(objects)
        for obj in objects:
            node_id = matched.get(obj.id)
            if node_id is not None:
                self._observe(node_id, obj, step, viewpoint)
            elif len(obj.points) >= self.params.min_points_new_node:
                node_id = self._add_node(obj, step, viewpoint)
            else:
                skipped[obj.id] = f'{len(obj.points)} points, fewer than min_points_new_node'
                continue
            alignment[obj.id] = node_id
        if self.params.merge_containment > 0:
            self._merge_contained()
        alignment = {lid: self._resolve(gid) for lid, gid in alignment.items()}
        self._fuse_edges(local.graph, alignment)

        g = self._graph
        g.step, g.episode = step, int(local.graph.episode)
        g.scene = local.graph.scene or g.scene
        self.steps_fused += 1
        return FusionStep(episode=g.episode, step=step, node_ops=self._node_ops(),
                          edge_ops=self._edge_ops(), alignment=alignment, skipped=skipped)

    # input --------------------------------------------------------------------------------------
    def _prepare(self, local: LocalSceneGraph) -> tuple[list[_LocalObject], dict[int, str]]:
        """Validate the whole local graph first (so a bad one changes nothing); build the objects."""
        p = self.params
        graph = local.graph
        if len(tuple(local.viewpoint)) != 3:
            raise FusionError(f'viewpoint key must have 3 values, got {local.viewpoint!r}')
        unknown = sorted(set(local.points) - set(graph.nodes))
        if unknown:
            raise FusionError(f'points given for nodes that are not in the local graph: {unknown[:5]}')
        for node in graph.nodes.values():
            self._check_scores(node)
        for rel in graph.edges.values():
            if p.validate_labels and rel.predicate not in PREDICATE_INDEX:
                raise FusionError(f'edge {rel.subject}->{rel.object}: unknown predicate {rel.predicate!r}')
            if not (math.isfinite(rel.score) and rel.score >= 0):
                raise FusionError(f'edge {rel.subject}->{rel.object}: score {rel.score} is not finite and >= 0')
        objects, skipped = [], {}
        for node_id in sorted(graph.nodes):
            node = graph.nodes[node_id]
            pts = np.asarray(local.points.get(node_id, np.zeros((0, 3))), float)
            if pts.ndim != 2 or pts.shape[1] != 3:
                raise FusionError(f'node {node_id}: points must be (N, 3), got shape {pts.shape}')
            if not np.isfinite(pts).all():
                raise FusionError(f'node {node_id}: points contain NaN or infinite values')
            if not len(pts):
                skipped[node_id] = 'no points'
                continue
            weight = node.num_points if node.num_points > 0 else len(pts)
            votes = {k: v * weight for k, v in node.class_scores.items() if v > 0}
            if not votes:
                votes = {node.label: float(weight)}
            if p.max_points_per_object and len(pts) > p.max_points_per_object:
                pts = pts[::math.ceil(len(pts) / p.max_points_per_object)]
            lo, hi = _robust_bounds(pts, p.box_percentile)
            objects.append(_LocalObject(node_id, node.label, pts, votes, lo - p.box_margin, hi + p.box_margin))
        return objects, skipped

    def _check_scores(self, node: ObjectNode) -> None:
        labels = [node.label, *node.class_scores]
        if self.params.validate_labels:
            bad = [lab for lab in labels if lab not in CLASS_INDEX]
            if bad:
                raise FusionError(f'node {node.id}: unknown label {bad[0]!r}')
        for label, value in node.class_scores.items():
            if not (math.isfinite(value) and value >= 0):
                raise FusionError(f'node {node.id}: class score {label}={value} is not finite and >= 0')

    # alignment ----------------------------------------------------------------------------------
    def _align(self, objects: list[_LocalObject]) -> dict[int, int]:
        """Local object id -> global node id: one-to-one, best pairs first (the bidirectional rule)."""
        p = self.params
        symmetric = p.alignment == 'symmetric'
        pairs: list[tuple[float, float, int, int]] = []
        for obj in objects:
            candidates = self._index.query(obj.points.min(axis=0), obj.points.max(axis=0))
            if not candidates:
                continue
            los = np.array([self._index.box(c)[0] for c in candidates])
            his = np.array([self._index.box(c)[1] for c in candidates])
            forward = _fraction_inside(obj.points, los, his)
            for node_id, f_obj in zip(candidates, forward.tolist()):
                if f_obj <= 0:
                    continue
                if symmetric:
                    f_node = float(_fraction_inside(self._stores[node_id].points, obj.lo[None], obj.hi[None])[0])
                    if max(f_obj, f_node) < p.alignment_threshold or min(f_obj, f_node) < p.min_reverse_fraction:
                        continue
                    score = f_obj * f_node
                else:
                    if f_obj < p.alignment_threshold:
                        continue
                    score = f_obj
                pairs.append((score, f_obj, obj.id, node_id))
        pairs.sort(key=lambda t: (-t[0], -t[1], t[2], t[3]))
        matched: dict[int, int] = {}
        taken: set[int] = set()
        for _, _, obj_id, node_id in pairs:
            if obj_id not in matched and node_id not in taken:
                matched[obj_id] = node_id
                taken.add(node_id)
        return matched

    # nodes ----------------------------------------------------------------------------------------
    def _touch_node(self, node_id: int) -> ObjectNode:
        node = self._graph.nodes[node_id]
        if node_id not in self._node_before:
            self._node_before[node_id] = _copy_node(node)
        return node

    def _refresh_geometry(self, node_id: int) -> None:
        node, store, p = self._graph.nodes[node_id], self._stores[node_id], self.params
        lo, hi = _robust_bounds(store.points, p.box_percentile)
        node.box = Box3D.from_min_max(lo, hi)
        node.num_points = len(store.points)
        self._index.insert(node_id, lo - p.box_margin, hi + p.box_margin)

    @staticmethod
    def _relabel(node: ObjectNode) -> None:
        node.label = _argmax_label(node.class_scores, keep=node.label)
        node.score = node.class_scores[node.label] / sum(node.class_scores.values())

    def _observe(self, node_id: int, obj: _LocalObject, step: int, viewpoint) -> None:
        node = self._touch_node(node_id)
        for label, vote in obj.votes.items():
            node.class_scores[label] = node.class_scores.get(label, 0.0) + vote
        self._relabel(node)
        self._stores[node_id].add(obj.points, self.params.max_points_per_node)
        self._refresh_geometry(node_id)
        node.viewpoints.add(viewpoint)
        if step not in node.observed_steps:
            bisect.insort(node.observed_steps, step)

    def _add_node(self, obj: _LocalObject, step: int, viewpoint) -> int:
        node_id = self._next_id
        self._next_id += 1
        scores = dict(obj.votes)
        label = _argmax_label(scores, keep=obj.label)
        store = _PointStore(self.params.voxel_size)
        store.add(obj.points, self.params.max_points_per_node)
        self._stores[node_id] = store
        self._graph.add_node(ObjectNode(
            id=node_id, label=label, box=Box3D((0, 0, 0), (0, 0, 0)),
            score=scores[label] / sum(scores.values()), class_scores=scores,
            viewpoints={viewpoint}, observed_steps=[step]))
        self._refresh_geometry(node_id)
        self._node_before[node_id] = None
        return node_id

    def _resolve(self, node_id: int) -> int:
        while node_id in self._redirect:
            node_id = self._redirect[node_id]
        return node_id

    def _merge_contained(self) -> None:
        """Let nodes touched this step absorb same-label nodes they contain or that contain them."""
        nodes = self._graph.nodes
        for node_id in sorted(self._node_before):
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
        lo, hi = node.box.min, node.box.max
        steps = set(node.observed_steps)
        for other in self._index.query(lo, hi):
            cand = nodes[other]
            if other == node_id or cand.label != node.label or steps.intersection(cand.observed_steps):
                continue
            a_in_b = _fraction_inside(self._stores[node_id].points, cand.box.min[None], cand.box.max[None])[0]
            b_in_a = _fraction_inside(self._stores[other].points, lo[None], hi[None])[0]
            if max(a_in_b, b_in_a) >= p.merge_containment:
                return other
        return None

    def _absorb(self, keep: int, gone: int) -> None:
        """Merge node ``gone`` into node ``keep``: votes, points, viewpoints, steps and edges."""
        nodes = self._graph.nodes
        survivor = self._touch_node(keep)
        self._touch_node(gone)
        absorbed = nodes[gone]
        for label, vote in absorbed.class_scores.items():
            survivor.class_scores[label] = survivor.class_scores.get(label, 0.0) + vote
        self._relabel(survivor)
        self._stores[keep].add(self._stores[gone].points, self.params.max_points_per_node)
        survivor.viewpoints |= absorbed.viewpoints
        survivor.observed_steps = sorted(set(survivor.observed_steps) | set(absorbed.observed_steps))
        for key in [k for k in self._edge_votes if gone in k]:
            self._touch_edge(key)
            votes = self._edge_votes.pop(key)
            new_key = tuple(keep if n == gone else n for n in key)
            if new_key[0] != new_key[1]:
                self._vote_edge(new_key, votes)
        self._graph.remove_node(gone)
        del self._stores[gone]
        self._index.remove(gone)
        self._redirect[gone] = keep
        self._refresh_geometry(keep)

    # edges ----------------------------------------------------------------------------------------
    def _touch_edge(self, key: tuple[int, int]) -> None:
        if key not in self._edge_before:
            self._edge_before[key] = self._graph.edges.get(key)

    def _vote_edge(self, key: tuple[int, int], votes: dict[str, float]) -> None:
        self._touch_edge(key)
        dist = self._edge_votes.setdefault(key, {})
        for predicate, vote in votes.items():
            dist[predicate] = dist.get(predicate, 0.0) + vote
        current = self._graph.edges.get(key)
        predicate = _argmax_label(dist, keep=current.predicate if current else '')
        score = dist[predicate] / sum(dist.values()) if sum(dist.values()) > 0 else 1.0
        self._graph.edges[key] = Relation(key[0], key[1], predicate, float(score))

    def _fuse_edges(self, local: SceneGraph, alignment: dict[int, int]) -> None:
        unit = self.params.edge_vote == 'unit'
        for (ls, lo), rel in sorted(local.edges.items()):
            gs, go = alignment.get(ls), alignment.get(lo)
            if gs is None or go is None or gs == go:
                continue
            vote = 1.0 if unit else float(rel.score)
            if vote > 0:  # a zero-score edge is no evidence
                self._vote_edge((gs, go), {rel.predicate: vote})

    # operations -------------------------------------------------------------------------------------
    def _node_ops(self) -> list[NodeOp]:
        ops = []
        for node_id in sorted(self._node_before):
            before, after = self._node_before[node_id], self._graph.nodes.get(node_id)
            if after is not None:
                after = _copy_node(after)
            if before is None and after is None:
                continue  # added and absorbed within the step
            if before is None:
                op = Op.ADD
            elif after is None:
                op = Op.REMOVE
            else:
                op = Op.REPLACE if after.label != before.label else Op.UPDATE
            ops.append(NodeOp(op, node_id, before, after))
        return ops

    def _edge_ops(self) -> list[EdgeOp]:
        ops = []
        for key in sorted(self._edge_before):
            before, after = self._edge_before[key], self._graph.edges.get(key)
            if before is None and after is None:
                continue
            if before is None:
                op = Op.ADD
            elif after is None:
                op = Op.REMOVE
            else:
                op = Op.REPLACE if after.predicate != before.predicate else Op.UPDATE
            ops.append(EdgeOp(op, key, before, after))
        return ops
