"""SegNet: the SGGen detector's network, a small U-Net on RGB-D with a class head and a boundary head.

The network predicts, per pixel of a downscaled RGB-D frame, the logits of the 118 classes
(0 = background, ``k`` = ``OBJECT_CLASSES[k - 1]``) and one logit of "instance boundary".
Instances are then the connected regions of one class cut by predicted boundaries and depth
discontinuities (essg_perception.learned_detector). docs/sggen.md says why this and not a
Mask R-CNN: on 2 CPU cores it trains several times faster and runs in tens of milliseconds.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from essg_common.files import atomic_torch_save
from essg_graph.labels import OBJECT_CLASSES
from essg_perception.errors import EssgPerceptionError

NUM_CLASSES = len(OBJECT_CLASSES) + 1   # background + the 117 object classes
DEPTH_SCALE = 4.0                       # m: depth channel = clip(depth, 0, 2 * scale) / scale - 1
DOWNSAMPLINGS = 3                       # max-pool levels of the U-Net


class SegNetError(EssgPerceptionError, ValueError):
    """A checkpoint or an input that does not fit the network."""


@dataclass(frozen=True)
class SegNetConfig:
    """Architecture and input size of a SegNet."""

    widths: tuple[int, ...] = (16, 32, 64, 128)
    in_channels: int = 4          # RGB + depth
    num_classes: int = NUM_CLASSES
    input_size: int = 160         # the longer image side the frame is resized to
    stem_stride: int = 2          # the first conv's stride: outputs are at input_size / stem_stride

    def __post_init__(self) -> None:
        if len(self.widths) != DOWNSAMPLINGS + 1:
            raise SegNetError(f'widths needs {DOWNSAMPLINGS + 1} entries, got {self.widths}')
        if self.stem_stride not in (1, 2):
            raise SegNetError(f'stem_stride must be 1 or 2, got {self.stem_stride}')
        if self.input_size % self.multiple:
            raise SegNetError(f'input_size must be a multiple of {self.multiple}, got {self.input_size}')

    @property
    def multiple(self) -> int:
        """Input sides must be multiples of this."""
        return 2 ** DOWNSAMPLINGS * self.stem_stride

    def to_dict(self) -> dict:
        """The config as a dict of plain values (for checkpoints and settings files)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> SegNetConfig:
        """The config of ``to_dict``'s output (``widths`` back to a tuple)."""
        return cls(**{**data, 'widths': tuple(data['widths'])})


def _conv(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False), nn.BatchNorm2d(cout),
                         nn.ReLU(inplace=True))


def _block(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(_conv(cin, cout, stride), _conv(cout, cout))


class SegNet(nn.Module):
    """U-Net: (B, 4, H, W) -> class logits (B, C, H/s, W/s) and boundary logits (B, 1, H/s, W/s), s = stem stride."""

    def __init__(self, config: SegNetConfig = SegNetConfig()):
        super().__init__()
        self.config = config
        w = config.widths
        # a strided stem: the network works at half the input resolution (4x cheaper), the input
        # still carries the full-resolution colour and depth
        self.down = nn.ModuleList([_block(config.in_channels, w[0], config.stem_stride)] +
                                  [_block(w[i - 1], w[i]) for i in range(1, len(w))])
        # decoder: one conv per level (the encoder has two): most of the cost is at high resolution
        self.up = nn.ModuleList([_conv(w[i] + w[i - 1], w[i - 1]) for i in range(len(w) - 1, 0, -1)])
        self.classes = nn.Conv2d(w[0], config.num_classes, 1)
        self.boundary = nn.Conv2d(w[0], 1, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Class logits (B, C, H/s, W/s) and boundary logits (B, 1, H/s, W/s) of a (B, 4, H, W) input."""
        skips = []
        for i, block in enumerate(self.down):
            x = block(x if i == 0 else F.max_pool2d(x, 2))
            skips.append(x)
        for block, skip in zip(self.up, reversed(skips[:-1])):
            x = block(torch.cat([F.interpolate(x, scale_factor=2.0, mode='bilinear', align_corners=False), skip], 1))
        return self.classes(x), self.boundary(x)


def network_size(shape: tuple[int, int], input_size: int, multiple: int = 16) -> tuple[int, int]:
    """(h, w) the network sees for a frame of ``shape``: longer side ``input_size``, multiples of ``multiple``."""
    h, w = shape
    scale = input_size / max(h, w)
    step = multiple
    return max(step, int(round(h * scale / step)) * step), max(step, int(round(w * scale / step)) * step)


def resize_frame(rgb: np.ndarray, depth: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """RGB area-averaged, depth nearest (no averaging across object edges) to ``size`` = (h, w)."""
    h, w = size
    if rgb.shape[:2] == (h, w):
        return rgb, depth.astype(np.float32)
    rgb = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
    depth = cv2.resize(depth.astype(np.float32), (w, h), interpolation=cv2.INTER_NEAREST)
    return rgb, depth


def input_tensor(rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """(4, h, w) float32 network input of an already resized frame (NaN depth = no return)."""
    colour = rgb.astype(np.float32).transpose(2, 0, 1) / 255.0 - 0.5
    d = np.nan_to_num(depth.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    d = np.clip(d, 0.0, 2 * DEPTH_SCALE) / DEPTH_SCALE - 1.0
    return np.concatenate([colour, d[None]], 0)


def boundary_target(instances: np.ndarray) -> np.ndarray:
    """(h, w) bool: pixels whose 4-neighbourhood holds another instance id (both sides of each edge)."""
    b = np.zeros(instances.shape, bool)
    dy = instances[1:, :] != instances[:-1, :]
    dx = instances[:, 1:] != instances[:, :-1]
    b[1:, :] |= dy
    b[:-1, :] |= dy
    b[:, 1:] |= dx
    b[:, :-1] |= dx
    return b


def count_parameters(model: nn.Module) -> int:
    """Number of weights of ``model`` (trainable or not)."""
    return sum(p.numel() for p in model.parameters())


def save_checkpoint(model: SegNet, path, **extra) -> None:
    """Weights as float16 (half the size; the network runs in float32) with the config."""
    state = {k: (v.half() if v.is_floating_point() else v) for k, v in model.state_dict().items()}
    atomic_torch_save({'config': model.config.to_dict(), 'state_dict': state, **extra}, path)


def load_segnet(path) -> tuple[SegNet, dict]:
    """A SegNet in eval mode from a checkpoint of save_checkpoint (or a training checkpoint)."""
    try:
        ckpt = torch.load(path, map_location='cpu', weights_only=True)   # tensors and plain values: no code runs
    except Exception as exc:   # torch.load raises OSError, RuntimeError, UnpicklingError, EOFError, ...
        raise SegNetError(f'cannot read the SegNet checkpoint {path}: {exc}') from None
    if not isinstance(ckpt, dict) or 'config' not in ckpt or ('state_dict' not in ckpt and 'model' not in ckpt):
        raise SegNetError(f'{path} is not a SegNet checkpoint (no config / state_dict)')
    model = SegNet(SegNetConfig.from_dict(ckpt['config']))
    state = ckpt.get('state_dict', ckpt.get('model'))
    try:
        model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in state.items()})
    except RuntimeError as exc:
        raise SegNetError(f'{path}: weights do not fit the configured network: {exc}') from None
    return model.eval(), ckpt
