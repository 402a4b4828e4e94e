"""Launch files of `essg launch`: which nodes to start, with which ROS parameters.

A launch file is YAML::

    arguments:                 # defaults, overridden on the command line as name:=value
      scene: FloorPlan26
    parameters: [common.yaml]  # ROS parameter files (or inline dicts) given to every node
    nodes:
      - package: essg_sim_bridge
        executable: sim_bridge
        name: sim_bridge       # node name (default: the executable's name)
        namespace: ''          # optional
        parameters:            # files relative to the launch file, or inline dicts
          - sim_bridge.yaml
          - {scene: $(arg scene)}
        remappings: {/essg/frame: /robot/frame}
        arguments: []          # extra command-line arguments before --ros-args
        env: {}                # extra environment variables
        required: true         # when it exits (for good), everything is shut down (default true)
        respawn: false         # start it again when it exits (ROS launch's respawn; default false)
        respawn_delay: 1.0     # seconds to wait before each respawn (ROS launch's respawn_delay; default 0)
        respawn_max_retries: 3 # respawns at most (ROS launch's respawn_max_retries; -1 = forever; default 3)
      - name: probe            # any other program (a ROS node or not), like ExecuteProcess:
        cmd: [python3, tools/probe.py]   # relative paths are taken from the launch file's directory

A node with ``respawn`` that exits while the launch runs is started again with the same command
line after ``respawn_delay`` seconds, up to ``respawn_max_retries`` times; after that a
``required`` node ends the launch and any other stays stopped (docs/launch.md).

``$(arg NAME)`` and ``$(env NAME)`` / ``$(env NAME default)`` are substituted in every string.
Parameter files are ROS 2 parameter files (``node_name: {ros__parameters: {...}}``, ``/**``
for every node), the same files a full ROS install's ``ros2 launch`` takes.
"""
from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from essg_bringup.errors import EssgBringupError
from essg_common.share import package_root, share_dir


class LaunchConfigError(EssgBringupError):
    """The launch file is malformed or names something that does not exist."""


_SUBST = re.compile(r'\$\((arg|env)\s+([A-Za-z_][A-Za-z0-9_]*)(?:\s+([^)]*))?\)')


@dataclass
class NodeSpec:
    """One node process of a launch file."""

    package: str
    executable: str
    name: str
    cmd: list[str] = field(default_factory=list)   # instead of package/executable
    namespace: str = ''
    param_files: list[Path] = field(default_factory=list)
    inline_params: dict[str, Any] = field(default_factory=dict)
    remappings: dict[str, str] = field(default_factory=dict)
    arguments: list[str] = field(default_factory=list)
    env: dict[str, str] = field(default_factory=dict)
    required: bool = True
    respawn: bool = False
    respawn_delay: float = 0.0
    respawn_max_retries: int = 3
    compose: bool = True    # with --compose: in the container (False: its own process all the same)

    @property
    def fqn(self) -> str:
        """Fully qualified node name, as the ROS graph reports it."""
        ns = '/' + self.namespace.strip('/') if self.namespace.strip('/') else ''
        return f'{ns}/{self.name}'


@dataclass
class LaunchConfig:
    """A loaded launch file: its path, the launch arguments (defaults with the overrides) and its nodes."""

    path: Path
    arguments: dict[str, str]
    nodes: list[NodeSpec]


def parse_assignments(items: list[str], *, what: str = 'launch argument', form: str = 'name:=value') -> dict[str, str]:
    """``['scene:=FloorPlan27']`` -> ``{'scene': 'FloorPlan27'}`` (launch arguments, remappings)."""
    out = {}
    for item in items:
        if ':=' not in item:
            raise LaunchConfigError(f'{what} {item!r} is not of the form {form}')
        key, value = item.split(':=', 1)
        out[key.strip()] = value.strip()
    return out


def parse_overrides(items: list[str]) -> dict[str, str]:
    """Launch arguments ``name:=value`` of the command line."""
    return parse_assignments(items)


def resolve_launch_file(name: str | Path) -> Path:
    """A path as given, else a file of essg_bringup's config/ directory (installed share or source tree)."""
    path = Path(name)
    if path.is_file():
        return path
    config = share_dir('essg_bringup', package_root(__file__)) / 'config'
    for candidate in (str(name), f'{name}.yaml'):
        if (config / candidate).is_file():
            return config / candidate
    return path


def _substitute(value: Any, args: Mapping[str, str]) -> Any:
    if isinstance(value, dict):
        return {_substitute(k, args): _substitute(v, args) for k, v in value.items()}
    if isinstance(value, list):
        return [_substitute(v, args) for v in value]
    if not isinstance(value, str):
        return value

    def repl(match: re.Match) -> str:
        kind, name, default = match.groups()
        if kind == 'arg':
            if name not in args:
                raise LaunchConfigError(f'$(arg {name}) is used but no argument {name!r} is declared')
            return str(args[name])
        found = os.environ.get(name, default)
        if found is None:
            raise LaunchConfigError(f'$(env {name}) is not set and has no default')
        return found

    new = _SUBST.sub(repl, value)
    # a whole-string substitution keeps YAML typing: "$(arg steps)" -> 40, "true" -> True; an empty
    # value stays the empty string (YAML would make it null, which no ROS parameter accepts)
    if new != value and _SUBST.fullmatch(value.strip()) and new.strip():
        try:
            return yaml.safe_load(new)
        except yaml.YAMLError:
            return new
    return new


def load(path: str | os.PathLike, overrides: Mapping[str, str] | None = None) -> LaunchConfig:
    """Read and validate a launch file; substitute arguments."""
    path = Path(path).resolve()
    if not path.is_file():
        raise LaunchConfigError(f'{path}: no such launch file')
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise LaunchConfigError(f'{path}: not valid YAML: {exc}') from exc
    if not isinstance(raw, dict) or not isinstance(raw.get('nodes'), list) or not raw['nodes']:
        raise LaunchConfigError(f'{path}: needs a non-empty list "nodes"')
    args = {str(k): str(v) for k, v in (raw.get('arguments') or {}).items()}
    for key, value in (overrides or {}).items():
        if key not in args:
            raise LaunchConfigError(f'{path}: unknown launch argument {key!r} (declared: {sorted(args)})')
        args[key] = value
    common = _substitute(raw.get('parameters') or [], args)
    nodes = [_node(path, _substitute(n, args), common, i) for i, n in enumerate(raw['nodes'])]
    names = [n.fqn for n in nodes]
    dupes = {n for n in names if names.count(n) > 1}
    if dupes:
        raise LaunchConfigError(f'{path}: node names must be unique; repeated: {sorted(dupes)}')
    return LaunchConfig(path=path, arguments=args, nodes=nodes)


def _node(path: Path, raw: Any, common: list, index: int) -> NodeSpec:
    where = f'{path}: nodes[{index}]'
    if not isinstance(raw, dict):
        raise LaunchConfigError(f'{where}: must be a mapping')
    unknown = set(raw) - {'package', 'executable', 'cmd', 'name', 'namespace', 'parameters',
                          'remappings', 'arguments', 'env', 'required', 'respawn', 'respawn_delay',
                          'respawn_max_retries', 'compose'}
    if unknown:
        raise LaunchConfigError(f'{where}: unknown keys {sorted(unknown)}')
    cmd = [str(c) for c in raw.get('cmd') or []]
    if cmd:
        if not raw.get('name'):
            raise LaunchConfigError(f'{where}: a "cmd" entry needs a "name"')
        cmd = [str((path.parent / c).resolve()) if (path.parent / c).is_file() else c for c in cmd]
    elif 'package' not in raw or 'executable' not in raw:
        raise LaunchConfigError(f'{where}: needs "package" and "executable", or "cmd"')
    spec = NodeSpec(package=str(raw.get('package', '')), executable=str(raw.get('executable', '')),
                    cmd=cmd, name=str(raw.get('name') or raw['executable']),
                    namespace=str(raw.get('namespace') or ''),
                    remappings={str(k): str(v) for k, v in (raw.get('remappings') or {}).items()},
                    arguments=[str(a) for a in raw.get('arguments') or []],
                    env={str(k): str(v) for k, v in (raw.get('env') or {}).items()},
                    required=_flag(raw.get('required', True), f'{where}: required'),
                    respawn=_flag(raw.get('respawn', False), f'{where}: respawn'),
                    respawn_delay=_number(raw.get('respawn_delay', 0.0), f'{where}: respawn_delay', float, 0),
                    respawn_max_retries=_number(raw.get('respawn_max_retries', 3), f'{where}: respawn_max_retries',
                                                int, -1),
                    compose=_flag(raw.get('compose', True), f'{where}: compose'))
    for entry in list(common) + list(raw.get('parameters') or []):
        if isinstance(entry, dict):
            spec.inline_params.update(entry)
        elif isinstance(entry, str):
            file = (path.parent / entry).resolve()
            if not file.is_file():
                raise LaunchConfigError(f'{where}: parameter file {entry!r} not found (looked at {file})')
            spec.param_files.append(file)
        else:
            raise LaunchConfigError(f'{where}: a parameters entry must be a file name or a mapping')
    return spec


def _flag(value: Any, what: str) -> bool:
    """A YAML boolean (or the strings true/false of a substituted argument); LaunchConfigError otherwise."""
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in ('true', 'false'):
        return value.strip().lower() == 'true'
    raise LaunchConfigError(f'{what} must be true or false, got {value!r}')


def _number(value: Any, what: str, kind: type, low: float) -> Any:
    """A number of ``kind`` (int or float) that is at least ``low``; LaunchConfigError otherwise."""
    try:
        if isinstance(value, bool) or (kind is int and isinstance(value, float) and not value.is_integer()):
            raise ValueError
        number = kind(value)
    except (TypeError, ValueError):
        raise LaunchConfigError(f'{what} must be {"an integer" if kind is int else "a number"}, '
                                f'got {value!r}') from None
    if not number >= low:
        raise LaunchConfigError(f'{what} must be >= {low}, got {value!r}')
    return number
