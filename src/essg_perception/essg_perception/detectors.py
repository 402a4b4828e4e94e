"""The detector interface and the RelCls detector (ground-truth instances of the frame).

A detector turns a Frame into Instances: a label, a confidence, a class score distribution
and a pixel mask each. RelCls (paper §6.2) hands the agent the ground-truth masks and labels
of the visible objects; learned detectors (SGGen) plug into the same interface.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from essg_perception.errors import EssgPerceptionError
from essg_perception.frame import Frame


class DetectorError(EssgPerceptionError, RuntimeError):
    """A detector cannot run on this frame (e.g. RelCls without ground-truth instances)."""


@dataclass
class Instance:
    """One detected object instance in a frame."""

    instance_id: int                 # 1..65535, unique in the frame
    label: str                       # most likely class
    score: float                     # confidence of `label`
    mask: np.ndarray                 # (H, W) bool
    class_scores: dict[str, float] = field(default_factory=dict)  # distribution (defaults to {label: score})
    object_id: str = ''              # ground-truth object id when known (RelCls), for diagnostics only

    def __post_init__(self) -> None:
        if not self.class_scores:
            self.class_scores = {self.label: float(self.score)}

    @property
    def pixel_count(self) -> int:
        """Pixels in the mask."""
        return int(self.mask.sum())

    def box2d(self) -> tuple[int, int, int, int]:
        """(x_offset, y_offset, width, height) of the mask, as sensor_msgs/RegionOfInterest."""
        ys, xs = np.nonzero(self.mask)
        if len(xs) == 0:
            return 0, 0, 0, 0
        return int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)


class Detector(ABC):
    """Finds object instances in a frame."""

    name: str = 'detector'
    # what makes its output (weights file and thresholds) in a few hex digits, '' when unknown: files of
    # detections made by another detector (essg_policy.detector_nodes) are recomputed, not reused
    fingerprint: str = ''

    @abstractmethod
    def detect(self, frame: Frame) -> list[Instance]:
        """The instances of ``frame``, in a deterministic order."""


class RelClsDetector(Detector):
    """Ground-truth instances: every labelled object with at least ``min_pixels`` visible pixels."""

    name = 'relcls'

    def __init__(self, min_pixels: int = 50):
        if min_pixels < 1:
            raise ValueError(f'min_pixels must be >= 1, got {min_pixels}')
        self.min_pixels = int(min_pixels)

    def detect(self, frame: Frame) -> list[Instance]:
        """The labelled instances of ``frame`` with at least ``min_pixels`` pixels, in instance id order;
        raises DetectorError when the frame has no ground-truth instance image."""
        if frame.instances is None:
            raise DetectorError('RelCls needs the ground-truth instance image; this frame has none '
                                '(a robot or SGGen frame): choose a learned detector')
        ids, counts = np.unique(frame.instances, return_counts=True)
        out = []
        for inst_id, count in zip(ids.tolist(), counts.tolist()):
            if inst_id == 0 or count < self.min_pixels or inst_id not in frame.instance_labels:
                continue
            out.append(Instance(instance_id=inst_id, label=frame.instance_labels[inst_id], score=1.0,
                                mask=frame.instances == inst_id,
                                object_id=frame.instance_object_ids.get(inst_id, '')))
        return out
