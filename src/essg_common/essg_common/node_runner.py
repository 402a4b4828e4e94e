"""The ``main()`` of every node: init, build, spin, clean shutdown; bad parameters exit with code 2."""
from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from essg_common.components import Component
from essg_common.errors import ConfigError

N = TypeVar('N', bound=Node)


def run_node(make: Callable[[], N], name: str, *, config_errors: tuple[type[BaseException], ...] = (),
             on_exit: Callable[[N], None] | None = None, args: list[str] | None = None) -> int:
    """Spin the node ``make()`` until Ctrl-C / SIGTERM / shutdown; return the process exit code.

    A ConfigError (essg_common.parameters: a parameter out of range, of the wrong type) or an
    exception of ``config_errors`` while building the node (a missing checkpoint, an unknown
    scene) is printed with the node's name and gives exit code 2, without a traceback.
    ``on_exit`` runs before the node is destroyed (final counts, closing files).
    """
    rclpy.init(args=sys.argv if args is None else args)
    try:
        node = make()
    except (ConfigError, *config_errors) as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if on_exit is not None:
            on_exit(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def run_component(component: Component, args: list[str] | None = None) -> int:
    """``run_node`` of a node module's ``COMPONENT``: the node alone in this process."""
    return run_node(component.make, component.name, config_errors=component.config_errors,
                    on_exit=component.on_exit, args=args)
