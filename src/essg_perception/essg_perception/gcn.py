"""The local scene graph prediction network (paper §4): a triplet graph convolution network.

Nodes are the in-view objects: a class embedding and their observed box (centre and size
in a camera-heading-aligned frame, height above the floor kept absolute). Candidate edges
are the ordered pairs the relationship rules consider (close enough to relate), with
pairwise geometry (offsets, gaps, overlaps, size ratios). Triplet convolutions
(subject, edge, object -> new subject, edge, object; node states averaged over their edges)
pass information between objects, then the edge head classifies each pair into one of the
16 predicates or "no relation". As in the paper, auxiliary heads restore each node's class
and box from its state.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from essg_graph.labels import CLASS_INDEX, NO_RELATION, OBJECT_CLASSES, PREDICATES
from essg_graph.scene_graph import ObjectNode, Relation

NODE_GEOM = 6    # centre (x forward, y left, z up) relative to the camera position; size
EDGE_GEOM = 16


@dataclass(frozen=True)
class GCNConfig:
    """Sizes of the GCN: class embedding, hidden width, number of triplet layers; and its dropout."""

    class_embedding: int = 32
    hidden: int = 96
    layers: int = 3
    dropout: float = 0.1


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


def pair_features(a: ObjectNode, b: ObjectNode, camera_yaw: float) -> np.ndarray:
    """Geometry of the ordered pair (a, b): what the relationship rules look at, and more."""
    return edge_features([a, b], np.array([[0, 1]]), camera_yaw)[0]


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


def mlp(sizes: Sequence[int], dropout: float = 0.0) -> nn.Sequential:
    """Linear layers between consecutive ``sizes``, with ReLU (and dropout when non-zero) between them."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers += [nn.ReLU(), nn.Dropout(dropout)] if dropout else [nn.ReLU()]
    return nn.Sequential(*layers)


class TripletConv(nn.Module):
    """One graph convolution over (subject, edge, object) triplets with mean pooling at nodes."""

    def __init__(self, hidden: int, dropout: float):
        super().__init__()
        self.hidden = hidden
        self.net = mlp([3 * hidden, 2 * hidden, 3 * hidden], dropout)
        self.node_update = mlp([2 * hidden, hidden])
        self.norm_n, self.norm_e = nn.LayerNorm(hidden), nn.LayerNorm(hidden)

    def forward(self, h: torch.Tensor, e: torch.Tensor, edges: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Updated node states (N, hidden) and edge states (E, hidden); unchanged without edges."""
        if len(edges) == 0:
            return h, e
        s, o = edges[:, 0], edges[:, 1]
        out = self.net(torch.cat([h[s], e, h[o]], dim=1))
        new_s, new_e, new_o = out.split(self.hidden, dim=1)
        pooled = torch.zeros_like(h).index_add_(0, s, new_s).index_add_(0, o, new_o)
        count = torch.zeros(len(h), 1, device=h.device).index_add_(
            0, torch.cat([s, o]), torch.ones(2 * len(s), 1, device=h.device)).clamp(min=1)
        h = self.norm_n(h + self.node_update(torch.cat([h, pooled / count], dim=1)))
        return h, self.norm_e(e + new_e)


class LocalGraphGCN(nn.Module):
    """Predicate logits (E, 17) for candidate edges; class (N, 117) and box (N, 6) reconstructions."""

    def __init__(self, config: GCNConfig = GCNConfig()):
        super().__init__()
        self.config = config
        hid = config.hidden
        self.class_embedding = nn.Embedding(len(OBJECT_CLASSES), config.class_embedding)
        self.node_in = mlp([config.class_embedding + NODE_GEOM, hid, hid])
        self.edge_in = mlp([EDGE_GEOM, hid, hid])
        self.convs = nn.ModuleList(TripletConv(hid, config.dropout) for _ in range(config.layers))
        self.edge_head = mlp([3 * hid, hid, len(PREDICATES) + 1])
        self.class_head = nn.Linear(hid, len(OBJECT_CLASSES))
        self.box_head = nn.Linear(hid, NODE_GEOM)

    def forward(self, classes, node_geom, edge_geom, edges):
        """(predicate logits (E, 17), class logits (N, 117), box (N, 6)) of a collated batch."""
        h = self.node_in(torch.cat([self.class_embedding(classes), node_geom], dim=1))
        e = self.edge_in(edge_geom)
        for conv in self.convs:
            h, e = conv(h, e, edges)
        logits = self.edge_head(torch.cat([h[edges[:, 0]], e, h[edges[:, 1]]], dim=1)) if len(edges) else \
            torch.zeros(0, len(PREDICATES) + 1)
        return logits, self.class_head(h), self.box_head(h)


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


def collate(samples: Sequence[GraphSample]) -> dict[str, torch.Tensor]:
    """Concatenate graphs into one disconnected batch graph."""
    offsets = np.cumsum([0] + [len(s.classes) for s in samples])[:-1]
    batch = {
        'classes': torch.from_numpy(np.concatenate([s.classes for s in samples])),
        'node_geom': torch.from_numpy(np.concatenate([s.node_geom for s in samples])),
        'edges': torch.from_numpy(np.concatenate([s.edges + off for s, off in zip(samples, offsets)])),
        'edge_geom': torch.from_numpy(np.concatenate([s.edge_geom for s in samples])),
    }
    if all(s.targets is not None for s in samples):
        batch['targets'] = torch.from_numpy(np.concatenate([s.targets for s in samples]))
    return batch


def decode(nodes: Sequence[ObjectNode], sample: GraphSample, logits: torch.Tensor) -> list[Relation]:
    """Relations from the edge logits: the argmax when it is a predicate, with its probability."""
    if len(sample.edges) == 0:
        return []
    prob = torch.softmax(logits, dim=1)
    score, best = prob.max(dim=1)
    out = []
    for (i, j), k, p in zip(sample.edges.tolist(), best.tolist(), score.tolist()):
        if k != NO_RELATION:
            out.append(Relation(nodes[i].id, nodes[j].id, PREDICATES[k], float(p)))
    return out
