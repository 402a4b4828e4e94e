"""Where embarrassingly parallel work runs: here, one task after another (the default), or on Ray.

The viewpoint cache and the detector dataset (per scene), the DAgger and REINFORCE rollouts and the
evaluations (per episode) are maps of a module-level function over independent tasks. An engine
runs such a map and yields the results in the order of the tasks, whichever worker finished first,
so what a stage writes does not depend on the engine: every task carries its own seed.

    LocalEngine()             each task in this process, in order (what every command does without --ray)
    RayEngine('auto')         a local Ray started on this machine (``workers`` CPUs, default: all)
    RayEngine('HOST:6379')    an existing Ray cluster (docs/scale.md)

Ray is optional (requirements/ installs it): only ``RayEngine`` imports it.
"""
from __future__ import annotations

import os
import socket
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from tqdm import tqdm

from essg_common.errors import EssgError


class EngineError(EssgError, RuntimeError):
    """Ray is missing or its cluster cannot be reached."""


class Engine:
    """Runs ``fn(*task)`` (or ``fn(shared, *task)``) for every task; results in task order."""

    name = 'local'
    workers = 1

    def map(self, fn: Callable, tasks: Sequence[tuple], *, shared: Any = None, desc: str = '',
            unit: str = 'task', progress: bool = True) -> Iterator[Any]:
        """Yield ``fn``'s result of each task, in the order of ``tasks``.

        ``shared`` (when not None) is passed as the first argument of every call: a large object that
        every task needs (a model's weights), sent to each Ray worker once rather than with every task.
        """
        raise NotImplementedError

    def close(self) -> None:
        """Release the engine's workers (a no-op here)."""

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LocalEngine(Engine):
    """Each task in this process, one after another."""

    def map(self, fn, tasks, *, shared=None, desc='', unit='task', progress=True):
        """Yield ``fn``'s result of each task, computed here in order."""
        for task in tqdm(tasks, desc=desc, unit=unit, disable=not progress or not desc):
            yield fn(*task) if shared is None else fn(shared, *task)


class RayEngine(Engine):
    """Tasks as Ray remote functions of one CPU each, on a local Ray or an existing cluster.

    ``address`` 'auto' starts a local Ray with ``workers`` CPUs (default: every core) unless
    RAY_ADDRESS names a cluster; any other address joins that cluster. The workers inherit this
    process's environment (a local Ray) or need the same set-up (scripts/setup.sh, ``source env.sh``)
    before ``ray start`` on each machine of a cluster.
    """

    name = 'ray'

    def __init__(self, address: str = 'auto', workers: int | None = None):
        try:
            import ray  # noqa: PLC0415  optional, and slow to import (2 s)
        except ImportError as exc:   # optional: requirements/base.txt pins it
            raise EngineError('--ray needs the ray package (pip install -r requirements/base.txt)') from exc
        self._ray = ray
        self._own = not ray.is_initialized()
        if self._own:
            local = address == 'auto' and not os.environ.get('RAY_ADDRESS')
            if not local:
                _check_reachable(address if address != 'auto' else os.environ['RAY_ADDRESS'])
            kwargs = {'num_cpus': workers} if local and workers else {}
            try:
                ray.init(address=None if local else address, include_dashboard=False, log_to_driver=True,
                         configure_logging=False, **kwargs)
            except (ConnectionError, ValueError, RuntimeError) as exc:
                raise EngineError(f'cannot start or join Ray at {address!r}: {exc}') from exc
        self.workers = int(ray.cluster_resources().get('CPU', 1))
        self._remote: dict[Callable, Any] = {}

    def map(self, fn, tasks, *, shared=None, desc='', unit='task', progress=True):
        """Submit every task, then yield the results in task order as they arrive."""
        ray = self._ray
        remote = self._remote.setdefault(fn, ray.remote(num_cpus=1, max_retries=2)(fn))
        head = () if shared is None else (ray.put(shared),)   # one copy in the object store for all tasks
        refs = [remote.remote(*head, *task) for task in tasks]
        done: dict[Any, Any] = {}
        with tqdm(total=len(refs), desc=f'{desc} (ray, {self.workers} CPUs)' if desc else '', unit=unit,
                  disable=not progress or not desc) as bar:
            pending = list(refs)
            for ref in refs:
                while ref not in done:
                    ready, pending = ray.wait(pending, num_returns=1)
                    done[ready[0]] = ray.get(ready[0])
                    bar.update(1)
                yield done.pop(ref)

    def close(self) -> None:
        """Shut the local Ray down when this engine started it."""
        if self._own and self._ray.is_initialized():
            self._ray.shutdown()


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """Fail fast on a cluster address nobody listens at (Ray itself retries for minutes)."""
    host, _, port = address.removeprefix('ray://').rpartition(':')
    try:
        with socket.create_connection((host or 'localhost', int(port)), timeout=timeout):
            pass
    except (OSError, ValueError) as exc:
        raise EngineError(f'cannot start or join Ray at {address!r}: nothing answers there ({exc}); '
                          'start the head with `ray start --head` (docs/scale.md)') from exc


def make_engine(ray: str | None = None, workers: int | None = None) -> Engine:
    """The engine of a command's ``--ray`` option: None → LocalEngine, 'auto' or an address → RayEngine."""
    return LocalEngine() if not ray else RayEngine(ray, workers)


def add_engine_arguments(parser) -> None:
    """Add ``--ray [ADDRESS]`` and ``--ray-workers N`` to an argparse parser."""
    parser.add_argument('--ray', nargs='?', const='auto', default=None, metavar='ADDRESS',
                        help="run the per-scene / per-episode work on Ray: 'auto' (or no value) starts a local Ray, "
                             'HOST:PORT joins a cluster (docs/scale.md); without it everything runs in this process')
    parser.add_argument('--ray-workers', type=int, default=None, metavar='N',
                        help='--ray auto: CPUs of the local Ray (default: every core)')
