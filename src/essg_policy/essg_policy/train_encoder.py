"""Training of the visual encoder (essg_policy.encoder): multi-label visible classes on cached thumbnails.

``essg train encoder`` (essg_policy.pipeline.stage_encoder) gathers the thumbnails and labels of
the training and validation floorplans and calls ``train_encoder``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from essg_policy.encoder import VisualEncoder
from essg_policy.training import Curves


def train_encoder(x_train: np.ndarray, y_train: np.ndarray, x_val: np.ndarray, y_val: np.ndarray, run: Path, *,
                  epochs: int, batch: int, rng: np.random.Generator) -> tuple[VisualEncoder, float]:
    """AdamW with a one-cycle schedule, horizontal flips; curves in ``run``. The model and its last val micro-F1."""
    model = VisualEncoder()
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-3, weight_decay=1e-4)
    steps = epochs * int(np.ceil(len(x_train) / batch))
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=2e-3, total_steps=steps)
    loss_fn = torch.nn.BCEWithLogitsLoss()
    run.mkdir(parents=True, exist_ok=True)
    curves = Curves(run / 'curves.csv')
    for epoch in range(epochs):
        model.train()
        order = rng.permutation(len(x_train))
        losses = []
        for i in tqdm(range(0, len(order), batch), desc=f'encoder epoch {epoch + 1}/{epochs}', unit='batch'):
            j = order[i:i + batch]
            thumbs = x_train[j]
            if rng.random() < 0.5:  # horizontal flips: the task is symmetric
                thumbs = thumbs[:, :, ::-1]
            _, logits = model(np.ascontiguousarray(thumbs))
            loss = loss_fn(logits, torch.from_numpy(y_train[j]))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            schedule.step()
            losses.append(loss.item())
        f1 = encoder_f1(model, x_val, y_val)
        curves.add(epoch=epoch + 1, loss=float(np.mean(losses)), val_micro_f1=f1)
        print(f'encoder epoch {epoch + 1}: loss {np.mean(losses):.4f}, validation micro-F1 {f1:.3f}')
    curves.plot('epoch', ['loss', 'val_micro_f1'], 'visual encoder (multi-label visible classes)')
    return model, f1


@torch.no_grad()
def encoder_f1(model: VisualEncoder, x: np.ndarray, y: np.ndarray, batch: int = 256) -> float:
    """Micro-F1 of the multi-label head (logit > 0) on thumbnails ``x`` against multi-hot ``y``."""
    model.eval()
    pred = np.concatenate([(model(x[i:i + batch])[1] > 0).numpy() for i in range(0, len(x), batch)])
    tp = (pred & (y > 0)).sum()
    return float(2 * tp / max(pred.sum() + (y > 0).sum(), 1))
