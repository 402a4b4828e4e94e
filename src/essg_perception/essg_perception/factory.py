"""Detectors and predicate predictors by name, as the node's parameters and the commands choose them."""
from __future__ import annotations

from pathlib import Path

from essg_perception.detectors import Detector, RelClsDetector
from essg_perception.predicates import GeometricPredictor, NoRelations, PredicatePredictor

DETECTORS = ('relcls',)
PREDICTORS = ('gcn', 'geometric', 'none')
DEFAULT_GCN = 'lssg_gcn.pt'


class PerceptionConfigError(ValueError):
    """An unknown detector or predictor name, or a checkpoint that cannot be loaded."""


def make_detector(name: str, *, min_pixels: int = 50) -> Detector:
    if name == 'relcls':
        return RelClsDetector(min_pixels=min_pixels)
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
