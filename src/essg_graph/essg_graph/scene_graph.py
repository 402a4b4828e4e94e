"""The scene graph data model shared by the simulator, perception, fusion, metrics and replay.

Plain dataclasses, no ROS: ``essg_graph.conversions`` turns them into messages and back.
Coordinates are in the map frame (REP 103: x, y horizontal, z up), metres.

A graph has at most one predicate per ordered pair of nodes (``edges[(subject, object)]``);
docs/relationships.md says which one wins when several rules apply.
"""
from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from essg_graph.errors import EssgGraphError


class GraphError(EssgGraphError):
    """A graph operation got an inconsistent input (unknown node, bad box, bad file)."""


@dataclass(frozen=True)
class Box3D:
    """Axis-aligned 3D box: centre and full extent along x, y, z (metres, map frame)."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]

    def __post_init__(self) -> None:
        if len(self.center) != 3 or len(self.size) != 3:
            raise GraphError(f'a box needs 3 centre and 3 size values, got {self.center}, {self.size}')
        if not all(math.isfinite(v) for v in (*self.center, *self.size)) or min(self.size) < 0:
            raise GraphError(f'invalid box: centre {self.center}, size {self.size}')
        object.__setattr__(self, 'center', tuple(float(v) for v in self.center))
        object.__setattr__(self, 'size', tuple(float(v) for v in self.size))

    @classmethod
    def trusted(cls, center: tuple[float, float, float], size: tuple[float, float, float]) -> Box3D:
        """The box of ``center`` and ``size``, tuples of 3 finite Python floats (size >= 0), unchecked.

        For hot paths whose values are known good (fusion's robust boxes); ~6x faster than the checks.
        """
        box = object.__new__(cls)
        object.__setattr__(box, 'center', center)
        object.__setattr__(box, 'size', size)
        return box

    @classmethod
    def from_min_max(cls, lo: Iterable[float], hi: Iterable[float]) -> Box3D:
        """The box spanning the corners ``lo`` and ``hi``."""
        lo, hi = np.asarray(list(lo), float), np.asarray(list(hi), float)
        return cls(tuple((lo + hi) / 2), tuple(hi - lo))

    @classmethod
    def from_points(cls, points: np.ndarray) -> Box3D:
        """The smallest box holding the (N, 3) points; GraphError when there are none."""
        points = np.asarray(points, float).reshape(-1, 3)
        if len(points) == 0:
            raise GraphError('cannot make a box from no points')
        return cls.from_min_max(points.min(axis=0), points.max(axis=0))

    @property
    def min(self) -> np.ndarray:
        """The minimum corner (x, y, z)."""
        return np.asarray(self.center) - np.asarray(self.size) / 2

    @property
    def max(self) -> np.ndarray:
        """The maximum corner (x, y, z)."""
        return np.asarray(self.center) + np.asarray(self.size) / 2

    def bounds(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(``min``, ``max``) as tuples of floats: the same IEEE arithmetic without numpy's cost per small call
        (for hot paths: fusion's merge tests, the markers' corners)."""
        (cx, cy, cz), (sx, sy, sz) = self.center, self.size
        return (cx - sx / 2, cy - sy / 2, cz - sz / 2), (cx + sx / 2, cy + sy / 2, cz + sz / 2)

    @property
    def volume(self) -> float:
        """Volume in cubic metres (x * y * z: np.prod's product in its order, without its ~4 µs a call)."""
        x, y, z = self.size
        return x * y * z

    def contains(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Boolean mask of the (N, 3) points inside the box grown by ``margin`` on every side."""
        points = np.asarray(points, float).reshape(-1, 3)
        return np.all((points >= self.min - margin) & (points <= self.max + margin), axis=1)

    def intersection_volume(self, other: Box3D) -> float:
        """Volume of the overlap of the two boxes (0 when they do not overlap)."""
        overlap = np.minimum(self.max, other.max) - np.maximum(self.min, other.min)
        return float(np.prod(np.clip(overlap, 0.0, None)))

    def iou(self, other: Box3D) -> float:
        """Intersection over union of the two boxes' volumes (0 when both are empty)."""
        inter = self.intersection_volume(other)
        union = self.volume + other.volume - inter
        return inter / union if union > 0 else 0.0

    def union(self, other: Box3D) -> Box3D:
        """The smallest box holding both boxes."""
        return Box3D.from_min_max(np.minimum(self.min, other.min), np.maximum(self.max, other.max))

    def gap(self, other: Box3D) -> float:
        """Euclidean distance between the two boxes (0 when they touch or overlap)."""
        d = np.maximum(0.0, np.maximum(self.min - other.max, other.min - self.max))
        return float(np.linalg.norm(d))


ViewpointKey = tuple[int, int, int]
VIEWPOINT_GRID = 0.25  # metres; the simulator's navigation grid


def viewpoint_key(x: float, y: float, yaw: float, grid: float = VIEWPOINT_GRID) -> ViewpointKey:
    """Quantise a camera position and heading into a viewpoint (grid cell x heading of 90 deg).

    Eq. 3 counts the distinct viewpoints that saw an object; on a robot poses are continuous,
    so they are binned onto the simulator's 0.25 m grid and its 4 headings.
    """
    heading = int(round(yaw / (math.pi / 2))) % 4
    return (int(round(x / grid)), int(round(y / grid)), heading)


@dataclass
class ObjectNode:
    """An object of a scene graph.

    ``class_scores`` is the accumulated (not normalised) class score distribution of the
    paper's weighted voting; ``label`` is its argmax and ``score`` the argmax's share.
    ``object_id`` is set in ground-truth graphs only (the AI2-THOR objectId).
    """

    id: int
    label: str
    box: Box3D
    score: float = 1.0
    class_scores: dict[str, float] = field(default_factory=dict)
    num_points: int = 0
    viewpoints: set[ViewpointKey] = field(default_factory=set)
    observed_steps: list[int] = field(default_factory=list)
    object_id: str = ''

    def __post_init__(self) -> None:
        if not self.class_scores:
            self.class_scores = {self.label: float(self.score)}


@dataclass(frozen=True)
class Relation:
    """A directed edge: ``subject`` ``predicate`` ``object`` (node ids)."""

    subject: int
    object: int
    predicate: str
    score: float = 1.0

    @classmethod
    def trusted(cls, subject: int, obj: int, predicate: str, score: float) -> Relation:
        """``Relation(subject, obj, predicate, score)`` without the frozen dataclass's ``__init__`` (a third of the
        time; the hot loops of fusion and of reading a graph's bytes): the fields go into the instance dict in
        field order, as ``__init__`` puts them."""
        rel = object.__new__(cls)
        fields = rel.__dict__
        fields['subject'], fields['object'], fields['predicate'], fields['score'] = subject, obj, predicate, score
        return rel


@dataclass
class SceneGraph:
    """Nodes by id and edges by (subject, object) id pair."""

    nodes: dict[int, ObjectNode] = field(default_factory=dict)
    edges: dict[tuple[int, int], Relation] = field(default_factory=dict)
    scene: str = ''
    episode: int = 0
    step: int = 0

    def add_node(self, node: ObjectNode) -> ObjectNode:
        """Add (or replace) a node under its id; return it."""
        self.nodes[node.id] = node
        return node

    def add_edge(self, relation: Relation) -> Relation:
        """Add (or replace) the edge subject -> object; GraphError for a self-loop or an unknown node."""
        if relation.subject not in self.nodes or relation.object not in self.nodes:
            raise GraphError(f'edge {relation} names a node that is not in the graph')
        if relation.subject == relation.object:
            raise GraphError(f'edge {relation} is a self-loop')
        self.edges[(relation.subject, relation.object)] = relation
        return relation

    def remove_node(self, node_id: int) -> list[Relation]:
        """Remove a node and its edges; return the removed edges."""
        self.nodes.pop(node_id, None)
        gone = [r for key, r in self.edges.items() if node_id in key]
        for r in gone:
            del self.edges[(r.subject, r.object)]
        return gone

    def relations(self) -> Iterator[Relation]:
        """The edges, in insertion order."""
        return iter(self.edges.values())

    def labels(self) -> list[str]:
        """The label of each node, in insertion order."""
        return [n.label for n in self.nodes.values()]

    def subgraph(self, node_ids: Iterable[int]) -> SceneGraph:
        """The graph restricted to ``node_ids`` (ids not in the graph are ignored) and the edges between them."""
        keep = set(node_ids) & set(self.nodes)
        return SceneGraph(nodes={i: self.nodes[i] for i in sorted(keep)},
                          edges={k: r for k, r in self.edges.items() if k[0] in keep and k[1] in keep},
                          scene=self.scene, episode=self.episode, step=self.step)

    def by_label(self, label: str) -> SceneGraph:
        """The subgraph of the nodes labelled ``label``."""
        return self.subgraph(i for i, n in self.nodes.items() if n.label == label)

    # networkx node-link JSON ------------------------------------------------------------------
    def to_node_link(self) -> dict:
        """networkx node-link data (``nx.node_link_graph(d, edges='links')`` reads it)."""
        return {
            'directed': True, 'multigraph': False,
            'graph': {'scene': self.scene, 'episode': self.episode, 'step': self.step, 'frame_id': 'map'},
            'nodes': [{'id': n.id, 'label': n.label, 'score': n.score,
                       'class_scores': n.class_scores, 'center': list(n.box.center),
                       'size': list(n.box.size), 'num_points': n.num_points,
                       'num_viewpoints': len(n.viewpoints),
                       'viewpoints': [list(v) for v in sorted(n.viewpoints)],
                       'observed_steps': list(n.observed_steps), 'object_id': n.object_id}
                      for n in self.nodes.values()],
            'links': [{'source': r.subject, 'target': r.object, 'predicate': r.predicate,
                       'score': r.score} for r in self.edges.values()],
        }

    @classmethod
    def from_node_link(cls, data: dict) -> SceneGraph:
        """A graph from node-link data (as ``to_node_link`` writes it); GraphError when it is malformed."""
        try:
            meta = data.get('graph', {})
            graph = cls(scene=meta.get('scene', ''), episode=int(meta.get('episode', 0)),
                        step=int(meta.get('step', 0)))
            for d in data['nodes']:
                graph.add_node(ObjectNode(
                    id=int(d['id']), label=d['label'], box=Box3D(tuple(d['center']), tuple(d['size'])),
                    score=float(d.get('score', 1.0)), class_scores=dict(d.get('class_scores') or {}),
                    num_points=int(d.get('num_points', 0)),
                    viewpoints={tuple(v) for v in d.get('viewpoints', [])},
                    observed_steps=list(d.get('observed_steps', [])), object_id=d.get('object_id', '')))
            for d in data.get('links', data.get('edges', [])):
                graph.add_edge(Relation(int(d['source']), int(d['target']), d['predicate'],
                                        float(d.get('score', 1.0))))
        except (KeyError, TypeError, ValueError) as exc:
            raise GraphError(f'not a scene graph in node-link form: {exc!r}') from exc
        return graph

    def save_json(self, path: str | Path) -> Path:
        """Write the graph as node-link JSON to ``path`` (parents created); return the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_node_link(), indent=1))
        return path

    @classmethod
    def load_json(cls, path: str | Path) -> SceneGraph:
        """Read a graph written by ``save_json``; GraphError when the file is unreadable or malformed."""
        try:
            return cls.from_node_link(json.loads(Path(path).read_text()))
        except (OSError, json.JSONDecodeError) as exc:
            raise GraphError(f'{path}: cannot read a scene graph: {exc}') from exc


@dataclass
class DepthView:
    """A frame's depth at reduced resolution with its camera: what the visibility test of fusion needs.

    ``depth`` (h, w) float32 metres, NaN = no return: each pixel the nearest return of a
    ``binning`` x ``binning`` block of the frame (conservative: an occluder anywhere in the block
    occludes). ``K`` is the full frame's pinhole matrix (as sensor_msgs/CameraInfo with binning);
    ``rotation`` maps optical-frame vectors (z forward, x right, y down) to map, ``position`` is
    the optical centre in map.
    """

    depth: np.ndarray
    K: np.ndarray
    rotation: np.ndarray
    position: np.ndarray
    binning: int = 1

    @classmethod
    def from_depth(cls, depth: np.ndarray, K: np.ndarray, rotation: np.ndarray, position: np.ndarray,
                   binning: int) -> DepthView:
        """Bin a full-resolution depth image (nearest return per block; a block without any is NaN)."""
        if binning < 1:
            raise GraphError(f'binning must be >= 1, got {binning}')
        h, w = depth.shape
        hb, wb = h // binning, w // binning
        blocks = np.asarray(depth[:hb * binning, :wb * binning], np.float32).reshape(hb, binning, wb, binning)
        with np.errstate(invalid='ignore'):   # no return (NaN, 0, negative, inf) -> inf
            valid = np.where(blocks > 0, blocks, np.float32(np.inf))
        # the block minimum as 2 x (binning - 1) elementwise minima: numpy's .min(axis=(1, 3)) over such short
        # axes took 4x as long (the same values: a minimum is exact)
        row_min = valid[:, :, :, 0].copy()
        for k in range(1, binning):
            np.minimum(row_min, valid[:, :, :, k], out=row_min)
        near = row_min[:, 0, :].copy()
        for k in range(1, binning):
            np.minimum(near, row_min[:, k, :], out=near)
        near[~np.isfinite(near)] = np.nan
        return cls(depth=near.astype(np.float32), K=np.asarray(K, float), rotation=np.asarray(rotation, float),
                   position=np.asarray(position, float), binning=int(binning))

    @property
    def pixel_area(self) -> int:
        """Full-frame pixels per pixel of ``depth``."""
        return self.binning * self.binning

    def pixels(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u, v) full-resolution pixel coordinates of (N, 3) map points and their depth z (NaN / inf behind)."""
        cam = (np.asarray(points, float) - self.position) @ self.rotation   # map -> optical frame
        z = cam[:, 2]
        with np.errstate(divide='ignore', invalid='ignore'):
            u = self.K[0, 0] * cam[:, 0] / z + self.K[0, 2]
            v = self.K[1, 1] * cam[:, 1] / z + self.K[1, 2]
        return u, v, z

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row, col) of (N, 3) map points in ``depth`` (-1 outside the image or behind) and their depth."""
        u, v, z = self.pixels(points)
        return (*self.cells(u, v, z), z)

    def cells(self, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) in ``depth`` of full-resolution pixel coordinates ``pixels`` gave (-1 outside or behind)."""
        h, w = self.depth.shape
        ok = (z > 0) & np.isfinite(u) & np.isfinite(v) & (np.abs(u) < 1e7) & (np.abs(v) < 1e7)
        col = np.floor((np.where(ok, u, -1.0) + 0.5) / self.binning).astype(np.int64)
        row = np.floor((np.where(ok, v, -1.0) + 0.5) / self.binning).astype(np.int64)
        inside = ok & (col >= 0) & (col < w) & (row >= 0) & (row < h)
        return np.where(inside, row, -1), np.where(inside, col, -1)


@dataclass
class LocalSceneGraph:
    """A local scene graph (LSSG) of one frame with the observed points of each node.

    ``points[node_id]`` is an (N, 3) float array in the map frame; fusion aligns local
    objects with global nodes by these points (paper, section 4).
    """

    graph: SceneGraph
    points: dict[int, np.ndarray]
    viewpoint: ViewpointKey
    camera_position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    camera_yaw: float = 0.0
    view: DepthView | None = None   # the frame's binned depth: which known nodes the camera should have seen
