"""The ``main()`` of every node: init, build, spin, clean shutdown; bad parameters exit with code 2."""
from __future__ import annotations

import os
import sys
import threading
from collections.abc import Callable
from typing import NoReturn, TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from essg_common.components import Component
from essg_common.errors import ConfigError

N = TypeVar('N', bound=Node)


def _preload_lazy_modules() -> None:
    """Import now what numpy imports on first use: numpy.ma, at the first np.median (its NaN check), took
    20-60 ms inside the first step of sim_bridge, perception and policy (it came with scipy before the nodes
    dropped scipy); at start-up it is ~10 ms beside the other imports."""
    import numpy.ma  # noqa: F401, PLC0415


def run_node(make: Callable[[], N], name: str, *, config_errors: tuple[type[BaseException], ...] = (),
             on_exit: Callable[[N], None] | None = None, args: list[str] | None = None) -> int:
    """Spin the node ``make()`` until Ctrl-C / SIGTERM / shutdown; return the process exit code.

    A ConfigError (essg_common.parameters: a parameter out of range, of the wrong type) or an
    exception of ``config_errors`` while building the node (a missing checkpoint, an unknown
    scene) is printed with the node's name and exits the process with code 2 (os._exit), without a
    traceback.
    ``on_exit`` runs before the node is destroyed (final counts, closing files).
    """
    _preload_lazy_modules()
    rclpy.init(args=sys.argv if args is None else args)
    try:
        node = make()
    except (ConfigError, *config_errors) as exc:
        print(f'{name}: {exc}', file=sys.stderr, flush=True)
        # exit here: in one CI run, 7 sim_bridge processes with bad values printed this and then did not
        # exit for 180 s (the half-built node's middleware teardown, at rclpy's shutdown or at the
        # interpreter's exit); the shutdown is bounded like tear_down's, and nothing is left to clean up
        _bounded(rclpy.try_shutdown, TEARDOWN_TIMEOUT)
        exit_now(2)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if on_exit is not None:
            on_exit(node)
        if not tear_down(node, timeout=TEARDOWN_TIMEOUT):
            # its work is done: a middleware teardown that hangs (seen at the end of a demo: the policy
            # SIGKILLed by the launcher 20 s later) must not turn a clean stop into a kill
            print(f'{name}: the ROS teardown did not end within {TEARDOWN_TIMEOUT:.0f} s; exiting without it',
                  file=sys.stderr, flush=True)
            exit_now(0)
    return 0


TEARDOWN_TIMEOUT = 5.0   # s


def tear_down(node: Node, timeout: float, executor=None) -> bool:
    """Remove the node from ``executor`` (if any), destroy it and shut rclpy down, in a daemon thread;
    False when that did not end within ``timeout`` s."""
    def work() -> None:
        if executor is not None:
            executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return _bounded(work, timeout)


def exit_now(code: int) -> NoReturn:
    """End the process at once with ``code``, its output flushed, without the interpreter's finalization
    (where a half-torn-down middleware can hang or crash once the node's work is done)."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _bounded(work: Callable[[], object], timeout: float) -> bool:
    """Run ``work`` in a daemon thread; False when it did not end within ``timeout`` s."""
    thread = threading.Thread(target=work, name='ros-teardown', daemon=True)
    thread.start()
    thread.join(timeout)
    return not thread.is_alive()


def run_component(component: Component, args: list[str] | None = None) -> int:
    """``run_node`` of a node module's ``COMPONENT``: the node alone in this process."""
    return run_node(component.make, component.name, config_errors=component.config_errors,
                    on_exit=component.on_exit, args=args)
