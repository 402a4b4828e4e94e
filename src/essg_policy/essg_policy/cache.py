"""The viewpoint cache: every reachable viewpoint of a scene rendered once, for training and evaluation.

Per scene, one directory ``<root>/<scene>/`` holds, for every viewpoint (grid cell x heading):

- ``meta.json``: scene, viewpoints (ix, iy, heading), camera (K, size, height), version;
- ``transitions.npy`` (V, 27) int32: the viewpoint index each action leads to; ``blocked.npy`` (V, 27);
- ``thumbs.npy`` (V, S, S, 3) uint8: the RGB frame downscaled, input of the visual encoder;
- ``scan.npy`` (V, 60) float16: the obstacle scan (essg_policy.scan) of the depth image;
- ``visible.npz``: CSR of the ground-truth objects in view (GT node id, pixels), all of them;
- ``nodes.npz``: CSR of the local scene graph nodes (essg_perception.local_graph, RelCls, no edges):
  label, score, box, number of points, the GT node id of the instance, and their points (float16,
  at most ``MAX_POINTS`` per node, evenly subsampled);
- written later by ``essg train``: ``features.npy`` (V, 128) float16 (the frozen ResNet) and
  ``edges_<predictor>.npz`` (CSR of the predicted local edges per viewpoint).

Building renders each viewpoint exactly once and is resumable scene by scene (a scene is
complete when its ``meta.json`` exists; it is written last). Episodes read the cache through
``SceneCache`` and run the same fusion and metrics as the nodes.
"""
from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from essg_common.files import atomic_path, atomic_write
from essg_graph.labels import CLASS_INDEX, OBJECT_CLASSES, PREDICATE_INDEX, PREDICATES
from essg_graph.scene_graph import Box3D, LocalSceneGraph, ObjectNode, Relation, SceneGraph, viewpoint_key
from essg_perception.frame import Frame
from essg_policy.errors import EssgPolicyError
from essg_policy.observation import THUMB, frame_inputs
from essg_policy.scan import ScanParams

VERSION = 1
MAX_POINTS = 300


class CacheError(EssgPolicyError, RuntimeError):
    """A cache directory is missing, incomplete or from another version."""


def csr(rows: list[np.ndarray], dtype) -> tuple[np.ndarray, np.ndarray]:
    """Rows of varying length as (ptr, flat): row i is flat[ptr[i]:ptr[i + 1]] (compressed sparse rows)."""
    ptr = np.zeros(len(rows) + 1, np.int64)
    ptr[1:] = np.cumsum([len(r) for r in rows])
    flat = np.concatenate(rows).astype(dtype) if rows else np.zeros((0,), dtype)
    return ptr, flat


def subsample(points: np.ndarray, limit: int = MAX_POINTS) -> np.ndarray:
    """At most ``limit`` of ``points``, evenly spaced in their order (all of them when there are fewer)."""
    if len(points) <= limit:
        return points
    return points[np.linspace(0, len(points) - 1, limit).round().astype(int)]


def pack_local_nodes(local: LocalSceneGraph, gt_ids: dict[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """A local graph's nodes as cache rows (N, 11) and their subsampled points (P, 3), in node order.

    A row: label index, score, box centre (3), size (3), number of points, the node's ground-truth
    id (``gt_ids``, -1: none), number of stored points.
    """
    rows, pts = [], []
    for nid, node in local.graph.nodes.items():
        cloud = subsample(local.points[nid])
        rows.append([CLASS_INDEX[node.label], node.score, *node.box.center, *node.box.size, node.num_points,
                     gt_ids.get(nid, -1), len(cloud)])
        pts.append(cloud)
    return np.array(rows, np.float64).reshape(-1, 11), (np.concatenate(pts) if pts else np.zeros((0, 3)))


def build_scene(sim, scene: str, root: Path, builder, scan_params: ScanParams | None = None,
                progress=None) -> Path:
    """Render every viewpoint of ``scene`` with ``sim`` and write its cache directory."""
    scan_params = scan_params or ScanParams()
    out = Path(root) / scene
    if (out / 'meta.json').is_file():
        return out
    out.mkdir(parents=True, exist_ok=True)
    sim.load(scene)
    gt = sim.ground_truth()
    gt_of = {n.object_id: i for i, n in gt.nodes.items()}
    vps = sim.viewpoints()
    index = {tuple(vp): i for i, vp in enumerate(vps)}
    transitions = np.zeros((len(vps), 27), np.int32)
    blocked = np.zeros((len(vps), 27), bool)
    thumbs = np.zeros((len(vps), THUMB, THUMB, 3), np.uint8)
    scans = np.zeros((len(vps), scan_params.n_bins), np.float16)
    vis_rows, node_rows, point_rows = [], [], []
    K = None
    for i, vp in enumerate(vps):
        for a in range(27):
            nxt, was_blocked = sim.transition(vp, a)
            transitions[i, a], blocked[i, a] = index[tuple(nxt)], was_blocked
        obs = sim.render(vp)
        K = obs.K
        frame = Frame.from_observation(obs)
        thumbs[i], scans[i] = frame_inputs(frame, scan_params)
        ids, counts = np.unique(obs.instances, return_counts=True)
        vis_rows.append(np.array([(gt_of[obs.instance_object_ids[k]], c) for k, c in zip(ids.tolist(), counts.tolist())
                                  if k and obs.instance_object_ids.get(k) in gt_of], np.int64).reshape(-1, 2))
        result = builder.build(frame)
        gt_ids = {nid: gt_of.get(frame.instance_object_ids.get(nid, ''), -1) for nid in result.local.graph.nodes}
        rows, points = pack_local_nodes(result.local, gt_ids)
        node_rows.append(rows)
        point_rows.append(points)
        if progress is not None:
            progress.update(1)
    np.save(out / 'transitions.npy', transitions)
    np.save(out / 'blocked.npy', blocked)
    np.save(out / 'thumbs.npy', thumbs)
    np.save(out / 'scan.npy', scans)
    vptr, vis = csr(vis_rows, np.int64)
    np.savez(out / 'visible.npz', ptr=vptr, data=vis)
    nptr, nodes = csr(node_rows, np.float64)
    _, points = csr(point_rows, np.float16)
    # points of node k (in viewpoint order) are points[node_point_ptr[k]:node_point_ptr[k + 1]]
    node_point_ptr = np.concatenate([[0], np.cumsum(nodes[:, 10] if len(nodes) else [])]).astype(np.int64)
    np.savez(out / 'nodes.npz', ptr=nptr, data=nodes.astype(np.float32), point_ptr=node_point_ptr, points=points)
    gt.save_json(out / 'ground_truth.json')
    meta = {'version': VERSION, 'scene': scene, 'viewpoints': [list(map(int, vp)) for vp in vps],
            'K': np.asarray(K).tolist(), 'width': int(obs.rgb.shape[1]), 'height': int(obs.rgb.shape[0]),
            'grid': float(sim.grid_size), 'camera_height': float(obs.camera_position[2]),
            'scan_bins': scan_params.n_bins, 'thumb': THUMB, 'max_points': MAX_POINTS}
    atomic_write(out / 'meta.json', json.dumps(meta))   # written last: a scene with meta.json is complete
    return out


def read_scene_files(directory: Path) -> dict[str, bytes]:
    """The files of one built scene directory, by name (a cache task's result, sent back to the writer)."""
    return {p.name: p.read_bytes() for p in sorted(Path(directory).iterdir()) if p.is_file()}


def write_scene_files(root: Path, scene: str, files: dict[str, bytes]) -> Path:
    """Write the files of ``read_scene_files`` as ``<root>/<scene>/``, meta.json last (the scene's "complete" mark)."""
    out = Path(root) / scene
    out.mkdir(parents=True, exist_ok=True)
    for name in sorted(files, key=lambda n: n == 'meta.json'):
        atomic_write(out / name, files[name])
    return out


@dataclass
class SceneCache:
    """Read access to one scene's cache (memory-mapped arrays, local graphs on demand)."""

    root: Path
    meta: dict
    transitions: np.ndarray
    blocked: np.ndarray
    scan: np.ndarray
    _vis: tuple[np.ndarray, np.ndarray]
    _nodes: dict

    @classmethod
    def open(cls, root: str | Path, scene: str) -> SceneCache:
        """The cache of ``scene`` under ``root``; raises CacheError when it is missing or of another version."""
        d = Path(root) / scene
        try:
            meta = json.loads((d / 'meta.json').read_text())
        except FileNotFoundError:
            raise CacheError(f'{d}: no cache for {scene} (run: essg train cache --scenes {scene})') from None
        if meta.get('version') != VERSION:
            raise CacheError(f'{d}: cache version {meta.get("version")}, expected {VERSION}; rebuild it')
        vis = np.load(d / 'visible.npz')
        nodes = dict(np.load(d / 'nodes.npz'))
        return cls(root=d, meta=meta, transitions=np.load(d / 'transitions.npy'),
                   blocked=np.load(d / 'blocked.npy'), scan=np.load(d / 'scan.npy'),
                   _vis=(vis['ptr'], vis['data']), _nodes=nodes)

    @property
    def scene(self) -> str:
        """The scene's name."""
        return self.meta['scene']

    @property
    def num_viewpoints(self) -> int:
        """Number of cached viewpoints (V)."""
        return len(self.meta['viewpoints'])

    @property
    def K(self) -> np.ndarray:
        """(3, 3) camera intrinsics of the rendered frames."""
        return np.asarray(self.meta['K'])

    def viewpoint(self, v: int) -> tuple[int, int, int]:
        """Viewpoint ``v`` as (ix, iy, heading): grid cell and heading in quarter turns."""
        return tuple(self.meta['viewpoints'][v])

    def index_of(self, viewpoint) -> int:
        """Index of the viewpoint (ix, iy, heading); raises KeyError when it is not cached."""
        if not hasattr(self, '_index'):
            self._index = {tuple(vp): i for i, vp in enumerate(self.meta['viewpoints'])}
        return self._index[tuple(int(x) for x in viewpoint)]

    def pose(self, v: int) -> tuple[tuple[float, float, float], float]:
        """Camera position (x, y, height) in metres and yaw in radians of viewpoint ``v``."""
        ix, iy, h = self.viewpoint(v)
        g = self.meta['grid']
        return (ix * g, iy * g, self.meta['camera_height']), h * math.pi / 2

    def ground_truth(self) -> SceneGraph:
        """The scene's ground-truth scene graph (read from ground_truth.json on every call)."""
        return SceneGraph.load_json(self.root / 'ground_truth.json')

    def visible(self, v: int, min_pixels: int = 1) -> dict[int, int]:
        """GT node id -> pixels of the objects in view at viewpoint ``v``."""
        ptr, data = self._vis
        rows = data[ptr[v]:ptr[v + 1]]
        return {int(i): int(c) for i, c in rows if c >= min_pixels}

    def thumbs(self) -> np.ndarray:
        """(V, S, S, 3) uint8 thumbnails of every viewpoint, memory-mapped."""
        return np.load(self.root / 'thumbs.npy', mmap_mode='r')

    def features(self) -> np.ndarray:
        """(V, 128) float16 visual features of every viewpoint, memory-mapped; raises CacheError
        when ``essg train features`` has not written them yet."""
        path = self.root / 'features.npy'
        if not path.is_file():
            raise CacheError(f'{path} missing: run essg train features')
        return np.load(path, mmap_mode='r')

    def local_nodes(self, v: int) -> tuple[list[ObjectNode], dict[int, np.ndarray], list[int]]:
        """The LSSG nodes of viewpoint ``v`` (ids 1..n), their points, and their GT node ids."""
        ptr, data = self._nodes['ptr'], self._nodes['data']
        pptr, pts = self._nodes['point_ptr'], self._nodes['points']
        rows = data[ptr[v]:ptr[v + 1]]
        first = int(ptr[v])
        (pos, yaw) = self.pose(v)
        vp = viewpoint_key(pos[0], pos[1], yaw)
        nodes, points, gt_ids = [], {}, []
        for k, row in enumerate(rows):
            nid = k + 1
            label = OBJECT_CLASSES[int(row[0])]
            nodes.append(ObjectNode(id=nid, label=label, box=Box3D(tuple(row[2:5]), tuple(row[5:8])),
                                    score=float(row[1]), class_scores={label: float(row[1])},
                                    num_points=int(row[8]), viewpoints={vp}))
            points[nid] = pts[pptr[first + k]:pptr[first + k + 1]].astype(np.float64)
            gt_ids.append(int(row[9]))
        return nodes, points, gt_ids

    def edges(self, predictor: str) -> tuple[np.ndarray, np.ndarray] | None:
        """(ptr, data) CSR of the stored edges of ``predictor`` (rows: subject, object, predicate, score),
        or None when there are none."""
        path = self.root / f'edges_{predictor}.npz'
        if not path.is_file():
            return None
        z = np.load(path)
        return z['ptr'], z['data']

    def local_graph(self, v: int, predictor: str, step: int = 0, episode: int = 0) -> LocalSceneGraph:
        """The LSSG of viewpoint ``v`` (RelCls nodes) with the edges of ``predictor``."""
        nodes, points, _ = self.local_nodes(v)
        return self.assemble_local_graph(v, nodes, points, predictor, step, episode)

    def assemble_local_graph(self, v: int, nodes: list, points: dict, edges: str, step: int = 0,
                             episode: int = 0) -> LocalSceneGraph:
        """The LSSG of viewpoint ``v`` from its nodes and the stored ``edges_<edges>.npz`` (read once)."""
        graph = SceneGraph(scene=self.scene, episode=episode, step=step)
        for n in nodes:
            n.observed_steps = [step]
            graph.add_node(n)
        key = (str(self.root), edges)
        if key not in _EDGE_CACHE:
            _EDGE_CACHE[key] = self.edges(edges)
        if _EDGE_CACHE[key] is None:
            del _EDGE_CACHE[key]
            raise CacheError(f'{self.root}: no edges_{edges}.npz: run essg train edges (RelCls nodes) '
                             'or essg detector nodes --predictors (a detector\'s nodes)')
        ptr, data = _EDGE_CACHE[key]
        for s, o, p, score in data[ptr[v]:ptr[v + 1]]:
            graph.add_edge(Relation(int(s), int(o), PREDICATES[int(p)], float(score)))
        pos, yaw = self.pose(v)
        return LocalSceneGraph(graph=graph, points=points, viewpoint=viewpoint_key(pos[0], pos[1], yaw),
                               camera_position=pos, camera_yaw=yaw)


# (cache root, edges name) -> (ptr, data): episodes read each scene's edges once per process
_EDGE_CACHE: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}


def write_edges(cache: SceneCache, predictor, name: str, nodes_of=None) -> Path:
    """Predict the local edges of every viewpoint with ``predictor`` and store them as
    ``edges_<name>.npz``; ``nodes_of(v)`` gives a viewpoint's nodes (default: the RelCls ones)."""
    nodes_of = nodes_of or (lambda v: cache.local_nodes(v)[0])
    rows = []
    for v in range(cache.num_viewpoints):
        pos, yaw = cache.pose(v)
        rels = predictor.predict(nodes_of(v), np.asarray(pos), yaw)
        rows.append(np.array([(r.subject, r.object, PREDICATE_INDEX[r.predicate], r.score) for r in rels],
                             np.float32).reshape(-1, 4))
    ptr, data = csr(rows, np.float32)
    path = cache.root / f'edges_{name}.npz'
    with atomic_path(path) as tmp:   # an interrupted run leaves no half file that counts as done
        np.savez(tmp, ptr=ptr, data=data.reshape(-1, 4))
    return path


def complete_scenes(root: str | Path, scenes: Iterable[str]) -> list[str]:
    """The scenes of ``scenes`` whose cache under ``root`` is complete (has its meta.json), in order."""
    return [s for s in scenes if (Path(root) / s / 'meta.json').is_file()]
