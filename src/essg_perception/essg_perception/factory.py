"""Detectors and predicate predictors by name, as the node's parameters and the commands choose them."""
from __future__ import annotations

from pathlib import Path

from essg_perception.detectors import Detector, RelClsDetector
from essg_perception.predicates import GeometricPredictor, NoRelations, PredicatePredictor

DETECTORS = ('relcls', 'learned', 'torchvision', 'onnx')
PREDICTORS = ('gcn', 'geometric', 'none')
DEFAULT_GCN = 'lssg_gcn.pt'


class PerceptionConfigError(ValueError):
    """An unknown detector or predictor name, or a checkpoint that cannot be loaded."""


DEFAULT_DETECTOR = 'sggen_segnet.pt'


def make_detector(name: str, *, min_pixels: int = 50, weights: str | Path = '', class_map: str | Path = '',
                  score_threshold: float = 0.15, runtime: str = 'auto', device: str = 'cpu',
                  threads: int = 0, grouping: str = 'objectness') -> Detector:
    """A detector by name (docs/sggen.md):

    - ``relcls``: the frame's ground-truth instances (RelCls);
    - ``learned``: the SGGen SegNet (``weights``: a SegNet checkpoint, default the shipped one;
      ``runtime`` auto / onnxruntime / torch; ``grouping`` class / objectness, see learned_detector);
    - ``torchvision``: a user's Mask R-CNN state dict (``weights``) with a ``class_map`` file;
    - ``onnx``: a user's ONNX instance segmentation model (``weights``) with a ``class_map`` file.
    """
    if name == 'relcls':
        return RelClsDetector(min_pixels=min_pixels)
    if name == 'learned':
        from essg_perception.learned_detector import InstanceParams, LearnedDetector, LearnedDetectorError
        if device != 'cpu':
            raise PerceptionConfigError(f'the learned detector runs on cpu; device {device!r} is not supported')
        path = Path(weights) if str(weights) else default_checkpoint(DEFAULT_DETECTOR)
        try:
            params = InstanceParams(min_pixels=min_pixels, score_threshold=score_threshold, grouping=grouping)
            return LearnedDetector.from_checkpoint(path, runtime=runtime, threads=threads, params=params)
        except LearnedDetectorError as exc:
            raise PerceptionConfigError(str(exc)) from exc
    if name in ('torchvision', 'onnx'):
        from essg_perception.user_detectors import OnnxDetector, TorchvisionDetector, UserModelError, load_class_map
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
    """The checkpoint shipped in essg_perception's share/models/ directory."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    try:
        return Path(get_package_share_directory('essg_perception')) / 'models' / filename
    except PackageNotFoundError:  # running from a source tree
        return Path(__file__).resolve().parents[1] / 'models' / filename


def make_predictor(name: str, *, checkpoint: str | Path = '') -> PredicatePredictor:
    if name == 'geometric':
        return GeometricPredictor()
    if name == 'none':
        return NoRelations()
    if name == 'gcn':
        from essg_perception.gcn_predictor import GCNPredictor, load_gcn
        path = Path(checkpoint) if checkpoint else default_checkpoint()
        try:
            return GCNPredictor(load_gcn(path))
        except (OSError, KeyError, RuntimeError) as exc:
            raise PerceptionConfigError(f'cannot load the GCN checkpoint {path}: {exc}') from exc
    raise PerceptionConfigError(f'unknown predicate predictor {name!r}; one of {PREDICTORS}')
