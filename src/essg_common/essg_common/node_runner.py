"""The ``main()`` of every node: init, build, spin, clean shutdown; bad parameters exit with code 2."""
from __future__ import annotations

import faulthandler
import os
import select
import signal
import sys
import threading
import time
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
    The stop is bounded (``StopWatchdog``): a node still running ``STOP_GRACE`` s after the first SIGINT, or
    after its spin ended, prints the stacks of its threads and exits with code 1.
    """
    try:
        grace = stop_grace()
    except ConfigError as exc:
        print(f'{name}: {exc}', file=sys.stderr, flush=True)
        return 2
    _preload_lazy_modules()
    rclpy.init(args=sys.argv if args is None else args)
    watchdog = StopWatchdog(name, grace)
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
        watchdog.arm()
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
STOP_GRACE = 12.0        # s: before the launcher's SIGTERM (20 s after its SIGINT) and SIGKILL (3 s later)


def stop_grace() -> float:
    """The stop's grace in s: ``$ESSG_STOP_GRACE`` when set (a launcher that waits longer), else STOP_GRACE."""
    text = os.environ.get('ESSG_STOP_GRACE', '')
    try:
        return float(text) if text else STOP_GRACE
    except ValueError:
        raise ConfigError(f'ESSG_STOP_GRACE must be a number of seconds, got {text!r}') from None


class StopWatchdog:
    """Bound a node's stop, and say where it hung (once in 18 demos the policy outlived SIGINT by 20 s, silent,
    and was SIGKILLed; a py-spy dump could not be taken in time).

    Armed by the first SIGINT, seen through the interpreter's wakeup fd (written by its C-level handler,
    which rclpy's handler chains, even while the main thread is blocked in C); by rclpy's context going
    down (its own handler's answer to SIGTERM, and to SIGINT where the interpreter has no handler: a
    process started with SIGINT ignored, as a shell's background job is); or by :meth:`arm`. From then
    on, ``grace`` s later, ``faulthandler`` (its own C thread, no GIL needed) prints every thread's stack
    to stderr and ends the process with code 1. A process that exits sooner never hears of it.
    """

    def __init__(self, name: str, grace: float = STOP_GRACE) -> None:
        self.name, self.grace = name, grace
        self._armed = threading.Event()
        self._lock = threading.Lock()
        read_fd, write_fd = os.pipe()
        os.set_blocking(write_fd, False)
        try:
            signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
        except ValueError:   # not the main thread: the context's end and arm() alone
            os.close(read_fd)
            os.close(write_fd)
            read_fd = -1
        threading.Thread(target=self._watch, args=(read_fd,), name='stop-watchdog', daemon=True).start()

    def _watch(self, read_fd: int, poll: float = 0.2) -> None:
        fds = [read_fd] if read_fd >= 0 else []
        while not self._armed.is_set():
            readable, _, _ = select.select(fds, [], [], poll)
            # the wakeup fd carries the numbers of the signals caught
            if (readable and signal.SIGINT in os.read(read_fd, 64)) or not rclpy.ok():
                self.arm()

    def arm(self) -> None:
        """Start the grace period now (once: a later call keeps the first deadline)."""
        with self._lock:
            if self._armed.is_set():
                return
            self._armed.set()
        faulthandler.dump_traceback_later(self.grace, exit=True, file=sys.stderr)
        threading.Thread(target=self._say, name='stop-watchdog-note', daemon=True).start()

    def _say(self) -> None:
        time.sleep(max(self.grace - 0.3, 0.0))
        print(f'{self.name}: still running {self.grace:.0f} s after the stop began: the stacks of its threads '
              'follow, then it exits with code 1', file=sys.stderr, flush=True)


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
