"""A node's parameters declared from its configuration record (essg_common.config), in one call.

    self.params = declare_params(self, BridgeParams)             # every field, with its descriptor
    self.fusion = declare_params(self, FusionParams, prefix='fusion.')

Each field becomes a ROS parameter with a ParameterDescriptor carrying its description, its
range (IntegerRange / FloatingPointRange, so ``ros2 param describe`` and ``ros2 param set`` see
and enforce it) and its choices (in ``additional_constraints``). A value out of range, of the
wrong type or not among the choices raises ConfigError naming the parameter: the node's main()
turns that into exit code 2 (essg_common.node_runner).
"""
from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from essg_common.config import Config, float_bounds, int_bounds
from essg_common.errors import ConfigError

T = TypeVar('T', bound=Config)
_ARRAY_TYPES = {str: Parameter.Type.STRING_ARRAY, int: Parameter.Type.INTEGER_ARRAY,
                float: Parameter.Type.DOUBLE_ARRAY, bool: Parameter.Type.BOOL_ARRAY}


def descriptor(meta: dict[str, Any]) -> ParameterDescriptor:
    """The ParameterDescriptor of a field: description, range, choices."""
    out = ParameterDescriptor(description=meta['description'])
    default = meta['default']
    bounded = meta['low'] is not None or meta['high'] is not None
    if bounded and isinstance(default, int) and not isinstance(default, bool):
        low, high = int_bounds(meta)
        out.integer_range = [IntegerRange(from_value=low, to_value=high, step=0)]
    elif bounded and isinstance(default, float):
        low, high = float_bounds(meta)
        out.floating_point_range = [FloatingPointRange(from_value=low, to_value=high, step=0.0)]
    if meta['choices'] is not None:
        out.additional_constraints = 'one of: ' + ', '.join(map(str, meta['choices']))
    return out


def _declared_value(node: Node, name: str, meta: dict[str, Any]) -> Any:
    """Declare one parameter; its value (the override, else the default)."""
    default = meta['default']
    plain = ParameterDescriptor(description=meta['description'])
    try:
        if isinstance(default, (list, tuple)) and not default:
            # an empty list has no ROS type of its own: declare by type, fall back to the default
            param = node.declare_parameter(name, _ARRAY_TYPES[meta['item_type'] or str], plain)
            value = param.value if param.type_ != Parameter.Type.NOT_SET and param.value is not None else []
        else:
            value = node.declare_parameter(name, list(default) if isinstance(default, tuple) else default, plain).value
    except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
        raise ConfigError(f'parameter {name}: {exc}') from None
    return list(value) if isinstance(value, (list, tuple)) or type(value).__name__ == 'array' else value


def declare_params(node: Node, cls: type[T], *, prefix: str = '') -> T:
    """Declare every field of ``cls`` as parameter ``prefix + name`` of ``node``; the checked record.

    The values are checked by the record (ConfigError names the first bad one); then each
    parameter gets its full descriptor, so later ``set_parameters`` calls are range-checked by ROS.
    """
    metas = {f.name: dict(f.metadata) for f in dataclasses.fields(cls)  # type: ignore[arg-type]
             if 'description' in f.metadata}
    values = {name: _declared_value(node, prefix + name, meta) for name, meta in metas.items()}
    try:
        record = cls(**values)
    except ConfigError as exc:
        where = f' (prefix {prefix!r})' if prefix else ''
        raise ConfigError(f'{exc}{where}') from None
    for name, meta in metas.items():
        if isinstance(meta['default'], (list, tuple)) and not meta['default']:
            continue   # declared by type, possibly without a value: keeps its plain descriptor
        full = descriptor(meta)
        full.type = node.get_parameter(prefix + name).type_.value
        node.set_descriptor(prefix + name, full)
    return record
