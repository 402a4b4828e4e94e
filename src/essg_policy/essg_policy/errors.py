"""The base of every error of essg_policy: a node or a command catches this one type."""
from __future__ import annotations

from essg_common.errors import EssgError


class EssgPolicyError(EssgError):
    """An error raised on purpose by the policy package (viewpoint cache, episodes, models, training, evaluation)."""
