"""ROS 2 parameter files read without ROS: what a node started with ``--params-file`` would see.

Replay's offline path runs the nodes' pure modules with the nodes' own parameter files
(``ros2_ws/params/<node>.yaml``), so that it computes what the node processes compute.

    params = load_node_params(params_dir() / 'global_graph.yaml', 'global_graph')
    params['fusion.alignment_threshold']    # nested keys flattened with dots, as ROS names them
"""
from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from essg_bringup.errors import EssgBringupError


class ParamsError(EssgBringupError):
    """A parameter file is missing or malformed."""


def params_dir() -> Path:
    """``ros2_ws/params`` of this checkout: ``$ESSG_ROOT`` when set, else found from this source file."""
    root = os.environ.get('ESSG_ROOT')
    if root and (Path(root) / 'ros2_ws' / 'params').is_dir():
        return Path(root) / 'ros2_ws' / 'params'
    # with colcon --symlink-install this module resolves into src/essg_bringup/essg_bringup/
    return Path(__file__).resolve().parents[3] / 'ros2_ws' / 'params'


def _flatten(values: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in values.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(_flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def load_node_params(path: str | Path, node: str, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The parameters of ``node`` in a ROS 2 parameter file: ``/**`` first, then the node's own section.

    Keys are flattened with dots (``fusion: {voxel_size: 0.03}`` -> ``fusion.voxel_size``);
    ``overrides`` (flat names) win.
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ParamsError(f'cannot read parameter file {path}: {exc}') from exc
    if not isinstance(data, dict):
        raise ParamsError(f'{path}: a parameter file is a mapping of node names, got {type(data).__name__}')
    out: dict[str, Any] = {}
    for section in ('/**', node, f'/{node}'):
        body = data.get(section)
        if body is None:
            continue
        if not isinstance(body, dict) or not isinstance(body.get('ros__parameters', {}), dict):
            raise ParamsError(f'{path}: section {section!r} needs a mapping "ros__parameters"')
        out.update(_flatten(body.get('ros__parameters') or {}))
    out.update(overrides or {})
    return out
