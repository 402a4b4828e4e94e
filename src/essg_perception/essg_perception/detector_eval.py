"""Mask AP and per-class recall of a detector on rendered frames (COCO-style, numpy, no pycocotools).

For every class and IoU threshold, detections of all frames are ranked by score; each is matched
greedily to the unmatched ground-truth mask of its class with the highest IoU in its frame
(a true positive when that IoU reaches the threshold). Ground-truth objects smaller than
``min_pixels`` are "crowd": a detection whose best match is one of them is neither a true nor a
false positive (COCO's ignore rule). AP is the area under the interpolated precision-recall
curve sampled at 101 recall points; mAP averages over the classes with ground truth;
AP@[.5:.95] averages the thresholds 0.50, 0.55, ..., 0.95.
"""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from essg_graph.labels import OBJECT_CLASSES
from essg_perception.errors import EssgPerceptionError

THRESHOLDS = tuple(np.round(np.arange(0.5, 0.951, 0.05), 2).tolist())
RECALL_POINTS = np.linspace(0, 1, 101)


class EvaluationError(EssgPerceptionError, ValueError):
    """Masks whose shapes disagree, or an empty evaluation."""


@dataclass
class FrameResult:
    """One frame: the detections (label, score, mask) and the ground truth (label, mask)."""

    detections: list[tuple[str, float, np.ndarray]]
    ground_truth: list[tuple[str, np.ndarray]]


@dataclass
class DetectionMetrics:
    """Mask AP and recall of a detector over a set of frames, overall and per class."""

    ap50: float
    ap: float                                          # AP@[.5:.95]
    per_class_ap50: dict[str, float]
    per_class_recall: dict[str, float]                 # at IoU 0.5 and the detector's own threshold
    gt_counts: dict[str, int]
    det_counts: dict[str, int]
    frames: int
    recall50: float = 0.0                              # over all ground-truth objects
    precision50: float = 0.0                           # over all detections
    extra: dict = field(default_factory=dict)

    def table(self, top: int | None = None) -> list[tuple[str, int, int, float, float]]:
        """(class, GT objects, detections, AP50, recall) sorted by GT objects, most first."""
        rows = [(c, n, self.det_counts.get(c, 0), self.per_class_ap50.get(c, 0.0), self.per_class_recall.get(c, 0.0))
                for c, n in sorted(self.gt_counts.items(), key=lambda kv: (-kv[1], kv[0]))]
        return rows[:top] if top else rows


def mask_iou(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """(P, G) IoU of two stacks of boolean masks (P, H, W) and (G, H, W)."""
    if pred.shape[1:] != gt.shape[1:]:
        raise EvaluationError(f'mask shapes {pred.shape[1:]} and {gt.shape[1:]} differ')
    if not len(pred) or not len(gt):
        return np.zeros((len(pred), len(gt)))
    p = pred.reshape(len(pred), -1).astype(np.float32)
    g = gt.reshape(len(gt), -1).astype(np.float32)
    inter = p @ g.T
    union = p.sum(1)[:, None] + g.sum(1)[None, :] - inter
    return inter / np.maximum(union, 1)


def average_precision(tp: np.ndarray, scores: np.ndarray, n_gt: int) -> float:
    """COCO 101-point interpolated AP of ranked detections (``tp`` bool, ignored ones already removed)."""
    if n_gt == 0:
        return float('nan')
    if len(tp) == 0:
        return 0.0
    order = np.argsort(-scores, kind='stable')
    tp = tp[order].astype(np.float64)
    ctp, cfp = np.cumsum(tp), np.cumsum(1 - tp)
    recall = ctp / n_gt
    precision = ctp / np.maximum(ctp + cfp, 1e-9)
    precision = np.maximum.accumulate(precision[::-1])[::-1]   # monotone envelope
    idx = np.searchsorted(recall, RECALL_POINTS, side='left')
    return float(np.where(idx < len(precision), precision[np.minimum(idx, len(precision) - 1)], 0.0).mean())


@dataclass
class FrameMatches:
    """One frame reduced to what AP needs: per detection its label, score, rank among the frame's
    detections of its label, IoUs with the frame's ground truth of that label and their crowd flags."""

    entries: list[tuple[str, float, int, np.ndarray, np.ndarray]]
    gt_counts: dict[str, int]


def match_frame(fr: FrameResult, min_pixels: int = 50) -> FrameMatches:
    """IoUs of one frame's detections with its ground truth, class by class (the masks can then go)."""
    entries, gt_counts = [], {}
    for label in sorted({lbl for lbl, _ in fr.ground_truth} | {lbl for lbl, _, _ in fr.detections}):
        gts = [m for lbl, m in fr.ground_truth if lbl == label]
        crowd = np.array([m.sum() < min_pixels for m in gts], bool)
        gt_counts[label] = int((~crowd).sum())
        ds = [(s, m) for lbl, s, m in fr.detections if lbl == label]
        if not ds:
            continue
        gstack = np.stack(gts) if gts else np.zeros((0,) + ds[0][1].shape, bool)
        ious = mask_iou(np.stack([m for _, m in ds]), gstack)
        for rank, i in enumerate(np.argsort([-s for s, _ in ds], kind='stable').tolist()):
            entries.append((label, float(ds[i][0]), rank, ious[i], crowd))
    return FrameMatches(entries, gt_counts)


def evaluate_frames(results: list[FrameResult], min_pixels: int = 50) -> DetectionMetrics:
    """Mask AP@0.5, AP@[.5:.95], per-class AP@0.5 and recall over frames."""
    return evaluate_matches([match_frame(r, min_pixels) for r in results])


def evaluate_matches(frames: list[FrameMatches], score_threshold: float = 0.0) -> DetectionMetrics:
    """The metrics of matched frames, counting only detections scoring at least ``score_threshold``."""
    if not frames:
        raise EvaluationError('no frames to evaluate')
    # per class: (score, IoUs with the frame's GT of the class, their crowd flags, frame, rank in frame)
    dets: dict[str, list[tuple]] = defaultdict(list)
    gt_counts: dict[str, int] = defaultdict(int)
    det_counts: dict[str, int] = defaultdict(int)
    for f, fm in enumerate(frames):
        for label, n in fm.gt_counts.items():
            gt_counts[label] += n
        for label, score, rank, ious, crowd in fm.entries:
            if score >= score_threshold:
                det_counts[label] += 1
                dets[label].append((score, ious, crowd, f, rank))
    per_thr_ap: dict[float, dict[str, float]] = {}
    tp_total50 = 0
    det_total50 = 0
    recall: dict[str, float] = {}
    for thr in THRESHOLDS:
        aps = {}
        for label in gt_counts:
            tp, scores = _class_tp(dets.get(label, []), thr)
            aps[label] = average_precision(tp, scores, gt_counts[label])
            if thr == 0.5:
                tp_total50 += int(tp.sum())
                det_total50 += len(tp)
                if gt_counts[label]:
                    recall[label] = float(tp.sum()) / gt_counts[label]
        per_thr_ap[thr] = {c: v for c, v in aps.items() if not np.isnan(v)}
    ap50 = per_thr_ap[0.5]
    mean = [np.mean(list(per_thr_ap[t].values())) for t in THRESHOLDS if per_thr_ap[t]]
    n_gt = sum(gt_counts.values())
    return DetectionMetrics(ap50=float(np.mean(list(ap50.values()))) if ap50 else 0.0,
                            ap=float(np.mean(mean)) if mean else 0.0, per_class_ap50=ap50,
                            per_class_recall=recall, gt_counts={c: n for c, n in gt_counts.items() if n},
                            det_counts=dict(det_counts), frames=len(frames),
                            recall50=tp_total50 / max(n_gt, 1), precision50=tp_total50 / max(det_total50, 1))


def _class_tp(entries: list, thr: float) -> tuple[np.ndarray, np.ndarray]:
    """Greedy matching per frame in score order; returns tp flags and scores of non-ignored detections."""
    by_frame: dict[int, list] = defaultdict(list)
    for e in entries:
        by_frame[e[3]].append(e)
    tps, scores = [], []
    for frame_entries in by_frame.values():
        frame_entries.sort(key=lambda e: e[4])            # score order within the frame
        taken = np.zeros(len(frame_entries[0][1]), bool)
        for score, ious, crowd, _, _ in frame_entries:
            cand = np.where(taken | crowd, -1.0, ious)
            j = int(cand.argmax()) if len(cand) else -1
            if j >= 0 and cand[j] >= thr:
                taken[j] = True
                tps.append(True)
            elif crowd.any() and ious[crowd].max() >= thr:
                continue                                   # it found a tiny (crowd) object: ignored
            else:
                tps.append(False)
            scores.append(score)
    return np.array(tps, bool), np.array(scores, float)


def frames_of_dataset(detector, frames, min_pixels: int = 50) -> list[FrameMatches]:
    """Run ``detector`` on every frame of a SceneFrames (essg_perception.detection_dataset, with the camera pose
    of each viewpoint) and match (ground-truth objects under ``min_pixels`` are crowd)."""
    out = []
    for i in range(len(frames)):
        dets = [(d.label, d.score, d.mask) for d in detector.detect(frames.frame(i))]
        gts = [(OBJECT_CLASSES[c - 1], m) for c, m in frames.ground_truth(i, 1)]
        out.append(match_frame(FrameResult(dets, gts), min_pixels))
    return out
