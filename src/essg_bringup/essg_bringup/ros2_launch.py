"""The launch YAML of `essg launch` as `ros2 launch` actions: one schema, two launchers.

``launch/explore.launch.py`` (a full ROS install) reads the same ``config/*.yaml`` with
``essg_bringup.launch_config.load`` and turns each NodeSpec into the keyword arguments of a
``launch_ros.actions.Node`` (package/executable entries) or a ``launch.actions.ExecuteProcess``
(``cmd`` entries). This module builds those keyword arguments without importing launch or
launch_ros (not on PyPI), so the translation is unit-tested here; the launch file only
instantiates the classes.

Respawn maps one to one: ``respawn``, ``respawn_delay`` and ``respawn_max_retries`` are the
keyword arguments of the same names of ``ExecuteProcess`` / ``Node`` (Jazzy). ROS launch runs a
node's ``on_exit`` at every exit, respawned or not, so a required node's Shutdown is decided by
:meth:`LaunchAction.ends_launch` (the launch ends at the exit that has no respawn left), as
`essg launch` does. Every node gets ``ESSG_STATE_DIR`` (one directory per launch) like
`essg launch` gives it, so a respawned global_graph continues with its graph.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from essg_bringup.launch_config import LaunchConfig, LaunchConfigError, NodeSpec, load
from essg_bringup.launcher import node_command


@dataclass
class LaunchAction:
    """One action of the launch description: which class, its keyword arguments, and whether
    its exit shuts everything down (``required``, as in `essg launch`)."""

    kind: str                      # 'node' (launch_ros.actions.Node) or 'process' (ExecuteProcess)
    kwargs: dict[str, Any] = field(default_factory=dict)
    required: bool = True

    def ends_launch(self, exits: int) -> bool:
        """Whether the ``exits``-th exit of this node (1 = the first) shuts the launch down.

        A required node without respawn: its first exit; with respawn: the exit after its
        ``respawn_max_retries`` respawns (never, when that is negative); a node that is not
        required: none.
        """
        if not self.required:
            return False
        if not self.kwargs.get('respawn'):
            return True
        retries = int(self.kwargs.get('respawn_max_retries', -1))
        return 0 <= retries < exits


def node_kwargs(spec: NodeSpec) -> dict[str, Any]:
    """launch_ros.actions.Node(**kwargs) for a package/executable entry.

    Parameter files come first and the inline parameters last, so inline values win: the order
    `essg launch` uses (a file per node written after the listed files).
    """
    parameters: list[Any] = [str(p) for p in spec.param_files]
    if spec.inline_params:
        parameters.append(dict(spec.inline_params))
    kwargs: dict[str, Any] = {'package': spec.package, 'executable': spec.executable, 'name': spec.name,
                              'output': 'screen', 'emulate_tty': True}
    if spec.namespace.strip('/'):
        kwargs['namespace'] = spec.namespace.strip('/')
    if parameters:
        kwargs['parameters'] = parameters
    if spec.remappings:
        kwargs['remappings'] = list(spec.remappings.items())
    if spec.arguments:
        kwargs['arguments'] = list(spec.arguments)
    if spec.env:
        kwargs['additional_env'] = dict(spec.env)
    kwargs.update(respawn_kwargs(spec))
    return kwargs


def respawn_kwargs(spec: NodeSpec) -> dict[str, Any]:
    """``respawn``, ``respawn_delay``, ``respawn_max_retries`` of ExecuteProcess / Node (empty without respawn)."""
    if not spec.respawn:
        return {}
    return {'respawn': True, 'respawn_delay': float(spec.respawn_delay),
            'respawn_max_retries': int(spec.respawn_max_retries)}


def process_kwargs(spec: NodeSpec, param_dir: Path) -> dict[str, Any]:
    """launch.actions.ExecuteProcess(**kwargs) for a ``cmd`` entry (same command line as `essg launch`)."""
    kwargs: dict[str, Any] = {'cmd': node_command(spec, param_dir), 'name': spec.name, 'output': 'screen',
                              'emulate_tty': True}
    if spec.env:
        kwargs['additional_env'] = dict(spec.env)
    kwargs.update(respawn_kwargs(spec))
    return kwargs


def launch_actions(config: LaunchConfig, param_dir: Path, state_dir: Path | None = None) -> list[LaunchAction]:
    """The actions of every node of ``config``; ``cmd`` entries' inline parameters go to ``param_dir``.

    ``state_dir``: given to every node as ``ESSG_STATE_DIR`` (unless its entry sets one).
    """
    actions = [LaunchAction('process', process_kwargs(spec, param_dir), spec.required) if spec.cmd
               else LaunchAction('node', node_kwargs(spec), spec.required) for spec in config.nodes]
    if state_dir is not None:
        for action in actions:
            env = action.kwargs.setdefault('additional_env', {})
            env.setdefault('ESSG_STATE_DIR', str(state_dir))
    return actions


def load_with_launch_configurations(path: str | Path, configurations: Mapping[str, str]) -> LaunchConfig:
    """Load a launch YAML with the values of its declared arguments taken from ``configurations``.

    ``configurations`` are ros2 launch's launch configurations (``name:=value`` on its command
    line, plus everything else ros2 launch declares): only the YAML's own arguments are used.
    """
    declared = load(path).arguments
    overrides = {name: str(configurations[name]) for name in declared if name in configurations}
    return load(path, overrides)


__all__ = ['LaunchAction', 'LaunchConfigError', 'launch_actions', 'load_with_launch_configurations',
           'node_kwargs', 'process_kwargs', 'respawn_kwargs']
