"""The base of every error of essg_perception: a node or a command catches this one type."""
from __future__ import annotations

from essg_common.errors import EssgError


class EssgPerceptionError(EssgError):
    """An error raised on purpose by essg_perception (frames, detectors, back-projection, local graphs, rgbd_sync)."""
