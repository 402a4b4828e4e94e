"""The base of every error of essg_bringup: a node or a command catches this one type."""
from __future__ import annotations

from essg_common.errors import EssgError


class EssgBringupError(EssgError):
    """An error raised on purpose by the bringup package (launching, recording, bags, replay, the demo, the CLI)."""
