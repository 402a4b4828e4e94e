"""Ground truth of a scene: its full 3D semantic scene graph, and which objects a frame shows.

Node ids are 1..N in the order of ``Scene.objects`` (the same numbers as the instance ids of
rendered frames); each node carries its AI2-THOR objectId. Edges follow the rules of
``essg_graph.relationships`` with the metadata's parentReceptacles (docs/relationships.md); in a
house, none goes through a wall (the segment between the two boxes' centres).
"""
from __future__ import annotations

import numpy as np

from essg_graph.relationships import RelObject, ground_truth_relations
from essg_graph.scene_graph import ObjectNode, SceneGraph
from essg_sim_bridge.errors import EssgSimBridgeError
from essg_sim_bridge.scenes import Scene, SceneObject


class GroundTruthError(EssgSimBridgeError, ValueError):
    """An observation that does not carry what ground-truth visibility needs."""


def rel_object(obj: SceneObject) -> RelObject:
    """The relationships module's view of a scene object (parents None where the metadata has none)."""
    return RelObject(id=obj.index, label=obj.label, box=obj.box, object_id=obj.object_id,
                     parent_receptacles=tuple(obj.parent_receptacles) if obj.parents_known else None)


def ground_truth_graph(scene: Scene, *, receptacle_info: bool = True) -> SceneGraph:
    """The scene's ground-truth graph (a fresh copy of the one cached on the scene)."""
    key = ('ground_truth', receptacle_info)
    if key not in scene.cache:
        scene.cache[key] = _build_graph(scene, receptacle_info)
    return SceneGraph.from_node_link(scene.cache[key].to_node_link())


def _build_graph(scene: Scene, receptacle_info: bool) -> SceneGraph:
    graph = SceneGraph(scene=scene.name)
    for obj in scene.objects:
        graph.add_node(ObjectNode(id=obj.index, label=obj.label, box=obj.box, score=1.0, object_id=obj.object_id))
    walls = floor_walls(scene)
    for rel in ground_truth_relations([rel_object(o) for o in scene.objects], receptacle_info=receptacle_info):
        a, b = graph.nodes[rel.subject].box.center, graph.nodes[rel.object].box.center
        if walls is not None and crosses_any(walls, np.asarray(a[:2]), np.asarray(b[:2])):
            continue   # a house: no relation through a wall (a sink is not "near" the table behind it)
        graph.add_edge(rel)
    return graph


def floor_walls(scene: Scene) -> np.ndarray | None:
    """(K, 4) xmin, ymin, xmax, ymax of a house's wall pieces that stand on the floor (door holes stay open);
    None in a one-room scene."""
    pieces = [(lo[0], lo[1], hi[0], hi[1]) for lo, hi in scene.floor_walls()]
    return np.array(pieces, float).reshape(-1, 4) if pieces else None


def crosses_any(boxes: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the segment a-b (2D) passes through any of the (K, 4) rectangles (slab test): in and out
    again between its ends, so a thing on a wall (a painting, a window), whose centre is in the wall's
    footprint, still relates to its own room."""
    d = b - a
    lo_t, hi_t = np.zeros(len(boxes)), np.ones(len(boxes))
    for axis in (0, 1):
        lo, hi = boxes[:, axis], boxes[:, axis + 2]
        if abs(d[axis]) < 1e-12:
            outside = (a[axis] < lo) | (a[axis] > hi)
            hi_t = np.where(outside, -1.0, hi_t)
            continue
        t0, t1 = (lo - a[axis]) / d[axis], (hi - a[axis]) / d[axis]
        lo_t = np.maximum(lo_t, np.minimum(t0, t1))
        hi_t = np.minimum(hi_t, np.maximum(t0, t1))
    return bool(np.any((lo_t <= hi_t) & (lo_t > 1e-6) & (hi_t < 1 - 1e-6)))


def visible_objects(observation, min_pixels: int = 1) -> dict[str, int]:
    """objectId -> pixel count of every object with at least ``min_pixels`` pixels in the frame."""
    instances = getattr(observation, 'instances', None)
    ids = getattr(observation, 'instance_object_ids', None)
    if instances is None or ids is None:
        raise GroundTruthError('the observation has no instance image or instance objectIds')
    counts = np.bincount(np.asarray(instances, np.int64).ravel())
    return {ids[i]: int(c) for i, c in enumerate(counts) if i and c >= min_pixels and i in ids}
