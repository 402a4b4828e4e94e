"""The base of every error of essg_sim_bridge: a node or a command catches this one type."""
from __future__ import annotations

from essg_common.errors import EssgError


class EssgSimBridgeError(EssgError):
    """An error raised on purpose by the simulator package (scenes, navigation, rendering, backends, the bridge)."""
