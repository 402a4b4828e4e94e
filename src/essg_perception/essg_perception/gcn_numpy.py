"""The GCN's forward pass in numpy, for inference without torch (the perception node's start and step).

``LocalGraphGCN`` (essg_perception.gcn, torch) is the network: its definition, training and
checkpoint. This module runs the same layers on its weights exported as plain arrays
(``export_gcn``: ``lssg_gcn.npz`` beside ``lssg_gcn.pt``), so a process that only predicts
never imports torch (2-3 s of start-up on these machines) and pays no per-op dispatch on the
small graphs of one frame. test_gcn checks that both give the same logits.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from essg_common.files import read_arrays, write_arrays
from essg_graph.labels import OBJECT_CLASSES, PREDICATES

FORMAT = 'essg-gcn-numpy-1'
_LN_EPS = 1e-5


class GCNWeightsError(ValueError):
    """A weights file that is not an exported GCN of this label and predicate set."""


def _linear_layers(arrays: dict[str, np.ndarray], prefix: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """The (weight.T, bias) of an mlp()'s Linear layers under ``prefix``, in order (torch Sequential indices)."""
    pattern = re.compile(re.escape(prefix) + r'\.(\d+)\.weight$')
    found = sorted((int(m.group(1)), k) for k in arrays if (m := pattern.match(k)))
    return [(arrays[k].T.copy(), arrays[k[:-len('weight')] + 'bias']) for _, k in found]


def _mlp(x: np.ndarray, layers: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    for i, (w, b) in enumerate(layers):
        x = x @ w + b
        if i < len(layers) - 1:
            np.maximum(x, 0.0, out=x)
    return x


def _layer_norm(x: np.ndarray, gain: np.ndarray, bias: np.ndarray) -> np.ndarray:
    mean = x.mean(axis=1, keepdims=True)
    var = ((x - mean) ** 2).mean(axis=1, keepdims=True)
    return (x - mean) / np.sqrt(var + _LN_EPS) * gain + bias


class NumpyGCN:
    """LocalGraphGCN's inference: predicate logits (E, 17) of a local graph's candidate edges."""

    def __init__(self, arrays: dict[str, np.ndarray], layers: int, source_sha256: str = ''):
        self.source_sha256 = source_sha256           # of the checkpoint the weights were exported from
        a = {k: np.asarray(v, np.float32) for k, v in arrays.items()}
        self.embedding = a['class_embedding.weight']
        self.node_in = _linear_layers(a, 'node_in')
        self.edge_in = _linear_layers(a, 'edge_in')
        self.edge_head = _linear_layers(a, 'edge_head')
        self.convs = [(_linear_layers(a, f'convs.{i}.net'), _linear_layers(a, f'convs.{i}.node_update'),
                       (a[f'convs.{i}.norm_n.weight'], a[f'convs.{i}.norm_n.bias']),
                       (a[f'convs.{i}.norm_e.weight'], a[f'convs.{i}.norm_e.bias'])) for i in range(layers)]
        self.hidden = self.node_in[-1][0].shape[1]

    def edge_logits(self, classes: np.ndarray, node_geom: np.ndarray, edge_geom: np.ndarray,
                    edges: np.ndarray) -> np.ndarray:
        """The edge head's logits for ``edges`` (E, 2) of one graph."""
        h = _mlp(np.concatenate([self.embedding[classes], node_geom], axis=1).astype(np.float32), self.node_in)
        e = _mlp(np.asarray(edge_geom, np.float32), self.edge_in)
        if not len(edges):
            return np.zeros((0, len(PREDICATES) + 1), np.float32)
        s, o = edges[:, 0], edges[:, 1]
        # incidence matrices: a node's pooled state is the sum over its edges (dense: local graphs are small)
        at_s, at_o = np.zeros((len(h), len(s)), np.float32), np.zeros((len(h), len(s)), np.float32)
        at_s[s, np.arange(len(s))] = 1.0
        at_o[o, np.arange(len(s))] = 1.0
        count = np.maximum(at_s.sum(axis=1) + at_o.sum(axis=1), 1.0)[:, None]
        hid = self.hidden
        for net, update, (gn, bn), (ge, be) in self.convs:
            out = _mlp(np.concatenate([h[s], e, h[o]], axis=1), net)
            pooled = at_s @ out[:, :hid] + at_o @ out[:, 2 * hid:]
            h = _layer_norm(h + _mlp(np.concatenate([h, pooled / count], axis=1), update), gn, bn)
            e = _layer_norm(e + out[:, hid:2 * hid], ge, be)
        return _mlp(np.concatenate([h[s], e, h[o]], axis=1), self.edge_head)

    @classmethod
    def load(cls, path: str | Path) -> NumpyGCN:
        """Read an exported GCN; GCNWeightsError when it is not one of this label and predicate set."""
        path = Path(path)
        a = read_arrays(path, GCNWeightsError, 'GCN weights', FORMAT)
        del a['format']
        classes, predicates = a.pop('classes').tolist(), a.pop('predicates').tolist()
        if classes != list(OBJECT_CLASSES) or predicates != list(PREDICATES):
            raise GCNWeightsError(f'{path} was trained with another label or predicate set')
        layers = int(a.pop('layers'))
        return cls(a, layers, str(a.pop('source_sha256', '')))


def export_gcn(state_dict: dict, layers: int, path: str | Path, source_sha256: str = '') -> Path:
    """Write a LocalGraphGCN state dict (tensors or arrays) as the plain arrays NumpyGCN loads."""
    return write_arrays(path, FORMAT, state_dict, classes=OBJECT_CLASSES, predicates=PREDICATES, layers=layers,
                        source_sha256=source_sha256)
