"""Start the nodes of a launch file as separate processes: our stand-in for `ros2 launch`.

Each node runs as its installed executable (``<prefix>/lib/<package>/<executable>``, where
``ros2 run`` looks), with ``--ros-args`` for its name, parameters and remappings. The
launcher waits until every node is visible in the ROS graph, forwards each process's log
lines prefixed with the node name, and shuts all of them down (SIGINT, then SIGTERM, then
SIGKILL) on Ctrl-C, on SIGTERM, or as soon as a required node exits. Children die with
the launcher even if it is killed (PR_SET_PDEATHSIG), so no orphan survives.
"""
from __future__ import annotations

import os
import signal
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import TextIO

import rclpy
import yaml
from rclpy.node import Node

from essg_bringup.errors import EssgBringupError
from essg_bringup.launch_config import LaunchConfig, NodeSpec
from essg_bringup.process import ManagedProcess, stop_all


class LaunchError(EssgBringupError):
    """A node could not be found, started, or did not come up in time."""


def find_executable(package: str, executable: str) -> Path:
    """Find ``lib/<package>/<executable>`` under the AMENT_PREFIX_PATH prefixes."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in prefixes:
        candidate = Path(prefix) / 'lib' / package / executable
        if candidate.is_file():
            return candidate
    raise LaunchError(f'executable {executable!r} of package {package!r} not found under '
                      f'AMENT_PREFIX_PATH ({len(prefixes)} prefixes); did you build and source env.sh?')


def node_command(spec: NodeSpec, param_dir: Path, use_sim_time: bool | None = None) -> list[str]:
    """The command line of one node: executable, its arguments, then --ros-args."""
    if spec.cmd:
        cmd = list(spec.cmd)
    else:
        exe = find_executable(spec.package, spec.executable)
        cmd = [str(exe)] if os.access(exe, os.X_OK) else [sys.executable, str(exe)]
    cmd += spec.arguments + ['--ros-args', '-r', f'__node:={spec.name}']
    if spec.namespace.strip('/'):
        cmd += ['-r', f'__ns:=/{spec.namespace.strip("/")}']
    for file in spec.param_files:
        cmd += ['--params-file', str(file)]
    inline = dict(spec.inline_params)
    if use_sim_time is not None:
        inline.setdefault('use_sim_time', use_sim_time)
    if inline:
        file = param_dir / f'{spec.name}.yaml'
        file.write_text(yaml.safe_dump({spec.fqn: {'ros__parameters': inline}}))
        cmd += ['--params-file', str(file)]
    for src, dst in spec.remappings.items():
        cmd += ['-r', f'{src}:={dst}']
    return cmd


class Launcher:
    """Run the nodes of a launch configuration; a context manager that always cleans up.

    >>> with Launcher(config) as launch:   # doctest: +SKIP
    ...     launch.wait_until_up()
    ...     code = launch.spin()           # until Ctrl-C or a required node exits
    """

    def __init__(self, config: LaunchConfig, *, sink: TextIO | None = sys.stdout,
                 env: Mapping[str, str] | None = None, up_timeout: float = 60.0):
        self.config = config
        self.sink = sink
        self.env = dict(os.environ if env is None else env)
        self.up_timeout = up_timeout
        self.processes: list[ManagedProcess] = []
        self._tmp = tempfile.TemporaryDirectory(prefix='essg-launch-')
        self._stop_requested = False
        self.exit_reason = ''

    def __enter__(self) -> Launcher:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.shutdown()

    def log(self, message: str) -> None:
        """Write ``[launch] message`` to the sink, if there is one."""
        if self.sink is not None:
            self.sink.write(f'[launch] {message}\n')
            self.sink.flush()

    def start(self) -> None:
        """Start every node of the launch file as its own process (does not wait for them to come up)."""
        param_dir = Path(self._tmp.name)
        commands = [(spec, node_command(spec, param_dir)) for spec in self.config.nodes]
        for spec, cmd in commands:
            env = dict(self.env)
            env.update(spec.env)
            proc = ManagedProcess(spec.name, cmd, env=env, sink=self.sink).start()
            self.processes.append(proc)
            what = f'{spec.package}/{spec.executable}' if not spec.cmd else ' '.join(spec.cmd)
            self.log(f'started {spec.fqn} ({what}) pid {proc.pid}')

    def wait_until_up(self) -> None:
        """Block until every node appears in the ROS graph; raise if one dies or times out."""

        wanted = {spec.fqn for spec in self.config.nodes}
        context = rclpy.Context()
        domain = self.env.get('ROS_DOMAIN_ID')   # the nodes' domain, which need not be this process's
        rclpy.init(context=context, domain_id=int(domain) if domain else None)
        try:
            probe = Node('essg_launch_probe', context=context, enable_rosout=False,
                         start_parameter_services=False)
            deadline = time.monotonic() + self.up_timeout
            while True:
                self._raise_if_dead()
                seen = {(ns.rstrip('/') + '/' + n) for n, ns in probe.get_node_names_and_namespaces()}
                missing = wanted - seen
                if not missing:
                    break
                if time.monotonic() > deadline:
                    raise LaunchError(f'nodes not up after {self.up_timeout:.0f} s: {sorted(missing)}')
                time.sleep(0.1)
            probe.destroy_node()
        finally:
            rclpy.shutdown(context=context)
        self.log(f'all {len(wanted)} nodes are up')

    def _raise_if_dead(self) -> None:
        for proc in self.processes:
            code = proc.poll()
            if code is not None:
                tail = '\n'.join(list(proc.lines)[-15:])
                raise LaunchError(f'{proc.name} exited with code {code} before the graph was up:\n{tail}')

    def request_stop(self, *_: object) -> None:
        """Make :meth:`spin` return (the SIGINT / SIGTERM handler while it runs)."""
        self._stop_requested = True

    def spin(self, timeout: float | None = None) -> int:
        """Run until Ctrl-C/SIGTERM, a required node exits, or ``timeout``; return an exit code."""
        old = {s: signal.signal(s, self.request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
        deadline = None if timeout is None else time.monotonic() + timeout
        code = 0
        try:
            while not self._stop_requested:
                exited = [(p, p.poll()) for p in self.processes if p.poll() is not None]
                required = [(p, c) for p, c in exited
                            if self._spec(p.name).required]
                if required:
                    proc, code = required[0]
                    self.exit_reason = f'{proc.name} exited with code {code}'
                    break
                if deadline is not None and time.monotonic() > deadline:
                    self.exit_reason = 'timeout'
                    break
                time.sleep(0.1)
            else:
                self.exit_reason = 'stop requested (signal)'
        finally:
            for sig, handler in old.items():
                signal.signal(sig, handler)
        self.log(f'shutting down: {self.exit_reason}')
        return code

    def _spec(self, name: str) -> NodeSpec:
        return next(s for s in self.config.nodes if s.name == name)

    def shutdown(self, timeout: float = 20.0) -> dict[str, int]:
        """Stop every process (SIGINT, then SIGTERM / SIGKILL after ``timeout``); return the exit code per node."""
        codes = stop_all(self.processes, timeout=timeout)
        if codes:
            self.log('stopped: ' + ', '.join(f'{n} ({c})' for n, c in codes.items()))
        self.processes = []
        self._tmp.cleanup()
        return codes
