"""Training of the segment detector (essg_perception.segment_detector) on the detector dataset's frames.

Three passes over the training frames, each written to the run directory once (a stopped run
resumes at the first pass without its file):

1. ``pairs0.npz``: every adjacent patch pair of level 0 with its target (both patches mostly
   cover the same object); the level-0 merge model is trained on them;
2. ``pairs.npz``: the pairs of every merge level, the regions merged by the level-0 model (so
   later levels see the merges the detector will make); the merge model is trained on them;
3. ``segments.npz``: the regions merged by the merge model, with the class of the object most
   of each covers, the fraction it covers (purity) and its IoU with that object; the class model
   is trained on them, a region counting as its object's class when ``purity`` and ``iou`` reach
   the label rule's thresholds, else as "no object".

The class model is an ensemble of ``class_models`` MLPs of consecutive seeds (their
probabilities averaged). All are MLPs trained with AdamW, a one-cycle schedule, on signed-log
standardised features (torch; inference is numpy). ``detector.npz`` in the run directory is the result.
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from essg_common.files import atomic_path, atomic_write
from essg_perception.detection_dataset import SceneFrames, iter_split
from essg_perception.errors import EssgPerceptionError
from essg_perception.segment_detector import (
    CLASS_FEATURES,
    Mlp,
    SegmentDetector,
    SegmentDetectorConfig,
    class_features,
    signed_log,
)
from essg_perception.segments import MergeLevel, Patches, PatchStats, merge_regions


class SegmentTrainingError(EssgPerceptionError, RuntimeError):
    """The training data cannot be made or a run directory is inconsistent."""


@dataclass(frozen=True)
class SegmentTrainConfig:
    """What the segment detector is trained on and how."""

    frame_stride: int = 2          # every n-th frame of each training scene (merge pairs)
    segment_stride: int = 1        # every n-th frame for the class model's regions
    hidden: int = 256              # MLP hidden width (two hidden layers)
    epochs_merge: int = 15
    epochs_class: int = 8          # more overfits: validation AP@0.5 0.29 at 8 epochs, 0.28 at 15, 0.26 at 30
    class_models: int = 3          # class models of seeds seed, seed + 1, ...: their mean ranks better
    lr: float = 2e-3
    batch: int = 512
    min_purity: float = 0.6        # label rule: a region counts as its object's class when it is at least this pure
    min_iou: float = 0.0           # ... and overlaps the object at least this much (0.5: whole objects only)
    threads: int = 1
    seed: int = 0


def _majority(labels: np.ndarray, n: int, instances: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per region 0..n: the instance most of it covers, the fraction it covers, and the joint pixel counts."""
    m = int(instances.max()) + 1
    joint = np.bincount(labels.ravel().astype(np.int64) * m + instances.ravel(), minlength=(n + 1) * m)
    joint = joint.reshape(n + 1, m)
    return joint.argmax(axis=1), joint.max(axis=1) / np.maximum(joint.sum(axis=1), 1), joint


def _pair_targets(level: MergeLevel, instances: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(same object, weight) of each adjacent pair of a merge level: weight = the purer side's purity."""
    major, purity, _ = _majority(level.labels, level.n, instances)
    a, b = level.pairs[:, 0], level.pairs[:, 1]
    same = (major[a] == major[b]) & (major[a] > 0)
    return same.astype(np.int64), np.minimum(purity[a], purity[b])


def _frames(data: Path, split: str, stride: int):
    for frames in iter_split(data, split):
        for i in range(0, len(frames), stride):
            yield frames, i


def _count(data: Path, split: str, stride: int) -> int:
    return sum((len(f) + stride - 1) // stride for f in iter_split(data, split))


def pair_data(data: Path, detector: SegmentDetector | None, config: SegmentDetectorConfig, stride: int,
              levels: int, desc: str) -> dict[str, np.ndarray]:
    """Features and targets of the adjacent pairs of every merge level over the training frames."""
    xs, ys, ws = [], [], []
    for frames, i in tqdm(_frames(data, 'train', stride), total=_count(data, 'train', stride), desc=desc,
                          unit='frame'):
        patches = Patches(frames.frame(i), config.segments)
        instances = frames.instances[i]

        def record(level: MergeLevel, instances=instances) -> np.ndarray | None:
            same, weight = _pair_targets(level, instances)
            xs.append(level.features)
            ys.append(same)
            ws.append(weight)
            return None if detector is not None else same.astype(np.float64)

        merge = (lambda f: detector.merge.probabilities(f)[:, 1]) if detector is not None else None
        merge_regions(patches, PatchStats(patches), merge, threshold=config.merge_threshold, levels=levels,
                      on_level=record)
    return {'x': np.concatenate(xs), 'y': np.concatenate(ys), 'w': np.concatenate(ws)}


def segment_data(data: Path, detector: SegmentDetector, stride: int) -> dict[str, np.ndarray]:
    """Class-model features of the regions the detector merges, with (class + 1, purity, IoU) of each."""
    xs, targets = [], []
    for frames, i in tqdm(_frames(data, 'train', stride), total=_count(data, 'train', stride), desc='segments',
                          unit='frame'):
        patches, stats, labels, n, mapping = detector.regions(frames.frame(i))
        if n == 0:
            continue
        xs.append(class_features(patches, stats, mapping, n))
        targets.append(region_targets(frames, i, labels, n))
    return {'x': np.concatenate(xs), 't': np.concatenate(targets)}


def region_targets(frames: SceneFrames, i: int, labels: np.ndarray, n: int) -> np.ndarray:
    """(n, 3) float32: class index + 1 of the object most of each region covers (0: structure), purity, IoU."""
    instances = frames.instances[i]
    major, purity, joint = _majority(labels, n, instances)
    gt_pixels = np.bincount(instances.ravel(), minlength=joint.shape[1])
    r = np.arange(1, n + 1)
    k = major[r]
    inter = joint[r, k]
    iou = np.where(k > 0, inter / np.maximum(joint[r].sum(axis=1) + gt_pixels[k] - inter, 1), 0.0)
    cls = np.where(k > 0, frames.instance_class[k], 0)
    return np.stack([cls, purity[r], iou], axis=1).astype(np.float32)


def fit_mlp(x: np.ndarray, y: np.ndarray, outputs: int, *, weights: np.ndarray | None = None, hidden: int,
            epochs: int, lr: float, batch: int, seed: int, desc: str) -> Mlp:
    """An MLP (two hidden ReLU layers) fitted by weighted cross-entropy; returned as numpy arrays."""
    torch.manual_seed(seed)
    z = signed_log(x.astype(np.float32))
    mean, scale = z.mean(axis=0), z.std(axis=0) + 1e-6
    xt = torch.from_numpy(((z - mean) / scale).astype(np.float32))
    yt = torch.from_numpy(y.astype(np.int64))
    wt = torch.from_numpy((weights if weights is not None else np.ones(len(y))).astype(np.float32))
    net = torch.nn.Sequential(torch.nn.Linear(x.shape[1], hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, hidden),
                              torch.nn.ReLU(), torch.nn.Linear(hidden, outputs))
    optimizer = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    steps = epochs * ((len(y) + batch - 1) // batch)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=lr, total_steps=steps)
    generator = torch.Generator().manual_seed(seed)
    for _ in tqdm(range(epochs), desc=desc, unit='epoch'):
        order = torch.randperm(len(y), generator=generator)
        for start in range(0, len(y), batch):
            j = order[start:start + batch]
            loss = (torch.nn.functional.cross_entropy(net(xt[j]), yt[j], reduction='none') * wt[j]).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            schedule.step()
    layers = [m for m in net if isinstance(m, torch.nn.Linear)]
    return Mlp([m.weight.detach().numpy().T.copy() for m in layers], [m.bias.detach().numpy().copy() for m in layers],
               mean.astype(np.float32), scale.astype(np.float32))


def class_targets(targets: np.ndarray, config: SegmentTrainConfig) -> tuple[np.ndarray, np.ndarray]:
    """(classes, output index of every region): a region is its object's class under the label rule, else 0."""
    cls, purity, iou = targets[:, 0].astype(np.int64), targets[:, 1], targets[:, 2]
    label = np.where((cls > 0) & (purity >= config.min_purity) & (iou >= config.min_iou), cls, 0)
    classes = np.unique(np.concatenate([[0], label]))
    return classes, np.searchsorted(classes, label)


def _cached(path: Path, make) -> dict[str, np.ndarray]:
    if path.is_file():
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    arrays = make()
    with atomic_path(path) as tmp:
        np.savez(tmp, **arrays)
    return arrays


def train_segment_detector(data: Path, run: Path, config: SegmentTrainConfig | None = None,
                           detector_config: SegmentDetectorConfig | None = None, merge: Mlp | None = None) -> Path:
    """Train both models; write ``run/detector.npz`` (and ``run/report.json``); return its path.

    With ``merge`` (another detector's merge model) the two pair passes are skipped and only the
    class models are trained, on the regions that model merges at ``detector_config``'s threshold.
    """
    tc = config or SegmentTrainConfig()
    dc = detector_config or SegmentDetectorConfig()
    run = Path(run)
    run.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(max(1, tc.threads))
    out = run / 'detector.npz'
    if out.is_file():
        return out
    t0 = time.perf_counter()
    mlp = dict(hidden=tc.hidden, lr=tc.lr, batch=tc.batch, seed=tc.seed)
    counts = {}
    if merge is None:
        merge, counts = _train_merge(data, run, tc, dc, mlp)
    merged = SegmentDetector(merge, _placeholder(), np.array([0]), dc)
    seg = _cached(run / 'segments.npz', lambda: segment_data(data, merged, tc.segment_stride))
    classes, target = class_targets(seg['t'], tc)
    members = [fit_mlp(seg['x'], target, len(classes), epochs=tc.epochs_class, desc=f'class model {k + 1}',
                       **{**mlp, 'seed': tc.seed + k}) for k in range(tc.class_models)]
    detector = SegmentDetector(merge, members, classes, dc)
    with atomic_path(out) as tmp:
        detector.save(tmp)
    report = {'train': asdict(tc), 'detector': json.loads(dc.to_json()), **counts, 'segments': len(seg['t']),
              'classes': int(len(classes) - 1),
              'object_segments': int((target > 0).sum()), 'seconds': time.perf_counter() - t0}
    atomic_write(run / 'report.json', json.dumps(report, indent=1))
    return out


def train_detector_file(data: Path, run: Path, config: SegmentTrainConfig | None = None,
                        detector_config: SegmentDetectorConfig | None = None, merge_from: Path | None = None,
                        detect_merge_threshold: float | None = None) -> Path:
    """train_segment_detector with the merge model of the detector file ``merge_from`` (if given); with
    ``detect_merge_threshold`` it also writes ``run/detector_merge<t>.npz``, the same models merging at that
    threshold. Returns the weights file to use (`essg detector train-segments` and `essg reproduce`)."""
    merge = SegmentDetector.load(merge_from).merge if merge_from else None
    out = train_segment_detector(data, run, config, detector_config, merge)
    if detect_merge_threshold is None:
        return out
    detector = SegmentDetector.load(out, merge_threshold=detect_merge_threshold)
    return detector.save(Path(run) / f'detector_merge{detect_merge_threshold:g}.npz')


def _train_merge(data: Path, run: Path, tc: SegmentTrainConfig, dc: SegmentDetectorConfig, mlp: dict
                 ) -> tuple[Mlp, dict[str, int]]:
    """The merge model of the two pair passes, and their pair counts."""
    p0 = _cached(run / 'pairs0.npz', lambda: pair_data(data, None, dc, tc.frame_stride, 1, 'pairs (level 0)'))
    merge0 = fit_mlp(p0['x'], p0['y'], 2, weights=p0['w'], epochs=tc.epochs_merge, desc='merge model 0', **mlp)
    first = SegmentDetector(merge0, _placeholder(), np.array([0]), dc)
    pairs = _cached(run / 'pairs.npz', lambda: pair_data(data, first, dc, tc.frame_stride, dc.levels, 'pairs'))
    merge = fit_mlp(pairs['x'], pairs['y'], 2, weights=pairs['w'], epochs=tc.epochs_merge, desc='merge model', **mlp)
    return merge, {'pairs0': len(p0['y']), 'pairs': len(pairs['y'])}


def _placeholder() -> Mlp:
    """A class model that says "no object" (the merge passes do not classify)."""
    return Mlp([np.zeros((CLASS_FEATURES, 1), np.float32)], [np.zeros(1, np.float32)],
               np.zeros(CLASS_FEATURES, np.float32), np.ones(CLASS_FEATURES, np.float32))
