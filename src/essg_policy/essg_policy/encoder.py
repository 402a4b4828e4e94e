"""The visual encoder of the policy: a ResNet-18 (torchvision's block topology), trained on the simulator's frames.

No pretrained weights can be downloaded here, so the ResNet is trained from scratch on the
training floorplans' frames with a multi-label task: which object classes are visible (at
least ``min_pixels`` pixels) in the frame. The task was chosen because it is exactly the
visual knowledge the exploration needs (what is in view, so what is not yet), needs no extra
labels (the cache's visibility data), and forces features that separate object classes
rather than room layouts. Once trained it is frozen; its global-average-pooled features are
cached for every viewpoint.

The network is torchvision's ResNet-18 topology (its ``BasicBlock``, [2, 2, 2, 2] blocks) at a
quarter of the width (16-32-64-128 channels, 0.7 M parameters, a 128-d feature): the full
width (11.7 M parameters, 45 MB) measured 90 ms per 96x96 training image on one core here,
too slow to train on 2 cores and too large to commit; the quarter width trains ~15x faster and
its weights are 2.8 MB.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from essg_common.files import atomic_path, atomic_torch_save, file_sha256
from essg_common.onnx_models import add_metadata
from essg_graph.labels import OBJECT_CLASSES

FEATURE_DIM = 128
WIDTHS = (16, 32, 64, 128)
MEAN = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
STD = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)


class BasicBlock(nn.Module):
    """ResNet's basic block: two 3x3 convolutions and a shortcut (a 1x1 ``downsample`` where the shape changes).

    The topology, parameter names and operation order of torchvision's ``BasicBlock``, so its state
    dicts load and its outputs are the same bits, written here because importing torchvision costs
    ~3 s of start-up (its ops pull in torch._dynamo) for three layers.
    """

    def __init__(self, inplanes: int, planes: int, stride: int = 1, downsample: nn.Module | None = None):
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(planes, planes, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.downsample = downsample

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """relu(bn2(conv2(relu(bn1(conv1(x))))) + shortcut(x))."""
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        out += x if self.downsample is None else self.downsample(x)
        return self.relu(out)


def resnet18_trunk(widths: tuple[int, ...] = WIDTHS, block: type[nn.Module] = BasicBlock) -> nn.Sequential:
    """ResNet-18 (``block``s, 2 per stage) with the given stage widths, pooled."""

    def stage(inplanes: int, planes: int, stride: int) -> nn.Sequential:
        down = None if stride == 1 and inplanes == planes else nn.Sequential(
            nn.Conv2d(inplanes, planes, 1, stride, bias=False), nn.BatchNorm2d(planes))
        return nn.Sequential(block(inplanes, planes, stride, down), block(planes, planes))

    layers = [nn.Conv2d(3, widths[0], 7, 2, 3, bias=False), nn.BatchNorm2d(widths[0]), nn.ReLU(inplace=True),
              nn.MaxPool2d(3, 2, 1)]
    inplanes = widths[0]
    for i, planes in enumerate(widths):
        layers.append(stage(inplanes, planes, 1 if i == 0 else 2))
        inplanes = planes
    layers += [nn.AdaptiveAvgPool2d(1), nn.Flatten()]
    return nn.Sequential(*layers)


class VisualEncoder(nn.Module):
    """ResNet-18 trunk -> 128-d feature; a linear multi-label head over the object classes."""

    def __init__(self):
        super().__init__()
        self.trunk = resnet18_trunk()
        self.head = nn.Linear(FEATURE_DIM, len(OBJECT_CLASSES))

    @staticmethod
    def preprocess(thumbs: np.ndarray | torch.Tensor) -> torch.Tensor:
        """(B, S, S, 3) uint8 -> normalised (B, 3, S, S) float."""
        x = torch.from_numpy(np.array(thumbs, dtype=np.uint8)).permute(0, 3, 1, 2).float() / 255.0
        return (x - MEAN) / STD

    def features(self, thumbs) -> torch.Tensor:
        """(B, 128) features of (B, S, S, 3) uint8 thumbnails."""
        return self.trunk(self.preprocess(thumbs))

    def forward(self, thumbs) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, 128) features and (B, 117) class logits of (B, S, S, 3) uint8 thumbnails."""
        f = self.features(thumbs)
        return f, self.head(f)


def save_encoder(model: VisualEncoder, path: str | Path, **meta) -> Path:
    """Save the encoder's weights, with the class set and ``meta``, to ``path`` (creating its folder), and
    their ONNX export beside it (essg_policy.inference: what the policy node and the feature cache run)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_torch_save({'state_dict': model.state_dict(), 'classes': list(OBJECT_CLASSES), 'meta': meta}, path)
    export_encoder(model, path.with_suffix('.onnx'), file_sha256(path))
    return path


def load_encoder(path: str | Path) -> VisualEncoder:
    """The encoder saved by ``save_encoder``, on the CPU in eval mode."""
    ckpt = torch.load(Path(path), map_location='cpu', weights_only=True)
    model = VisualEncoder()
    model.load_state_dict(ckpt['state_dict'])
    return model.eval()


class _ThumbnailFeatures(nn.Module):
    """What the ONNX export computes: uint8 (B, S, S, 3) thumbnails in, the trunk's (B, 128) features out."""

    def __init__(self, model: VisualEncoder):
        super().__init__()
        self.trunk = model.trunk

    def forward(self, thumbs: torch.Tensor) -> torch.Tensor:
        x = thumbs.permute(0, 3, 1, 2).float() / 255.0
        return self.trunk((x - MEAN) / STD)


def export_encoder(model: VisualEncoder, path: str | Path, source_sha256: str = '') -> Path:
    """The encoder's features as ONNX (opset 17, any batch): input ``thumbs`` (B, S, S, 3) uint8, output
    ``features`` (B, 128); the source checkpoint's sha256 in its metadata (``checkpoint_sha256``)."""
    path = Path(path)
    with atomic_path(path) as tmp, warnings.catch_warnings():
        warnings.simplefilter('ignore')   # the TorchScript exporter's deprecation notice
        torch.onnx.export(_ThumbnailFeatures(model).eval(), (torch.zeros(1, 96, 96, 3, dtype=torch.uint8),), str(tmp),
                          dynamo=False, opset_version=17, input_names=['thumbs'], output_names=['features'],
                          dynamic_axes={'thumbs': {0: 'batch'}, 'features': {0: 'batch'}})
        add_metadata(tmp, {'checkpoint_sha256': source_sha256})
    return path
