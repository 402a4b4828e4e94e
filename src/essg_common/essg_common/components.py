"""What a node module offers besides its ``main()``: the node, to be built in a process of its own or in a
container with other nodes (composition: one process, one executor, as a ROS 2 component container).

Each node module defines ``COMPONENT = Component(NodeClass, name, ...)``; its ``main()`` runs it alone
(``node_runner.run_component``), and ``essg_bringup.container`` builds several in one process.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from rclpy.node import Node


@dataclass(frozen=True)
class Component:
    """A node class, its name in error messages, the construction errors that are a bad configuration
    (printed without a traceback, exit code 2) and what to run when it stops, before it is destroyed
    (final counts, the last snapshot, closing files).

    ``make`` takes rclpy Node keyword arguments (``cli_args``, ``context``, ...) and passes them on.
    """

    make: Callable[..., Node]
    name: str
    config_errors: tuple[type[BaseException], ...] = ()
    on_exit: Callable[[Node], None] | None = None
