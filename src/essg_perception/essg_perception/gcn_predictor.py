"""The GCN as a PredicatePredictor, and its checkpoint format."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from essg_graph.labels import OBJECT_CLASSES, PREDICATES
from essg_graph.scene_graph import ObjectNode, Relation
from essg_perception.gcn import GCNConfig, LocalGraphGCN, collate, decode, make_sample
from essg_perception.predicates import PredicatePredictor, candidate_pairs


def save_gcn(model: LocalGraphGCN, path: str | Path, **meta) -> Path:
    """Weights + config + the label and predicate sets they were trained with."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({'config': asdict(model.config), 'state_dict': model.state_dict(),
                'classes': list(OBJECT_CLASSES), 'predicates': list(PREDICATES), 'meta': meta}, path)
    return path


def load_gcn(path: str | Path) -> LocalGraphGCN:
    """The GCN saved by ``save_gcn``, on the CPU in eval mode; raises KeyError when it was trained
    with another label or predicate set."""
    ckpt = torch.load(Path(path), map_location='cpu', weights_only=True)
    if ckpt['classes'] != list(OBJECT_CLASSES) or ckpt['predicates'] != list(PREDICATES):
        raise KeyError(f'{path} was trained with another label or predicate set')
    model = LocalGraphGCN(GCNConfig(**ckpt['config']))
    model.load_state_dict(ckpt['state_dict'])
    return model.eval()


class GCNPredictor(PredicatePredictor):
    """Predicates of the candidate pairs (docs/relationships.md range rule) by the trained GCN."""

    name = 'gcn'

    def __init__(self, model: LocalGraphGCN):
        self.model = model.eval()
        torch.set_num_threads(max(1, torch.get_num_threads()))

    @torch.no_grad()
    def predict(self, nodes: Sequence[ObjectNode], camera_position: np.ndarray, camera_yaw: float) -> list[Relation]:
        """The GCN's relations among the candidate pairs of ``nodes`` (none when no pair is in range)."""
        nodes = list(nodes)
        pairs = candidate_pairs(nodes)
        if not pairs:
            return []
        sample = make_sample(nodes, pairs, np.asarray(camera_position), camera_yaw)
        batch = collate([sample])
        logits, _, _ = self.model(batch['classes'], batch['node_geom'], batch['edge_geom'], batch['edges'])
        return decode(nodes, sample, logits)
