"""The GCN as a PredicatePredictor, and its checkpoint format.

Inference runs the numpy forward pass (essg_perception.gcn_numpy) on the checkpoint's weights:
``lssg_gcn.npz`` beside ``lssg_gcn.pt`` (written by save_gcn, checked against the checkpoint's
sha256), or converted from the checkpoint when that file is missing or stale. Training, and only
training, runs the torch network (essg_perception.gcn).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np

from essg_common.files import atomic_torch_save, file_sha256, load_export, plain_arrays
from essg_graph.labels import NO_RELATION, OBJECT_CLASSES, PREDICATES
from essg_graph.scene_graph import ObjectNode, Relation
from essg_perception.gcn_features import make_sample
from essg_perception.gcn_numpy import GCNWeightsError, NumpyGCN, export_gcn
from essg_perception.predicates import PredicatePredictor, candidate_pairs


def save_gcn(model, path: str | Path, **meta) -> Path:
    """Weights + config + the label and predicate sets they were trained with; the numpy export beside it."""
    path = Path(path)
    atomic_torch_save({'config': asdict(model.config), 'state_dict': model.state_dict(),
                       'classes': list(OBJECT_CLASSES), 'predicates': list(PREDICATES), 'meta': meta}, path)
    export_gcn(model.state_dict(), model.config.layers, path.with_suffix('.npz'), file_sha256(path))
    return path


def load_gcn(path: str | Path):
    """The torch LocalGraphGCN saved by ``save_gcn``, on the CPU in eval mode; raises KeyError when it was
    trained with another label or predicate set."""
    import torch  # noqa: PLC0415  heavy: torch

    from essg_perception.gcn import GCNConfig, LocalGraphGCN  # noqa: PLC0415  heavy: torch
    ckpt = torch.load(Path(path), map_location='cpu', weights_only=True)
    if ckpt['classes'] != list(OBJECT_CLASSES) or ckpt['predicates'] != list(PREDICATES):
        raise KeyError(f'{path} was trained with another label or predicate set')
    model = LocalGraphGCN(GCNConfig(**ckpt['config']))
    model.load_state_dict(ckpt['state_dict'])
    return model.eval()


def load_inference_gcn(path: str | Path) -> NumpyGCN:
    """The GCN of a checkpoint for inference: its numpy export when current, else converted from it."""
    return load_export(path, NumpyGCN.load, _convert_gcn, GCNWeightsError)


def _convert_gcn(path: Path) -> NumpyGCN:
    model = load_gcn(path)                    # no current export: torch reads the checkpoint once
    return NumpyGCN(plain_arrays(model.state_dict()), model.config.layers)


def decode_logits(nodes: Sequence[ObjectNode], edges: np.ndarray, logits: np.ndarray) -> list[Relation]:
    """Relations from edge logits (E, 17): the argmax when it is a predicate, with its softmax probability."""
    if not len(edges):
        return []
    z = logits - logits.max(axis=1, keepdims=True)
    prob = np.exp(z)
    prob /= prob.sum(axis=1, keepdims=True)
    best = prob.argmax(axis=1)
    score = prob[np.arange(len(best)), best]
    return [Relation(nodes[i].id, nodes[j].id, PREDICATES[k], float(p))
            for (i, j), k, p in zip(edges.tolist(), best.tolist(), score.tolist()) if k != NO_RELATION]


class GCNPredictor(PredicatePredictor):
    """Predicates of the candidate pairs (docs/relationships.md range rule) by the trained GCN."""

    name = 'gcn'

    def __init__(self, model: NumpyGCN):
        self.model = model

    def predict(self, nodes: Sequence[ObjectNode], camera_position: np.ndarray, camera_yaw: float) -> list[Relation]:
        """The GCN's relations among the candidate pairs of ``nodes`` (none when no pair is in range)."""
        nodes = list(nodes)
        pairs = candidate_pairs(nodes)
        if not pairs:
            return []
        sample = make_sample(nodes, pairs, np.asarray(camera_position), camera_yaw)
        logits = self.model.edge_logits(sample.classes, sample.node_geom, sample.edge_geom, sample.edges)
        return decode_logits(nodes, sample.edges, logits)
