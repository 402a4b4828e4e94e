"""A user's own instance segmentation model as a detector: torchvision Mask R-CNN weights or an ONNX file.

Both need a class-map file (YAML or JSON) from the model's class indices to our labels
(``essg_graph.labels.OBJECT_CLASSES``); detections of indices the map does not name are dropped::

    architecture: maskrcnn_resnet50_fpn   # torchvision only: see ARCHITECTURES
    num_classes: 91                       # torchvision only: the box predictor's outputs, background included
    min_size: 480                         # torchvision only, optional: the model's resize (default 800)
    max_size: 640                         # torchvision only, optional (default 1333)
    mask_threshold: 0.5                   # optional: mask probability that is inside
    mean: [0.0, 0.0, 0.0]                 # ONNX only, optional: input = (rgb / 255 - mean) / std
    std: [1.0, 1.0, 1.0]
    classes:                              # model class index -> our label (null: drop)
      62: Chair
      63: Sofa

The ONNX signature is torchvision's Mask R-CNN export: one input, float32 (1, 3, H, W) RGB
(H and W fixed in the file, or dynamic: then the frame's own size), outputs ``boxes`` (N, 4),
``labels`` (N,) int, ``scores`` (N,) and ``masks`` (N, 1, H, W) probabilities, found by these
names or, failing that, in this order. Overlapping masks go to the higher-scoring detection.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from essg_graph.labels import CLASS_INDEX, OBJECT_CLASSES
from essg_perception.detectors import Detector, Instance
from essg_perception.errors import EssgPerceptionError
from essg_perception.frame import Frame

ARCHITECTURES = ('maskrcnn_resnet50_fpn', 'maskrcnn_resnet50_fpn_v2', 'maskrcnn_mobilenet_v3_large_fpn')
ONNX_OUTPUTS = ('boxes', 'labels', 'scores', 'masks')


class UserModelError(EssgPerceptionError, ValueError):
    """A class map, weights file or ONNX model that cannot be used; the message names the value."""


@dataclass
class ClassMap:
    """The model's class indices -> our labels, and the model's settings from the same file."""

    classes: dict[int, str]
    architecture: str = 'maskrcnn_resnet50_fpn'
    num_classes: int = 0
    min_size: int = 800
    max_size: int = 1333
    mask_threshold: float = 0.5
    mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    std: tuple[float, float, float] = (1.0, 1.0, 1.0)
    source: str = ''
    dropped: list = field(default_factory=list)

    def label(self, index: int) -> str | None:
        """Our label of the model's class ``index``, or None when the class is not mapped."""
        return self.classes.get(int(index))


def load_class_map(path: str | Path) -> ClassMap:
    """Read and check a class-map file (YAML or JSON)."""
    path = Path(path)
    if not str(path) or not path.is_file():
        raise UserModelError(f'class map {str(path)!r} not found (detector_class_map)')
    text = path.read_text()
    try:
        if path.suffix == '.json':
            data = json.loads(text)
        else:
            import yaml  # noqa: PLC0415  optional: may be missing
            data = yaml.safe_load(text)
    except Exception as exc:   # yaml and json raise their own types
        raise UserModelError(f'{path}: not valid YAML/JSON: {exc}') from None
    if not isinstance(data, dict) or not isinstance(data.get('classes'), dict) or not data['classes']:
        raise UserModelError(f'{path}: needs a non-empty "classes" mapping (model index -> label)')
    classes, dropped = {}, []
    for key, label in data['classes'].items():
        try:
            index = int(key)
        except (TypeError, ValueError):
            raise UserModelError(f'{path}: class index {key!r} is not an integer') from None
        if label is None:
            dropped.append(index)
            continue
        if label not in CLASS_INDEX:
            raise UserModelError(f'{path}: label {label!r} (model class {index}) is not one of our '
                                 f'{len(OBJECT_CLASSES)} classes (essg_graph.labels)')
        classes[index] = label
    cm = ClassMap(classes=classes, source=str(path), dropped=dropped)
    for key in ('architecture', 'num_classes', 'min_size', 'max_size', 'mask_threshold'):
        if key in data:
            setattr(cm, key, type(getattr(cm, key))(data[key]))
    for key in ('mean', 'std'):
        if key in data:
            values = tuple(float(v) for v in data[key])
            if len(values) != 3:
                raise UserModelError(f'{path}: {key} needs 3 values, got {data[key]!r}')
            setattr(cm, key, values)
    if any(s == 0 for s in cm.std):
        raise UserModelError(f'{path}: std {cm.std} has a zero')
    return cm


def instances_from_detections(boxes_labels_scores_masks, class_map: ClassMap, shape: tuple[int, int],
                              score_threshold: float, min_pixels: int) -> list[Instance]:
    """Instances from Mask R-CNN outputs: mapped labels only, above the threshold, masks made disjoint."""
    _, labels, scores, masks = boxes_labels_scores_masks
    h, w = shape
    taken = np.zeros((h, w), bool)
    out: list[Instance] = []
    for i in np.argsort(-np.asarray(scores, float), kind='stable').tolist():
        label = class_map.label(int(labels[i]))
        score = float(scores[i])
        if label is None or score < score_threshold:
            continue
        m = np.asarray(masks[i]).reshape(masks[i].shape[-2:]).astype(np.float32)
        if m.shape != (h, w):
            m = cv2.resize(m, (w, h), interpolation=cv2.INTER_LINEAR)
        mask = (m > class_map.mask_threshold) & ~taken
        if mask.sum() < min_pixels:
            continue
        taken |= mask
        out.append(Instance(instance_id=len(out) + 1, label=label, score=score, mask=mask))
    return out


def build_torchvision(class_map: ClassMap):
    """The architecture named in the class map, randomly initialised (weights=None, weights_backbone=None)."""
    from torchvision.models import detection  # noqa: PLC0415  heavy: torch
    if class_map.architecture not in ARCHITECTURES:
        raise UserModelError(f'{class_map.source}: architecture {class_map.architecture!r}; one of {ARCHITECTURES}')
    if class_map.num_classes < 2:
        raise UserModelError(f'{class_map.source}: num_classes (background included) must be >= 2, '
                             f'got {class_map.num_classes}')
    kw = dict(num_classes=class_map.num_classes, min_size=class_map.min_size, max_size=class_map.max_size)
    if class_map.architecture == 'maskrcnn_resnet50_fpn':
        return detection.maskrcnn_resnet50_fpn(weights=None, weights_backbone=None, **kw)
    if class_map.architecture == 'maskrcnn_resnet50_fpn_v2':
        return detection.maskrcnn_resnet50_fpn_v2(weights=None, weights_backbone=None, **kw)
    from torchvision.models.detection.anchor_utils import AnchorGenerator  # noqa: PLC0415  heavy: torch
    from torchvision.models.detection.backbone_utils import mobilenet_backbone  # noqa: PLC0415  heavy: torch
    backbone = mobilenet_backbone(backbone_name='mobilenet_v3_large', weights=None, fpn=True, trainable_layers=6)
    anchors = AnchorGenerator(sizes=((32, 64, 128, 256, 512),) * 3, aspect_ratios=((0.5, 1.0, 2.0),) * 3)
    return detection.MaskRCNN(backbone, rpn_anchor_generator=anchors, **kw)


class TorchvisionDetector(Detector):
    """A user's torchvision Mask R-CNN state dict with a class map."""

    name = 'torchvision'

    def __init__(self, weights: str | Path, class_map: ClassMap, *, score_threshold: float = 0.5,
                 min_pixels: int = 50, device: str = 'cpu'):
        import torch  # noqa: PLC0415  heavy: torch
        self.class_map, self.score_threshold, self.min_pixels = class_map, float(score_threshold), int(min_pixels)
        self.device = torch.device(check_device(device))
        self.model = build_torchvision(class_map)
        try:
            state = torch.load(weights, map_location='cpu', weights_only=True)
        except Exception as exc:   # torch raises several types for unreadable files
            raise UserModelError(f'cannot read the torchvision weights {weights}: {exc}') from None
        if isinstance(state, dict) and ('model' in state or 'state_dict' in state):
            state = state.get('model', state.get('state_dict'))
        try:
            self.model.load_state_dict(state)
        except (RuntimeError, TypeError, AttributeError) as exc:
            raise UserModelError(f'{weights} does not fit {class_map.architecture} with num_classes '
                                 f'{class_map.num_classes}: {str(exc)[:300]}') from None
        self.model.eval().to(self.device)

    def detect(self, frame: Frame) -> list[Instance]:
        """The mapped instances the model finds in ``frame``'s RGB above the score threshold."""
        import torch  # noqa: PLC0415  heavy: torch
        x = torch.from_numpy(np.ascontiguousarray(frame.rgb)).permute(2, 0, 1).float().div(255).to(self.device)
        with torch.inference_mode():
            out = self.model([x])[0]
        arrays = [out[k].cpu().numpy() for k in ONNX_OUTPUTS]
        return instances_from_detections(arrays, self.class_map, frame.shape, self.score_threshold, self.min_pixels)


class OnnxDetector(Detector):
    """A user's ONNX instance segmentation model (torchvision Mask R-CNN signature) with a class map."""

    name = 'onnx'

    def __init__(self, path: str | Path, class_map: ClassMap, *, score_threshold: float = 0.5,
                 min_pixels: int = 50, threads: int = 0):
        import onnxruntime as ort  # noqa: PLC0415  heavy: onnxruntime
        self.class_map, self.score_threshold, self.min_pixels = class_map, float(score_threshold), int(min_pixels)
        options = ort.SessionOptions()
        options.log_severity_level = 3
        if threads:
            options.intra_op_num_threads = threads
        try:
            self.session = ort.InferenceSession(str(path), options, providers=['CPUExecutionProvider'])
        except Exception as exc:   # onnxruntime raises its own types
            raise UserModelError(f'onnxruntime cannot load {path}: {exc}') from None
        inputs = self.session.get_inputs()
        if len(inputs) != 1 or len(inputs[0].shape) != 4:
            raise UserModelError(f'{path}: expected one (1, 3, H, W) input, got '
                                 f'{[(i.name, i.shape) for i in inputs]}')
        self.input = inputs[0].name
        dims = inputs[0].shape[2:]
        self.fixed = tuple(dims) if all(isinstance(d, int) for d in dims) else None
        names = [o.name for o in self.session.get_outputs()]
        if len(names) < 4:
            raise UserModelError(f'{path}: expected outputs {ONNX_OUTPUTS}, got {names}')
        self.outputs = list(ONNX_OUTPUTS) if set(ONNX_OUTPUTS) <= set(names) else names[:4]

    def detect(self, frame: Frame) -> list[Instance]:
        """The mapped instances the model finds in ``frame``'s RGB above the score threshold."""
        rgb = frame.rgb
        if self.fixed and rgb.shape[:2] != self.fixed:
            rgb = cv2.resize(rgb, (self.fixed[1], self.fixed[0]), interpolation=cv2.INTER_AREA)
        x = rgb.astype(np.float32) / 255.0
        x = (x - np.array(self.class_map.mean, np.float32)) / np.array(self.class_map.std, np.float32)
        boxes, labels, scores, masks = self.session.run(self.outputs, {self.input: x.transpose(2, 0, 1)[None]})
        return instances_from_detections((boxes, labels, scores, masks), self.class_map, frame.shape,
                                         self.score_threshold, self.min_pixels)


def check_device(device: str) -> str:
    """'cpu', or 'cuda' / 'cuda:N' where torch sees a GPU."""
    if device == 'cpu':
        return device
    if device.startswith('cuda'):
        import torch  # noqa: PLC0415  heavy: torch
        if not torch.cuda.is_available():
            raise UserModelError(f'device {device!r}: torch sees no CUDA device here; use cpu')
        return device
    raise UserModelError(f'device {device!r}: cpu or cuda[:N]')
