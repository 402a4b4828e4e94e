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

from essg_graph.labels import OBJECT_CLASSES, PREDICATES
from essg_perception.gcn_features import EDGE_GEOM, NODE_GEOM, GraphSample


@dataclass(frozen=True)
class GCNConfig:
    """Sizes of the GCN: class embedding, hidden width, number of triplet layers; and its dropout."""

    class_embedding: int = 32
    hidden: int = 96
    layers: int = 3
    dropout: float = 0.1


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
