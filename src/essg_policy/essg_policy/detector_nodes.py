"""SGGen local graph nodes for the viewpoint cache: a learned detector's nodes of every cached viewpoint.

``write_detector_nodes`` renders each viewpoint of a cached scene again (the cache keeps no full
frames), runs a detector through the same LocalGraphBuilder as the perception node and writes
``nodes_<name>.npz`` beside ``nodes.npz`` (essg_policy.cache), in the same format plus the
instances' class distributions, which the global graph's voting needs:

- ``ptr`` (V + 1,), ``data`` (M, 11) float32: label index, score, box centre (3), size (3),
  number of points, the GT node id of the object most of the mask covers (-1: mostly none),
  stored points; ``point_ptr`` (M + 1,), ``points`` (P, 3) float16 -- as nodes.npz;
- ``class_ids`` (M, K) int16 (-1 = padding) and ``class_probs`` (M, K) float32: the top-K entries
  of each node's class_scores.

``read_detector_nodes`` returns what ``SceneCache.local_nodes`` returns, with the class scores;
``write_detector_edges`` predicts their local edges (``edges_<name>_<predictor>.npz``);
``detector_local_graph`` is ``SceneCache.local_graph`` for these nodes (what CachedEpisode fuses).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from essg_common.compute import limit_compute_threads
from essg_common.files import atomic_path
from essg_graph.conversions import optical_rotation
from essg_graph.fusion import GlobalGraphFusion, Op
from essg_graph.labels import CLASS_INDEX, OBJECT_CLASSES
from essg_graph.metrics import evaluate
from essg_graph.scene_graph import Box3D, DepthView, LocalSceneGraph, ObjectNode, viewpoint_key
from essg_perception.factory import make_predictor
from essg_perception.frame import Frame
from essg_perception.local_graph import LocalGraphBuilder
from essg_policy.cache import CacheError, SceneCache, complete_scenes, csr, pack_local_nodes, write_edges
from essg_sim_bridge.backend import SimConfig
from essg_sim_bridge.simulator import EmbeddedSimulator

TOP_CLASSES = 5
VIEW_BINNING = 6   # the perception node's default depth_view_binning


def nodes_path(cache: SceneCache | str | Path, name: str) -> Path:
    """Where the nodes of detector ``name`` are stored: ``nodes_<name>.npz`` in the scene's cache (a
    SceneCache, or its directory)."""
    return (Path(cache) if isinstance(cache, (str, Path)) else cache.root) / f'nodes_{name}.npz'


def _majority_gt(mask: np.ndarray, instances: np.ndarray, object_ids: dict[int, str], gt_of: dict[str, int]) -> int:
    ids, counts = np.unique(instances[mask], return_counts=True)
    if not len(ids):
        return -1
    k = int(counts.argmax())
    if ids[k] == 0 or counts[k] * 2 < mask.sum():
        return -1
    return gt_of.get(object_ids.get(int(ids[k]), ''), -1)


def write_detector_nodes(cache: SceneCache, builder, *, name: str = 'sggen', sim=None, progress=None,
                         overwrite: bool = False) -> Path:
    """Run ``builder`` (a LocalGraphBuilder with a learned detector) on every viewpoint of ``cache``.

    An existing file is kept when it was made by the same detector (its ``fingerprint``: weights and
    thresholds), else it is recomputed: a retrained detector never reuses stale detections.
    """
    path = nodes_path(cache, name)
    fingerprint = getattr(builder.detector, 'fingerprint', '')
    if path.is_file() and not overwrite and stored_fingerprint(path) == fingerprint:
        return path
    meta = cache.meta
    if sim is None:
        sim = EmbeddedSimulator(SimConfig(width=int(meta['width']), height=int(meta['height'])))
    sim.load(cache.scene)
    if not np.allclose(sim.intrinsics(), cache.K, atol=1e-6):
        raise CacheError(f'{cache.root}: the simulator\'s camera {sim.intrinsics().tolist()} is not the '
                         f'cache\'s {cache.K.tolist()}')
    gt_of = {n.object_id: i for i, n in cache.ground_truth().nodes.items()}
    binning = builder.view_binning or VIEW_BINNING
    node_rows, point_rows, class_rows, views = [], [], [], []
    for v in range(cache.num_viewpoints):
        obs = sim.render(cache.viewpoint(v))
        frame = Frame.from_observation(obs)
        result = builder.build(frame)
        views.append(DepthView.from_depth(frame.depth, frame.K, frame.rotation, frame.position, binning)
                     .depth.astype(np.float16))
        masks = {inst.instance_id: inst.mask for inst in result.instances}
        gt_ids = {nid: _majority_gt(masks[nid], obs.instances, obs.instance_object_ids, gt_of)
                  for nid in result.local.graph.nodes}
        rows, points = pack_local_nodes(result.local, gt_ids)
        classes = []
        for node in result.local.graph.nodes.values():
            top = sorted(node.class_scores.items(), key=lambda kv: -kv[1])[:TOP_CLASSES]
            classes.append([(CLASS_INDEX[c], p) for c, p in top] + [(-1, 0.0)] * (TOP_CLASSES - len(top)))
        node_rows.append(rows)
        point_rows.append(points)
        class_rows.append(np.array(classes, np.float64).reshape(-1, TOP_CLASSES, 2))
        if progress is not None:
            progress.update(1)
    nptr, nodes = csr(node_rows, np.float64)
    _, points = csr(point_rows, np.float16)
    _, cls = csr(class_rows, np.float64)
    cls = cls.reshape(-1, TOP_CLASSES, 2)
    node_point_ptr = np.concatenate([[0], np.cumsum(nodes[:, 10] if len(nodes) else [])]).astype(np.int64)
    with atomic_path(path) as tmp:   # complete or absent
        np.savez(tmp, ptr=nptr, data=nodes.astype(np.float32).reshape(-1, 11), point_ptr=node_point_ptr,
                 points=points.reshape(-1, 3), class_ids=cls[:, :, 0].astype(np.int16),
                 class_probs=cls[:, :, 1].astype(np.float32), views=np.stack(views), view_binning=binning,
                 detector=np.array(fingerprint))
    _LOADED.pop((str(cache.root), name), None)
    return path


def stored_fingerprint(path: Path) -> str:
    """The fingerprint of the detector that wrote a nodes file ('' in files written before it was stored)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return str(z['detector']) if 'detector' in z.files else ''
    except (OSError, ValueError):
        return '\0unreadable'   # never equal to a detector's: the file is rewritten


def fingerprints(root: str | Path, scenes, name: str = 'sggen') -> dict[str, list[str]]:
    """The scenes of ``scenes`` with a nodes file of ``name`` under the cache ``root``, grouped by the
    fingerprint of the detector that wrote them ('' for files older than fingerprints)."""
    out: dict[str, list[str]] = {}
    for scene in scenes:
        path = nodes_path(Path(root) / scene, name)
        if path.is_file():
            out.setdefault(stored_fingerprint(path), []).append(scene)
    return out


_LOADED: dict[tuple[str, str], dict] = {}


def _load(cache: SceneCache, name: str) -> dict:
    key = (str(cache.root), name)
    if key not in _LOADED:
        path = nodes_path(cache, name)
        if not path.is_file():
            raise CacheError(f'{path} missing: run essg detector nodes --cache {cache.root.parent} '
                             f'--scenes {cache.scene}')
        _LOADED[key] = dict(np.load(path))
    return _LOADED[key]


def read_detector_nodes(cache: SceneCache, v: int, name: str = 'sggen'
                        ) -> tuple[list[ObjectNode], dict[int, np.ndarray], list[int]]:
    """Like ``SceneCache.local_nodes``: the detector's nodes (ids 1..n) of viewpoint ``v`` with their
    class distributions, their points and the GT node id each mostly covers (-1: none)."""
    z = _load(cache, name)
    ptr, data, pptr, pts = z['ptr'], z['data'], z['point_ptr'], z['points']
    first = int(ptr[v])
    pos, yaw = cache.pose(v)
    vp = viewpoint_key(pos[0], pos[1], yaw)
    nodes, points, gt_ids = [], {}, []
    for k, row in enumerate(data[ptr[v]:ptr[v + 1]]):
        nid = k + 1
        label = OBJECT_CLASSES[int(row[0])]
        ids, probs = z['class_ids'][first + k], z['class_probs'][first + k]
        scores = {OBJECT_CLASSES[int(c)]: float(p) for c, p in zip(ids, probs) if c >= 0}
        nodes.append(ObjectNode(id=nid, label=label, box=Box3D(tuple(row[2:5]), tuple(row[5:8])), score=float(row[1]),
                                class_scores=scores or {label: float(row[1])}, num_points=int(row[8]),
                                viewpoints={vp}))
        points[nid] = pts[pptr[first + k]:pptr[first + k + 1]].astype(np.float64)
        gt_ids.append(int(row[9]))
    return nodes, points, gt_ids


def write_detector_edges(cache: SceneCache, predictor, predictor_name: str, name: str = 'sggen') -> Path:
    """Local edges of the detector's nodes with ``predictor``: ``edges_<name>_<predictor_name>.npz``
    (cache.write_edges, so ``SceneCache.edges(f'{name}_{predictor_name}')`` reads it)."""
    return write_edges(cache, predictor, f'{name}_{predictor_name}',
                       nodes_of=lambda v: read_detector_nodes(cache, v, name)[0])


def detector_local_graph(cache: SceneCache, v: int, predictor: str, name: str = 'sggen', step: int = 0,
                         episode: int = 0) -> LocalSceneGraph:
    """The SGGen LSSG of viewpoint ``v``: the detector's nodes with the edges of ``predictor``
    (``edges_<name>_<predictor>.npz``; CacheError when missing)."""
    nodes, points, _ = read_detector_nodes(cache, v, name)
    local = cache.assemble_local_graph(v, nodes, points, f'{name}_{predictor}', step, episode)
    local.view = detector_view(cache, v, name)
    return local


def detector_view(cache: SceneCache, v: int, name: str = 'sggen') -> DepthView | None:
    """The binned depth of viewpoint ``v`` stored with the detector's nodes (None in files without views)."""
    z = _load(cache, name)
    if 'views' not in z:
        return None
    pos, yaw = cache.pose(v)
    return DepthView(depth=z['views'][v].astype(np.float32), K=cache.K, rotation=optical_rotation(yaw, 0.0),
                     position=np.asarray(pos, float), binning=int(z['view_binning']))


def traverse_metrics(cache, predictor: str = 'geometric', name: str = 'sggen') -> dict[str, dict]:
    """The Traverse oracle on a cached scene (every viewpoint fused in cache order), with the cache's
    RelCls nodes and with the detector's nodes: node and edge P / R."""
    gt = cache.ground_truth()
    out = {}
    for label, local_of in (('relcls', lambda v, t: cache.local_graph(v, predictor, step=t)),
                            (name, lambda v, t: detector_local_graph(cache, v, predictor, name, step=t))):
        fusion = GlobalGraphFusion()
        fusion.reset(scene=cache.scene)
        replaced = 0
        for v in range(cache.num_viewpoints):
            replaced += fusion.fuse(local_of(v, v), v).count(Op.REPLACE)
        m = evaluate(fusion.graph, gt)
        out[label] = {**m.as_dict(), 'replaced': replaced, 'nodes': len(fusion.graph.nodes)}
    return out


def write_scene_nodes(cache_root: Path, scenes, detector, *, name: str = 'sggen', predictors=('geometric',)) -> float:
    """``write_detector_nodes`` and their local edges of each of ``predictors`` for every complete cache
    scene of ``scenes``, with one compute thread as the perception node runs (BLAS's thread count decides
    the last bits of the detector's sums); returns the milliseconds per viewpoint."""
    limit_compute_threads(1)
    caches = [SceneCache.open(cache_root, s) for s in complete_scenes(cache_root, scenes)]
    builder = LocalGraphBuilder(detector, make_predictor('none'))
    bar = tqdm(total=sum(c.num_viewpoints for c in caches), desc=f'nodes_{name}', unit='viewpoint')
    t0 = time.perf_counter()
    for cache in caches:
        bar.set_postfix_str(cache.scene)
        write_detector_nodes(cache, builder, name=name, progress=bar)
        for predictor in predictors:
            write_detector_edges(cache, make_predictor(predictor), predictor, name)
    bar.close()
    return 1000 * (time.perf_counter() - t0) / max(sum(c.num_viewpoints for c in caches), 1)
