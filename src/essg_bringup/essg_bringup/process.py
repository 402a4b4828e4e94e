"""Child processes that forward their output with a name prefix and never outlive their parent.

One implementation used by the launcher (`essg launch`) and by the multi-process test harness.
"""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TextIO

from essg_bringup.errors import EssgBringupError

_PR_SET_PDEATHSIG = 1


class ProcessError(EssgBringupError):
    """A managed process could not be started or did not stop."""


def ros_env(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment of node processes: the caller's ROS domain (0 when unset) and localhost-only
    discovery unless configured otherwise (``base``: default this process's environment)."""
    env = dict(os.environ if base is None else base)
    env.setdefault('ROS_DOMAIN_ID', '0')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return env


def _die_with_parent() -> None:
    """Runs in the child before exec: SIGTERM it when the parent dies (even by SIGKILL)."""
    try:
        libc = ctypes.CDLL('libc.so.6', use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:  # not Linux: best effort only
        pass


@dataclass
class ManagedProcess:
    """A named child process whose stdout and stderr lines are forwarded as ``[name] line``.

    The last ``keep_lines`` lines are kept in ``lines`` so tests and the launcher can show
    what a process said before it died. ``on_line`` is called for every line (from a reader
    thread).
    """

    name: str
    cmd: Sequence[str]
    env: Mapping[str, str] | None = None
    cwd: str | None = None
    sink: TextIO | None = None
    on_line: Callable[[str, str], None] | None = None
    keep_lines: int = 2000
    lines: deque = field(default_factory=deque, init=False)
    popen: subprocess.Popen | None = field(default=None, init=False)
    _reader: threading.Thread | None = field(default=None, init=False)

    def start(self) -> ManagedProcess:
        """Start the child in its own process group and forward its lines; return self (ProcessError if it fails)."""
        self.lines = deque(maxlen=self.keep_lines)
        env = dict(os.environ if self.env is None else self.env)
        env.setdefault('PYTHONUNBUFFERED', '1')
        # ROS loggers print in colour only on a terminal; keep the prefix readable
        env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
        try:
            self.popen = subprocess.Popen(
                list(self.cmd), env=env, cwd=self.cwd, stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
                start_new_session=True, preexec_fn=_die_with_parent)
        except OSError as exc:
            raise ProcessError(f'{self.name}: cannot start {self.cmd[0]!r}: {exc}') from exc
        self._reader = threading.Thread(target=self._forward, name=f'log-{self.name}', daemon=True)
        self._reader.start()
        return self

    def _forward(self) -> None:
        assert self.popen is not None and self.popen.stdout is not None
        for raw in self.popen.stdout:
            line = raw.rstrip('\n')
            self.lines.append(line)
            if self.sink is not None:
                try:
                    self.sink.write(f'[{self.name}] {line}\n')
                    self.sink.flush()
                except ValueError:  # sink closed during shutdown
                    pass
            if self.on_line is not None:
                self.on_line(self.name, line)

    @property
    def pid(self) -> int:
        """The child's process id, or -1 before it started."""
        return self.popen.pid if self.popen else -1

    def poll(self) -> int | None:
        """Exit code, or None while running."""
        return None if self.popen is None else self.popen.poll()

    def alive(self) -> bool:
        """Whether the child was started and is still running."""
        return self.popen is not None and self.popen.poll() is None

    def output(self) -> str:
        """The kept lines of the child's output, joined by newlines."""
        return '\n'.join(self.lines)

    def send(self, sig: int) -> None:
        """Signal the whole process group of the child (it may have children of its own)."""
        if self.alive():
            try:
                os.killpg(self.popen.pid, sig)
            except ProcessLookupError:
                pass

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT (clean ROS shutdown), then SIGTERM, then SIGKILL; return the exit code."""
        if self.popen is None:
            return 0
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if not self.alive():
                break
            self.send(sig)
            try:
                self.popen.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        if self.alive():
            raise ProcessError(f'{self.name} (pid {self.pid}) survived SIGKILL')
        # the group may hold grandchildren that ignored the signal to the leader
        try:
            os.killpg(self.popen.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        if self._reader is not None:
            self._reader.join(timeout=2.0)
        return self.popen.returncode


def stop_all(processes: Sequence[ManagedProcess], timeout: float = 10.0) -> dict[str, int]:
    """Stop several processes at once: SIGINT to all, then wait for all (not one by one)."""
    for proc in processes:
        proc.send(signal.SIGINT)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(p.alive() for p in processes):
        time.sleep(0.05)
    return {proc.name: proc.stop(timeout=0.1) for proc in processes}


def python_executable_cmd(path: str) -> list[str]:
    """Run an installed console script with the current interpreter (works without +x)."""
    return [sys.executable, path]
