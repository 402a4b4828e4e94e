"""The segment detector (SGGen): geometric segments of the RGB-D frame, merged and classified by learned models.

``essg_perception.segments`` cuts a frame into surface patches and agglomerates them with the
*merge model* (same object or not, for every pair of adjacent regions); the *class model* then
gives every merged region a distribution over the object classes plus "no object" (walls,
floor, counter carcasses, fragments). Regions whose best class is an object class with enough
probability become instances. Both models are small multi-layer perceptrons over hand-made
features (shape, height above the floor, normals, colour and its spread, image extent),
trained on the simulator's frames by ``essg detector train-segments``
(essg_perception.train_segments); inference is numpy only (no torch at run time).

The weights file is a ``.npz`` of plain arrays (read with ``allow_pickle=False``: loading a
model never runs code): ``merge_*`` layer weights and input normalisation, the same as
``class0_*`` .. ``class{k-1}_*`` for an ensemble of ``class_models`` = k class models (their
probabilities are averaged), ``classes`` (class index + 1 of each output; 0 = no object) and
``config`` (JSON).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from essg_graph.labels import OBJECT_CLASSES
from essg_perception.detectors import Detector, DetectorError, Instance
from essg_perception.frame import Frame
from essg_perception.segments import (
    CONTEXT_FEATURES,
    REGION_FEATURES,
    SHAPE_FEATURES,
    Patches,
    PatchStats,
    SegmentParams,
    context_features,
    merge_regions,
    region_features,
    shape_features,
)

FORMAT = 'essg-segment-detector-2'   # 2: the class model also sees shape, appearance and context features
CLASS_FEATURES = REGION_FEATURES + 1 + SHAPE_FEATURES + CONTEXT_FEATURES


def signed_log(x: np.ndarray) -> np.ndarray:
    """sign(x) log(1 + |x|): features of very different scales (pixels, metres, colours) for an MLP."""
    return np.sign(x) * np.log1p(np.abs(x))


@dataclass
class Mlp:
    """A multi-layer perceptron with ReLU hidden layers and softmax outputs, on normalised signed-log inputs."""

    weights: list[np.ndarray]
    biases: list[np.ndarray]
    mean: np.ndarray
    scale: np.ndarray

    def probabilities(self, x: np.ndarray) -> np.ndarray:
        """(N, outputs) softmax probabilities of (N, inputs) raw features."""
        h = ((signed_log(np.asarray(x, np.float32)) - self.mean) / self.scale).astype(np.float32)
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = h @ w + b
            if i < len(self.weights) - 1:
                np.maximum(h, 0.0, out=h)
        h -= h.max(axis=1, keepdims=True)
        np.exp(h, out=h)
        return h / h.sum(axis=1, keepdims=True)

    def arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """The model as named arrays (for a .npz file)."""
        out = {f'{prefix}_mean': self.mean, f'{prefix}_scale': self.scale}
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            out[f'{prefix}_w{i}'], out[f'{prefix}_b{i}'] = w, b
        return out

    @classmethod
    def from_arrays(cls, arrays, prefix: str) -> Mlp:
        """The model stored under ``prefix`` (DetectorError when a layer is missing or inconsistent)."""
        weights, biases = [], []
        while f'{prefix}_w{len(weights)}' in arrays:
            weights.append(np.asarray(arrays[f'{prefix}_w{len(weights)}'], np.float32))
            biases.append(np.asarray(arrays[f'{prefix}_b{len(biases)}'], np.float32))
        if not weights:
            raise DetectorError(f'no {prefix} model in the weights file')
        for a, b in zip(weights, weights[1:]):
            if a.shape[1] != b.shape[0]:
                raise DetectorError(f'{prefix} model: layer shapes {a.shape} and {b.shape} do not chain')
        return cls(weights, biases, np.asarray(arrays[f'{prefix}_mean'], np.float32),
                   np.asarray(arrays[f'{prefix}_scale'], np.float32))


@dataclass(frozen=True)
class SegmentDetectorConfig:
    """How frames are segmented and merged, and which regions become instances."""

    segments: SegmentParams = SegmentParams()
    merge_threshold: float = 0.8      # regions merge when the merge model says "same" this likely (0.5 chains objects)
    levels: int = 2                   # rounds of merging
    score_threshold: float = 0.15     # a region is an instance when its best object class is this likely
    min_pixels: int = 50              # ... and it covers at least this many pixels
    top_classes: int = 5              # entries kept in an instance's class_scores

    def to_json(self) -> str:
        """The configuration as JSON (stored in the weights file)."""
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str, **overrides) -> SegmentDetectorConfig:
        """The configuration of a weights file, with ``overrides`` (e.g. the node's thresholds)."""
        values = json.loads(text)
        values['segments'] = SegmentParams(**values.get('segments', {}))
        return cls(**{**values, **overrides})


def class_features(patches: Patches, stats: PatchStats, mapping: np.ndarray, n: int) -> np.ndarray:
    """(n, CLASS_FEATURES) class-model features of merged regions: their statistics, patch count, point
    spread and appearance, and their surroundings (essg_perception.segments)."""
    patches_per_region = np.bincount(mapping[1:], minlength=n + 1)[1:].astype(np.float32)
    base = region_features(stats, mapping, n)
    return np.concatenate([base, patches_per_region[:, None], shape_features(stats, mapping, n),
                           context_features(patches, mapping, base)], axis=1)


class SegmentDetector(Detector):
    """Geometric segments merged and classified by the two models of a weights file."""

    name = 'segments'

    def __init__(self, merge: Mlp, classify: Mlp | list[Mlp], classes: np.ndarray, config: SegmentDetectorConfig):
        members = classify if isinstance(classify, list) else [classify]
        if not members:
            raise DetectorError('no class model')
        self.merge, self.members, self.classes, self.config = merge, members, np.asarray(classes), config
        for m in members:
            if m.weights[0].shape[0] != CLASS_FEATURES:
                raise DetectorError(f'class model takes {m.weights[0].shape[0]} features, not {CLASS_FEATURES}: '
                                    'retrain it (essg detector train-segments)')
            if m.weights[-1].shape[1] != len(self.classes):
                raise DetectorError(f'class model has {m.weights[-1].shape[1]} outputs for {len(self.classes)} '
                                    'classes')
        self.object_columns = np.flatnonzero(self.classes > 0)

    def class_probabilities(self, features: np.ndarray) -> np.ndarray:
        """(n, classes) mean of the class models' probabilities (an ensemble of seeds ranks better)."""
        prob = self.members[0].probabilities(features)
        for m in self.members[1:]:
            prob += m.probabilities(features)
        return prob / len(self.members)

    @classmethod
    def load(cls, path: str | Path, **overrides) -> SegmentDetector:
        """A detector from a weights file (DetectorError when missing, foreign or malformed)."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            digest = hashlib.sha256(path.read_bytes())
        except (OSError, ValueError) as exc:
            raise DetectorError(f'cannot read segment detector weights {path}: {exc}') from None
        if str(arrays.get('format', '')) != FORMAT:
            raise DetectorError(f'{path} is not a segment detector weights file (format {FORMAT})')
        config = SegmentDetectorConfig.from_json(str(arrays['config']), **overrides)
        members = [Mlp.from_arrays(arrays, f'class{k}') for k in range(int(arrays.get('class_models', 1)))]
        detector = cls(Mlp.from_arrays(arrays, 'merge'), members, arrays['classes'], config)
        digest.update(config.to_json().encode())
        detector.fingerprint = digest.hexdigest()[:16]
        return detector

    def save(self, path: str | Path) -> Path:
        """Write the weights file (plain arrays)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        members = {k: v for i, m in enumerate(self.members) for k, v in m.arrays(f'class{i}').items()}
        np.savez_compressed(path, format=np.array(FORMAT), config=np.array(self.config.to_json()),
                            classes=self.classes, class_models=np.array(len(self.members)),
                            **self.merge.arrays('merge'), **members)
        return path

    def regions(self, frame: Frame) -> tuple[Patches, PatchStats, np.ndarray, int, np.ndarray]:
        """(patches, their stats, region label image, number of regions, patch -> region) of a frame."""
        c = self.config
        patches = Patches(frame, c.segments)
        stats = PatchStats(patches)
        labels, n, mapping = merge_regions(patches, stats, lambda f: self.merge.probabilities(f)[:, 1],
                                           threshold=c.merge_threshold, levels=c.levels)
        return patches, stats, labels, n, mapping

    def detect(self, frame: Frame) -> list[Instance]:
        """The instances of a frame: merged regions whose best object class passes the thresholds."""
        c = self.config
        patches, stats, labels, n, mapping = self.regions(frame)
        if n == 0:
            return []
        prob = self.class_probabilities(class_features(patches, stats, mapping, n))
        objects = prob[:, self.object_columns]
        best = objects.argmax(axis=1)
        score = objects[np.arange(n), best]
        pixels = np.bincount(labels.ravel(), minlength=n + 1)[1:]
        out = []
        for r in np.flatnonzero((score >= c.score_threshold) & (pixels >= c.min_pixels)).tolist():
            top = np.argsort(-objects[r])[:c.top_classes]
            mass = objects[r, top].sum()
            scores = {OBJECT_CLASSES[int(self.classes[self.object_columns[k]]) - 1]: float(objects[r, k] / mass)
                      for k in top.tolist() if objects[r, k] > 0}
            label = OBJECT_CLASSES[int(self.classes[self.object_columns[best[r]]]) - 1]
            out.append(Instance(instance_id=len(out) + 1, label=label, score=float(score[r]), mask=labels == r + 1,
                                class_scores=scores))
        return out
