"""The GCN's inputs (numpy, no torch): node and pair geometry in the camera-heading frame, one graph's sample.

Used by training (essg_perception.train_gcn through the viewpoint cache), by the torch network
(essg_perception.gcn) and by inference (essg_perception.gcn_predictor), so that every one of them
sees the same features.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from essg_graph.labels import CLASS_INDEX
from essg_graph.scene_graph import ObjectNode

NODE_GEOM = 6    # centre (x forward, y left, z up) relative to the camera position; size
EDGE_GEOM = 16


def node_features(nodes: Sequence[ObjectNode], camera_position: np.ndarray,
                  camera_yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """(class indices (N,), geometry (N, 6)) of the nodes in the camera-heading frame."""
    c, s = np.cos(-camera_yaw), np.sin(-camera_yaw)
    classes = np.array([CLASS_INDEX.get(n.label, 0) for n in nodes], np.int64)
    geom = np.zeros((len(nodes), NODE_GEOM), np.float32)
    for i, n in enumerate(nodes):
        dx, dy = n.box.center[0] - camera_position[0], n.box.center[1] - camera_position[1]
        geom[i] = (c * dx - s * dy, s * dx + c * dy, n.box.center[2], *n.box.size)
    return classes, geom


def edge_features(nodes: Sequence[ObjectNode], edges: np.ndarray, camera_yaw: float) -> np.ndarray:
    """(E, EDGE_GEOM) float32 geometry of the ordered pairs ``edges`` (indices into ``nodes``), all at once."""
    centre = np.array([n.box.center for n in nodes], float).reshape(-1, 3)
    size = np.array([n.box.size for n in nodes], float).reshape(-1, 3)
    lo, hi = centre - size / 2, centre + size / 2
    i, j = edges[:, 0], edges[:, 1]
    amin, amax, bmin, bmax = lo[i], hi[i], lo[j], hi[j]
    c, s = np.cos(-camera_yaw), np.sin(-camera_yaw)
    d = centre[j] - centre[i]
    overlap = np.minimum(amax, bmax) - np.maximum(amin, bmin)           # >0: overlapping extent
    asz, bsz = np.maximum(size[i], 1e-3), np.maximum(size[j], 1e-3)
    xy_inter = np.maximum(overlap[:, 0], 0) * np.maximum(overlap[:, 1], 0)
    gap = np.linalg.norm(np.maximum(0.0, np.maximum(amin - bmax, bmin - amax)), axis=1)
    return np.stack([
        c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1], d[:, 2],
        overlap[:, 0], overlap[:, 1], overlap[:, 2],
        amin[:, 2] - bmax[:, 2],                 # a's bottom above b's top (support / above)
        bmin[:, 2] - amax[:, 2],
        xy_inter / (asz[:, 0] * asz[:, 1]), xy_inter / (bsz[:, 0] * bsz[:, 1]),
        np.log(np.prod(asz, axis=1) / np.prod(bsz, axis=1)),
        np.log(asz[:, 2] / bsz[:, 2]),
        gap,
        np.all((amin >= bmin - 0.02) & (amax <= bmax + 0.02), axis=1),   # a inside b
        np.all((bmin >= amin - 0.02) & (bmax <= amax + 0.02), axis=1),
        np.linalg.norm(d[:, :2], axis=1),
    ], axis=1).astype(np.float32)


@dataclass
class GraphSample:
    """One local graph as network input (and its targets when used for training)."""

    classes: np.ndarray      # (N,) int64
    node_geom: np.ndarray    # (N, 6) float32
    edges: np.ndarray        # (E, 2) int64 local indices
    edge_geom: np.ndarray    # (E, 16) float32
    targets: np.ndarray | None = None   # (E,) int64 predicate index, NO_RELATION for none


def make_sample(nodes: Sequence[ObjectNode], pairs: Sequence[tuple[int, int]], camera_position: np.ndarray,
                camera_yaw: float, targets: Sequence[int] | None = None) -> GraphSample:
    """Network input for ``nodes`` and candidate ``pairs`` (indices into nodes)."""
    classes, geom = node_features(nodes, camera_position, camera_yaw)
    edges = np.array(pairs, np.int64).reshape(-1, 2)
    edge_geom = edge_features(nodes, edges, camera_yaw) if len(edges) else np.zeros((0, EDGE_GEOM), np.float32)
    return GraphSample(classes, geom, edges, edge_geom,
                       None if targets is None else np.asarray(targets, np.int64))
