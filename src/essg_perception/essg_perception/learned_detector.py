"""The SGGen detector: SegNet's per-pixel classes and boundaries, turned into instances.

The frame is resized so its longer side is the network's ``input_size`` (RGB area-averaged, depth
nearest); the network gives class probabilities and a boundary probability per pixel. Instances
are the connected regions of one class after cutting along predicted boundaries and depth
discontinuities; the cut pixels go back to the nearest region of their class. Each instance's
``class_scores`` is the mean class distribution over its pixels (background removed, renormalised);
its label the most likely class, its score that class's mean probability. ``class_scores`` keeps the
``top_classes`` most likely classes, renormalised to sum to 1. Masks are upsampled
(nearest) to the frame's resolution.

The network runs on onnxruntime (default; several times faster on CPU) or torch.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage

from essg_common.files import atomic_path, file_sha256
from essg_common.onnx_models import add_metadata, cpu_session
from essg_graph.labels import OBJECT_CLASSES
from essg_perception.detectors import Detector, Instance
from essg_perception.errors import EssgPerceptionError
from essg_perception.frame import Frame
from essg_perception.segnet import SegNetError, input_tensor, load_segnet, network_size, resize_frame

DEFAULT_CHECKPOINT = 'sggen_segnet.pt'
RUNTIMES = ('auto', 'onnxruntime', 'torch')
GROUPINGS = ('class', 'objectness')


class LearnedDetectorError(EssgPerceptionError, RuntimeError):
    """The learned detector cannot be built (missing checkpoint, failed export, bad runtime name)."""


@dataclass(frozen=True)
class InstanceParams:
    """How per-pixel predictions become instances (docs/sggen.md)."""

    boundary_threshold: float = 0.5   # boundary probability above which a pixel separates instances
    depth_jump: float = 0.10          # m: neighbours further apart in depth than this ...
    depth_jump_rel: float = 0.04      # ... and than this fraction of their depth are on different objects
    regrow_pixels: int = 2            # cut pixels within this distance rejoin a region of their class
    min_pixels: int = 50              # at the frame's resolution, like RelCls
    score_threshold: float = 0.15     # instances whose label scores below are dropped (best F1 on val)
    top_classes: int = 5              # entries kept in class_scores
    grouping: str = 'objectness'      # 'objectness': regions of any object class, labelled by their mean
                                      # distribution (best on val); 'class': regions of one predicted class

    def __post_init__(self) -> None:
        if self.grouping not in GROUPINGS:
            raise LearnedDetectorError(f'grouping {self.grouping!r}; one of {GROUPINGS}')


def softmax(logits: np.ndarray, axis: int = 0) -> np.ndarray:
    """Softmax of ``logits`` along ``axis`` (shifted by the maximum, so it does not overflow)."""
    z = logits - logits.max(axis=axis, keepdims=True)
    np.exp(z, out=z)
    z /= z.sum(axis=axis, keepdims=True)
    return z


def depth_edges(depth: np.ndarray, jump: float, rel: float) -> np.ndarray:
    """(h, w) bool: pixels next to a depth discontinuity (either side); NaN next to a hit counts too."""
    d = np.nan_to_num(depth.astype(np.float32), nan=0.0)
    edges = np.zeros(d.shape, bool)
    for a, b, sl_a, sl_b in ((d[1:, :], d[:-1, :], np.s_[1:, :], np.s_[:-1, :]),
                             (d[:, 1:], d[:, :-1], np.s_[:, 1:], np.s_[:, :-1])):
        diff = np.abs(a - b)
        cut = (diff > jump) & (diff > rel * np.maximum(a, b))
        edges[sl_a] |= cut
        edges[sl_b] |= cut
    return edges


def segment_instances(probs: np.ndarray, boundary: np.ndarray, depth: np.ndarray,
                      params: InstanceParams = InstanceParams()) -> tuple[np.ndarray, list[np.ndarray]]:
    """Instance map (h, w) int32 (0 = none, k = instance k) and each instance's mean class distribution.

    ``probs`` (C, h, w) class probabilities (class 0 = background), ``boundary`` (h, w) probability.
    """
    classes = probs.argmax(0)
    if params.grouping == 'objectness':   # one "object" class: the votes of the region decide its label
        classes = (classes > 0).astype(classes.dtype)
    cut = (boundary > params.boundary_threshold) | depth_edges(depth, params.depth_jump, params.depth_jump_rel)
    regions = np.zeros(classes.shape, np.int32)
    region_class = [0]
    for c in np.unique(classes[classes > 0]).tolist():
        labels, n = ndimage.label((classes == c) & ~cut)   # 4-connectivity: diagonal touches stay apart
        if n:
            regions[labels > 0] = labels[labels > 0] + len(region_class) - 1
            region_class.extend([c] * n)
    region_class = np.array(region_class)
    if len(region_class) > 1 and params.regrow_pixels > 0:
        _regrow(regions, classes, region_class, params.regrow_pixels)
    flat = regions.ravel()
    counts = np.bincount(flat, minlength=len(region_class))
    sums = np.stack([np.bincount(flat, weights=p.ravel(), minlength=len(region_class)) for p in probs], 1)
    dists = [sums[k] / max(counts[k], 1) for k in range(len(region_class))]
    return regions, dists


def _regrow(regions: np.ndarray, classes: np.ndarray, region_class: np.ndarray, pixels: int) -> None:
    """Cut pixels rejoin the nearest region of their own class within ``pixels`` (in place), so the
    cuts do not erode the masks."""
    orphans = (regions == 0) & (classes > 0)
    for c in np.unique(classes[orphans]).tolist():
        own = np.isin(regions, np.flatnonzero(region_class == c)) if (region_class == c).any() else None
        if own is None:
            continue
        dist, (iy, ix) = ndimage.distance_transform_edt(~own, return_indices=True)
        fill = orphans & (classes == c) & (dist <= pixels)
        regions[fill] = regions[iy[fill], ix[fill]]


def instances_from_regions(regions: np.ndarray, dists: list[np.ndarray], shape: tuple[int, int],
                           params: InstanceParams = InstanceParams()) -> list[Instance]:
    """Instances at the frame's resolution ``shape`` from segment_instances' output."""
    h, w = shape
    up = regions if regions.shape == (h, w) else cv2.resize(regions, (w, h), interpolation=cv2.INTER_NEAREST)
    counts = np.bincount(up.ravel(), minlength=len(dists))
    out: list[Instance] = []
    for k in range(1, len(dists)):
        if counts[k] < params.min_pixels:
            continue
        objects = dists[k][1:]
        if float(objects.sum()) <= 0:
            continue
        best = int(objects.argmax())
        score = float(objects[best])        # mean probability of the label (background included in the mass)
        if score < params.score_threshold:
            continue
        top = [i for i in np.argsort(-objects)[:params.top_classes].tolist() if objects[i] > 0]
        mass = float(objects[top].sum())   # the top classes, renormalised: a vote of the instance's full weight
        class_scores = {OBJECT_CLASSES[i]: float(objects[i] / mass) for i in top}
        out.append(Instance(instance_id=len(out) + 1, label=OBJECT_CLASSES[best], score=score, mask=up == k,
                            class_scores=class_scores))
    return out


class TorchRuntime:
    """SegNet on torch (CPU)."""

    name = 'torch'

    def __init__(self, model, threads: int = 0):
        import torch  # noqa: PLC0415  heavy: torch
        if threads:
            torch.set_num_threads(threads)
        self.model = model.eval()

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Class logits and boundary logits of a (B, 4, H, W) float32 input, as arrays."""
        import torch  # noqa: PLC0415  heavy: torch
        with torch.inference_mode():
            logits, boundary = self.model(torch.from_numpy(x))
        return logits.numpy(), boundary.numpy()


class OnnxRuntime:
    """SegNet (or any network with its signature) on onnxruntime's CPU provider."""

    name = 'onnxruntime'

    def __init__(self, path: str | Path, threads: int = 0):
        self.path = Path(path)
        self.session = cpu_session(path, threads, LearnedDetectorError)
        self.input = self.session.get_inputs()[0].name

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Class logits and boundary logits of a (B, 4, H, W) float32 input (the model's first two outputs)."""
        logits, boundary = self.session.run(None, {self.input: x})[:2]
        return logits, boundary


def export_onnx(model, path: str | Path, input_size: int = 160, metadata: dict[str, str] | None = None) -> Path:
    """SegNet -> ONNX (opset 17, dynamic height and width): input ``input`` (1, 4, H, W) float32,
    outputs ``classes`` (1, C, H/s, W/s) logits and ``boundary`` (1, 1, H/s, W/s) logits; ``metadata``
    goes into the file's metadata_props (the source checkpoint's digest, the input size)."""
    import torch  # noqa: PLC0415  heavy: torch
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    x = torch.zeros(1, model.config.in_channels, input_size, input_size)
    axes = {'input': {2: 'height', 3: 'width'}, 'classes': {2: 'out_height', 3: 'out_width'},
            'boundary': {2: 'out_height', 3: 'out_width'}}
    with atomic_path(path) as tmp, warnings.catch_warnings():
        warnings.simplefilter('ignore')   # the TorchScript exporter's deprecation notice
        torch.onnx.export(model.eval(), (x,), str(tmp), dynamo=False, opset_version=17, input_names=['input'],
                          output_names=['classes', 'boundary'], dynamic_axes=axes)
        add_metadata(tmp, {'input_size': str(input_size), **(metadata or {})})
    return path


def file_digest(path: Path) -> str:
    """The first 16 hex digits of the file's SHA-256."""
    return file_sha256(path)[:16]


def onnx_metadata(path: Path) -> dict[str, str]:
    """The metadata_props of an ONNX file as a dict (empty when the file cannot be read)."""
    import onnx  # noqa: PLC0415  heavy: onnx
    try:
        return {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}
    except Exception:   # an unreadable file has no usable metadata
        return {}


def onnx_for(checkpoint: Path, model, input_size: int, cache_dir: Path | None = None) -> Path:
    """The ONNX export of ``checkpoint``: ``<name>.onnx`` beside it when that file was exported from
    this very checkpoint (its metadata holds the checkpoint's digest), else exported once into
    ``cache_dir`` (default ``~/.cache/essg``), keyed by the digest."""
    digest = file_digest(checkpoint)
    beside = checkpoint.with_suffix('.onnx')
    if beside.is_file() and onnx_metadata(beside).get('checkpoint_sha256') == digest:
        return beside
    cache_dir = Path(cache_dir) if cache_dir else Path.home() / '.cache' / 'essg'
    target = cache_dir / f'{checkpoint.stem}-{digest}.onnx'
    if not target.is_file():
        export_onnx(model, target, input_size, {'checkpoint_sha256': digest})
    return target


class LearnedDetector(Detector):
    """SegNet instances (SGGen): needs only RGB and depth, never the frame's ground truth."""

    name = 'segnet'

    def __init__(self, runtime, input_size: int, params: InstanceParams = InstanceParams(), multiple: int = 16):
        self.runtime = runtime
        self.input_size = int(input_size)
        self.multiple = int(multiple)
        self.params = params

    @classmethod
    def from_checkpoint(cls, path: str | Path, *, runtime: str = 'auto', params: InstanceParams = InstanceParams(),
                        threads: int = 0, onnx_cache: Path | None = None) -> LearnedDetector:
        """A detector from SegNet weights, on onnxruntime ('auto' falls back to torch when the ONNX
        export or load fails) or torch; raises LearnedDetectorError for an unknown runtime or unreadable weights."""
        if runtime not in RUNTIMES:
            raise LearnedDetectorError(f'unknown runtime {runtime!r}; one of {RUNTIMES}')
        path = Path(path).resolve()   # a symlinked install: the .onnx beside the real file
        try:
            model, _ = load_segnet(path)
        except SegNetError as exc:
            raise LearnedDetectorError(str(exc)) from None
        size, multiple = model.config.input_size, model.config.multiple
        if runtime in ('auto', 'onnxruntime'):
            try:
                return cls(OnnxRuntime(onnx_for(path, model, size, onnx_cache), threads), size, params, multiple)
            except Exception as exc:   # export or load failed: torch still works (auto) or say why
                if runtime == 'onnxruntime':
                    raise LearnedDetectorError(f'{path}: no ONNX runtime: {exc}') from exc
        return cls(TorchRuntime(model, threads), size, params, multiple)

    @property
    def runtime_name(self) -> str:
        """Name of the runtime the network runs on ('onnxruntime' or 'torch')."""
        return self.runtime.name

    def predict(self, frame: Frame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Class probabilities (C, h, w), boundary probabilities (h, w) and depth (h, w) at the network's
        output resolution (its input size over the stem stride)."""
        size = network_size(frame.shape, self.input_size, self.multiple)
        rgb, depth = resize_frame(frame.rgb, frame.depth, size)
        logits, boundary = self.runtime(input_tensor(rgb, depth)[None])
        h, w = logits.shape[2:]
        if (h, w) != depth.shape:
            depth = cv2.resize(frame.depth.astype(np.float32), (w, h), interpolation=cv2.INTER_NEAREST)
        return softmax(logits[0].astype(np.float32)), 1.0 / (1.0 + np.exp(-boundary[0, 0])), depth

    def detect(self, frame: Frame) -> list[Instance]:
        """The instances SegNet finds in ``frame`` (RGB and depth only), at the frame's resolution."""
        probs, boundary, depth = self.predict(frame)
        regions, dists = segment_instances(probs, boundary, depth, self.params)
        return instances_from_regions(regions, dists, frame.shape, self.params)
