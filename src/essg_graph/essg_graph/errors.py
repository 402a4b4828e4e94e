"""The base of every error of essg_graph: a node or a command catches this one type."""
from __future__ import annotations

from essg_common.errors import EssgError


class EssgGraphError(EssgError):
    """An error raised on purpose by the global graph package (data model, fusion, metrics, captions, drawing)."""
