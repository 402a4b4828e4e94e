"""The root of every ESSG exception: each package derives its own base from it, nodes catch one type."""
from __future__ import annotations


class EssgError(Exception):
    """Base of every error raised on purpose by an ESSG package (bad input, bad parameter, bad file)."""


class ConfigError(EssgError, ValueError):
    """A parameter value out of its range or choice set, or of the wrong type; the message names it."""
