"""A component container: several nodes of a launch file in one process, on one executor.

``essg launch FILE --compose`` (and ``essg demo --compose``) start this instead of one process per
node, as a ROS 2 component container does: the nodes share one Python interpreter (torch, Open3D
and the messages are imported once) and one executor (``ESSG_CONTAINER_EXECUTOR``, default
single-threaded). Each node gets the same ``--ros-args`` as its own process would (its name,
parameter files, remappings), as node-local arguments. Each node module names its node in
``COMPONENT`` (essg_common.components).

    python -m essg_bringup.container SPEC_JSON

SPEC_JSON: a list of {"name", "package", "executable", "ros_args"}. Exit codes as run_node's: 0
after SIGINT / SIGTERM, 2 when a node's parameters are bad (printed with the node's name).
"""
from __future__ import annotations

import importlib
import json
import os
import signal
import sys
from importlib.metadata import PackageNotFoundError, distribution

import rclpy
from rclpy.signals import SignalHandlerOptions

from essg_bringup.errors import EssgBringupError
from essg_common.components import Component
from essg_common.errors import ConfigError
from essg_common.executors import make_executor
from essg_common.node_runner import StopWatchdog, stop_grace


class ContainerError(EssgBringupError, ValueError):
    """A node that cannot be composed: no entry point, or its module has no COMPONENT."""


def component_of(package: str, executable: str) -> Component:
    """The ``COMPONENT`` of the module whose ``main`` is ``package``'s console script ``executable``."""
    try:
        points = distribution(package.replace('_', '-')).entry_points
    except PackageNotFoundError:
        raise ContainerError(f'{package}: not an installed Python package') from None
    point = next((p for p in points if p.group == 'console_scripts' and p.name == executable), None)
    if point is None:
        raise ContainerError(f'{package} has no executable {executable!r}')
    module = importlib.import_module(point.value.partition(':')[0])
    component = getattr(module, 'COMPONENT', None)
    if not isinstance(component, Component):
        raise ContainerError(f'{package}/{executable} ({module.__name__}) has no COMPONENT: run it as its own '
                             'process (compose: false in the launch file)')
    return component


EXECUTOR_ENV = 'ESSG_CONTAINER_EXECUTOR'
DEFAULT_EXECUTOR = 'single'   # the fastest of the three in bench_demo --compose (docs/launch.md)


def container_executor(kind: str, nodes: int):
    """The container's executor (essg_common.executors.make_executor); ContainerError for an unknown name."""
    try:
        return make_executor(kind, nodes)
    except ValueError as exc:
        raise ContainerError(f'{EXECUTOR_ENV}: {exc}') from None


def run(specs: list[dict]) -> int:
    """Build every node of ``specs`` in this process and spin them until SIGINT / SIGTERM; the exit code."""
    try:
        grace = stop_grace()
    except ConfigError as exc:
        print(f'[container] {exc}', file=sys.stderr, flush=True)
        return 2
    rclpy.init(args=['essg_container'], signal_handler_options=SignalHandlerOptions.NO)
    stopping: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, lambda signum, _frame: stopping.append(signum))
    watchdog = StopWatchdog('essg_container', grace)   # a stop that hangs says where, and ends
    built = []
    try:
        for spec in specs:
            component = component_of(spec['package'], spec['executable'])
            try:
                built.append((component, component.make(cli_args=spec['ros_args'])))
            except (ConfigError, *component.config_errors) as exc:
                print(f'{spec["name"]}: {exc}', file=sys.stderr, flush=True)
                return 2
        executor = container_executor(os.environ.get(EXECUTOR_ENV, DEFAULT_EXECUTOR), len(built))
        for _, node in built:
            executor.add_node(node)
        print(f'[container] {len(built)} nodes in one process: {", ".join(n.get_name() for _, n in built)}',
              flush=True)
        while not stopping and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        return 0
    except ContainerError as exc:
        print(f'[container] {exc}', file=sys.stderr, flush=True)
        return 2
    finally:
        watchdog.arm()
        for component, node in reversed(built):
            if component.on_exit is not None:
                component.on_exit(node)
            node.destroy_node()
        rclpy.try_shutdown()


def main(argv: list[str] | None = None) -> int:
    """``python -m essg_bringup.container SPEC_JSON``."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print('usage: python -m essg_bringup.container SPEC_JSON', file=sys.stderr)
        return 2
    return run(json.loads(argv[0]))


if __name__ == '__main__':
    sys.exit(main())
