"""Perception by name and parameters: detectors, predicate predictors, and the whole local-graph set-up.

``PerceptionParams`` are the perception node's parameters; ``perception_from_params`` builds
the LocalGraphBuilder they describe. The node, offline replay and the commands all call it, so
a replayed bag runs exactly what the node ran (detector weights, class map, thresholds,
runtime, threads and grouping included).
"""
from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path

from essg_common.compute import limit_compute_threads
from essg_common.config import Config, param
from essg_common.share import package_root, share_dir
from essg_perception.backprojection import CloudParams
from essg_perception.detectors import Detector, DetectorError, RelClsDetector
from essg_perception.errors import EssgPerceptionError
from essg_perception.local_graph import LocalGraphBuilder
from essg_perception.predicates import GeometricPredictor, NoRelations, PredicatePredictor
from essg_perception.segment_detector import SegmentDetector

DETECTORS = ('relcls', 'learned', 'segments', 'segnet', 'torchvision', 'onnx')
LEARNED = 'segments'   # what 'learned' means: the shipped learned detector that was best on validation (docs/sggen.md)
PREDICTORS = ('gcn', 'geometric', 'none')
DEFAULT_GCN = 'lssg_gcn.pt'


class PerceptionConfigError(EssgPerceptionError, ValueError):
    """An unknown detector or predictor name, or a checkpoint that cannot be loaded."""


DEFAULT_DETECTOR = 'sggen_segnet.pt'
DEFAULT_SEGMENTS = 'sggen_segments.npz'


def make_detector(name: str, *, min_pixels: int = 50, weights: str | Path = '', class_map: str | Path = '',
                  score_threshold: float = 0.15, runtime: str = 'auto', device: str = 'cpu',
                  threads: int = 0, grouping: str = 'objectness', merge_threshold: float | None = None) -> Detector:
    """A detector by name (docs/sggen.md):

    - ``relcls``: the frame's ground-truth instances (RelCls);
    - ``learned``: the shipped learned detector that did best on the validation floorplans (LEARNED);
    - ``segments``: the segment detector (geometric segments, learned merge and class models;
      ``weights``: a weights file of essg detector train-segments, default the shipped one;
      ``merge_threshold``: instead of the one it was trained with);
    - ``segnet``: the SegNet U-Net (``weights``: a SegNet checkpoint, default the shipped one;
      ``runtime`` auto / onnxruntime / torch; ``grouping`` class / objectness, see learned_detector);
    - ``torchvision``: a user's Mask R-CNN state dict (``weights``) with a ``class_map`` file;
    - ``onnx``: a user's ONNX instance segmentation model (``weights``) with a ``class_map`` file.
    """
    if name == 'relcls':
        return RelClsDetector(min_pixels=min_pixels)
    if name == 'learned':
        name = LEARNED
    if name == 'segnet':
        from essg_perception.learned_detector import (  # noqa: PLC0415  heavy: torch / onnxruntime
            InstanceParams,
            LearnedDetector,
            LearnedDetectorError,
        )
        if device != 'cpu':
            raise PerceptionConfigError(f'the SegNet detector runs on cpu; device {device!r} is not supported')
        path = Path(weights) if str(weights) else default_checkpoint(DEFAULT_DETECTOR)
        try:
            params = InstanceParams(min_pixels=min_pixels, score_threshold=score_threshold, grouping=grouping)
            return LearnedDetector.from_checkpoint(path, runtime=runtime, threads=threads, params=params)
        except LearnedDetectorError as exc:
            raise PerceptionConfigError(str(exc)) from exc
    if name == 'segments':
        path = Path(weights) if str(weights) else default_checkpoint(DEFAULT_SEGMENTS)
        if not path.is_file():
            raise PerceptionConfigError(f'segment detector weights {str(path)!r} not found (train them with '
                                        'essg detector train-segments)')
        try:
            merge = {} if merge_threshold is None else {'merge_threshold': float(merge_threshold)}
            return SegmentDetector.load(path, score_threshold=score_threshold, min_pixels=min_pixels, **merge)
        except DetectorError as exc:
            raise PerceptionConfigError(str(exc)) from exc
    if name in ('torchvision', 'onnx'):
        from essg_perception.user_detectors import (  # noqa: PLC0415  heavy: torch / onnxruntime
            OnnxDetector,
            TorchvisionDetector,
            UserModelError,
            load_class_map,
        )
        if not str(weights) or not Path(weights).is_file():
            raise PerceptionConfigError(f'detector {name!r} needs detector_weights: file {str(weights)!r} not found')
        try:
            cmap = load_class_map(class_map)
            if name == 'torchvision':
                return TorchvisionDetector(weights, cmap, score_threshold=score_threshold, min_pixels=min_pixels,
                                           device=device)
            if device != 'cpu':
                raise UserModelError(f'the onnx detector runs on onnxruntime\'s CPU provider; device {device!r}')
            return OnnxDetector(weights, cmap, score_threshold=score_threshold, min_pixels=min_pixels, threads=threads)
        except UserModelError as exc:
            raise PerceptionConfigError(str(exc)) from exc
    raise PerceptionConfigError(f'unknown detector {name!r}; one of {DETECTORS}')


def default_checkpoint(filename: str = DEFAULT_GCN) -> Path:
    """The checkpoint shipped in essg_perception's share/models/ directory (or the source tree's models/)."""
    return share_dir('essg_perception', package_root(__file__)) / 'models' / filename


def make_predictor(name: str, *, checkpoint: str | Path = '') -> PredicatePredictor:
    """The predicate predictor ``name`` ('geometric', 'none' or 'gcn', the GCN read from ``checkpoint``,
    by default the shipped one); raises PerceptionConfigError for an unknown name or unreadable checkpoint."""
    if name == 'geometric':
        return GeometricPredictor()
    if name == 'none':
        return NoRelations()
    if name == 'gcn':
        from essg_perception.gcn_numpy import GCNWeightsError  # noqa: PLC0415
        from essg_perception.gcn_predictor import GCNPredictor, load_inference_gcn  # noqa: PLC0415  torch if no export
        path = Path(checkpoint) if checkpoint else default_checkpoint()
        try:
            return GCNPredictor(load_inference_gcn(path))
        except (OSError, KeyError, RuntimeError, EOFError, pickle.UnpicklingError, GCNWeightsError) as exc:
            raise PerceptionConfigError(f'cannot load the GCN checkpoint {path}: {exc}') from exc   # a crafted file
    raise PerceptionConfigError(f'unknown predicate predictor {name!r}; one of {PREDICTORS}')


_CLOUD = CloudParams()


@dataclass(frozen=True)
class PerceptionParams(Config):
    """The perception node's parameters (ros2_ws/params/perception.yaml; docs/perception.md, docs/sggen.md)."""

    detector: str = param('relcls', 'relcls (ground-truth instances of the frame), learned (the shipped SGGen '
                          'detector, today segments), segments, segnet, '
                          'torchvision (a Mask R-CNN state dict) or onnx (an ONNX instance model); see docs/sggen.md',
                          choices=DETECTORS)
    detector_weights: str = param('', 'learned / segments: a weights file of essg detector train-segments, '
                                  'segnet: a SegNet checkpoint (empty: the shipped one); torchvision / onnx: '
                                  'the model file')
    detector_class_map: str = param('', "torchvision / onnx: YAML or JSON file from the model's class indices to "
                                    'our labels')
    detector_runtime: str = param('auto', 'segnet: auto (onnxruntime, else torch), onnxruntime or torch',
                                  choices=('auto', 'onnxruntime', 'torch'))
    score_threshold: float = param(0.15, 'learned / torchvision / onnx: detections scoring below are dropped',
                                   low=0.0, high=1.0)
    device: str = param('cpu', 'where the detector runs: cpu (torchvision also cuda[:N] where torch sees a GPU)')
    instance_grouping: str = param('objectness', 'segnet: objectness (object regions labelled by their mean '
                                   'class distribution) or class (regions of one predicted class)',
                                   choices=('objectness', 'class'))
    detector_threads: int = param(1, "segnet / onnx: CPU threads of the network (0 = the runtime's default; 1 is "
                                  'fastest for the small SegNet)', low=0)
    compute_threads: int = param(1, 'torch, OpenCV and BLAS threads of the process (0: their default, one per '
                                 'core): the GCN, a torch detector (over detector_threads; onnxruntime keeps '
                                 "detector_threads) and the segment detector's numpy. 1: the nodes share the cores, "
                                 'and a second thread spin-waits for more CPU than it saves. It also decides the '
                                 "last bits of BLAS sums, so replay uses the recorded value (essg_common.compute)",
                                 low=0)
    min_pixels: int = param(50, 'smallest instance (pixels) that becomes an object (every detector)', low=1)
    predictor: str = param('gcn', 'predicate predictor: gcn (learned), geometric (rules on observed boxes) or none',
                           choices=PREDICTORS)
    gcn_checkpoint: str = param('', 'GCN weights; empty: the checkpoint shipped with essg_perception')
    voxel_size: float = param(_CLOUD.voxel_size, 'voxel grid of object clouds (m)', low=0.0, low_exclusive=True)
    max_depth: float = param(_CLOUD.max_depth, 'depth returns beyond this are ignored (m)', low=0.0,
                             low_exclusive=True)
    min_points: int = param(_CLOUD.min_points, 'objects with fewer cloud points are dropped', low=1)
    depth_view_binning: int = param(6, "the local graph carries the frame's depth binned by this factor (300 x 300 "
                                    '-> 50 x 50), for the global graph\'s negative evidence; 0: none', low=0)
    publish_cloud: bool = param(True, 'publish the semantic PointCloud2 for viewers')
    frame_reliability: str = param('reliable', 'QoS reliability of the frame subscription: reliable (lock-step) '
                                   'or best_effort', choices=('reliable', 'best_effort'))

    def cloud(self) -> CloudParams:
        """How instance masks become object clouds."""
        return CloudParams(voxel_size=self.voxel_size, max_depth=self.max_depth, min_points=self.min_points)


def perception_from_params(params: PerceptionParams) -> LocalGraphBuilder:
    """The detector, predicate predictor and back-projection ``params`` describe (PerceptionConfigError)."""
    detector = make_detector(params.detector, min_pixels=params.min_pixels, weights=params.detector_weights,
                             class_map=params.detector_class_map, score_threshold=params.score_threshold,
                             runtime=params.detector_runtime, device=params.device, threads=params.detector_threads,
                             grouping=params.instance_grouping)
    builder = LocalGraphBuilder(detector, make_predictor(params.predictor, checkpoint=params.gcn_checkpoint),
                                params.cloud(), view_binning=params.depth_view_binning)
    limit_compute_threads(params.compute_threads)   # once the networks' libraries are loaded
    return builder
