"""The detector interface and the RelCls detector (ground-truth instances of the frame).

A detector turns a Frame into Instances: a label, a confidence, a class score distribution
and a pixel mask each. RelCls (paper §6.2) hands the agent the ground-truth masks and labels
of the visible objects; learned detectors (SGGen) plug into the same interface.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from essg_perception.backprojection import mask_window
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
        self._window: tuple[slice, slice] | None = None
        self._pixels: int | None = None

    @property
    def window(self) -> tuple[slice, slice] | None:
        """The mask's bounding box as (rows, cols) slices, None for an empty mask (computed once: the
        per-object work of a frame then runs on the box, not the whole image, which at 640x480 was
        most of perception's time)."""
        if self._window is None and self._pixels != 0:
            self._window = mask_window(self.mask)
            if self._window is None:
                self._pixels = 0
        return self._window

    @property
    def pixel_count(self) -> int:
        """Pixels in the mask."""
        if self._pixels is None:
            window = self.window
            self._pixels = 0 if window is None else int(self.mask[window].sum())
        return self._pixels

    def box2d(self) -> tuple[int, int, int, int]:
        """(x_offset, y_offset, width, height) of the mask, as sensor_msgs/RegionOfInterest."""
        window = self.window
        if window is None:
            return 0, 0, 0, 0
        rows, cols = window
        return cols.start, rows.start, cols.stop - cols.start, rows.stop - rows.start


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
        counts = np.bincount(frame.instances.ravel())   # O(pixels): np.unique sorted them (5 ms at 640x480)
        out = []
        for inst_id in np.flatnonzero(counts >= self.min_pixels).tolist():
            if inst_id == 0 or inst_id not in frame.instance_labels:
                continue
            out.append(Instance(instance_id=inst_id, label=frame.instance_labels[inst_id], score=1.0,
                                mask=frame.instances == inst_id,
                                object_id=frame.instance_object_ids.get(inst_id, '')))
        return out
