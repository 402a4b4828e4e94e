"""Training and evaluation of the local scene graph GCN on local graphs of the simulator.

Samples are in-view objects of rendered frames (observed boxes from back-projection, RelCls
labels) with the ground-truth predicate of every candidate pair (NO_RELATION where the
ground truth has no edge). Loss: class-weighted cross-entropy over the 17 edge classes, plus
the paper's reconstruction of node classes and boxes (small weight).
"""
from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from essg_graph.labels import NO_RELATION, PREDICATES
from essg_perception.gcn import GCNConfig, LocalGraphGCN, collate
from essg_perception.gcn_features import GraphSample
from essg_perception.gcn_predictor import save_gcn


@dataclass
class GCNTrainConfig:
    """How the GCN is trained (epochs, batch size, optimiser, auxiliary loss weight, seed)."""

    epochs: int = 12
    batch_size: int = 32
    lr: float = 2e-3
    weight_decay: float = 1e-5
    aux_weight: float = 0.1
    seed: int = 0


@dataclass
class PredicateScores:
    """Scores of predicted local edges against the ground truth on candidate pairs."""

    accuracy: float        # predicate correct among pairs with a ground-truth edge
    precision: float       # predicted edges (not NO_RELATION) that are correct
    recall: float          # ground-truth edges predicted with the right predicate
    f1: float
    per_predicate_recall: dict[str, float]
    pairs: int
    gt_edges: int

    def row(self) -> str:
        """The scores on one line, for logs."""
        return (f'accuracy {self.accuracy:.3f}  precision {self.precision:.3f}  recall {self.recall:.3f}  '
                f'F1 {self.f1:.3f}  ({self.gt_edges} GT edges in {self.pairs} candidate pairs)')


def score_predictions(pred: np.ndarray, target: np.ndarray) -> PredicateScores:
    """Edge classes (E,) predicted vs true, NO_RELATION meaning no edge."""
    pos = target != NO_RELATION
    predicted = pred != NO_RELATION
    correct = (pred == target) & pos
    n_pos, n_pred = int(pos.sum()), int(predicted.sum())
    precision = correct.sum() / n_pred if n_pred else 0.0
    recall = correct.sum() / n_pos if n_pos else 0.0
    per = {}
    for k, name in enumerate(PREDICATES):
        m = target == k
        if m.any():
            per[name] = float((pred[m] == k).mean())
    return PredicateScores(accuracy=float(correct.sum() / n_pos) if n_pos else 0.0, precision=float(precision),
                           recall=float(recall),
                           f1=float(2 * precision * recall / (precision + recall)) if precision + recall else 0.0,
                           per_predicate_recall=per, pairs=int(len(target)), gt_edges=n_pos)


def class_weights(samples: Sequence[GraphSample]) -> torch.Tensor:
    """Edge-class loss weights: inverse square root of the class counts of ``samples``, mean 1."""
    counts = np.bincount(np.concatenate([s.targets for s in samples]), minlength=NO_RELATION + 1).astype(float)
    w = 1.0 / np.sqrt(np.maximum(counts, 1.0))
    return torch.tensor(w / w.mean(), dtype=torch.float32)


@torch.no_grad()
def predict_classes(model: LocalGraphGCN, samples: Sequence[GraphSample], batch: int = 256) -> np.ndarray:
    """The predicted edge class (E,) of every candidate edge of ``samples``, in sample order."""
    model.eval()
    out = []
    for i in range(0, len(samples), batch):
        b = collate(samples[i:i + batch])
        logits, _, _ = model(b['classes'], b['node_geom'], b['edge_geom'], b['edges'])
        out.append(logits.argmax(1).numpy())
    return np.concatenate(out) if out else np.zeros(0, np.int64)


def train_gcn(train: list[GraphSample], val: list[GraphSample], out: Path,
              tc: GCNTrainConfig | None = None, config: GCNConfig | None = None) -> tuple[Path, list[dict]]:
    """Train; keep the weights with the best validation F1; return (checkpoint, curve rows)."""
    tc = tc or GCNTrainConfig()
    config = config or GCNConfig()
    random.seed(tc.seed)
    np.random.seed(tc.seed)
    torch.manual_seed(tc.seed)
    out = Path(out)
    model = LocalGraphGCN(config)
    optimizer = torch.optim.AdamW(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=tc.epochs)
    edge_loss = nn.CrossEntropyLoss(weight=class_weights(train))
    val_targets = np.concatenate([s.targets for s in val])
    best, rows = -math.inf, []
    train = [s for s in train if len(s.edges)]
    for epoch in tqdm(range(tc.epochs), desc='GCN', unit='epoch'):
        model.train()
        order = np.random.permutation(len(train))
        losses = []
        for i in range(0, len(order), tc.batch_size):
            b = collate([train[j] for j in order[i:i + tc.batch_size]])
            logits, cls, box = model(b['classes'], b['node_geom'], b['edge_geom'], b['edges'])
            loss = edge_loss(logits, b['targets'])
            loss = loss + tc.aux_weight * (nn.functional.cross_entropy(cls, b['classes']) +
                                           nn.functional.smooth_l1_loss(box, b['node_geom']))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
        schedule.step()
        scores = score_predictions(predict_classes(model, val), val_targets)
        rows.append({'epoch': epoch + 1, 'loss': float(np.mean(losses)), 'val_f1': scores.f1,
                     'val_precision': scores.precision, 'val_recall': scores.recall})
        if scores.f1 > best:
            best = scores.f1
            save_gcn(model, out, epoch=epoch + 1, val_f1=scores.f1, val_precision=scores.precision,
                     val_recall=scores.recall)
    return out, rows
