"""Ground truth of a scene: its full 3D semantic scene graph, and which objects a frame shows.

Node ids are 1..N in the order of ``Scene.objects`` (the same numbers as the instance ids of
rendered frames); each node carries its AI2-THOR objectId. Edges follow the rules of
``essg_graph.relationships`` with the metadata's parentReceptacles (docs/relationships.md).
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
    for rel in ground_truth_relations([rel_object(o) for o in scene.objects], receptacle_info=receptacle_info):
        graph.add_edge(rel)
    return graph


def visible_objects(observation, min_pixels: int = 1) -> dict[str, int]:
    """objectId -> pixel count of every object with at least ``min_pixels`` pixels in the frame."""
    instances = getattr(observation, 'instances', None)
    ids = getattr(observation, 'instance_object_ids', None)
    if instances is None or ids is None:
        raise GroundTruthError('the observation has no instance image or instance objectIds')
    counts = np.bincount(np.asarray(instances, np.int64).ravel())
    return {ids[i]: int(c) for i, c in enumerate(counts) if i and c >= min_pixels and i in ids}
