"""The rclpy executors a process of ours can spin on, by name (a node alone, the recorder, a container)."""
from __future__ import annotations

from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

EXECUTORS = ('events', 'single', 'multi')


def make_executor(kind: str, nodes: int = 1):
    """'events' (rclpy's EventsExecutor: one thread, callbacks dispatched from C++ queues; experimental in
    Jazzy), 'single' (SingleThreadedExecutor) or 'multi' (MultiThreadedExecutor, a thread per node);
    ValueError for another name."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor  # noqa: PLC0415  experimental in Jazzy
        return EventsExecutor()
    if kind == 'single':
        return SingleThreadedExecutor()
    if kind == 'multi':
        return MultiThreadedExecutor(num_threads=nodes + 1)
    raise ValueError(f'executor {kind!r}: not one of {", ".join(EXECUTORS)}')
