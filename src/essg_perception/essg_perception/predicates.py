"""Predicate predictors of the local scene graph: the interface, and the geometric rule predictor.

A predictor gets the in-view objects of one frame (labels and observed 3D boxes in the map)
and the camera pose, and returns directed relations between them, at most one per ordered
pair. The geometric predictor applies the ground truth's own rules (essg_graph.relationships)
to the observed boxes, without receptacle metadata: the reference and fallback of the GCN.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from essg_graph import relationships
from essg_graph.scene_graph import ObjectNode, Relation


class PredicatePredictor(ABC):
    """Predicts the relations among the objects of one frame."""

    name: str = 'predictor'

    @abstractmethod
    def predict(self, nodes: Sequence[ObjectNode], camera_position: np.ndarray,
                camera_yaw: float) -> list[Relation]:
        """Directed relations among ``nodes`` (by their ids), at most one per ordered pair."""


class GeometricPredictor(PredicatePredictor):
    """The ground-truth rules of docs/relationships.md applied to observed boxes."""

    name = 'geometric'

    def predict(self, nodes, camera_position, camera_yaw):
        """The ground-truth relationship rules applied to the nodes' observed boxes (no receptacle data)."""
        objects = [relationships.RelObject(id=n.id, label=n.label, box=n.box) for n in nodes]
        return relationships.ground_truth_relations(objects, receptacle_info=False)


def candidate_pairs(nodes: Sequence[ObjectNode]) -> list[tuple[int, int]]:
    """Ordered index pairs close enough to be related (the ground truth's range rule)."""
    if len(nodes) < 2:
        return []
    lo = np.array([n.box.min for n in nodes])
    hi = np.array([n.box.max for n in nodes])
    gap = np.linalg.norm(np.maximum(0.0, np.maximum(lo[:, None] - hi[None], lo[None] - hi[:, None])), axis=2)
    near = gap <= relationships.MAX_DISTANCE
    np.fill_diagonal(near, False)
    return [(int(i), int(j)) for i, j in zip(*np.nonzero(near))]


class NoRelations(PredicatePredictor):
    """No edges (nodes only): a baseline and a way to switch edge prediction off."""

    name = 'none'

    def predict(self, nodes, camera_position, camera_yaw):
        """No relations."""
        return []
