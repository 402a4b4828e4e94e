"""Training of the SGGen detector (SegNet) on the rendered dataset: resumable, checkpointed, with loss curves.

Loss: class-weighted cross-entropy over the 118 classes (weights ``(median / frequency) ** 0.5`` of
the training pixels, clipped, so rare small objects count) plus a binary cross-entropy on the
instance boundaries. Adam with a cosine learning-rate decay, horizontal flips and brightness jitter.

A run directory holds ``last.pt`` (everything needed to resume: weights, optimiser, step, history,
written every ``save_every`` steps and at each epoch's end), ``epoch_<k>.pt`` (the float16 weights
after epoch k), ``best.pt`` (float16 weights of the lowest validation loss), ``history.json`` and
``loss.png``.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.nn import functional as F
from tqdm import tqdm

from essg_common.files import atomic_path
from essg_perception.detection_dataset import iter_split
from essg_perception.errors import EssgPerceptionError
from essg_perception.segnet import (
    NUM_CLASSES,
    SegNet,
    SegNetConfig,
    boundary_target,
    count_parameters,
    input_tensor,
    load_segnet,
    network_size,
    resize_frame,
    save_checkpoint,
)


class TrainingError(EssgPerceptionError, RuntimeError):
    """A run directory that cannot be resumed with these settings."""


@dataclass(frozen=True)
class TrainConfig:
    """How a SegNet is trained (optimiser, loss weights, checkpoints, validation, threads)."""

    epochs: int = 4
    batch: int = 8
    lr: float = 2e-3
    weight_decay: float = 1e-4
    boundary_weight: float = 0.5
    boundary_pos_weight: float = 3.0
    max_class_weight: float = 10.0
    save_every: int = 100          # steps between resumable checkpoints
    val_frames: int = 200          # validation frames scored after each epoch (evenly spaced)
    seed: int = 0
    threads: int = 1               # on a shared 2-core box one thread is faster (no spinning workers)


@dataclass
class Tensors:
    """A split at the network's resolution, compact (uint8 colour, float16 depth, uint8 targets)."""

    rgb: np.ndarray         # (N, h, w, 3) uint8
    depth: np.ndarray       # (N, h, w) float16
    classes: np.ndarray     # (N, h/s, w/s) uint8: class index + 1, 0 = background (s = stem stride)
    boundary: np.ndarray    # (N, h/s, w/s) bool

    def __len__(self) -> int:
        return len(self.rgb)

    def batch(self, idx: np.ndarray, flip: np.ndarray | None = None, gain: np.ndarray | None = None):
        """Network input (B, 4, h, w), class targets and boundary targets of frames ``idx`` as tensors;
        ``flip`` (bool per frame) mirrors frames left-right, ``gain`` scales their colour."""
        xs = []
        for j, i in enumerate(idx.tolist()):
            rgb = self.rgb[i].astype(np.float32)
            if gain is not None:
                rgb = np.clip(rgb * gain[j], 0, 255)
            xs.append(input_tensor(rgb, self.depth[i]))
        x, y, b = np.stack(xs), self.classes[idx].astype(np.int64), self.boundary[idx].astype(np.float32)
        if flip is not None and flip.any():
            x[flip], y[flip], b[flip] = x[flip, :, :, ::-1], y[flip, :, ::-1], b[flip, :, ::-1]
        return (torch.from_numpy(np.ascontiguousarray(x)), torch.from_numpy(np.ascontiguousarray(y)),
                torch.from_numpy(np.ascontiguousarray(b)))


def load_tensors(root: Path, split: str, mc: SegNetConfig, scenes=None, progress: bool = True) -> Tensors:
    """Inputs at the network's input size, targets at its output size (input / stem stride)."""
    rgb, depth, classes, boundary = [], [], [], []
    for frames in tqdm(list(iter_split(root, split, scenes)), desc=f'load {split}', unit='scene', disable=not progress):
        size = network_size(frames.rgb.shape[1:3], mc.input_size, mc.multiple)
        out = (size[0] // mc.stem_stride, size[1] // mc.stem_stride)
        for i in range(len(frames)):
            r, d = resize_frame(frames.rgb[i], frames.depth[i].astype(np.float32), size)
            inst = cv2.resize(frames.instances[i], (out[1], out[0]), interpolation=cv2.INTER_NEAREST)
            rgb.append(r)
            depth.append(d.astype(np.float16))
            classes.append(frames.instance_class[inst].astype(np.uint8))
            boundary.append(boundary_target(inst))
    return Tensors(np.stack(rgb), np.stack(depth), np.stack(classes), np.stack(boundary))


def class_weights(classes: np.ndarray, max_weight: float) -> np.ndarray:
    """Median-frequency weights, square-rooted and clipped; classes never seen get weight 1."""
    counts = np.bincount(classes.ravel(), minlength=NUM_CLASSES).astype(np.float64)
    freq = counts / counts.sum()
    seen = counts > 0
    w = np.ones(NUM_CLASSES)
    w[seen] = np.sqrt(np.median(freq[seen]) / freq[seen])
    return np.clip(w, 1.0 / max_weight, max_weight).astype(np.float32)


def losses(model: SegNet, x, y, b, weights: torch.Tensor, tc: TrainConfig) -> tuple[torch.Tensor, dict]:
    """The training loss (class cross-entropy + ``boundary_weight`` x boundary BCE) and its parts as floats."""
    logits, boundary = model(x)
    ce = F.cross_entropy(logits, y, weight=weights)
    bce = F.binary_cross_entropy_with_logits(boundary[:, 0], b, pos_weight=torch.tensor(tc.boundary_pos_weight))
    return ce + tc.boundary_weight * bce, {'ce': float(ce.detach()), 'boundary': float(bce.detach())}


@torch.no_grad()
def validate(model: SegNet, val: Tensors, weights: torch.Tensor, tc: TrainConfig) -> dict:
    """Mean loss, pixel accuracy on object pixels and mean IoU over the classes present."""
    model.eval()
    idx = np.linspace(0, len(val) - 1, min(tc.val_frames, len(val))).round().astype(int)
    inter = np.zeros(NUM_CLASSES)
    union = np.zeros(NUM_CLASSES)
    total, correct, objects, loss = 0.0, 0, 0, 0.0
    for s in range(0, len(idx), 16):
        x, y, b = val.batch(idx[s:s + 16])
        logits, boundary = model(x)
        loss += float(F.cross_entropy(logits, y, weight=weights, reduction='mean')) * len(x)
        loss += tc.boundary_weight * float(F.binary_cross_entropy_with_logits(
            boundary[:, 0], b, pos_weight=torch.tensor(tc.boundary_pos_weight))) * len(x)
        pred = logits.argmax(1).numpy().ravel()
        true = y.numpy().ravel()
        obj = true > 0
        correct += int((pred[obj] == true[obj]).sum())
        objects += int(obj.sum())
        inter += np.bincount(true[pred == true], minlength=NUM_CLASSES)
        union += np.bincount(true, minlength=NUM_CLASSES) + np.bincount(pred, minlength=NUM_CLASSES)
        total += len(x)
    union -= inter
    present = union[1:] > 0
    model.train()
    return {'val_loss': loss / total, 'object_pixel_acc': correct / max(objects, 1),
            'miou': float((inter[1:][present] / union[1:][present]).mean()) if present.any() else 0.0}


def plot_history(history: dict, path: Path) -> None:
    """Plot the training loss, validation loss and validation scores of ``history`` to ``path`` (PNG)."""
    import matplotlib  # noqa: PLC0415  heavy: matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415  heavy: matplotlib
    steps = np.array(history['step'])
    loss = np.array(history['loss'])
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    if len(loss):
        k = max(1, len(loss) // 50)
        smooth = np.convolve(loss, np.ones(k) / k, mode='valid')
        a.plot(steps, loss, alpha=0.25, label='train (step)')
        a.plot(steps[k - 1:], smooth, label=f'train (mean of {k})')
    epochs = history['epochs']
    if epochs:
        a.plot([e['step'] for e in epochs], [e['val_loss'] for e in epochs], 'o-', label='validation')
        b.plot([e['epoch'] for e in epochs], [e['miou'] for e in epochs], 'o-', label='val mIoU (objects)')
        b.plot([e['epoch'] for e in epochs], [e['object_pixel_acc'] for e in epochs], 's-',
               label='val object pixel acc')
    a.set(xlabel='step', ylabel='loss', yscale='log')
    b.set(xlabel='epoch', ylim=(0, 1))
    for ax in (a, b):
        ax.grid(alpha=0.3)
    for ax in (a, b):
        if ax.get_legend_handles_labels()[0]:
            ax.legend()
    fig.suptitle('SegNet (SGGen detector) training')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def train(data: Path, run_dir: Path, tc: TrainConfig = TrainConfig(), mc: SegNetConfig | None = None,
          *, train_scenes=None, val_scenes=None, init: Path | None = None, progress: bool = True) -> Path:
    """Train (or resume) a SegNet; returns the path of the best weights (``best.pt``).

    ``init``: start from these SegNet weights (a second stage with a fresh learning-rate schedule)."""
    mc = mc or SegNetConfig()
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(tc.threads)
    settings = {'train': asdict(tc), 'model': mc.to_dict(), 'data': str(data), 'init': str(init or '')}
    settings_path = run_dir / 'settings.json'
    if settings_path.is_file():
        stored = json.loads(settings_path.read_text())
        if stored['model'] != json.loads(json.dumps(mc.to_dict())) or stored['train']['seed'] != tc.seed:
            raise TrainingError(f'{run_dir} holds a run with other settings ({stored}); use another --run')
    settings_path.write_text(json.dumps(settings, indent=1))
    tr = load_tensors(data, 'train', mc, train_scenes, progress)
    val = load_tensors(data, 'val', mc, val_scenes, progress)
    weights = torch.from_numpy(class_weights(tr.classes, tc.max_class_weight))
    torch.manual_seed(tc.seed)
    model = SegNet(mc)
    if init:
        start, _ = load_segnet(init)
        if start.config != mc:
            raise TrainingError(f'{init} is a {start.config}, not the {mc} of this run')
        model.load_state_dict(start.state_dict())
    opt = torch.optim.AdamW(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    steps_per_epoch = len(tr) // tc.batch
    total = steps_per_epoch * tc.epochs
    history = {'step': [], 'loss': [], 'ce': [], 'boundary': [], 'epochs': [], 'seconds': 0.0,
               'parameters': count_parameters(model), 'train_frames': len(tr), 'val_frames': len(val)}
    step = 0
    last = run_dir / 'last.pt'
    if last.is_file():
        ckpt = torch.load(last, map_location='cpu', weights_only=True)
        model.load_state_dict(ckpt['model'])
        opt.load_state_dict(ckpt['optimizer'])
        step, history = ckpt['step'], ckpt['history']
    model.train()

    def save() -> None:
        with atomic_path(last) as tmp:
            torch.save({'model': model.state_dict(), 'optimizer': opt.state_dict(), 'step': step,
                        'history': history, 'config': mc.to_dict()}, tmp)
        (run_dir / 'history.json').write_text(json.dumps(history))
        plot_history(history, run_dir / 'loss.png')

    bar = tqdm(total=total, initial=step, desc='train SegNet', unit='step', disable=not progress)
    t_start = time.time() - history['seconds']
    while step < total:
        epoch, within = divmod(step, steps_per_epoch)
        rng = np.random.default_rng(tc.seed * 1000 + epoch)     # the epoch's order: the same after a resume
        order = rng.permutation(len(tr))[:steps_per_epoch * tc.batch].reshape(steps_per_epoch, tc.batch)
        flips = rng.random(order.shape) < 0.5
        gains = rng.uniform(0.8, 1.2, order.shape)
        for s in range(within, steps_per_epoch):
            lr = tc.lr * 0.5 * (1 + math.cos(math.pi * step / total))
            for g in opt.param_groups:
                g['lr'] = lr
            x, y, b = tr.batch(order[s], flips[s], gains[s])
            loss, parts = losses(model, x, y, b, weights, tc)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            history['step'].append(step)
            history['loss'].append(float(loss.detach()))
            history['ce'].append(parts['ce'])
            history['boundary'].append(parts['boundary'])
            history['seconds'] = time.time() - t_start
            bar.update(1)
            bar.set_postfix(loss=f'{float(loss.detach()):.3f}', lr=f'{lr:.1e}')
            if step % tc.save_every == 0:
                save()
        scores = validate(model, val, weights, tc)
        history['epochs'].append({'epoch': epoch + 1, 'step': step, **scores, 'seconds': time.time() - t_start})
        bar.write(f'epoch {epoch + 1}: ' + ', '.join(f'{k} {v:.4f}' for k, v in scores.items()))
        save_checkpoint(model, run_dir / f'epoch_{epoch + 1}.pt', epoch=epoch + 1, scores=scores)
        if scores['val_loss'] <= min(e['val_loss'] for e in history['epochs']):
            save_checkpoint(model, run_dir / 'best.pt', epoch=epoch + 1, scores=scores)
        save()
    bar.close()
    return run_dir / 'best.pt'
