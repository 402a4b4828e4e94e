"""Typed configuration records: dataclass fields that carry their description, range and choices.

One record per node (and per algorithm that has settings), written once and used everywhere:

    @dataclass
    class BridgeParams(Config):
        width: int = param(300, 'image width (px)', low=1)
        backend: str = param('embedded', 'simulator backend', choices=('embedded', 'ai2thor'))

    BridgeParams(width=0)          # ConfigError: parameter width=0 must be >= 1

A node declares every field as a ROS parameter with a descriptor made from the same metadata
(``essg_common.parameters.declare_params``); pure code (training, replay, tests) builds the same
record from keyword arguments or a parameter file. Pure Python: no rclpy here.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, TypeVar

from essg_common.errors import ConfigError

T = TypeVar('T', bound='Config')
_INT64_MAX = 2**63 - 1


def param(default: Any, description: str, *, low: float | None = None, high: float | None = None,
          low_exclusive: bool = False, choices: Sequence[Any] | None = None, length: int | None = None,
          item_type: type | None = None) -> Any:
    """A dataclass field that is also a ROS parameter.

    ``low`` / ``high``: inclusive bounds of a number (``low_exclusive``: the value must exceed
    ``low``); ``choices``: the allowed values; ``length``: the exact length of a list;
    ``item_type``: the element type of a list whose default is empty (ROS cannot infer it).
    A list default is copied per instance.
    """
    meta = {'description': description, 'low': low, 'high': high, 'low_exclusive': low_exclusive,
            'choices': tuple(choices) if choices is not None else None, 'length': length,
            'item_type': item_type, 'default': default}
    if isinstance(default, (list, tuple)):
        items = list(default)
        return dataclasses.field(default_factory=lambda: list(items), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _kind(value: Any) -> type:
    """The type a parameter value is checked against: bool, int, float, str or list."""
    if isinstance(value, bool):
        return bool
    if isinstance(value, int):
        return int
    if isinstance(value, float):
        return float
    if isinstance(value, (list, tuple)):
        return list
    return str


def _coerce(name: str, value: Any, meta: Mapping[str, Any]) -> Any:
    """``value`` as the type of the field's default (an int where a float is expected is fine)."""
    want = _kind(meta['default'])
    have = _kind(value)
    if want is float and have is int:
        return float(value)
    if want is list and have is list:
        items = list(value)
        if meta['default'] and all(isinstance(v, float) for v in meta['default']):
            items = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in items]
        return items
    if want is not have:
        raise ConfigError(f'parameter {name}={value!r} must be of type {want.__name__}, not {type(value).__name__}')
    return value


def _check_value(name: str, value: Any, meta: Mapping[str, Any]) -> None:
    items = value if isinstance(value, list) else [value]
    if meta['length'] is not None and isinstance(value, list) and len(value) != meta['length']:
        raise ConfigError(f'parameter {name}={value!r} must have {meta["length"]} values')
    for item in items:
        if isinstance(item, float) and not math.isfinite(item):
            raise ConfigError(f'parameter {name}={value!r} must be finite')
        if meta['low'] is not None and (item < meta['low'] or (meta['low_exclusive'] and item == meta['low'])):
            rel = '>' if meta['low_exclusive'] else '>='
            raise ConfigError(f'parameter {name}={value!r} must be {rel} {meta["low"]}')
        if meta['high'] is not None and item > meta['high']:
            raise ConfigError(f'parameter {name}={value!r} must be <= {meta["high"]}')
    if meta['choices'] is not None and value not in meta['choices']:
        raise ConfigError(f'parameter {name}={value!r} must be one of {", ".join(map(repr, meta["choices"]))}')


class Config:
    """Base of the configuration records: checks every field's type, range and choices on creation.

    Subclasses are dataclasses; ``check()`` can add rules that involve several fields (it runs
    after the per-field checks and raises ConfigError). ``error_type`` is the ConfigError
    subclass a record raises (a package's own, e.g. FusionError's).
    """

    error_type: type[ConfigError] = ConfigError

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check (and coerce) every field again: ``error_type`` naming the first bad value."""
        try:
            for f in dataclasses.fields(self):  # type: ignore[arg-type]
                if 'description' not in f.metadata:
                    continue
                value = _coerce(f.name, getattr(self, f.name), f.metadata)
                _check_value(f.name, value, f.metadata)
                object.__setattr__(self, f.name, value)
            self.check()
        except ConfigError as exc:
            if isinstance(exc, self.error_type):
                raise
            raise self.error_type(str(exc)) from None

    def check(self) -> None:
        """Rules across fields; the default has none."""

    @classmethod
    def from_mapping(cls: type[T], values: Mapping[str, Any], *, prefix: str = '', strict: bool = False) -> T:
        """The record from flat parameter names (``prefix`` + field name), defaults for the rest.

        ``strict``: names under ``prefix`` that are no field are an error (a typo in a parameter file).
        """
        names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        picked = {k[len(prefix):]: v for k, v in values.items() if k.startswith(prefix) and k[len(prefix):] in names}
        if strict:
            unknown = sorted(k for k in values if k.startswith(prefix) and k[len(prefix):] not in names)
            if unknown:
                raise ConfigError(f'unknown parameter(s) {", ".join(unknown)} for {cls.__name__}')
        return cls(**picked)

    @classmethod
    def describe(cls) -> dict[str, str]:
        """Field name -> description."""
        return {f.name: f.metadata['description'] for f in dataclasses.fields(cls)  # type: ignore[arg-type]
                if 'description' in f.metadata}

    def as_dict(self) -> dict[str, Any]:
        """Field name -> value (lists copied)."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), list) else v)
                for f in dataclasses.fields(self)}  # type: ignore[arg-type]


def int_bounds(meta: Mapping[str, Any]) -> tuple[int, int]:
    """The inclusive integer range of a field for a ROS IntegerRange (open ends as int64 limits)."""
    low = meta['low'] + (1 if meta['low_exclusive'] else 0) if meta['low'] is not None else -_INT64_MAX
    high = meta['high'] if meta['high'] is not None else _INT64_MAX
    return int(math.ceil(low)), int(math.floor(high))


def float_bounds(meta: Mapping[str, Any]) -> tuple[float, float]:
    """The inclusive float range of a field for a ROS FloatingPointRange (open ends infinite)."""
    low = float(meta['low']) if meta['low'] is not None else -math.inf
    high = float(meta['high']) if meta['high'] is not None else math.inf
    return low, high
